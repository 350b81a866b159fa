"""Per-sample randomness inside a training forward: dropout and drop-connect masks drawn from
each sample's own key, so that a sample's forward does not depend on its batch-mates.

A training sample carries ``dropout_seed`` (int64, drawn by the sample's own generator with
its diffusion noise, :class:`xembody.data.mixture.NoiseDraws`). :class:`SampleNoise` turns the
batch's seeds into uniform draws with a counter-based hash (the JAX / Philox way: a draw is a
pure function of key and position). Written by hand because torch has no generator that draws
a tensor's rows from different seeds in one call, and a ``torch.Generator`` per sample and per
layer would cost thousands of small kernel calls per step.
"""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

MASK32 = 0xFFFFFFFF


def _mul32(x: torch.Tensor, c: int) -> torch.Tensor:
    # x * c mod 2^32 for x in [0, 2^32) held in int64, in 16-bit halves of c so that no
    # product leaves the int64 range (signed overflow is not defined behaviour in C++)
    hi, lo = c >> 16, c & 0xFFFF
    return (x * lo + (((x * hi) & 0xFFFF) << 16)) & MASK32


def _mix32(x: torch.Tensor) -> torch.Tensor:
    # "lowbias32" (C. Wellons, hash-prospector): a bijective 32-bit mix with low bias
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    return x ^ (x >> 16)


class SampleNoise:
    """Uniform draws for the stochastic layers of one training forward.

    ``seeds`` int [B] (one per sample; only the low 32 bits count). The k-th call of
    :meth:`uniform` in a forward gives sample b the values ``h(seed_b, k, position)``: the same
    whatever else is in the batch, wherever the sample sits in it, however the batch is split
    into micro-batches or ranks. Layers must call it in the same order for every batch (they
    do: a forward visits its layers in a fixed order).
    """

    def __init__(self, seeds: torch.Tensor):
        if seeds.dim() != 1 or seeds.dtype not in (torch.int32, torch.int64):
            raise ValueError(f"dropout_seed: expected int [B], got {seeds.dtype} "
                             f"{list(seeds.shape)}")
        self.seeds = seeds.to(torch.int64) & MASK32
        self.draws = 0

    def uniform(self, rows: int, shape: tuple[int, ...] | torch.Size) -> torch.Tensor:
        """float32 [rows, *shape] in [0, 1) (24-bit resolution); ``rows`` = B * r, row i
        belonging to sample i // r (sample-major, as ``obs.reshape(B * T, ...)`` lays
        frames out). ValueError when ``rows`` is not a multiple of B."""
        b = len(self.seeds)
        if rows % b:
            raise ValueError(f"SampleNoise.uniform: {rows} rows for {b} samples; expected a "
                             "multiple (sample-major rows)")
        self.draws += 1
        per_sample = rows // b * math.prod(shape)
        device = self.seeds.device
        key = _mix32(self.seeds ^ _mix32(torch.tensor(self.draws, device=device)))
        counter = _mix32(torch.arange(per_sample, device=device, dtype=torch.int64))
        bits = _mix32(_mix32(key[:, None] ^ counter[None, :]) ^ key[:, None])
        values = (bits >> 8).to(torch.float32) * (1.0 / (1 << 24))
        return values.view(rows, *shape)


def dropout(x: torch.Tensor, p: float, training: bool, noise: SampleNoise | None) -> torch.Tensor:
    """Inverted dropout of x [N, ...] (rows sample-major) with drop probability ``p``: masks
    from ``noise`` when given, from the global RNG (``F.dropout``) otherwise; the identity
    outside training or at p = 0."""
    if not training or p == 0.0:
        return x
    if noise is None:
        return F.dropout(x, p, True)
    keep = noise.uniform(x.shape[0], x.shape[1:]) >= p  # compared in float32, also under autocast
    return x * keep / (1.0 - p)


def drop_rows(x: torch.Tensor, p: float, training: bool, noise: SampleNoise | None) -> torch.Tensor:
    """Drop connect (stochastic depth) of a residual branch x [N, ...]: each row zeroed with
    probability ``p``, the others scaled by 1 / (1 - p) (efficientnet-pytorch's
    ``drop_connect``, with the rows' draws from ``noise`` when given)."""
    if not training or p == 0.0:
        return x
    ones = (1,) * (x.dim() - 1)
    if noise is None:
        u = torch.rand((x.shape[0], *ones), dtype=x.dtype, device=x.device)
    else:
        u = noise.uniform(x.shape[0], ones)
    return x * (u >= p) / (1.0 - p)
