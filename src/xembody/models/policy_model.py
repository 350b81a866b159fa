"""``PolicyModel``: observation history + goal image -> embedding z -> action chunk, distance.

Batch contract (what the data loader delivers; B = batch, C = context, K = chunk):

=============  ==========================  ==================================================
key            dtype / shape               meaning
=============  ==========================  ==================================================
obs            uint8 [B, C+1, H, W, 3]     frames t-C..t, oldest first, channels last
goal           uint8 [B, H, W, 3]          goal frame
goal_mask      bool [B]                    True = goal hidden from the model
actions        float32 [B, K, 7]           normalized unified actions in [-1, 1]
action_pad     bool [B, K]                 True where a step is no label (past the episode, drift)
distance       float32 [B]                 steps from t to the goal frame
pair_goals     uint8 [B, P, H, W, 3]       (optional) P more goal frames of the sample's
                                           episode, each read against the current frame by
                                           the distance head alone (``sampling.distance_pairs``;
                                           needs ``distance_input: pair_encoder``)
pair_distance  float32 [B, P]              (with pair_goals) steps from t to each of them
dropout_seed   int64 [B] (optional)        the sample's key for its dropout and drop-connect
                                           masks in training (:class:`SampleNoise`)
dataset_id     int64 [B]                   the sample's dataset in the mixture: read only by
                                           a model with ``dataset_tokens`` > 0 (required then)
=============  ==========================  ==================================================

(``domain_id`` may be present; the model does not use it.)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal, NamedTuple

import torch
from torch import nn

from xembody.data.alignment import ACTION_DIM
from xembody.models.config import ModelConfig
from xembody.models.diffusion import DiffusionHead
from xembody.models.encoders import ImageEncoder
from xembody.models.heads import DiscreteHead, DistanceHead, masked_sum
from xembody.models.sample_noise import SampleNoise
from xembody.models.transformer import TokenTransformer


class LossCounts(NamedTuple):
    """What the training losses average over (float32 0-d tensors), :meth:`PolicyModel.loss_counts`."""

    actions: torch.Tensor  # action entries of unpadded steps
    distances: torch.Tensor  # readings of the distance head the navigator reads
    embedding_distances: torch.Tensor  # readings of the head on z (embedding_distance_head)


class PolicyModel(nn.Module):
    """The cross-embodiment policy network (docs/model.md).

    Args:
        config: the architecture.
        load_encoder_weights: read ``config.encoder_weights`` (if set) into the encoders; pass
            False when the weights will come from a checkpoint anyway.

    Main entry points: :meth:`encode` (images -> z [B, D]; :meth:`encode_parts` also returns
    the distance encoder's pair token), :meth:`sample_actions` (z -> [B, S, K, 7]),
    :meth:`predict_distance` (z, and the pair token where ``distance_input`` is
    ``pair_encoder`` -> [B]) and ``forward(batch)`` (the training losses).
    """

    def __init__(self, config: ModelConfig, load_encoder_weights: bool = True):
        super().__init__()
        config.validate()
        self.config = config
        c = config
        weights = c.encoder_weights if load_encoder_weights else None
        self.obs_encoder = ImageEncoder(c.obs_encoder, 3, c.image_size, c.embed_dim, weights)
        self.goal_encoder: ImageEncoder | None = None
        if c.goal_conditioned:
            shared = weights if c.goal_encoder == c.obs_encoder else None
            self.goal_encoder = ImageEncoder(c.goal_encoder, 6, c.image_size, c.embed_dim, shared)
        # The distance head's own encoder of the (current frame, goal) pair (distance_input).
        self.distance_encoder = (ImageEncoder(c.goal_encoder, 6, c.image_size, c.embed_dim)
                                 if c.distance_input == "pair_encoder" else None)
        # One learned vector per dataset id, fed as its own token (config.dataset_tokens).
        self.dataset_embedding = (nn.Embedding(c.dataset_tokens, c.embed_dim)
                                  if c.dataset_tokens > 0 else None)
        self.transformer = TokenTransformer(c.num_tokens, c.embed_dim, c.heads, c.layers,
                                            c.ff_dim, c.dropout, c.positional_encoding)
        self.action_head: DiffusionHead | DiscreteHead
        if c.head == "diffusion":
            self.action_head = DiffusionHead(c.embed_dim, c.chunk, ACTION_DIM, c.unet_dims,
                                             c.unet_kernel, c.unet_groups, c.step_embed_dim,
                                             c.film_scale, c.diffusion_iters, c.noise_draws,
                                             c.diffusion_prediction)
        else:
            self.action_head = DiscreteHead(c.embed_dim, c.chunk, ACTION_DIM, c.num_bins,
                                            c.discrete_sampling)
        self.distance_head = DistanceHead(c.embed_dim, c.distance_bins)
        # The paper's head on z, kept beside the pair encoder's as an auxiliary loss only.
        self.embedding_distance_head = (DistanceHead(c.embed_dim, c.distance_bins)
                                        if c.embedding_distance_head else None)

    def components(self) -> dict[str, nn.Module | None]:
        """The five parts, by name (``goal_encoder`` is None without goal conditioning)."""
        parts = {"obs_encoder": self.obs_encoder, "goal_encoder": self.goal_encoder,
                 "transformer": self.transformer, "action_head": self.action_head,
                 "distance_head": self.distance_head}
        if self.distance_encoder is not None:
            parts["distance_encoder"] = self.distance_encoder
        if self.embedding_distance_head is not None:
            parts["embedding_distance_head"] = self.embedding_distance_head
        return parts

    def encode(self, obs: torch.Tensor, goal: torch.Tensor | None,
               goal_mask: torch.Tensor | None,
               obs_tokens: torch.Tensor | None = None,
               sample_noise: SampleNoise | None = None,
               dataset_id: torch.Tensor | None = None) -> torch.Tensor:
        """Embedding z float [B, D] of an observation history and goal: :meth:`encode_parts`
        without the pair token (the arguments and errors are its)."""
        return self.encode_parts(obs, goal, goal_mask, obs_tokens, sample_noise, dataset_id)[0]

    def encode_parts(self, obs: torch.Tensor, goal: torch.Tensor | None,
                     goal_mask: torch.Tensor | None,
                     obs_tokens: torch.Tensor | None = None,
                     sample_noise: SampleNoise | None = None,
                     dataset_id: torch.Tensor | None = None,
                     ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(z float [B, D], pair token float [B, D] or None): the embedding of an observation
        history and goal, and, for a model with ``distance_input: pair_encoder``, the
        distance encoder's token of the (current frame, goal) pair (zeros where the goal is
        hidden; None for other models and with every goal hidden by ``goal=None``).

        obs uint8 [B, C+1, H, W, 3] (oldest first); goal uint8 [B, H, W, 3]; goal_mask bool [B]
        (True = goal hidden: z then does not depend on the goal image at all). ``goal`` and
        ``goal_mask`` both None hide the goal of every sample (the goal encoder is skipped).
        Without goal conditioning, goal and goal_mask are ignored. ``obs_tokens`` float
        [B, C+1, D]: ``obs_encoder`` of each frame, computed by the caller (e.g. kept from
        earlier calls: each frame's token depends on that frame only). ``sample_noise``: the
        per-sample draws of the stochastic layers in training (None: the global RNG).
        ``dataset_id`` int [B]: which dataset's robot each sample is, for a model with
        ``dataset_tokens`` (ValueError when it is missing or out of range there); ignored
        by a model without.
        """
        self.check_images(obs, goal, goal_mask)
        b, t, h, w, _ = obs.shape
        if obs_tokens is None:
            tokens = self.obs_encoder(obs.reshape(b * t, h, w, 3), sample_noise).view(b, t, -1)
        else:
            tokens = obs_tokens
        tail: list[torch.Tensor] = []
        if self.dataset_embedding is not None:
            self.check_dataset_id(dataset_id, b)
            tail.append(self.dataset_embedding(dataset_id.to(obs.device)).unsqueeze(1))
        if self.goal_encoder is None:
            return self.transformer(torch.cat([tokens, *tail], dim=1), None, sample_noise), None
        if goal is None:
            goal_mask = torch.ones(b, dtype=torch.bool, device=obs.device)
            goal_token = tokens.new_zeros(b, 1, tokens.shape[-1])
        else:
            pair = torch.cat([obs[:, -1], goal], dim=-1)
            goal_token = self.goal_encoder(pair, sample_noise).unsqueeze(1)
            # Zeroing the hidden token as well as masking it keeps z exactly goal-independent.
            goal_token = torch.where(goal_mask.view(b, 1, 1), torch.zeros_like(goal_token),
                                     goal_token)
        padding = torch.cat([torch.zeros(b, t, dtype=torch.bool, device=obs.device),
                             goal_mask.view(b, 1),
                             torch.zeros(b, len(tail), dtype=torch.bool, device=obs.device)],
                            dim=1)
        z = self.transformer(torch.cat([tokens, goal_token, *tail], dim=1), padding,
                             sample_noise)
        if self.distance_encoder is None or goal is None:
            return z, None
        pair_token = self.encode_distance_pair(obs[:, -1], goal, sample_noise)
        return z, torch.where(goal_mask.view(b, 1), torch.zeros_like(pair_token), pair_token)

    def encode_distance_pair(self, current: torch.Tensor, goal: torch.Tensor,
                             sample_noise: SampleNoise | None = None) -> torch.Tensor:
        """The distance encoder's token float [N, D] of current frames and goals, uint8
        [N, H, W, 3] each, stacked on channels as the goal encoder takes them. ValueError for
        a model without one (``distance_input`` other than ``pair_encoder``)."""
        if self.distance_encoder is None:
            raise ValueError("this model has no distance encoder (distance_input: "
                             f"{self.config.distance_input}); its distance head reads z")
        return self.distance_encoder(torch.cat([current, goal], dim=-1), sample_noise)

    def check_dataset_id(self, dataset_id: torch.Tensor | None, batch: int) -> None:
        """ValueError unless ``dataset_id`` is an integer tensor [batch] of ids below
        ``config.dataset_tokens`` (a model without dataset tokens accepts anything)."""
        n = self.config.dataset_tokens
        if n == 0:
            return
        if dataset_id is None:
            raise ValueError(f"dataset_id: this model has a token per dataset "
                             f"(dataset_tokens={n}); pass the dataset id of each sample")
        if (not isinstance(dataset_id, torch.Tensor) or dataset_id.is_floating_point()
                or dataset_id.dtype == torch.bool or tuple(dataset_id.shape) != (batch,)):
            got = (f"{dataset_id.dtype} {list(dataset_id.shape)}"
                   if isinstance(dataset_id, torch.Tensor) else type(dataset_id).__name__)
            raise ValueError(f"dataset_id: expected an integer tensor [{batch}], got {got}")
        # the range needs the values: on the CPU only (no device sync) and not while tracing
        if (dataset_id.device.type == "cpu" and batch and not torch.compiler.is_compiling()
                and not 0 <= int(dataset_id.min()) <= int(dataset_id.max()) < n):
            raise ValueError(f"dataset_id: ids {sorted(set(dataset_id.tolist()))}, this model "
                             f"has tokens for datasets 0..{n - 1}")

    def sample_actions(self, z: torch.Tensor, num_samples: int = 1,
                       generator: torch.Generator | None = None,
                       impl: Literal["fast", "unet-plan", "reference"] = "fast") -> torch.Tensor:
        """Action chunks float [B, S, K, 7] in [-1, 1] for z [B, D], S = ``num_samples``.

        ``generator`` (on z's device) makes the draw reproducible. ``impl`` picks the
        diffusion sampler (:meth:`DiffusionHead.sample`; all give the same actions within
        float rounding); the discrete head ignores it.
        """
        if num_samples < 1:
            raise ValueError(f"num_samples: expected >= 1, got {num_samples}")
        if isinstance(self.action_head, DiffusionHead):
            return self.action_head.sample(z, num_samples, generator, impl=impl)
        return self.action_head.sample(z, num_samples, generator)

    def predict_distance(self, z: torch.Tensor,
                         pair_token: torch.Tensor | None = None) -> torch.Tensor:
        """Predicted temporal distance to the goal, float [B] in steps, for z [B, D] and the
        pair token [B, D] of :meth:`encode_parts`, which a model whose ``distance_input`` is
        ``pair_encoder`` reads instead of z (ValueError there without it)."""
        return self.distance_head(self._distance_input(z, pair_token))

    def _distance_input(self, z: torch.Tensor, pair_token: torch.Tensor | None) -> torch.Tensor:
        if self.distance_encoder is None:
            return z
        if pair_token is None:
            raise ValueError("pair_token: this model reads the distance from its distance "
                             "encoder's token (distance_input: pair_encoder); pass the token "
                             "encode_parts returns, with the goal shown")
        return pair_token

    def forward(self, batch: Mapping[str, torch.Tensor], generator: torch.Generator | None = None,
                noise: torch.Tensor | None = None, timesteps: torch.Tensor | None = None,
                reduction: Literal["mean", "sum"] = "mean",
                checked: bool = False) -> dict[str, torch.Tensor]:
        """Training losses for a batch (module docstring), as 0-d tensors.

        The action loss is the diffusion noise MSE or the discrete cross-entropy per action
        entry; only entries of unpadded steps count. The distance loss is the squared error
        per sample (with ``distance_bins``: the cross-entropy of the distance's bin); only
        samples whose goal is visible count.

        With ``pair_goals`` each extra pair counts as one more distance sample.

        With ``embedding_distance_head`` the head on z adds its own distance loss
        (``embedding_distance_loss``, averaged over the samples whose goal is visible).

        ``reduction="mean"``: ``loss`` = action loss + distance_weight * (``distance_loss`` +
        ``embedding_distance_loss``), with the action loss (named ``diffusion_loss`` or
        ``discrete_loss`` after the head) averaged over the counted entries and each distance
        loss over its counted samples (0 when none counts; the second only with that head).
        ``reduction="sum"``: ``action_sum``, ``action_count``, ``distance_sum``,
        ``distance_count``, ``embedding_distance_sum``, ``embedding_distance_count`` (0
        without the head; :meth:`loss_counts`), for a caller that normalizes by counts
        gathered over micro-batches and ranks.

        ``noise`` / ``timesteps`` fix the diffusion draws (see :meth:`DiffusionHead.loss`);
        otherwise they come from ``generator`` or the global RNG. The discrete head ignores
        them. The dropout and drop-connect masks of training come from each sample's
        ``dropout_seed`` when the batch has it (:class:`SampleNoise`: a sample's loss then does
        not depend on its batch-mates), else from the global RNG. ``checked=True`` skips
        :meth:`check_targets` (ValueError for bad targets) for a
        caller that already ran it on this batch, e.g. on its CPU copy, so that the check costs
        no device sync.
        """
        if not checked:
            self.check_targets(batch)
        goal_mask = self._effective_goal_mask(batch)
        seeds = batch.get("dropout_seed")
        draws = SampleNoise(seeds) if self.training and seeds is not None else None
        z, pair_token = self.encode_parts(batch["obs"], batch.get("goal"), goal_mask,
                                          sample_noise=draws, dataset_id=batch.get("dataset_id"))
        actions = batch["actions"].to(z.dtype)
        if isinstance(self.action_head, DiffusionHead):
            per_entry = self.action_head.loss(z, actions, noise, timesteps, generator)
        else:
            per_entry = self.action_head.loss(z, actions)
        action_sum, _ = masked_sum(per_entry, ~batch["action_pad"])
        err = self.distance_head.loss(self._distance_input(z, pair_token), batch["distance"])
        distance_sum, _ = masked_sum(err, ~goal_mask)
        if "pair_goals" in batch:
            distance_sum = distance_sum + self._pair_distance_sum(batch, draws)
        embedding_sum = torch.zeros((), dtype=distance_sum.dtype, device=distance_sum.device)
        if self.embedding_distance_head is not None:
            embedding_sum, _ = masked_sum(self.embedding_distance_head.loss(z, batch["distance"]),
                                          ~goal_mask)
        counts = self.loss_counts(batch)
        if reduction == "sum":
            return {"action_sum": action_sum, "action_count": counts.actions,
                    "distance_sum": distance_sum, "distance_count": counts.distances,
                    "embedding_distance_sum": embedding_sum,
                    "embedding_distance_count": counts.embedding_distances}
        action_loss = action_sum / counts.actions.clamp(min=1)
        distance_loss = distance_sum / counts.distances.clamp(min=1)
        embedding_loss = embedding_sum / counts.embedding_distances.clamp(min=1)
        out = {
            "loss": action_loss + self.config.distance_weight * (distance_loss + embedding_loss),
            f"{self.config.head}_loss": action_loss,
            "distance_loss": distance_loss,
        }
        if self.embedding_distance_head is not None:
            out["embedding_distance_loss"] = embedding_loss
        return out

    def loss_counts(self, batch: Mapping[str, torch.Tensor]) -> LossCounts:
        """What the losses average over, as float32 0-d tensors on the batch's device: the
        action entries of unpadded steps (unpadded steps x 7); the samples whose goal the
        model sees (none without goal conditioning) plus the batch's extra goal pairs
        (``pair_distance``, each one distance sample); and, for ``embedding_distance_head``,
        the samples whose goal the model sees again (0 without that head). Needs
        ``action_pad`` (and ``goal_mask`` with goal conditioning); on a CPU batch it costs no
        device sync."""
        pad = batch["action_pad"]
        actions = (~pad).sum(dtype=torch.float32) * ACTION_DIM
        visible = (~self._effective_goal_mask(batch)).sum(dtype=torch.float32)
        distances = visible
        if "pair_distance" in batch:
            distances = distances + float(batch["pair_distance"].numel())
        embedding = visible if self.embedding_distance_head is not None else torch.zeros_like(visible)
        return LossCounts(actions, distances, embedding)

    def _pair_distance_sum(self, batch: Mapping[str, torch.Tensor],
                           draws: SampleNoise | None) -> torch.Tensor:
        """The summed distance loss of the batch's extra goal pairs (``pair_goals``), each
        read by the distance head from the distance encoder's token of (current frame, goal)."""
        goals, labels = batch["pair_goals"], batch["pair_distance"]
        b, p = labels.shape
        current = batch["obs"][:, -1].repeat_interleave(p, dim=0)  # sample-major rows
        tokens = self.encode_distance_pair(current, goals.reshape(b * p, *goals.shape[2:]), draws)
        return self.distance_head.loss(tokens, labels.reshape(-1)).sum()

    def _effective_goal_mask(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        obs = batch["obs"]
        if not self.config.goal_conditioned:
            return torch.ones(obs.shape[0], dtype=torch.bool, device=obs.device)
        return batch["goal_mask"]

    def check_images(self, obs: torch.Tensor, goal: torch.Tensor | None,
                     goal_mask: torch.Tensor | None) -> None:
        """ValueError naming the input and what was expected, for malformed image inputs."""
        c = self.config
        n, s = c.num_frames, c.image_size
        want = f"uint8 [B, {n}, {s}, {s}, 3] (context {c.context} + current frame, channels last)"
        if not isinstance(obs, torch.Tensor):
            raise ValueError(f"obs: expected a tensor {want}, got {type(obs).__name__}")
        if obs.dtype != torch.uint8:
            raise ValueError(f"obs: expected dtype uint8 (raw pixels 0-255; the model "
                             f"normalizes), got {obs.dtype}")
        if obs.dim() != 5:
            raise ValueError(f"obs: expected {want}, got shape {list(obs.shape)}")
        if obs.shape[-1] != 3 and obs.shape[2] == 3:
            raise ValueError(f"obs: shape {list(obs.shape)} looks channel-first "
                             f"[B, T, 3, H, W]; expected channels last: {want}")
        if obs.shape[1] != n:
            raise ValueError(f"obs: {obs.shape[1]} history frames, expected {n} "
                             f"(context {c.context} + current): {want}")
        if tuple(obs.shape[2:]) != (s, s, 3):
            raise ValueError(f"obs: images of shape {list(obs.shape[2:])}, expected "
                             f"[{s}, {s}, 3] for this model (image_size {s})")
        if not c.goal_conditioned:
            return
        b = obs.shape[0]
        if goal is None:
            if goal_mask is not None:
                raise ValueError("goal: None but a goal_mask was given; pass the goal images, "
                                 "or goal=None and goal_mask=None to hide every goal")
            return
        if not isinstance(goal, torch.Tensor) or goal.dtype != torch.uint8:
            got = goal.dtype if isinstance(goal, torch.Tensor) else type(goal).__name__
            raise ValueError(f"goal: expected uint8 [B, {s}, {s}, 3], got {got}")
        if tuple(goal.shape) != (b, s, s, 3):
            hint = " (channel-first?)" if goal.dim() == 4 and goal.shape[1] == 3 else ""
            raise ValueError(f"goal: shape {list(goal.shape)}{hint}, expected "
                             f"[{b}, {s}, {s}, 3] (channels last)")
        if (not isinstance(goal_mask, torch.Tensor) or goal_mask.dtype != torch.bool
                or tuple(goal_mask.shape) != (b,)):
            got = (f"{goal_mask.dtype} {list(goal_mask.shape)}"
                   if isinstance(goal_mask, torch.Tensor) else type(goal_mask).__name__)
            raise ValueError(f"goal_mask: expected bool [{b}] (True = goal hidden), got {got}")

    def check_targets(self, batch: Mapping[str, torch.Tensor]) -> None:
        """ValueError for missing, misshapen or non-finite training targets, and for padded
        action steps that do not hold the pad value (:func:`pad_value`)."""
        c = self.config
        required = ["obs", "actions", "action_pad", "distance"]
        if c.goal_conditioned:
            required += ["goal", "goal_mask"]
        if c.dataset_tokens:
            required.append("dataset_id")
        missing = [k for k in required if k not in batch]
        if missing:
            raise ValueError(f"batch: missing key(s) {missing}; expected {required}")
        b = batch["obs"].shape[0]
        actions, pad, dist = batch["actions"], batch["action_pad"], batch["distance"]
        if not actions.is_floating_point() or tuple(actions.shape) != (b, c.chunk, ACTION_DIM):
            raise ValueError(f"actions: expected float [{b}, {c.chunk}, {ACTION_DIM}], got "
                             f"{actions.dtype} {list(actions.shape)}")
        if not torch.isfinite(actions).all():
            bad = (~torch.isfinite(actions)).nonzero()[0].tolist()
            raise ValueError(f"actions: non-finite value (NaN/inf) at [sample, step, dim] = "
                             f"{bad}; expected finite normalized actions in [-1, 1]")
        if pad.dtype != torch.bool or tuple(pad.shape) != (b, c.chunk):
            raise ValueError(f"action_pad: expected bool [{b}, {c.chunk}], got {pad.dtype} "
                             f"{list(pad.shape)}")
        off_contract = (actions != pad_value(actions, pad)).any(dim=-1) & pad
        if off_contract.any():  # the denoiser sees the whole chunk: a padded step's value leaks
            sample, step = off_contract.nonzero()[0].tolist()
            raise ValueError(f"actions: padded step [sample, step] = [{sample}, {step}] holds "
                             f"{actions[sample, step].tolist()}; expected the pad value (zero "
                             "motion, the gripper of the last unpadded step before it, 0 if "
                             "none), as xembody.data.alignment pads")
        if not dist.is_floating_point() or tuple(dist.shape) != (b,):
            raise ValueError(f"distance: expected float [{b}], got {dist.dtype} "
                             f"{list(dist.shape)}")
        if not torch.isfinite(dist).all():
            bad = (~torch.isfinite(dist)).nonzero()[0].tolist()
            raise ValueError(f"distance: non-finite value at sample {bad}; expected steps")
        self.check_dataset_id(batch.get("dataset_id"), b)
        if "pair_goals" in batch or "pair_distance" in batch:
            self._check_pairs(batch, b)

    def _check_pairs(self, batch: Mapping[str, torch.Tensor], b: int) -> None:
        c = self.config
        if c.distance_input != "pair_encoder":
            raise ValueError("pair_goals: the batch has extra goal pairs, but this model reads "
                             "the distance from z (distance_input: embedding); set "
                             "model.distance_input: pair_encoder or sampling.distance_pairs: 0")
        if "pair_goals" not in batch or "pair_distance" not in batch:
            raise ValueError("batch: pair_goals and pair_distance come together; got only "
                             + ("pair_goals" if "pair_goals" in batch else "pair_distance"))
        goals, labels = batch["pair_goals"], batch["pair_distance"]
        s = c.image_size
        if (not labels.is_floating_point() or labels.dim() != 2 or labels.shape[0] != b
                or not torch.isfinite(labels).all()):
            raise ValueError(f"pair_distance: expected finite float [{b}, P] (steps), got "
                             f"{labels.dtype} {list(labels.shape)}")
        p = labels.shape[1]
        if goals.dtype != torch.uint8 or tuple(goals.shape) != (b, p, s, s, 3):
            raise ValueError(f"pair_goals: expected uint8 [{b}, {p}, {s}, {s}, 3], got "
                             f"{goals.dtype} {list(goals.shape)}")


def pad_value(actions: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
    """The data contract's value of every step, float [B, K, 7], for actions float [B, K, 7]
    and pad bool [B, K]: ``actions`` where unpadded; zero motion and the gripper of the last
    unpadded step before it (0 if there is none) where padded."""
    k = actions.shape[1]
    steps = torch.arange(k, device=actions.device).expand_as(pad)
    last_valid = torch.where(pad, -1, steps).cummax(dim=1).values
    gripper = actions[..., -1].gather(1, last_valid.clamp(min=0))
    gripper = torch.where(last_valid >= 0, gripper, torch.zeros_like(gripper))
    filled = torch.cat([torch.zeros_like(actions[..., :-1]), gripper.unsqueeze(-1)], dim=-1)
    return torch.where(pad.unsqueeze(-1), filled, actions)

