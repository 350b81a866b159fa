"""The inference fast path (U-Net plan, precomputed DDPM step, encoder prep) equals the
reference path (``unet.forward``, ``diffusers.DDPMScheduler.step``, the training modules).

Measured differences are ~1e-6 (float32 GEMMs summing in another order); tolerances are 1e-5
(5e-5 for a whole ten-step sampling run).
"""

from __future__ import annotations

import copy
import gc
import weakref

import pytest
import torch

from xembody.models.config import get_preset
from xembody.models.encoders import ImageEncoder, prepare_for_inference
from xembody.models.policy_model import PolicyModel
from xembody.models.unet import ConditionalUnet1D
from xembody.models.unet_inference import UnetPlan
from xembody.models.unet_workspace import cached_workspaces, workspace

ATOL = 1e-5
# A whole sampling run chains ten denoising steps; epsilon prediction divides by
# sqrt(alpha_bar) on the way to x0, so one step's round-off grows: measured up to 1.25e-5
# (cpu-tiny, batch 2 x 3 samples, 2026-12-24 on a 2-core AVX-512 VM). A wrong step differs by
# orders more.
SAMPLING_ATOL = 5e-5


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
def test_ddpm_step_is_bit_identical_to_diffusers_and_draws_the_same_noise(tiny_cfg, prediction):
    head = PolicyModel(tiny_cfg.replace(diffusion_prediction=prediction)).action_head
    assert head.scheduler.config.prediction_type == prediction
    for t, step in zip(head.scheduler.timesteps, head.ddpm_steps, strict=True):
        eps, x = torch.randn(3, 8, 7), 2 * torch.randn(3, 8, 7)  # |x| > 1: the clip matters
        g_ref, g_new = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
        want = head.scheduler.step(eps, t, x, generator=g_ref).prev_sample
        got = step(eps, x, g_new)
        assert torch.equal(got, want), f"t={int(t)}: max diff {(got - want).abs().max()}"
        # The generator advanced exactly as much (no draw at t = 0, one [3, 8, 7] draw else).
        assert torch.equal(torch.rand(4, generator=g_ref), torch.rand(4, generator=g_new))


UNET_SHAPES = [
    (8, (64, 128), 3, True),          # cpu-tiny
    (8, (64, 128, 256), 3, True),     # cpu-small / paper-27m shape
    (8, (16, 32, 64, 128), 3, True),  # length 1 at the bottom
    (5, (16, 32, 64), 3, True),       # padded to 8 and cropped
    (8, (16, 32), 5, False),          # shift-only FiLM, wider kernel
    (8, (16,), 1, True),              # no halving, 1-wide kernel
]


def _perturbed_unet(dims, kernel, film_scale) -> ConditionalUnet1D:
    unet = ConditionalUnet1D(7, 12, dims, kernel=kernel, groups=8 if dims[0] >= 64 else 4,
                             step_dim=16, film_scale=film_scale)
    with torch.no_grad():  # non-zero biases everywhere, so a dropped bias would show
        for p in unet.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return unet


@pytest.mark.parametrize("chunk,dims,kernel,film_scale", UNET_SHAPES)
@pytest.mark.parametrize("rows", [1, 3])
def test_unet_plan_equals_forward_at_every_step(chunk, dims, kernel, film_scale, rows):
    torch.manual_seed(0)
    unet = _perturbed_unet(dims, kernel, film_scale)
    cond = unet.condition(torch.randn(rows, 12))
    timesteps = torch.arange(9, -1, -1)
    plan = UnetPlan(unet, cond, timesteps)
    x = torch.randn(rows, chunk, 7)
    with torch.no_grad():
        for i, t in enumerate(timesteps):
            want = unet(x, t, cond)
            got = plan(x, i)
            assert got.shape == want.shape == (rows, chunk, 7)
            assert (got - want).abs().max() < ATOL * max(1.0, want.abs().max().item())


@pytest.mark.parametrize("chunk,dims,kernel,film_scale", UNET_SHAPES)
@pytest.mark.parametrize("rows,repeats", [(1, 1), (3, 1), (2, 3)])
@pytest.mark.parametrize("mode", ["inference_mode", "no_grad"])
def test_denoiser_workspace_equals_forward_at_every_step(chunk, dims, kernel, film_scale, rows,
                                                         repeats, mode):
    # The workspace route (preallocated buffers, FiLM of all blocks in one GEMM) against the
    # training forward, for z rows each used `repeats` times.
    torch.manual_seed(0)
    unet = _perturbed_unet(dims, kernel, film_scale)
    z = torch.randn(rows, 12)
    timesteps = torch.arange(9, -1, -1)
    x = torch.randn(rows * repeats, chunk, 7)
    with getattr(torch, mode)():
        cond = unet.condition(z).repeat_interleave(repeats)
        for call in range(2):  # the second call reuses the cached workspace
            with workspace(unet, z, repeats, timesteps, chunk) as ws:
                for i, t in enumerate(timesteps):
                    want = unet(x, t, cond)
                    got = ws(x, i)
                    assert got.shape == want.shape == (rows * repeats, chunk, 7)
                    tol = ATOL * max(1.0, want.abs().max().item())
                    assert (got - want).abs().max() < tol, (call, i)


def test_denoiser_workspace_follows_weight_changes():
    # The cached FiLM weights and buffers are rebuilt after an in-place change (an optimizer
    # step, load_state_dict) and after the parameters move (a new storage).
    torch.manual_seed(0)
    unet = _perturbed_unet((16, 32, 64), 3, True)
    z, x, timesteps = torch.randn(2, 12), torch.randn(2, 8, 7), torch.arange(9, -1, -1)

    def both():
        with torch.no_grad(), workspace(unet, z, 1, timesteps, 8) as ws:
            return ws(x, 4), unet(x, timesteps[4], z)

    before, _ = both()
    with torch.no_grad():
        for p in unet.parameters():
            p.mul_(1.1)
    got, want = both()
    assert (got - before).abs().max() > 1e-3  # it changed at all
    assert (got - want).abs().max() < ATOL * max(1.0, want.abs().max().item())
    unet.load_state_dict({k: v * 0.9 for k, v in unet.state_dict().items()})
    got, want = both()
    assert (got - want).abs().max() < ATOL * max(1.0, want.abs().max().item())
    unet.out[1].weight = torch.nn.Parameter(unet.out[1].weight.detach() * 2)  # a new Parameter
    got, want = both()
    assert (got - want).abs().max() < ATOL * max(1.0, want.abs().max().item())
    unet.double()  # new parameter tensors
    z, x = z.double(), x.double()
    got, want = both()
    assert got.dtype == torch.float64
    assert (got - want).abs().max() < ATOL * max(1.0, want.abs().max().item())


def test_denoiser_workspace_refuses_autograd_and_is_not_copied():
    unet = _perturbed_unet((16, 32), 3, True)
    z, timesteps = torch.randn(1, 12), torch.arange(9, -1, -1)
    with pytest.raises(RuntimeError, match="autograd"), workspace(unet, z, 1, timesteps, 8):
        pass
    with torch.no_grad(), workspace(unet, z, 1, timesteps, 8):
        pass
    assert cached_workspaces(unet)
    assert not cached_workspaces(copy.deepcopy(unet))
    assert unet.state_dict().keys() == copy.deepcopy(unet).state_dict().keys()


def test_denoiser_workspace_cache_does_not_keep_the_unet_alive():
    # The cache is keyed weakly by the U-Net and holds no reference back to it.
    unet = _perturbed_unet((16, 32), 3, True)
    with torch.no_grad(), workspace(unet, torch.randn(1, 12), 1, torch.arange(9, -1, -1), 8):
        pass
    assert cached_workspaces(unet)
    gone = weakref.ref(unet)
    del unet
    gc.collect()
    assert gone() is None


@pytest.mark.parametrize("preset,prediction", [("cpu-tiny", "epsilon"), ("cpu-small", "epsilon"),
                                               ("cpu-small", "sample")])
@pytest.mark.parametrize("batch,samples", [(1, 1), (1, 4), (3, 1), (2, 3)])
def test_fast_sampling_equals_the_reference_loop_for_a_fixed_seed(preset, prediction, batch,
                                                                  samples):
    torch.manual_seed(0)
    model = PolicyModel(get_preset(preset).replace(diffusion_prediction=prediction)).eval()
    z = torch.randn(batch, model.config.embed_dim)
    outs, next_draw = {}, {}
    with torch.inference_mode():
        for impl in ("reference", "unet-plan", "fast"):
            g = torch.Generator().manual_seed(7)
            outs[impl] = model.sample_actions(z, samples, generator=g, impl=impl)
            next_draw[impl] = torch.rand(3, generator=g)
    ref = outs["reference"]
    assert ref.shape == (batch, samples, 8, 7)
    assert (ref[:, 1:] != ref[:, :1]).any() or samples == 1  # samples differ: noise per sample
    for impl in ("unet-plan", "fast"):
        assert (outs[impl] - ref).abs().max() < SAMPLING_ATOL * max(1.0, ref.abs().max().item()), impl
        assert torch.equal(next_draw[impl], next_draw["reference"]), impl  # same draws


def test_fast_sampling_keeps_gradients_working(tiny):
    # Not used by training, but nothing in the plan may silently detach.
    z = torch.randn(2, tiny.config.embed_dim, requires_grad=True)
    tiny.sample_actions(z, 2, generator=torch.Generator().manual_seed(0)).sum().backward()
    assert z.grad is not None and torch.isfinite(z.grad).all()


def test_unknown_sampler_is_refused(tiny):
    with pytest.raises(ValueError, match="impl: expected"):
        tiny.sample_actions(torch.randn(1, tiny.config.embed_dim), 1, impl="magic")


def test_prepare_for_inference_keeps_efficientnet_outputs_and_weights():
    torch.manual_seed(0)
    encoder = ImageEncoder("efficientnet-b0", 6, 64, 32).eval()
    prepared = prepare_for_inference(copy.deepcopy(encoder))
    images = torch.randint(0, 256, (2, 64, 64, 6), dtype=torch.uint8)
    with torch.inference_mode():
        want, got = encoder(images), prepared(images)
    assert (got - want).abs().max() < ATOL * max(1.0, want.abs().max().item())
    assert prepared.state_dict().keys() == encoder.state_dict().keys()
    assert all(torch.equal(a, b) for a, b in zip(prepared.state_dict().values(),
                                                  encoder.state_dict().values()))
    names = {type(m).__name__ for m in prepared.modules()}
    assert "SiLU" in names and not {"MemoryEfficientSwish", "Swish"} & names
    pads = [m for m in prepared.modules() if isinstance(m, torch.nn.ZeroPad2d)]
    before = [m for m in encoder.modules() if isinstance(m, torch.nn.ZeroPad2d)]
    # Symmetric pads were folded into their convs; asymmetric (stride-2 "same") ones remain.
    assert 0 < len(pads) < len(before)
    assert all(m.padding[0] != m.padding[1] or m.padding[2] != m.padding[3] for m in pads)


def test_prepare_for_inference_leaves_small_cnns_alone(tiny):
    before = copy.deepcopy(tiny)
    prepare_for_inference(tiny)
    assert [type(m) for m in tiny.modules()] == [type(m) for m in before.modules()]
