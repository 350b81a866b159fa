"""Conditional 1-D U-Net denoiser over an action chunk (Diffusion Policy / NoMaD style).

Residual blocks of two Conv1d + GroupNorm + Mish layers, FiLM-conditioned on the embedding
``z`` and on a sinusoidal embedding of the diffusion step. Each block's FiLM input is
``Linear(mish([step_emb, z]))``; it is split exactly into a ``z`` part and a step part, so
:meth:`ConditionalUnet1D.condition` computes the ``z`` part once per observation and the
denoising loop reuses it for every step.

These are the trainable modules; training runs :meth:`ConditionalUnet1D.forward`. The
inference routes through the same weights are in :mod:`xembody.models.unet_inference` (every
conv one GEMM) and :mod:`xembody.models.unet_workspace` (the same GEMMs on preallocated
buffers, what the sampler runs without autograd).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


class SinusoidalStepEmbedding(nn.Module):
    """Diffusion step t (int or float tensor [N]) -> sinusoidal features [N, dim]."""

    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        freq = torch.exp(torch.arange(half, dtype=torch.float32) * -(math.log(1e4) / max(half - 1, 1)))
        self.register_buffer("freq", freq, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.to(self.freq.dtype).unsqueeze(-1) * self.freq
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class ConvNormMish(nn.Sequential):
    """Conv1d ('same' length) -> GroupNorm -> Mish, on [N, C, L]."""

    def __init__(self, cin: int, cout: int, kernel: int, groups: int):
        super().__init__(nn.Conv1d(cin, cout, kernel, padding=kernel // 2),
                         nn.GroupNorm(groups, cout), nn.Mish())


class FiLMResidualBlock(nn.Module):
    """Two ConvNormMish layers; FiLM (per-channel scale and shift, or shift only) after the
    first; a 1x1 conv on the skip path when the width changes. [N, cin, L] -> [N, cout, L]."""

    def __init__(self, cin: int, cout: int, cond_dim: int, step_dim: int, kernel: int,
                 groups: int, film_scale: bool):
        super().__init__()
        self.conv1 = ConvNormMish(cin, cout, kernel, groups)
        self.conv2 = ConvNormMish(cout, cout, kernel, groups)
        self.film_scale = film_scale
        width = 2 * cout if film_scale else cout
        # Together these are one Linear over the concatenation [step_emb, z].
        self.film_z = nn.Linear(cond_dim, width)
        self.film_step = nn.Linear(step_dim, width, bias=False)
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x)
        film = film.unsqueeze(-1)
        if self.film_scale:
            scale, shift = film.chunk(2, dim=1)
            h = h * (1 + scale) + shift
        else:
            h = h + film
        return self.conv2(h) + self.skip(x)


@dataclass
class UnetConditioning:
    """The ``z`` part of every block's FiLM input, computed once per observation.

    ``terms[i]``: float [N, width_i] for the i-th FiLM block (in forward order).
    """

    terms: list[torch.Tensor]

    def repeat_interleave(self, repeats: int) -> UnetConditioning:
        """Each row repeated ``repeats`` times ([N, .] -> [N*repeats, .]), for S samples per z."""
        if repeats == 1:
            return self
        return UnetConditioning([t.repeat_interleave(repeats, dim=0) for t in self.terms])


class ConditionalUnet1D(nn.Module):
    """Epsilon-predicting denoiser over an action chunk.

    ``forward(sample, timestep, cond)``: sample float [N, K, A] (noisy normalized actions),
    timestep int [N] or a scalar (DDPM step index), cond float [N, cond_dim] (the embedding z)
    or a :class:`UnetConditioning` from :meth:`condition` -> predicted noise float [N, K, A].

    The chunk is halved ``len(dims) - 1`` times; a K that is not a multiple of that power of 2
    is zero-padded at the end internally and the output cropped back to K.
    """

    def __init__(self, action_dim: int, cond_dim: int, dims: tuple[int, ...], kernel: int,
                 groups: int, step_dim: int, film_scale: bool):
        super().__init__()
        self.step_embed = nn.Sequential(
            SinusoidalStepEmbedding(step_dim), nn.Linear(step_dim, 4 * step_dim), nn.Mish(),
            nn.Linear(4 * step_dim, step_dim),
        )
        self.halvings = len(dims) - 1

        def block(cin: int, cout: int) -> FiLMResidualBlock:
            return FiLMResidualBlock(cin, cout, cond_dim, step_dim, kernel, groups, film_scale)

        levels = list(zip((action_dim, *dims[:-1]), dims))
        self.down = nn.ModuleList(
            nn.ModuleList([block(cin, cout), block(cout, cout),
                           nn.Conv1d(cout, cout, 3, stride=2, padding=1)
                           if i < self.halvings else nn.Identity()])
            for i, (cin, cout) in enumerate(levels)
        )
        self.mid = nn.ModuleList([block(dims[-1], dims[-1]), block(dims[-1], dims[-1])])
        self.up = nn.ModuleList(
            nn.ModuleList([block(2 * cout, cin), block(cin, cin),
                           nn.ConvTranspose1d(cin, cin, 4, stride=2, padding=1)])
            for cin, cout in reversed(levels[1:])
        )
        self.out = nn.Sequential(ConvNormMish(dims[0], dims[0], kernel, groups),
                                 nn.Conv1d(dims[0], action_dim, 1))
        self.blocks = [m for m in self.modules() if isinstance(m, FiLMResidualBlock)]

    def condition(self, z: torch.Tensor) -> UnetConditioning:
        """The ``z`` part of the FiLM inputs for z float [N, cond_dim]; reuse it across steps."""
        z = F.mish(z)
        return UnetConditioning([b.film_z(z) for b in self.blocks])

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor | int,
                cond: torch.Tensor | UnetConditioning) -> torch.Tensor:
        if not isinstance(cond, UnetConditioning):
            cond = self.condition(cond)
        k = sample.shape[1]
        unit = 2 ** self.halvings
        x = sample.transpose(1, 2)
        x = F.pad(x, (0, -k % unit))
        t = torch.as_tensor(timestep, device=sample.device).reshape(-1)
        step = F.mish(self.step_embed(t))
        film = iter([term + b.film_step(step) for term, b in zip(cond.terms, self.blocks)])

        skips = []
        for first, second, downsample in self.down:
            x = second(first(x, next(film)), next(film))
            skips.append(x)
            x = downsample(x)
        for b in self.mid:
            x = b(x, next(film))
        for first, second, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(second(first(x, next(film)), next(film)))
        return self.out(x)[:, :, :k].transpose(1, 2)
