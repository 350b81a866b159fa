"""``Policy.predict`` (fast sampler, prepared encoders, inference mode) returns what the
reference path returns for a fixed seed: the same preprocessing and embedding, the original
DDPM loop (``unet.forward`` + ``diffusers.DDPMScheduler.step``) with the same generator draws."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from xembody.data.normalization import compute_stats
from xembody.data.registry import get_spec
from xembody.deploy.policy import Policy, TrainedDataset
from xembody.models.config import get_preset
from xembody.models.policy_model import PolicyModel

ATOL = 1e-5  # measured ~1e-6 on actions; embedding and distance are bit-identical here
# Encoding only the new frames runs the encoder's GEMMs at other batch sizes, so the embedding
# differs in its last bits (within ATOL) and the 10 denoising steps carry that into the
# actions: 1.7e-5 (cpu-tiny) and 2.1e-5 (paper-27m) measured on one 2-core VM, ~1e-6 on
# another. Another frame in the history moves cpu-tiny's actions by 0.74.
ACTION_ATOL_FRAME_TOKENS = 1e-4


def reference_predict(policy: Policy, obs: np.ndarray, goal: np.ndarray, samples: int, seed: int,
                      model: PolicyModel | None = None):
    """The pre-fast-path predict, written out: no_grad, reference sampler (and ``model``, e.g.
    one without the inference rewrites of its encoders, in place of the policy's)."""
    model = model or policy.model
    with torch.no_grad():
        o = torch.from_numpy(np.stack([policy.preprocess(h) for h in obs]))
        g = torch.from_numpy(policy.preprocess(goal))
        z = model.encode(o, g, torch.zeros(len(obs), dtype=torch.bool))
        actions = model.sample_actions(z, samples, torch.Generator().manual_seed(seed),
                                       impl="reference")
        return actions.numpy(), model.predict_distance(z).numpy(), z.numpy()


@pytest.mark.parametrize("batch,samples", [(1, 1), (1, 4), (2, 1), (3, 2)])
def test_predict_equals_the_reference_path_for_a_fixed_seed(tiny_checkpoint, batch, samples):
    policy = Policy.from_pretrained(tiny_checkpoint)
    c = policy.config
    rng = np.random.default_rng(batch * 10 + samples)
    obs = rng.integers(0, 256, (batch, c.num_frames, 48, 64, 3), dtype=np.uint8)
    goal = rng.integers(0, 256, (batch, 48, 64, 3), dtype=np.uint8)
    out = policy.predict(obs, goal, dataset="bridge", num_samples=samples, seed=3)
    actions, distance, z = reference_predict(policy, obs, goal, samples, seed=3)
    assert out.actions.shape == actions.shape == (batch, samples, c.chunk, 7)
    assert np.abs(out.actions - actions).max() < ATOL
    assert np.abs(out.distance - distance).max() < ATOL
    assert np.abs(out.embedding - z).max() < ATOL


@pytest.mark.parametrize("preset", ["cpu-small", "paper-27m"])
def test_predict_at_batch_1_equals_the_unprepared_reference_model(preset):
    # What benchmarks/inference.py times: batch 1, one sample, 10 denoising steps, camera-size
    # frames. The reference is the model as training built it (no encoder rewrites: swish,
    # folded paddings, 1x1 convs as GEMMs) run through unet.forward + DDPMScheduler.step.
    torch.manual_seed(0)
    model = PolicyModel(get_preset(preset)).eval()
    reference = copy.deepcopy(model)
    stats = compute_stats("bridge", [np.random.default_rng(0).normal(0, 0.01, (100, 7))])
    policy = Policy(model, {"bridge": TrainedDataset(0, get_spec("bridge"), stats)},
                    torch.device("cpu"))
    c = policy.config
    assert c.diffusion_iters == 10
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 256, (1, c.num_frames, 480, 640, 3), dtype=np.uint8)
    goal = rng.integers(0, 256, (1, 480, 640, 3), dtype=np.uint8)
    for _ in range(2):  # the second call runs on the cached denoiser workspace
        out = policy.predict(obs, goal, dataset="bridge", num_samples=1, seed=0)
        actions, distance, z = reference_predict(policy, obs, goal, 1, seed=0, model=reference)
        assert np.abs(out.embedding - z).max() < ATOL * max(1.0, np.abs(z).max())
        assert np.abs(out.distance - distance).max() < ATOL * max(1.0, np.abs(distance).max())
        assert np.abs(out.actions - actions).max() < ATOL


def _policy(preset: str, compile: bool = False, **kwargs) -> Policy:
    torch.manual_seed(0)
    stats = compute_stats("bridge", [np.random.default_rng(0).normal(0, 0.01, (100, 7))])
    return Policy(PolicyModel(get_preset(preset)),
                  {"bridge": TrainedDataset(0, get_spec("bridge"), stats)}, torch.device("cpu"),
                  compile=compile, **kwargs)


@pytest.mark.parametrize("preset", ["cpu-tiny", "paper-27m"])
def test_kept_frame_tokens_give_the_outputs_of_encoding_every_frame(preset):
    # A control loop: the history shifts by one new frame per call (and starts with the first
    # frame repeated); two histories per call, the second a step behind the first.
    cached, plain = _policy(preset), _policy(preset, frame_tokens=0)
    assert plain.frame_tokens is None
    c = cached.config
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (c.num_frames + 4, 48, 64, 3), dtype=np.uint8)
    goal = rng.integers(0, 256, (2, 48, 64, 3), dtype=np.uint8)
    for t in range(4):
        index = [[max(0, t + 1 - c.context + i) for i in range(c.num_frames)],
                 [max(0, t - c.context + i) for i in range(c.num_frames)]]
        obs = frames[np.array(index)]
        got = cached.predict(obs, goal, dataset="bridge", num_samples=2, seed=t)
        want = plain.predict(obs, goal, dataset="bridge", num_samples=2, seed=t)
        assert np.abs(got.embedding - want.embedding).max() < ATOL * max(1.0, np.abs(want.embedding).max())
        assert np.abs(got.distance - want.distance).max() < ATOL * max(1.0, np.abs(want.distance).max())
        assert np.abs(got.actions - want.actions).max() < ACTION_ATOL_FRAME_TOKENS
    # Frames 0..4 are distinct; each was encoded once.
    assert cached.frame_tokens.misses == 5
    assert cached.frame_tokens.hits == 4 * 2 * c.num_frames - 5


def test_frame_tokens_keep_at_most_their_capacity():
    policy = _policy("cpu-tiny", frame_tokens=3)
    c = policy.config
    rng = np.random.default_rng(1)
    for _ in range(3):
        obs = rng.integers(0, 256, (2, c.num_frames, 32, 32, 3), dtype=np.uint8)
        policy.predict(obs, None, dataset="bridge", seed=0)
    assert len(policy.frame_tokens.tokens) == 3
    assert policy.frame_tokens.hits == 0


def test_a_failing_compile_falls_back_to_eager_encoding(monkeypatch, caplog):
    def broken(fn, **kwargs):
        def call(*args, **kwargs):
            raise RuntimeError("no C++ compiler\nmore")
        return call

    monkeypatch.setattr(torch, "compile", broken)
    eager, compiled = _policy("cpu-tiny", False), _policy("cpu-tiny", True)
    c = eager.config
    obs = np.random.default_rng(0).integers(0, 256, (1, c.num_frames, 32, 32, 3), dtype=np.uint8)
    with caplog.at_level("WARNING"):
        got = compiled.predict(obs, obs[:, -1], dataset="bridge", seed=0)
    assert compiled._encode.failed == "RuntimeError: no C++ compiler"
    assert "torch.compile of the encoders failed" in caplog.text
    want = eager.predict(obs, obs[:, -1], dataset="bridge", seed=0)
    assert np.array_equal(got.actions, want.actions)
    assert np.array_equal(got.embedding, want.embedding)


@pytest.mark.slow
def test_compiled_encoding_returns_the_eager_outputs():
    eager, compiled = _policy("cpu-tiny", False), _policy("cpu-tiny", True)
    c = eager.config
    rng = np.random.default_rng(0)
    for batch in (1, 2):  # batch 2 runs eagerly
        obs = rng.integers(0, 256, (batch, c.num_frames, 32, 32, 3), dtype=np.uint8)
        goal = rng.integers(0, 256, (batch, 32, 32, 3), dtype=np.uint8)
        got = compiled.predict(obs, goal, dataset="bridge", seed=0)
        want = eager.predict(obs, goal, dataset="bridge", seed=0)
        assert compiled._encode.failed is None
        assert np.abs(got.embedding - want.embedding).max() < ATOL * max(1.0, np.abs(want.embedding).max())
        assert np.abs(got.actions - want.actions).max() < ATOL
