"""Inference routes of :class:`~xembody.models.unet.ConditionalUnet1D`, numerically
equivalent to its ``forward`` through the same weights; training keeps using ``forward``.

The GEMM route, :class:`UnetPlan` (over :class:`UnetGemms`): every convolution becomes one
im2col GEMM with the activations as the tall operand (``[N*L, C*k] @ [C*k, O]``), and the
FiLM scale and shift of all blocks are computed for every denoising step at once. At batch 1
the chunk is only 8 steps long, so ``F.conv1d`` (``slow_conv2d``: a thin ``[O, C*k] @ [C*k,
L]`` GEMM, about 5x slower for these shapes on CPU) and per-module Python overhead dominated
the denoiser's cost (docs/deploy.md, "What predict costs").

Without autograd the sampler runs the same GEMMs on preallocated buffers instead:
:func:`xembody.models.unet_workspace.workspace`, built on this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from xembody.models.unet import ConditionalUnet1D, FiLMResidualBlock, UnetConditioning


def _conv_rows(x: torch.Tensor, conv: _ConvGemm) -> torch.Tensor:
    """Conv1d as one im2col GEMM: x float [N, C, L] (any strides) -> rows float [N, L_out, O].

    The activations are the tall operand: at L = 1..8 this is several times faster than
    ``F.conv1d``, whose GEMM puts the weight first and the short length last.
    """
    n = x.shape[0]
    if conv.padding:
        x = F.pad(x, (conv.padding, conv.padding))
    cols = x.unfold(2, conv.kernel, conv.stride)  # [N, C, L_out, kernel], a view
    lout = cols.shape[2]
    cols = cols.permute(0, 2, 1, 3).reshape(n * lout, conv.weight.shape[0])
    out = cols @ conv.weight if conv.bias is None else torch.addmm(conv.bias, cols, conv.weight)
    return out.view(n, lout, -1)


@dataclass
class _ConvGemm:
    """A Conv1d as a GEMM: ``weight`` [C*kernel, O] (index c*kernel + tap; a view of the
    Conv1d weight where the layout allows), ``bias`` [O] or None."""

    weight: torch.Tensor
    bias: torch.Tensor | None
    kernel: int
    stride: int
    padding: int

    @classmethod
    def of(cls, conv: nn.Conv1d) -> _ConvGemm:
        return cls(conv.weight.flatten(1).t(), conv.bias, conv.kernel_size[0], conv.stride[0],
                   conv.padding[0])

    @classmethod
    def of_upsample(cls, conv: nn.ConvTranspose1d) -> _ConvGemm:
        """ConvTranspose1d(c, o, 4, stride 2, padding 1) as a [C*3, 2*O] GEMM over a
        length-3 window (see :func:`_upsample`).

        Output position j = 2i - 1 + tap: even outputs 2m take taps 3 and 1 of inputs m-1
        and m, odd outputs 2m+1 take taps 2 and 0 of inputs m and m+1. So a length-3 window
        over the input (m-1, m, m+1) times this weight gives both phases of output m at once.
        """
        assert conv.kernel_size == (4,) and conv.stride == (2,) and conv.padding == (1,)
        w = conv.weight  # [C, O, 4]
        zero = torch.zeros_like(w[:, :, 0])
        # [C, 3 (window), 2 (phase), O]
        combined = torch.stack([torch.stack([w[:, :, 3], zero], 1),
                                torch.stack([w[:, :, 1], w[:, :, 2]], 1),
                                torch.stack([zero, w[:, :, 0]], 1)], 1)
        bias = None if conv.bias is None else torch.cat([conv.bias, conv.bias])
        return cls(combined.flatten(0, 1).flatten(1), bias, 3, 1, 1)


@dataclass
class _ConvNormMishGemm:
    """ConvNormMish on [N, C, L] -> [N, O, L] through :func:`_conv_rows`."""

    conv: _ConvGemm
    norm: nn.GroupNorm

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        y = _conv_rows(x, self.conv)
        n = self.norm
        return F.mish(F.group_norm(y.transpose(1, 2), n.num_groups, n.weight, n.bias, n.eps))


def _conv_norm_mish(layer: nn.Module) -> _ConvNormMishGemm:
    conv, norm = layer[0], layer[1]
    assert isinstance(conv, nn.Conv1d) and isinstance(norm, nn.GroupNorm)
    return _ConvNormMishGemm(_ConvGemm.of(conv), norm)


@dataclass
class _BlockGemm:
    """FiLMResidualBlock for inference, [N, cin, L] -> [N, cout, L], with its FiLM given:
    ``scale1`` float [N, cout, 1] (``1 + scale``; None without FiLM scale), ``shift``
    [N, cout, 1]."""

    conv1: _ConvNormMishGemm
    conv2: _ConvNormMishGemm
    skip: _ConvGemm | None

    @classmethod
    def of(cls, block: FiLMResidualBlock) -> _BlockGemm:
        skip = _ConvGemm.of(block.skip) if isinstance(block.skip, nn.Conv1d) else None
        return cls(_conv_norm_mish(block.conv1), _conv_norm_mish(block.conv2), skip)

    def __call__(self, x: torch.Tensor, scale1: torch.Tensor | None,
                 shift: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x)
        h = h + shift if scale1 is None else torch.addcmul(shift, h, scale1)
        h = self.conv2(h)
        if self.skip is None:
            return h + x
        return h + _conv_rows(x, self.skip).transpose(1, 2)


def _upsample(x: torch.Tensor, conv: _ConvGemm) -> torch.Tensor:
    """[N, C, L] -> [N, O, 2L] through :meth:`_ConvGemm.of_upsample`'s weight."""
    n, _, length = x.shape
    rows = _conv_rows(x, conv)  # [N, L, 2*O]: (phase, o) per input m
    return rows.view(n, 2 * length, -1).transpose(1, 2)


class UnetGemms:
    """The weights of a :class:`ConditionalUnet1D` arranged for the GEMM route, and that
    route: ``gemms(sample, scale1s, shifts)`` -> predicted noise float [N, K, A] for sample
    float [N, K, A] and every FiLM block's ``1 + scale`` (None each without FiLM scale) and
    shift, float [N, width, 1], in forward order (what :class:`UnetPlan` holds per step).

    Holds views of the module's weights (the upsampling weights are rearranged copies):
    build new ones after the weights change. Plain tensor code, so ``torch.compile`` traces
    it (benchmarks/denoiser.py compiles it).
    """

    def __init__(self, unet: ConditionalUnet1D):
        blocks = iter([_BlockGemm.of(b) for b in unet.blocks])
        self.unit = 2 ** unet.halvings
        self.down = [(next(blocks), next(blocks),
                      _ConvGemm.of(d) if isinstance(d, nn.Conv1d) else None)
                     for _, _, d in unet.down]
        self.mid = [next(blocks) for _ in unet.mid]
        self.up = [(next(blocks), next(blocks), _ConvGemm.of_upsample(u)) for _, _, u in unet.up]
        self.out_layer = _conv_norm_mish(unet.out[0])
        self.final = _ConvGemm.of(unet.out[1])

    def __call__(self, sample: torch.Tensor, scale1s: list[torch.Tensor | None],
                 shifts: list[torch.Tensor]) -> torch.Tensor:
        k = sample.shape[1]
        x = F.pad(sample.transpose(1, 2), (0, -k % self.unit))
        films = iter(zip(scale1s, shifts))
        skips = []
        for first, second, downsample in self.down:
            x = second(first(x, *next(films)), *next(films))
            skips.append(x)
            if downsample is not None:
                x = _conv_rows(x, downsample).transpose(1, 2)
        for b in self.mid:
            x = b(x, *next(films))
        for first, second, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = _upsample(second(first(x, *next(films)), *next(films)), upsample)
        x = self.out_layer(x)
        return _conv_rows(x, self.final)[:, :k]


class UnetPlan:
    """:class:`ConditionalUnet1D` bound to one conditioning and step sequence, for inference.
    ``plan(sample, i)``: sample float [N, K, A], i the index of the step in ``timesteps`` ->
    predicted noise float [N, K, A], equal to ``unet(sample, timesteps[i], cond)`` within
    float rounding (tests/models/test_fast_sampling.py).

    cond: from :meth:`ConditionalUnet1D.condition` for N rows; timesteps: int [T], the steps
    in the order they will be called.

    The FiLM scale and shift of every block for every step are computed here, once; each
    call runs :class:`UnetGemms` with step i's. Holds views of the module's weights: build a
    new plan after the weights change.
    """

    def __init__(self, unet: ConditionalUnet1D, cond: UnetConditioning, timesteps: torch.Tensor):
        t = torch.as_tensor(timesteps, device=cond.terms[0].device).reshape(-1)
        step = F.mish(unet.step_embed(t))  # [T, step_dim]: every step's embedding at once
        scales, shifts = [], []
        for block, z_term in zip(unet.blocks, cond.terms):
            # [T, N, width, 1]: the z part (once per observation) plus each step's part.
            film = (z_term.unsqueeze(0) + block.film_step(step).unsqueeze(1)).unsqueeze(-1)
            if block.film_scale:
                scale, shift = film.chunk(2, dim=2)
                scales.append((1 + scale).unbind(0))
                shifts.append(shift.unbind(0))
            else:
                scales.append((None,) * len(t))
                shifts.append(film.unbind(0))
        self.scale1s = [list(s) for s in zip(*scales)]  # [step][block]
        self.shifts = [list(s) for s in zip(*shifts)]
        self.denoiser = UnetGemms(unet)

    def __call__(self, sample: torch.Tensor, i: int) -> torch.Tensor:
        return self.denoiser(sample, self.scale1s[i], self.shifts[i])
