"""The PyTorch data path: a map-style dataset over a mixture's sample stream and a resumable sampler.

The stream is indexed: sample ``g`` is ``mixture.sample(g, seed)``. Rank ``r`` of ``world``
ranks takes the global indices ``g = r, r + world, r + 2*world, ...`` starting from a position
``k`` (samples already consumed per rank); the DataLoader's worker processes then share a
rank's batches round-robin and return them in order. So the batches a rank sees depend only on
(seed, rank, world, k) — not on the number of workers — and a run resumes exactly by restoring
``k`` (``ResumableSampler.state_dict``).

Memory stays bounded: workers hold the datasets' small indexes (aligned actions, file offsets),
images stay encoded on disk until a sample decodes the frames it needs, and each worker keeps at
most a few read episodes.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from xembody.data.mixture import Mixture, NoiseDraws


class MixtureDataset(Dataset):
    """``dataset[g]`` is sample ``g`` of the mixture stream with ``seed`` (numpy arrays), with
    its diffusion noise when ``noise`` is given (:class:`~xembody.data.mixture.NoiseDraws`)."""

    def __init__(self, mixture: Mixture, seed: int, split: str = "train",
                 noise: NoiseDraws | None = None):
        self.mixture = mixture
        self.seed = seed
        self.split = split
        self.noise = noise

    def __getitem__(self, g: int) -> dict[str, np.ndarray]:
        return self.mixture.sample(int(g), self.seed, self.split, self.noise)

    def __len__(self) -> int:  # the stream is unbounded; DataLoader only needs this for len()
        return 2**62


class ResumableSampler(Sampler[int]):
    """Global sample indices ``start*world + rank, (start+1)*world + rank, ...`` (unbounded).

    Args:
        rank, world_size: this process's DDP rank and the number of ranks.
        start: samples this rank has already consumed (restored on resume).
        num_samples: stop after this many samples (None = never; validation uses a fixed count).
    """

    def __init__(self, rank: int = 0, world_size: int = 1, start: int = 0,
                 num_samples: int | None = None):
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in [0, {world_size})")
        self.rank = rank
        self.world_size = world_size
        self.position = start
        self.num_samples = num_samples

    def __iter__(self) -> Iterator[int]:
        k = self.position
        while self.num_samples is None or k < self.num_samples:
            yield k * self.world_size + self.rank
            k += 1

    def __len__(self) -> int:
        if self.num_samples is None:
            raise TypeError("the training stream is unbounded")
        return max(0, self.num_samples - self.position)

    def state_dict(self, consumed: int) -> dict:
        """Sampler position after ``consumed`` samples of this rank since ``start``."""
        return {"position": self.position + consumed, "rank": self.rank, "world_size": self.world_size}

    def load_state_dict(self, state: dict) -> None:
        self.position = int(state["position"])


def collate(samples: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack samples into a batch of tensors (uint8 images stay uint8: 4x less to move)."""
    batch = {}
    for key in samples[0]:
        values = [s[key] for s in samples]
        # scalars: one array() call, where stack() would make a view of each first
        batch[key] = torch.from_numpy(np.array(values) if np.ndim(values[0]) == 0
                                      else np.stack(values))
    return batch


def make_loader(
    mixture: Mixture,
    batch_size: int,
    *,
    seed: int = 0,
    split: str = "train",
    rank: int = 0,
    world_size: int = 1,
    start: int = 0,
    num_samples: int | None = None,
    num_workers: int = 0,
    prefetch_factor: int = 2,
    pin_memory: bool = False,
    start_method: str = "forkserver",
    noise: NoiseDraws | None = None,
) -> tuple[DataLoader, ResumableSampler]:
    """A DataLoader over the mixture's stream for one rank, and its resumable sampler.

    ``start`` and ``num_samples`` count this rank's samples. Batches are dicts of tensors with the
    keys of the training sample (docs/architecture.md), plus ``noise`` [B, n, K, 7] and
    ``timesteps`` [B, n] and ``dropout_seed`` [B] when ``noise`` is given (training draws them
    so). Workers start with ``forkserver`` by default: a plain
    fork copies native library state (FFmpeg's decoder threads and locks after PyAV was used in
    the parent) and a worker then hangs in its first video decode.
    """
    sampler = ResumableSampler(rank, world_size, start, num_samples)
    loader = DataLoader(
        MixtureDataset(mixture, seed, split, noise),
        batch_size=batch_size,
        sampler=sampler,
        num_workers=num_workers,
        collate_fn=collate,
        pin_memory=pin_memory,
        prefetch_factor=prefetch_factor if num_workers > 0 else None,
        persistent_workers=num_workers > 0,
        multiprocessing_context=start_method if num_workers > 0 else None,
        drop_last=num_samples is None,
    )
    return loader, sampler
