"""``TrainConfig``: what ``xembody train --config CFG`` reads (YAML), validated on load."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from xembody.config import ConfigError, from_dict, load_config, to_dict
from xembody.data.sampling import SamplingConfig
from xembody.models.config import ModelConfig, get_preset


@dataclass
class DataSection:
    """Where training data comes from.

    Attributes:
        mixture: mixture config file (relative to the training config file).
        sampling: how samples are cut. ``context``, ``chunk_size`` and ``image_size`` come from
            the model; setting them here to other values is an error.
        num_workers: DataLoader worker processes per rank; ``auto``: none (samples drawn in
            the training process) when the frame cache serves every frame, where a sample is a
            few memory copies and a worker would only take a core from the model, else 2.
        prefetch_factor: batches each worker prepares ahead.
        skip_bad: skip (and count) bad records and episodes instead of stopping.
        frame_cache: serve frames from the decoded-frame cache (:mod:`xembody.data.frame_cache`:
            every frame resized once into a memory-mapped file under the dataset's cache
            folder, built at the start of the run when missing or stale, the same samples).
            ``true``: build it or stop with the reason (too big, no disk room); ``auto``: build
            it when it fits ``frame_cache_max_gb`` and the disk, else read the files as
            without it (logged); ``false``: decode every sample's frames from the files.
        frame_cache_max_gb: the most the frame caches of the mixture may take on disk.
    """

    mixture: str
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    num_workers: int | Literal["auto"] = "auto"
    prefetch_factor: int = 2
    skip_bad: bool = False
    frame_cache: bool | Literal["auto"] = "auto"
    frame_cache_max_gb: float = 16.0

    def validate(self):
        if self.num_workers != "auto" and self.num_workers < 0:
            raise ConfigError(f"num_workers: must be >= 0 or 'auto', got {self.num_workers}")
        if self.prefetch_factor < 1:
            raise ConfigError(f"prefetch_factor: must be >= 1, got {self.prefetch_factor}")
        if not self.frame_cache_max_gb > 0:
            raise ConfigError(f"frame_cache_max_gb: must be > 0, got {self.frame_cache_max_gb}")


@dataclass
class OptimConfig:
    """AdamW with linear warmup then cosine decay, stepped once per optimizer step.

    Attributes:
        lr: peak learning rate (paper: 1e-4).
        weight_decay: AdamW weight decay.
        betas: AdamW betas.
        warmup_steps: linear warmup from 0 over this many optimizer steps.
        min_lr_ratio: the cosine ends at ``lr * min_lr_ratio``.
        grad_clip: max global gradient norm (0 disables clipping).
        ema_decay: decay of the exponential moving average of the weights (evaluated and saved).
    """

    lr: float = 1e-4
    weight_decay: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 500
    min_lr_ratio: float = 0.0
    grad_clip: float = 1.0
    ema_decay: float = 0.999

    def validate(self):
        if not self.lr > 0:
            raise ConfigError(f"lr: must be > 0, got {self.lr}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ConfigError(f"ema_decay: must be in [0, 1), got {self.ema_decay}")
        if self.warmup_steps < 0:
            raise ConfigError(f"warmup_steps: must be >= 0, got {self.warmup_steps}")


@dataclass
class TrainConfig:
    """A training run.

    Attributes:
        data: the data section.
        preset: model preset name (``xembody model summary --preset P`` shows each).
        model: overrides of the preset's ModelConfig fields (e.g. ``{head: discrete}``).
        optim: optimizer, schedule, clipping, EMA.
        steps: optimizer steps in total.
        batch_size: global batch per optimizer step (paper: 256), over all ranks.
        micro_batch_size: samples per forward pass per rank; the step accumulates gradients over
            ``batch_size / (micro_batch_size * ranks)`` micro-batches. Default: the whole share.
        seed: the data stream, initialization and noise all derive from it.
        out_dir: run folder (TensorBoard logs, checkpoints); relative to the working directory.
        log_every, val_every, ckpt_every: in optimizer steps (0 disables validation/checkpoints
            until the end of the run).
        val_samples: held-out samples per validation (fixed, the same every time).
        keep_checkpoints: older step checkpoints are deleted beyond this many.
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``.
        precision: ``auto`` (bf16 autocast on CUDA, fp32 on CPU), ``fp32`` or ``bf16``.
        channels_last: channels-last memory format for the convolutions on CUDA.
        compile: ``torch.compile`` the model.
        threads: torch intra-op threads (default: torch's choice).
        keep_freed_memory: on the CPU, tell glibc's malloc to keep the memory torch frees for
            the next step instead of unmapping it (:mod:`xembody.cpu_malloc`; process-wide,
            changes no result; the process's memory stays at its peak).
        wandb_project: also log to Weights & Biases (needs ``wandb`` installed and logged in).
    """

    data: DataSection
    preset: str = "cpu-small"
    model: dict[str, Any] = field(default_factory=dict)
    optim: OptimConfig = field(default_factory=OptimConfig)
    steps: int = 10000
    batch_size: int = 256
    micro_batch_size: int | None = None
    seed: int = 0
    out_dir: str = "runs/train"
    log_every: int = 20
    val_every: int = 1000
    val_samples: int = 256
    ckpt_every: int = 1000
    keep_checkpoints: int = 3
    device: str = "auto"
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    channels_last: bool = True
    compile: bool = False
    threads: int | None = None
    keep_freed_memory: bool = True
    wandb_project: str | None = None
    base_dir: str = "."

    def validate(self):
        if self.steps < 1:
            raise ConfigError(f"steps: must be >= 1, got {self.steps}")
        if self.batch_size < 1:
            raise ConfigError(f"batch_size: must be >= 1, got {self.batch_size}")
        if self.micro_batch_size is not None and self.micro_batch_size < 1:
            raise ConfigError(f"micro_batch_size: must be >= 1, got {self.micro_batch_size}")
        model = self.model_config()  # preset and overrides are checked at load time
        sampling = self.sampling_config()
        if sampling.distance_pairs and model.distance_input != "pair_encoder":
            raise ConfigError(
                f"data.sampling.distance_pairs: {sampling.distance_pairs} extra goal pairs per "
                f"sample need model.distance_input: pair_encoder (the model reads the distance "
                f"from {model.distance_input!r}, which needs a whole forward per pair)")

    def model_config(self) -> ModelConfig:
        base = to_dict(get_preset(self.preset))
        unknown = sorted(set(self.model) - set(base))
        if unknown:
            raise ConfigError(f"model.{unknown[0]}: not a ModelConfig field; fields: {sorted(base)}")
        try:
            return from_dict(ModelConfig, {**base, **self.model})
        except ConfigError as exc:
            raise ConfigError(f"model.{exc}") from None

    def sampling_config(self) -> SamplingConfig:
        """The data section's sampling with the model's context, chunk and image size."""
        m = self.model_config()
        want = {"context": m.context, "chunk_size": m.chunk, "image_size": (m.image_size, m.image_size)}
        default = SamplingConfig()
        for name, value in want.items():
            given = getattr(self.data.sampling, name)
            if given != getattr(default, name) and tuple(np_tuple(given)) != tuple(np_tuple(value)):
                raise ConfigError(
                    f"data.sampling.{name}: {given} differs from the model's {value}; "
                    f"set it in `model:` instead (it must match the model)"
                )
        return dataclasses.replace(self.data.sampling, **want)

    def mixture_path(self) -> Path:
        path = Path(self.data.mixture)
        return path if path.is_absolute() else Path(self.base_dir) / path

    @classmethod
    def from_file(cls, path: str | Path, overrides: list[str] | None = None) -> TrainConfig:
        """Load from YAML/JSON with ``key=value`` overrides; relative paths are from the file."""
        return load_config(cls, path, overrides)


def np_tuple(value) -> tuple:
    return tuple(value) if isinstance(value, (list, tuple)) else (value,)
