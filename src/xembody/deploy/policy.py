"""``Policy``: a trained checkpoint, ready to act.

```python
policy = Policy.from_pretrained("runs/demo/checkpoints/last")
out = policy.predict(obs_history, goal, dataset="sim_widowx", num_samples=4)
out.actions      # [B, S, K, 7] normalized unified actions
out.raw_actions  # [B, S, K, 7] in that dataset's unified raw units
out.waypoints    # [B, S, K, 2] metres in the robot frame (navigation datasets), else None
out.distance     # [B] predicted steps to the goal
out.embedding    # [B, D]
```

Images go through :func:`xembody.data.transforms.preprocess_frames`, the function the training
sampler uses, so deployment sees exactly what training saw (center crop to the model's aspect,
bilinear resize, oldest frame first).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from xembody.config import from_dict
from xembody.data.alignment import ACTION_DIM, unified_to_navigation
from xembody.data.normalization import ActionStats
from xembody.data.registry.spec import DatasetSpec
from xembody.data.sampling import SamplingConfig
from xembody.data.transforms import preprocess_frames
from xembody.models.config import ModelConfig
from xembody.models.encoders import prepare_for_inference
from xembody.models.policy_model import PolicyModel
from xembody.policy_output import PolicyOutput
from xembody.train import checkpoint as ckpt

log = logging.getLogger(__name__)


@dataclass
class TrainedDataset:
    """One dataset the checkpoint was trained on: its id, spec and action stats."""

    dataset_id: int
    spec: DatasetSpec
    stats: ActionStats


class NonFiniteOutputError(ArithmeticError):
    """``predict`` computed a NaN or infinite action or distance (it returns none)."""


def _as_uint8_images(value, name: str, per_item_dims: int) -> np.ndarray:
    """numpy uint8 with a batch axis; ``per_item_dims`` = 4 for a history, 3 for one image."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    value = np.asarray(value)
    if value.dtype != np.uint8:
        raise ValueError(f"{name}: expected uint8 RGB pixels (0-255), got dtype {value.dtype}")
    if value.ndim == per_item_dims:
        value = value[None]
    if value.ndim != per_item_dims + 1:
        want = "[B, C+1, H, W, 3] or [C+1, H, W, 3]" if per_item_dims == 4 else "[B, H, W, 3] or [H, W, 3]"
        raise ValueError(f"{name}: expected {want}, got shape {list(value.shape)}")
    if value.shape[-1] != 3:
        hint = " (channel-first? move channels last)" if value.shape[-3] == 3 else ""
        raise ValueError(f"{name}: expected RGB channels last [..., H, W, 3], got shape "
                         f"{list(value.shape)}{hint}")
    if 0 in value.shape:
        raise ValueError(f"{name}: empty array of shape {list(value.shape)} (a batch of 0, or "
                         "an image without pixels)")
    return value


class CompiledEncode:
    """``model.encode_parts`` through ``torch.compile`` (inductor, the weights frozen into the
    compiled code as constants) for batch-1 calls; other batch sizes run eagerly, so a caller
    that encodes many map nodes at once does not recompile per size.

    Compiling happens on the first batch-1 call and takes tens of seconds (cpu-small) to
    minutes (paper-27m) on a small CPU; what it saves is in docs/deploy.md ("What predict
    costs"). A compile or run that fails (no C++ compiler, a backend error) logs a warning
    and every later call runs eagerly (``failed`` says why). The model's weights must not
    change afterwards.
    """

    def __init__(self, model: PolicyModel):
        self.model = model
        self.compiled = torch.compile(model.encode_parts, dynamic=False,
                                      options={"freezing": True})
        self.failed: str | None = None

    def __call__(self, obs: torch.Tensor, goal: torch.Tensor | None,
                 goal_mask: torch.Tensor | None,
                 obs_tokens: torch.Tensor | None = None,
                 dataset_id: torch.Tensor | None = None,
                 ) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self.failed is None and obs.shape[0] == 1:
            self.model.check_images(obs, goal, goal_mask)  # bad input: its own error, eagerly
            self.model.check_dataset_id(dataset_id, 1)
            try:
                return self.compiled(obs, goal, goal_mask, obs_tokens, dataset_id=dataset_id)
            except Exception as exc:  # noqa: BLE001 - any backend failure falls back to eager
                first = str(exc).splitlines()[0] if str(exc) else ""
                self.failed = f"{type(exc).__name__}: {first}"
                log.warning("torch.compile of the encoders failed (%s); encoding eagerly",
                            self.failed)
        return self.model.encode_parts(obs, goal, goal_mask, obs_tokens, dataset_id=dataset_id)


class FrameTokens:
    """The observation encoder's token of each recently seen (preprocessed) frame.

    A control loop sends the history t-C..t each step: C of its C+1 frames came in an earlier
    call, and a frame's token depends on that frame alone, so only new frames are encoded
    (paper-27m: one EfficientNet-b3 pass instead of six per call). Keyed by the frame's bytes
    (a dict compares them on a hash match: exact); the least recently used beyond
    ``capacity`` frames are dropped. ``hits`` / ``misses`` count frames. Thread-safe.
    """

    def __init__(self, encoder: torch.nn.Module, capacity: int):
        self.encoder, self.capacity = encoder, capacity
        self.tokens: OrderedDict[bytes, torch.Tensor] = OrderedDict()
        self.hits = self.misses = 0
        self._lock = threading.Lock()

    def __call__(self, frames: np.ndarray, device: torch.device) -> torch.Tensor:
        """Tokens float [N, D] of frames uint8 [N, H, W, 3]."""
        keys = [frame.tobytes() for frame in frames]
        with self._lock:
            first = {}
            for i, key in enumerate(keys):
                if key not in self.tokens:
                    first.setdefault(key, i)
            self.misses += len(first)
            self.hits += len(keys) - len(first)
            if first:
                new = self.encoder(torch.from_numpy(frames[list(first.values())]).to(device))
                self.tokens.update(zip(first, new))
            out = []
            for key in keys:
                self.tokens.move_to_end(key)
                out.append(self.tokens[key])
            while len(self.tokens) > self.capacity:
                self.tokens.popitem(last=False)
        return torch.stack(out)


class Policy:
    """A model, its config and the normalization of every dataset it was trained on.

    ``frame_tokens``: how many frames' observation tokens :class:`FrameTokens` keeps between
    calls (0: encode every frame of every call). ``compile=True`` runs batch-1 encoding
    through :class:`CompiledEncode` (off by default: minutes of compiling on a small CPU for
    a modest share of the encoder's time, docs/deploy.md "What predict costs").
    """

    def __init__(self, model: PolicyModel, datasets: dict[str, TrainedDataset],
                 device: torch.device, checkpoint: Path | None = None,
                 sampling: dict | None = None, compile: bool = False, frame_tokens: int = 64):
        # eval mode, and the EfficientNet trunks' inference-only rewrites (fused SiLU, folded
        # padding, 1x1 convs as GEMMs; same outputs within float rounding, docs/deploy.md
        # "What predict costs").
        self.model = prepare_for_inference(model.eval())
        self.config: ModelConfig = model.config
        self.datasets = datasets
        self.device = device
        self.checkpoint = checkpoint
        self.sampling = sampling or {}  # the training run's data.sampling, as saved
        self._encode = CompiledEncode(self.model) if compile else self.model.encode_parts
        self.frame_tokens = (FrameTokens(self.model.obs_encoder, frame_tokens)
                             if frame_tokens > 0 else None)

    def trained_goal_range(self, navigation: bool) -> tuple[int, int] | None:
        """(min, max) goal offsets in steps the model was trained on for navigation or arm
        datasets, so the distances its head has seen; None when the checkpoint does not say."""
        if not self.sampling:
            return None
        return from_dict(SamplingConfig, self.sampling, "sampling").goal_range(navigation)

    @classmethod
    def from_pretrained(cls, path: str | Path, *, device: str | torch.device = "cpu",
                        weights: str = "ema", preset: str | None = None,
                        compile: bool = False) -> Policy:
        """Load a checkpoint directory (or a run folder / ``last`` link).

        Args:
            device: where to run (``cpu``, ``cuda``, ``cuda:1``).
            weights: ``ema`` (default; what validation used) or ``model`` (raw weights).
            preset: if given, refuse a checkpoint trained with another preset.
            compile: encode batch-1 calls through ``torch.compile`` (:class:`CompiledEncode`).
        """
        folder = ckpt.resolve(path)
        saved = ckpt.read_config(folder)
        if preset is not None and saved.get("preset") != preset:
            raise ckpt.CheckpointError(f"{folder}: trained with preset {saved.get('preset')!r}, "
                                       f"not {preset!r}")
        model_config = ckpt.read_model_config(folder, saved)
        if weights not in ("ema", "model"):
            raise ValueError(f"weights: expected 'ema' or 'model', got {weights!r}")
        file = folder / (ckpt.EMA_FILE if weights == "ema" else ckpt.MODEL_FILE)
        model = PolicyModel(model_config, load_encoder_weights=False)
        ckpt.load_into(model, ckpt.load_weights(file), file)
        norm = ckpt.read_normalization(folder)
        datasets = {}
        for i, name in enumerate(norm.get("datasets", [])):
            entry = norm[name]
            datasets[name] = TrainedDataset(i, from_dict(DatasetSpec, entry["spec"]),
                                            ActionStats.from_json(entry["stats"], str(folder)))
        device = torch.device(device)
        sampling = (saved.get("train") or {}).get("data", {}).get("sampling")
        return cls(model.to(device), datasets, device, folder, sampling, compile=compile)

    def dataset(self, name: str) -> TrainedDataset:
        try:
            return self.datasets[name]
        except KeyError:
            raise ValueError(f"dataset {name!r}: this checkpoint was not trained on it; trained on "
                             f"{sorted(self.datasets)}") from None

    def dataset_ids(self, name: str, batch: int) -> torch.Tensor | None:
        """The ``dataset_id`` argument of ``model.encode`` for ``batch`` samples acting as
        dataset ``name``'s robot: int64 [batch] on the policy's device for a model with
        ``dataset_tokens``, None for one without (which takes any dataset name). ValueError
        for a dataset the checkpoint was not trained on, where the model needs its token."""
        if not self.config.dataset_tokens:
            return None
        return torch.full((batch,), self.dataset(name).dataset_id, dtype=torch.long,
                          device=self.device)

    def preprocess(self, frames: np.ndarray) -> np.ndarray:
        """Frames uint8 [N, H, W, 3] of any size -> the model's input size (the training transform)."""
        size = (self.config.image_size, self.config.image_size)
        return preprocess_frames(list(frames), size)

    @torch.inference_mode()  # no autograd bookkeeping at all (cheaper than no_grad)
    def predict(self, obs_history, goal=None, *, dataset: str, num_samples: int = 1,
                goal_mask=None, seed: int | None = None) -> PolicyOutput:
        """Actions and distance for a batch of observation histories and goal images.

        Args:
            obs_history: uint8 [B, C+1, H, W, 3] (or unbatched [C+1, H, W, 3]), oldest frame
                first, any H and W (center-cropped and resized like in training).
            goal: uint8 [B, H, W, 3] (or [H, W, 3]); None hides the goal.
            dataset: which training dataset's action units to return (``raw_actions``);
                for a model with ``dataset_tokens``, also the robot it acts as.
            num_samples: S action chunks sampled per observation; 0 skips the action head
                (distance and embedding only, e.g. to localize against many map nodes).
            goal_mask: optional bool [B]; True hides that sample's goal.
            seed: makes the sampled actions reproducible.
        """
        info = self.dataset(dataset)
        c = self.config
        if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)):
            raise ValueError(f"num_samples: expected an integer >= 0, got {num_samples!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or not 0 <= seed < 2**63):
            raise ValueError(f"seed: expected None or an integer in [0, 2**63), got {seed!r}")
        obs = _as_uint8_images(obs_history, "obs_history", 4)
        batch = obs.shape[0]
        if obs.shape[1] != c.num_frames:
            raise ValueError(f"obs_history: {obs.shape[1]} frames, this model takes {c.num_frames} "
                             f"(context {c.context} + the current frame), oldest first")
        obs = np.stack([self.preprocess(history) for history in obs])
        if goal is None:
            goal_img = np.zeros((batch, c.image_size, c.image_size, 3), dtype=np.uint8)
            mask = np.ones(batch, dtype=bool)
        else:
            goal_img = _as_uint8_images(goal, "goal", 3)
            if goal_img.shape[0] != batch:
                raise ValueError(f"goal: batch of {goal_img.shape[0]}, obs_history has {batch}")
            goal_img = self.preprocess(goal_img)
            mask = np.zeros(batch, dtype=bool)
        if goal_mask is not None:
            mask = mask | np.broadcast_to(np.asarray(goal_mask, dtype=bool), (batch,))
        obs_t = torch.from_numpy(obs).to(self.device)
        goal_t = torch.from_numpy(goal_img).to(self.device)
        mask_t = torch.from_numpy(mask).to(self.device)
        generator = None
        if seed is not None:
            generator = torch.Generator(device=self.device).manual_seed(seed)
        tokens = None
        if self.frame_tokens is not None:
            tokens = self.frame_tokens(obs.reshape(-1, *obs.shape[2:]), self.device)
            tokens = tokens.view(batch, c.num_frames, -1)
        z, pair_token = self._encode(obs_t, goal_t, mask_t, tokens,
                                     dataset_id=self.dataset_ids(dataset, batch))
        if num_samples < 0:
            raise ValueError(f"num_samples: expected >= 0, got {num_samples}")
        if num_samples == 0:
            actions = np.zeros((batch, 0, c.chunk, ACTION_DIM), dtype=np.float32)
        else:
            actions = self.model.sample_actions(z, num_samples, generator=generator).float().cpu().numpy()
        distance = self.model.predict_distance(z, pair_token).float().cpu().numpy()
        raw = info.stats.denormalize(actions)
        waypoints = None
        if info.spec.is_navigation:
            assert info.spec.navigation is not None
            deltas = unified_to_navigation(raw, info.spec.navigation.metric_waypoint_spacing)
            waypoints = np.cumsum(deltas, axis=-2)
        bad = [name for name, value in (("actions", actions), ("raw_actions", raw),
                                        ("distance", distance)) if not np.isfinite(value).all()]
        if bad:  # a robot must never be handed a NaN command
            raise NonFiniteOutputError(f"the model returned non-finite {', '.join(bad)} for "
                                       f"dataset {dataset!r}; nothing to execute")
        return PolicyOutput(actions=actions, raw_actions=raw, distance=distance,
                            embedding=z.float().cpu().numpy(), waypoints=waypoints)
