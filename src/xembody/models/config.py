"""``ModelConfig``: every size and switch of the policy model, and the named presets.

The six ``paper-*`` presets rebuild the rows of the paper's table "Architectures by Parameter
Count" (27M ... 186M parameters); how its ambiguous columns were read is documented in
``docs/model.md``. ``cpu-tiny`` is for tests (builds and trains a step in milliseconds) and
``cpu-small`` trains simple simulated tasks on a 2-core CPU within about an hour.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from xembody.config import ConfigError

EFFICIENTNETS: tuple[str, ...] = tuple(f"efficientnet-b{i}" for i in range(8))
SMALL_CNNS: tuple[str, ...] = ("cnn-small", "cnn-small-spatial", "cnn-wide", "cnn-wide-spatial")
EncoderName = Literal[
    "cnn-small",
    "cnn-small-spatial",
    "cnn-wide",
    "cnn-wide-spatial",
    "efficientnet-b0",
    "efficientnet-b1",
    "efficientnet-b2",
    "efficientnet-b3",
    "efficientnet-b4",
    "efficientnet-b5",
    "efficientnet-b6",
    "efficientnet-b7",
]


@dataclass
class ModelConfig:
    """Architecture of the goal-conditioned policy (see ``docs/model.md``).

    Inputs are ``obs`` uint8 [B, context+1, image_size, image_size, 3] (oldest frame first) and
    ``goal`` uint8 [B, image_size, image_size, 3]; the model predicts ``chunk`` x 7 normalized
    unified actions in [-1, 1] and the temporal distance to the goal in steps.

    Attributes:
        image_size: side of the square input images, pixels.
        context: number of past frames C; the observation holds C+1 frames t-C..t.
        chunk: number of future actions K predicted per call.
        obs_encoder: trunk shared by the C+1 history frames: ``efficientnet-b0`` .. ``-b7``
            (efficientnet-pytorch, BatchNorm swapped for GroupNorm), ``cnn-small`` (4 conv
            layers 32-64-64-128, stride 2, GroupNorm, average pooled; ~0.1M parameters, for CPU
            training) or ``cnn-small-spatial`` (the same convolutions, the final
            ceil(image_size/16)^2 x 128 map flattened instead of pooled, so positions survive);
            ``cnn-wide`` / ``cnn-wide-spatial``: the same at twice the widths, 64-128-128-256
            (~0.4M parameters, about 4x the FLOPs).
        goal_encoder: trunk for the current frame and the goal stacked on channels (6 channels).
            Ignored when ``goal_conditioned`` is false (no goal encoder is built then).
        encoder_weights: optional safetensors file holding an efficientnet-pytorch
            ``EfficientNet`` state dict of the ``obs_encoder`` architecture (for example ImageNet
            weights the user converted with ``safetensors.torch.save_file(net.state_dict(),
            path)``; nothing is ever downloaded). It initializes the observation trunk, and the
            goal trunk too when ``goal_encoder == obs_encoder`` (its stem then gets the 3-channel
            stem weights repeated over the 6 inputs and halved). The classifier (``_fc.*``) and
            BatchNorm running statistics are dropped; BatchNorm affine weights become the
            GroupNorm affine weights. Read only when a fresh model is built for training.
        embed_dim: width D of the tokens, of the transformer and of the embedding ``z`` [B, D].
        heads: attention heads of the transformer (must divide ``embed_dim``).
        layers: transformer encoder layers (pre-norm).
        ff_dim: hidden width of each transformer layer's feed-forward block.
        dropout: dropout inside the transformer.
        positional_encoding: ``learned`` (one trained vector per token slot) or ``sinusoidal``.
        head: action head, ``diffusion`` (conditional 1-D U-Net, DDPM) or ``discrete``
            (``num_bins`` uniform bins per action entry over [-1, 1], cross-entropy).
        unet_dims: channel widths of the U-Net levels; ``len(unet_dims) - 1`` halvings of the
            chunk (a chunk that is not a multiple of ``2**(len-1)`` is padded internally).
        unet_kernel: odd Conv1d kernel size of the U-Net residual blocks.
        unet_groups: GroupNorm groups in the U-Net (must divide every ``unet_dims`` entry).
        film_scale: FiLM with scale and shift (True) or shift only (False, the NoMaD setting).
        step_embed_dim: width of the sinusoidal diffusion-step embedding.
        diffusion_iters: DDPM steps for training and sampling (squaredcos_cap_v2 schedule,
            predicted sample clipped to [-1, 1]).
        diffusion_prediction: what the denoiser predicts, ``epsilon`` (the noise: Diffusion
            Policy, NoMaD and the paper) or ``sample`` (the clean action chunk).
        noise_draws: (noise, step) draws per sample in the diffusion loss, all sharing one
            encoder pass: the CPU prototype reused each image batch for 4 draws, since the
            encoders cost far more than the denoiser.
        num_bins: bins per action entry for the ``discrete`` head.
        discrete_sampling: ``argmax`` (the most likely bin) or ``sample`` (draw a bin from the
            predicted distribution) for the ``discrete`` head.
        distance_weight: lambda, weight of the distance loss (paper: 0.001, on the MSE).
        distance_bins: 0 (the paper) regresses the distance with a squared error; N >= 2
            classifies it over the whole steps 0..N-1 (the last bin "N-1 or more") with
            cross-entropy and reads the expected bin (:class:`~xembody.models.heads.DistanceHead`).
            For navigation goals 0-M use N = M + 1: far goals (labelled M) share the last bin.
        distance_input: what the distance head reads. ``embedding`` (the paper): z, the
            transformer's output over the history and goal tokens. ``pair_encoder``: the
            token of its own encoder (the goal encoder's architecture, separate weights) of
            the (current frame, goal) pair, so the distance is learnt apart from the action
            path and a sample's extra goal pairs (``sampling.distance_pairs``) cost one
            encoder pass each, not a whole forward (docs/model.md, "Where the distance head
            reads").
        embedding_distance_head: with ``distance_input: pair_encoder``, also keep the
            paper's distance head on z and train it with the same loss and weight: an
            auxiliary objective of the goal encoder and transformer that the action head
            drives on. The navigator still reads the pair encoder's head
            (:meth:`PolicyModel.predict_distance`).
        goal_conditioned: False hides the goal from the model always (the paper's ablation).
        dataset_tokens: 0 (the paper, NoMaD, GNM: the policy is told nothing of the robot)
            or the number of datasets of the training mixture: one more transformer token, a
            learned vector per dataset id (the sample's ``dataset_id``), so the policy knows
            which dataset's robot and action units it acts for. At deployment the dataset
            ``predict`` is asked for names the token; a robot the mixture lacks drives as that
            dataset's robot.
    """

    image_size: int = 96
    context: int = 5
    chunk: int = 8
    obs_encoder: EncoderName = "efficientnet-b0"
    goal_encoder: EncoderName = "efficientnet-b0"
    encoder_weights: Path | None = None
    embed_dim: int = 256
    heads: int = 4
    layers: int = 4
    ff_dim: int = 1024
    dropout: float = 0.0
    positional_encoding: Literal["learned", "sinusoidal"] = "sinusoidal"
    head: Literal["diffusion", "discrete"] = "diffusion"
    unet_dims: tuple[int, ...] = (64, 128, 256)
    unet_kernel: int = 3
    unet_groups: int = 8
    film_scale: bool = True
    step_embed_dim: int = 128
    diffusion_iters: int = 10
    diffusion_prediction: Literal["epsilon", "sample"] = "epsilon"
    noise_draws: int = 1
    num_bins: int = 256
    discrete_sampling: Literal["argmax", "sample"] = "argmax"
    distance_weight: float = 0.001
    distance_bins: int = 0
    distance_input: Literal["embedding", "pair_encoder"] = "embedding"
    embedding_distance_head: bool = False
    goal_conditioned: bool = True
    dataset_tokens: int = 0

    @property
    def num_frames(self) -> int:
        """Frames per observation, C+1."""
        return self.context + 1

    @property
    def num_tokens(self) -> int:
        """Transformer tokens: one per history frame, plus the goal token when conditioned,
        plus the dataset token when ``dataset_tokens`` > 0."""
        return self.num_frames + int(self.goal_conditioned) + int(self.dataset_tokens > 0)

    def validate(self) -> None:
        def need(ok: bool, field: str, what: str) -> None:
            if not ok:
                raise ConfigError(f"{field}: {what}, got {getattr(self, field)!r}")

        need(self.image_size >= 16, "image_size", "must be >= 16 px")
        need(self.context >= 0, "context", "must be >= 0")
        need(self.chunk >= 1, "chunk", "must be >= 1")
        need(self.embed_dim >= 1, "embed_dim", "must be >= 1")
        need(self.heads >= 1 and self.embed_dim % self.heads == 0, "heads",
             f"must be >= 1 and divide embed_dim={self.embed_dim}")
        need(self.layers >= 1, "layers", "must be >= 1")
        need(self.ff_dim >= 1, "ff_dim", "must be >= 1")
        need(0.0 <= self.dropout < 1.0, "dropout", "must be in [0, 1)")
        need(len(self.unet_dims) >= 1 and all(d >= 1 for d in self.unet_dims), "unet_dims",
             "must be a non-empty list of positive widths")
        need(self.unet_groups >= 1 and all(d % self.unet_groups == 0 for d in self.unet_dims),
             "unet_groups", f"must divide every unet_dims entry {list(self.unet_dims)}")
        need(self.unet_kernel >= 1 and self.unet_kernel % 2 == 1, "unet_kernel",
             "must be a positive odd number")
        need(self.step_embed_dim >= 2 and self.step_embed_dim % 2 == 0, "step_embed_dim",
             "must be an even number >= 2")
        need(self.diffusion_iters >= 1, "diffusion_iters", "must be >= 1")
        need(self.noise_draws >= 1, "noise_draws", "must be >= 1")
        need(self.num_bins >= 2, "num_bins", "must be >= 2")
        need(self.distance_weight >= 0.0, "distance_weight", "must be >= 0")
        need(self.distance_bins == 0 or self.distance_bins >= 2, "distance_bins",
             "must be 0 (regression, the paper) or >= 2 bins")
        need(self.distance_input in ("embedding", "pair_encoder"), "distance_input",
             "must be 'embedding' (the paper) or 'pair_encoder'")
        need(self.distance_input == "embedding" or self.goal_conditioned, "distance_input",
             "'pair_encoder' reads a (current frame, goal) pair, which a model with "
             "goal_conditioned: false never sees")
        need(not self.embedding_distance_head or self.distance_input == "pair_encoder",
             "embedding_distance_head", "is a second distance head beside the pair encoder's "
             "(distance_input: pair_encoder); with distance_input: embedding the one head "
             "already reads z")
        need(self.dataset_tokens >= 0, "dataset_tokens",
             "must be 0 (none, the paper) or the number of datasets in the mixture")

    def replace(self, **changes) -> ModelConfig:
        """A validated copy with ``changes`` applied."""
        cfg = dataclasses.replace(self, **changes)
        cfg.validate()
        return cfg


def _paper(obs_encoder: str, unet_dims: tuple[int, ...], layers: int, ff_dim: int,
           embed_dim: int, unet_kernel: int = 3) -> ModelConfig:
    # Shared by all six rows: NoMaD's 96 px / context 5 / chunk 8 and its b0 goal encoder,
    # 8 attention heads (the paper's hyperparameter table). Per row: the table's encoder,
    # U-Net dims, layers and "Embedding Size" (read as ff_dim), and a token width chosen so the
    # built model has the row's parameter count (docs/model.md).
    return ModelConfig(
        image_size=96, context=5, chunk=8, obs_encoder=obs_encoder,
        goal_encoder="efficientnet-b0", embed_dim=embed_dim, heads=8, layers=layers,
        ff_dim=ff_dim, dropout=0.1, positional_encoding="sinusoidal", unet_dims=unet_dims,
        unet_kernel=unet_kernel, film_scale=True, step_embed_dim=128,
    )


PRESETS: dict[str, ModelConfig] = {
    "cpu-tiny": ModelConfig(
        image_size=32, context=1, chunk=8, obs_encoder="cnn-small", goal_encoder="cnn-small",
        embed_dim=32, heads=2, layers=1, ff_dim=64, positional_encoding="learned",
        unet_dims=(64, 128), unet_groups=8, step_embed_dim=16,
    ),
    "cpu-small": ModelConfig(
        image_size=64, context=1, chunk=8, obs_encoder="cnn-small-spatial",
        goal_encoder="cnn-small-spatial", embed_dim=256, heads=4, layers=2, ff_dim=512,
        positional_encoding="learned",
        unet_dims=(64, 128, 256), step_embed_dim=64,
    ),
    "paper-27m": _paper("efficientnet-b3", (128, 256, 512), 4, 1024, 128),
    "paper-56m": _paper("efficientnet-b0", (128, 256, 512, 1024), 8, 1024, 192),
    "paper-66m": _paper("efficientnet-b0", (128, 256, 512, 1024), 8, 2048, 256),
    "paper-112m": _paper("efficientnet-b0", (128, 256, 512, 1024), 8, 2048, 832),
    "paper-176m": _paper("efficientnet-b5", (128, 256, 512, 1024), 8, 1024, 1280),
    "paper-186m": _paper("efficientnet-b5", (128, 256, 512, 1024), 8, 2048, 1280),
}
"""Named model configurations; use :func:`get_preset` for a private copy."""

PAPER_PARAM_TARGETS: dict[str, float] = {
    "paper-27m": 27e6,
    "paper-56m": 56e6,
    "paper-66m": 66e6,
    "paper-112m": 112e6,
    "paper-176m": 176e6,
    "paper-186m": 186e6,
}
"""Trainable parameter counts the paper reports for each row of its table."""


def get_preset(name: str) -> ModelConfig:
    """A copy of preset ``name`` (so callers may change it); ConfigError for unknown names."""
    if name not in PRESETS:
        raise ConfigError(f"model preset {name!r}: unknown; known presets: {sorted(PRESETS)}")
    return dataclasses.replace(PRESETS[name])
