"""Where a training process runs: its rank among the ``torchrun`` processes, its device, its
autocast dtype; and the two helpers the loop and validation share.

:func:`setup_runtime` reads torchrun's environment (``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``;
one process without them), picks the device (``config.device``; ``auto``: this rank's GPU if
CUDA is available, else the CPU) and initializes the process group (NCCL on GPU, gloo on CPU)
when there are several ranks. On the CPU it sets glibc's malloc to keep freed memory
(``config.keep_freed_memory``, :mod:`xembody.cpu_malloc`). Raises ConfigError for a CUDA device on a machine without CUDA.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from xembody.config import ConfigError
from xembody.cpu_malloc import keep_freed_memory
from xembody.train.config import TrainConfig


@dataclass
class Runtime:
    """Where this process runs: rank, world size, device, autocast dtype."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    amp_dtype: torch.dtype | None

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def setup_runtime(config: TrainConfig) -> Runtime:
    """Read torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK), pick the device, init DDP."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if config.device == "auto":
        device = torch.device(f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu")
    else:
        device = torch.device(config.device)
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ConfigError(f"device: '{config.device}' but CUDA is not available")
        if device.type == "cuda" and device.index is None:
            device = torch.device(f"cuda:{local_rank}")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    precision = config.precision
    if precision == "auto":
        precision = "bf16" if device.type == "cuda" else "fp32"
    amp = torch.bfloat16 if precision == "bf16" else None
    if config.threads:
        torch.set_num_threads(config.threads)
    if device.type == "cpu" and config.keep_freed_memory:
        keep_freed_memory()
    return Runtime(rank, world, local_rank, device, amp)


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    """``batch`` on ``device`` (copied without blocking to a GPU, from pinned memory)."""
    non_blocking = device.type == "cuda"
    return {k: v.to(device, non_blocking=non_blocking) for k, v in batch.items()}


def all_reduce(values: list[float], runtime: Runtime) -> list[float]:
    """The sums of ``values`` over every rank (``values`` itself with one rank)."""
    if runtime.world_size == 1:
        return values
    t = torch.tensor(values, dtype=torch.float64,
                     device=runtime.device if runtime.device.type == "cuda" else "cpu")
    dist.all_reduce(t)
    return t.tolist()
