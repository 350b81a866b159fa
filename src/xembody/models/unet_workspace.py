"""The denoising loop's route without autograd (``Policy.predict``, validation), a third
route of :class:`~xembody.models.unet.ConditionalUnet1D` over the GEMMs of
:mod:`xembody.models.unet_inference`: :func:`workspace`.

Every activation lives in a zero-padded buffer allocated once and reused across steps and
calls, each GEMM, GroupNorm + Mish and FiLM writes the next layer's input in place
(``out=``), and the FiLM of all blocks comes from one GEMM per call. At batch 1 the GEMMs
read ~9 MB of weights per step (cpu-small), which is the floor; the workspace cuts the ~300
tensor operations around them per step to ~110. (``torch.compile`` of the GEMM route is
slower than the workspace on a 2-core CPU: benchmarks/denoiser.py.)

The workspaces are cached per U-Net in a weak dictionary here, not on the module, so the
module carries no inference state (a deepcopy or pickle copies no buffers) and a U-Net's
cache goes with it.
"""

from __future__ import annotations

import contextlib
import functools
import weakref
from collections.abc import Iterator
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from xembody.models.unet import ConditionalUnet1D
from xembody.models.unet_inference import UnetGemms, _BlockGemm, _ConvGemm


def workspace_applies(z: torch.Tensor) -> bool:
    """Whether :func:`workspace` may run for z here: autograd and autocast off."""
    return not torch.is_grad_enabled() and not torch.is_autocast_enabled(z.device.type)


@contextlib.contextmanager
def workspace(unet: ConditionalUnet1D, z: torch.Tensor, repeats: int,
              timesteps: torch.Tensor | tuple[int, ...], chunk: int) -> Iterator[DenoiserWorkspace]:
    """A :class:`DenoiserWorkspace` for N = B * ``repeats`` rows of z float [B, cond_dim]
    (each z row ``repeats`` times), the step sequence ``timesteps`` and chunks of
    ``chunk``: ``ws(sample, i)`` equals ``unet(sample, timesteps[i], cond)`` within float
    rounding. Only where :func:`workspace_applies`. ``timesteps`` as a tuple of ints saves
    converting a tensor per call.

    Workspaces and the rearranged FiLM weights are kept between calls (one per caller at a
    time, while ``unet`` lives) and rebuilt when a parameter changed (its version counter or
    storage).
    """
    if not workspace_applies(z):
        raise RuntimeError("workspace: needs autograd and autocast off")
    steps = timesteps if isinstance(timesteps, tuple) else tuple(int(t) for t in timesteps)
    key = (chunk, steps, z.device, z.dtype, torch.is_inference_mode_enabled())
    cache = _cache_of(unet)
    stamp = _weights_stamp(cache)
    entry = cache.workspaces.get(key)
    if entry is None or stamp is None or entry[0] != stamp:
        entry = [stamp, _PackedUnet.of(unet, torch.tensor(steps), chunk), {}]
        if stamp is not None:
            cache.workspaces[key] = entry
    n = z.shape[0] * repeats
    free = entry[2].setdefault(n, [])
    ws = free.pop() if free else DenoiserWorkspace(entry[1], n, z)
    ws.set_condition(z, repeats)
    try:
        yield ws
    finally:
        free.append(ws)


def cached_workspaces(unet: ConditionalUnet1D) -> list[tuple]:
    """The keys (chunk, timesteps, device, dtype, inference mode) of the workspaces kept
    for ``unet``, for tests."""
    cache = _CACHES.get(unet)
    return [] if cache is None else list(cache.workspaces)


@dataclass
class _UnetCache:
    """What :func:`workspace` keeps for one U-Net: where each parameter is looked up
    (``(module._parameters, name)``) and, per key (chunk, timesteps, device, dtype,
    inference mode), [weights stamp, _PackedUnet, {rows: free DenoiserWorkspaces}]. Holds
    no reference to the U-Net itself, so the U-Net's entry goes when the U-Net does."""

    param_slots: list[tuple[dict, str]]
    workspaces: dict[tuple, list] = field(default_factory=dict)


_CACHES: weakref.WeakKeyDictionary[ConditionalUnet1D, _UnetCache] = weakref.WeakKeyDictionary()


def _cache_of(unet: ConditionalUnet1D) -> _UnetCache:
    cache = _CACHES.get(unet)
    if cache is None:  # walking the module tree costs more than the whole stamp
        slots = [(m._parameters, name) for m in unet.modules() for name in m._parameters]
        cache = _CACHES[unet] = _UnetCache(slots)
    return cache


def _weights_stamp(cache: _UnetCache) -> tuple | None:
    """Where every parameter lives and how often it was changed in place; None when that
    cannot be told (parameters made in inference mode keep no version)."""
    try:
        return tuple((p.data_ptr(), p._version) for params, name in cache.param_slots
                     if (p := params[name]) is not None)
    except RuntimeError:
        return None



class _Slot:
    """One activation of the denoiser, [N, C, L] inside a zero-padded buffer [N, C, L + 2p]
    (``full``; maybe a channel slice of a larger buffer, e.g. the two halves of a skip
    concatenation). Layers write ``inner`` in place; the padding stays zero."""

    def __init__(self, full: torch.Tensor, pad: int):
        self.full, self.pad = full, pad
        self.inner = full[:, :, pad:full.shape[2] - pad]

    def window(self, kernel: int, stride: int, padding: int) -> torch.Tensor:
        """The im2col view [N, L_out, C, kernel] of a conv with this padding (<= ``pad``)."""
        start = self.pad - padding
        view = self.full[:, :, start:self.full.shape[2] - start]
        return view.unfold(2, kernel, stride).permute(0, 2, 1, 3)


class _Gemm:
    """A conv as an im2col GEMM on preallocated buffers: ``run()`` fills ``cols`` [N*L_out,
    C*k] from the input slot's window and writes ``out`` [N*L_out, O] = cols @ W + b."""

    def __init__(self, conv: _ConvGemm, source: _Slot, n: int, like: torch.Tensor):
        window = source.window(conv.kernel, conv.stride, conv.padding)
        self.lout = window.shape[1]
        self.cols = like.new_empty(n * self.lout, conv.weight.shape[0])
        self.out = like.new_empty(n * self.lout, conv.weight.shape[1])
        self.n = n
        self.fill = functools.partial(self.cols.view(window.shape).copy_, window)
        self.gemm = _gemm_into(self.out, self.cols, conv.weight, conv.bias)

    def run(self) -> None:
        self.fill()
        self.gemm()

    def channels_first(self) -> torch.Tensor:
        """``out`` as [N, O, L_out] (a view)."""
        return self.out.view(self.n, self.lout, -1).transpose(1, 2)

    def norm_input(self) -> torch.Tensor:
        """``out`` as [N, O, L_out, 1], a channels-last view: GroupNorm reads it as it is and
        returns channels-last (the [N, O, L_out] transpose would be copied first)."""
        return self.out.view(self.n, self.lout, 1, -1).permute(0, 3, 1, 2)


def _gemm_into(out: torch.Tensor, rows: torch.Tensor, weight: torch.Tensor,
               bias: torch.Tensor | None):
    """A call writing ``rows @ weight (+ bias)`` into ``out``."""
    if bias is None:
        return functools.partial(torch.mm, rows, weight, out=out)
    return functools.partial(torch.addmm, bias, rows, weight, out=out)


def _norm_args(x: torch.Tensor, norm: nn.GroupNorm) -> tuple:
    return (x, norm.num_groups, norm.weight, norm.bias, norm.eps, False)


class _BlockRun:
    """One FiLMResidualBlock on slots: source -> (conv1, FiLM) -> mid -> conv2 (+ skip) -> dest.

    GroupNorm runs on 4-d channels-last views ([N, C, L, 1]) of the GEMM outputs; its output
    is [N, C, L, 1] too, so the FiLM and the residual sum read and write 4-d views.
    """

    def __init__(self, block: _BlockGemm, source: _Slot, dest: _Slot, n: int, pad: int,
                 like: torch.Tensor):
        self.source, self.dest = source, dest
        cout = block.conv1.conv.weight.shape[1]
        length = source.inner.shape[2]
        self.mid = _Slot(like.new_zeros(n, cout, length + 2 * pad), pad)
        self.conv1 = _Gemm(block.conv1.conv, source, n, like)
        self.conv2 = _Gemm(block.conv2.conv, self.mid, n, like)
        self.norm1 = _norm_args(self.conv1.norm_input(), block.conv1.norm)
        self.norm2 = _norm_args(self.conv2.norm_input(), block.conv2.norm)
        self.mid4, self.dest4 = self.mid.inner.unsqueeze(-1), dest.inner.unsqueeze(-1)
        self.skip = None
        if block.skip is not None:
            # The 1x1 skip reads conv1's columns at the centre tap: [N*L, C] (strided).
            k = block.conv1.conv.kernel
            centre = self.conv1.cols.view(n * length, -1, k)[:, :, k // 2]
            out = like.new_empty(n * length, cout)
            self.skip = _gemm_into(out, centre, block.skip.weight, block.skip.bias)
            self.skip4 = out.view(n, length, 1, cout).permute(0, 3, 1, 2)
        else:
            self.skip4 = source.inner.unsqueeze(-1)

    def run(self, scale1: torch.Tensor | None, shift: torch.Tensor) -> None:
        """scale1 (``1 + scale``; None without FiLM scale) and shift: float [N, cout, 1, 1]."""
        conv1, conv2 = self.conv1, self.conv2
        conv1.fill()
        conv1.gemm()
        h = torch.group_norm(*self.norm1)
        _mish_(h)
        if scale1 is None:
            torch.add(h, shift, out=self.mid4)
        else:
            torch.addcmul(shift, h, scale1, out=self.mid4)
        if self.skip is not None:
            self.skip()
        conv2.fill()
        conv2.gemm()
        h = torch.group_norm(*self.norm2)
        _mish_(h)
        torch.add(h, self.skip4, out=self.dest4)


_mish_ = torch._C._nn.mish_  # F.mish(x, inplace=True) without its Python wrapper


class DenoiserWorkspace:
    """The denoiser's route for a fixed set of N rows, without autograd: every activation
    lives in a buffer allocated once, each conv is one GEMM into its buffer and each
    GroupNorm + Mish + FiLM writes the next conv's zero-padded input in place, so a call is
    about a third of the tensor operations of
    :class:`~xembody.models.unet_inference.UnetGemms` (whose results it returns within float
    rounding, tests/models/test_fast_sampling.py). The FiLM of every block and step comes
    from :meth:`set_condition`: one GEMM over all blocks for the ``z`` part plus the step
    part, precomputed for the timesteps.

    ``ws(sample, i)``: sample float [N, K, A], i the step's index -> predicted noise, a new
    tensor float [N, K, A]. Not for concurrent use (:func:`workspace` hands one out per
    caller); runs only with autograd off (no_grad or inference mode).
    """

    def __init__(self, packed: _PackedUnet, n: int, like: torch.Tensor):
        g = packed.gemms
        self.packed, self.n = packed, n
        self.unit, self.chunk = g.unit, packed.chunk
        pad = max(packed.kernel // 2, 1)
        length = packed.chunk + (-packed.chunk % g.unit)

        def slot(channels: int, at: int) -> _Slot:
            return _Slot(like.new_zeros(n, channels, at + 2 * pad), pad)

        def halves(first: int, second: int, at: int) -> tuple[_Slot, _Slot, _Slot]:
            full = like.new_zeros(n, first + second, at + 2 * pad)
            return _Slot(full[:, :first], pad), _Slot(full[:, first:], pad), _Slot(full, pad)

        # The skip concatenations of the up path, bottom first: [x | skip].
        ups_in = []
        at = length >> len(g.up)
        for first, _, _ in g.up:
            cin = first.conv1.conv.weight.shape[0] // first.conv1.conv.kernel
            ups_in.append(halves(cin // 2, cin // 2, at))
            at *= 2
        self.input = slot(packed.action_dim, length)
        # The layers in order: ("block", _BlockRun) takes the next block's FiLM; other entries
        # are a call with its arguments.
        layers: list[tuple] = []
        source, at = self.input, length
        for i, (first, second, down) in enumerate(g.down):
            cout = first.conv1.conv.weight.shape[1]
            # Levels below the top are skips, popped by the up levels bottom first.
            dest = ups_in[len(g.down) - 1 - i][1] if i > 0 else slot(cout, at)
            a = _BlockRun(first, source, slot(cout, at), n, pad, like)
            b = _BlockRun(second, a.dest, dest, n, pad, like)
            layers += [("block", a), ("block", b)]
            source = dest
            if down is not None:  # stride-2 downsampling into the next level's input
                at //= 2
                gemm = _Gemm(down, source, n, like)
                source = slot(cout, at)
                layers.append((_run_and_copy, (gemm, gemm.channels_first(), source.inner)))
        for j, b in enumerate(g.mid):
            cout = b.conv1.conv.weight.shape[1]
            dest = ups_in[0][0] if j == len(g.mid) - 1 and ups_in else slot(cout, at)
            layers.append(("block", _BlockRun(b, source, dest, n, pad, like)))
            source = dest
        for j, (first, second, up) in enumerate(g.up):
            cin = first.conv1.conv.weight.shape[1]
            a = _BlockRun(first, ups_in[j][2], slot(cin, at), n, pad, like)
            b = _BlockRun(second, a.dest, slot(cin, at), n, pad, like)
            layers += [("block", a), ("block", b)]
            at *= 2
            dest = ups_in[j + 1][0] if j + 1 < len(ups_in) else slot(cin, at)
            # transposed-conv upsampling: the [N*L, 2*O] rows are (phase, o) per input m
            gemm = _Gemm(up, b.dest, n, like)
            phases = gemm.out.view(n, 2 * gemm.lout, -1).transpose(1, 2)
            layers.append((_run_and_copy, (gemm, phases, dest.inner)))
            source = dest
        self.out_gemm = _Gemm(g.out_layer.conv, source, n, like)
        self.out_norm = _norm_args(self.out_gemm.norm_input(), g.out_layer.norm)
        self.final = g.final
        self.length = length
        blocks = [layer[1] for layer in layers if layer[0] == "block"]
        assert len(blocks) == len(packed.film_slices)
        # FiLM of every step: film[t] [N, total width]; per block views [N, width, 1, 1].
        # programs[t]: every layer as (call, arguments) with step t's FiLM bound.
        self.film = like.new_empty(len(packed.timesteps), n, packed.step_part.shape[1])
        self.programs = []
        for t in range(len(packed.timesteps)):
            films = []
            for off, width, has_scale in packed.film_slices:
                part = self.film[t, :, off:off + width, None, None]
                films.append(part.chunk(2, dim=1) if has_scale else (None, part))
            films = iter(films)
            self.programs.append([(layer[1].run, next(films)) if layer[0] == "block" else layer
                                  for layer in layers])

    def set_condition(self, z: torch.Tensor, repeats: int) -> None:
        """FiLM of every block and step for z float [B, cond_dim], each row used ``repeats``
        times (B * repeats = N rows, row b*repeats + s for sample s of z[b])."""
        p = self.packed
        b = z.shape[0]
        z_part = torch.addmm(p.z_bias, F.mish(z), p.z_weight)  # [B, total width]
        width = z_part.shape[1]
        torch.add(z_part.view(1, b, 1, width).expand(-1, -1, repeats, -1),
                  p.step_part.view(-1, 1, 1, width), out=self.film.view(-1, b, repeats, width))

    def __call__(self, sample: torch.Tensor, i: int) -> torch.Tensor:
        k = sample.shape[1]
        self.input.inner[:, :, :k].copy_(sample.transpose(1, 2))
        for call, args in self.programs[i]:
            call(*args)
        self.out_gemm.run()
        h = torch.group_norm(*self.out_norm)
        _mish_(h)
        rows = h.permute(0, 2, 3, 1).reshape(self.n * self.length, -1)  # a view (channels-last)
        f = self.final
        out = rows @ f.weight if f.bias is None else torch.addmm(f.bias, rows, f.weight)
        return out.view(self.n, self.length, -1)[:, :k]


def _run_and_copy(gemm: _Gemm, result: torch.Tensor, dest: torch.Tensor) -> None:
    """Run ``gemm`` and copy ``result`` (a view of its output) into ``dest``."""
    gemm.run()
    dest.copy_(result)


@dataclass
class _PackedUnet:
    """What :class:`DenoiserWorkspace` needs of a U-Net for one step sequence: the GEMM
    weights (views) and the FiLM weights of all blocks side by side (copies), with the step
    part of every step precomputed (``1 +`` folded into the scale columns)."""

    gemms: UnetGemms
    z_weight: torch.Tensor     # [cond_dim, total width]
    z_bias: torch.Tensor       # [total width]
    step_part: torch.Tensor    # [T, total width]
    film_slices: list[tuple[int, int, bool]]  # per block: offset, width, FiLM scale
    timesteps: tuple[int, ...]
    chunk: int
    action_dim: int
    kernel: int

    @classmethod
    def of(cls, unet: ConditionalUnet1D, timesteps: torch.Tensor, chunk: int) -> _PackedUnet:
        t = torch.as_tensor(timesteps, device=unet.out[1].weight.device).reshape(-1)
        step = F.mish(unet.step_embed(t))  # [T, step_dim]
        parts, slices, off = [], [], 0
        for b in unet.blocks:
            part = b.film_step(step)
            width = part.shape[1]
            if b.film_scale:
                part = part.clone()
                part[:, :width // 2] += 1
            parts.append(part)
            slices.append((off, width, b.film_scale))
            off += width
        return cls(UnetGemms(unet),
                   torch.cat([b.film_z.weight for b in unet.blocks]).t(),
                   torch.cat([b.film_z.bias for b in unet.blocks]),
                   torch.cat(parts, dim=1), slices, tuple(int(s) for s in t), chunk,
                   unet.out[1].weight.shape[0], unet.blocks[0].conv1[0].kernel_size[0])
