"""Training: smoke run, checkpoints, resume equivalence, accumulation and DDP equivalence."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from xembody.config import ConfigError
from xembody.models.policy_model import PolicyModel
from xembody.train import checkpoint as ckpt
from xembody.train.config import TrainConfig
from xembody.train.loop import lr_factor, train

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "configs/train/fixtures_tiny.yaml"


def config(tmp_path, *overrides):
    return TrainConfig.from_file(TINY, [f"out_dir={tmp_path}", *overrides])


def weights(run: Path, file=ckpt.MODEL_FILE):
    return ckpt.load_weights(ckpt.resolve(run / "checkpoints") / file)


def assert_close(a, b, atol):
    assert a.keys() == b.keys()
    worst = max(float((a[k].float() - b[k].float()).abs().max()) for k in a)
    assert worst <= atol, worst


def test_lr_schedule_warmup_then_cosine():
    assert lr_factor(0, 10, 100, 0.0) == pytest.approx(0.1)
    assert lr_factor(9, 10, 100, 0.0) == pytest.approx(1.0)
    assert lr_factor(55, 10, 100, 0.0) == pytest.approx(0.5)
    assert lr_factor(100, 10, 100, 0.1) == pytest.approx(0.1)


def test_smoke_run_writes_a_complete_checkpoint(tmp_path):
    result = train(config(tmp_path, "steps=6", "ckpt_every=3", "val_every=3"), progress=False)
    assert result["step"] == 6
    last = ckpt.resolve(tmp_path / "checkpoints")
    assert last.name == "step_0000006" and (tmp_path / "checkpoints/last").is_symlink()
    assert sorted(p.name for p in last.iterdir()) == sorted(
        [ckpt.CONFIG_FILE, ckpt.MODEL_FILE, ckpt.EMA_FILE, ckpt.NORMALIZATION_FILE, ckpt.STATE_FILE])
    saved = ckpt.read_config(last)
    assert saved["preset"] == "cpu-tiny" and saved["step"] == 6
    norm = json.loads((last / ckpt.NORMALIZATION_FILE).read_text())
    assert len(norm["datasets"]) == 8 and norm["go_stanford"]["spec"]["domain"] == "navigation"
    state = ckpt.load_train_state(last)
    assert state["step"] == 6 and state["sampler_position"] == 6 * 8
    assert state["scheduler"]["last_epoch"] == 6  # stepped once per optimizer step
    model, ema = weights(tmp_path), weights(tmp_path, ckpt.EMA_FILE)
    assert any(not torch.equal(model[k], ema[k]) for k in model)
    assert {"val/action_mse_goal", "val/distance_mae_no_goal", "train/loss"} <= set(result["metrics"])
    assert (tmp_path / "tensorboard").is_dir()


def test_resume_continues_exactly(tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    train(config(full, "steps=8", "ckpt_every=0"), progress=False)
    train(config(cut, "steps=8", "ckpt_every=0"), progress=False, stop_after=3)  # "killed" at 3
    assert ckpt.resolve(cut / "checkpoints").name == "step_0000003"
    result = train(config(cut, "steps=8", "ckpt_every=0"), resume=True, progress=False)
    assert result["step"] == 8
    assert_close(weights(full), weights(cut), atol=1e-6)
    assert_close(weights(full, ckpt.EMA_FILE), weights(cut, ckpt.EMA_FILE), atol=1e-6)


def test_the_frame_cache_trains_the_same_weights_and_resumes_exactly(tmp_path):
    plain, cached, cut = tmp_path / "plain", tmp_path / "cached", tmp_path / "cut"
    common = ["steps=4", "ckpt_every=0", "val_every=0", "data.num_workers=auto"]
    train(config(plain, *common, "data.frame_cache=false"), progress=False)
    train(config(cached, *common, "data.frame_cache=true"), progress=False)
    assert_close(weights(plain), weights(cached), atol=0.0)
    train(config(cut, *common, "data.frame_cache=true"), progress=False, stop_after=2)
    train(config(cut, *common, "data.frame_cache=true"), resume=True, progress=False)
    assert_close(weights(plain), weights(cut), atol=1e-6)


def test_a_frame_cache_over_its_limit_stops_a_run_that_asks_for_it(tmp_path, caplog):
    from xembody.data.frame_cache import FrameCacheError

    small = ["steps=1", "ckpt_every=0", "val_every=0", "data.frame_cache_max_gb=0.000001"]
    with pytest.raises(FrameCacheError, match="over the limit"):
        train(config(tmp_path / "on", *small, "data.frame_cache=true"), progress=False)
    result = train(config(tmp_path / "auto", *small, "data.frame_cache=auto"), progress=False)
    assert result["step"] == 1
    assert "frame cache off" in caplog.text and "over the limit" in caplog.text


def test_a_failing_torch_compile_falls_back_to_the_eager_model(tmp_path, monkeypatch, caplog):
    def broken(model):
        def fails(*args, **kwargs):
            raise RuntimeError("no C compiler")
        return fails

    monkeypatch.setattr(torch, "compile", broken)
    eager = train(config(tmp_path / "eager", "steps=2", "ckpt_every=0", "val_every=0"),
                  progress=False)
    fallback = train(config(tmp_path / "compiled", "steps=2", "ckpt_every=0", "val_every=0",
                            "compile=true"), progress=False)
    assert eager["step"] == fallback["step"] == 2
    assert "torch.compile failed (RuntimeError: no C compiler)" in caplog.text
    assert_close(weights(tmp_path / "eager"), weights(tmp_path / "compiled"), atol=0.0)


def test_resume_refuses_another_model(tmp_path):
    train(config(tmp_path, "steps=2"), progress=False)
    with pytest.raises(ConfigError, match="another model config"):
        train(config(tmp_path, "steps=4", "model.embed_dim=48"), resume=True, progress=False)


@pytest.mark.parametrize("dropout", [0.0, 0.3])
def test_gradient_accumulation_matches_one_big_batch(tmp_path, dropout):
    # with dropout too: each sample's masks come from its own key, not from a step's RNG
    train(config(tmp_path / "a", "steps=4", f"model.dropout={dropout}"), progress=False)
    train(config(tmp_path / "b", "steps=4", "micro_batch_size=2", f"model.dropout={dropout}"),
          progress=False)
    assert_close(weights(tmp_path / "a"), weights(tmp_path / "b"), atol=2e-5)


CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


def assert_first_step_matches_cpu_fp32(tmp_path, *overrides):
    """One optimizer step with ``overrides`` against the same step on the CPU in fp32: the loss
    within 1% (and not bit-identical, so the other arithmetic really ran), AdamW's first update
    (lr x sign(gradient)) agreeing in sign on over 95% of the weights, fp32 weights saved."""
    torch.manual_seed(0)
    start = PolicyModel(config(tmp_path / "x").model_config()).state_dict()
    runs = {}
    for name, extra in (("ref", ("device=cpu", "precision=fp32")), ("run", overrides)):
        runs[name] = train(config(tmp_path / name, "steps=1", "log_every=1", *extra),
                           progress=False)["metrics"]
    ref, run = runs["ref"], runs["run"]
    assert run["train/loss"] != ref["train/loss"]
    assert run["train/loss"] == pytest.approx(ref["train/loss"], rel=0.01)
    assert all(math.isfinite(v) for k, v in run.items() if k.startswith("val/"))
    updated = {name: weights(tmp_path / name) for name in runs}
    assert all(v.dtype == torch.float32 for v in updated["run"].values())
    agree = total = 0
    for key, before in start.items():
        if not before.is_floating_point() or key not in updated["ref"]:
            continue
        a = (updated["ref"][key] - before).sign()
        b = (updated["run"][key] - before).sign()
        moved = a != 0
        agree += int((a[moved] == b[moved]).sum())
        total += int(moved.sum())
    assert total > 10_000 and agree / total > 0.95, agree / total


def test_bf16_autocast_keeps_fp32_weights_and_the_fp32_step(tmp_path):
    """precision=bf16 runs the GPU path's autocast regions, here on the CPU."""
    assert_first_step_matches_cpu_fp32(tmp_path, "device=cpu", "precision=bf16")


@CUDA
def test_cuda_step_bf16_channels_last_fused_adamw_matches_cpu(tmp_path):
    """The GPU defaults: bf16 autocast, channels_last, fused AdamW, pinned memory."""
    assert_first_step_matches_cpu_fp32(tmp_path, "device=cuda", "precision=auto",
                                       "channels_last=true")


def test_config_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match="model.embedd_dim: not a ModelConfig field"):
        config(tmp_path, "model.embedd_dim=4")
    with pytest.raises(ConfigError, match="data.sampling.context: 4 differs from the model's 1"):
        config(tmp_path, "data.sampling.context=4")
    with pytest.raises(ConfigError, match="data.frame_cache"):
        config(tmp_path, "data.frame_cache=sometimes")
    with pytest.raises(ConfigError, match="data.num_workers: must be >= 0 or 'auto'"):
        config(tmp_path, "data.num_workers=-1")
    with pytest.raises(ConfigError, match="data.frame_cache_max_gb: must be > 0"):
        config(tmp_path, "data.frame_cache_max_gb=0")
    with pytest.raises(ConfigError, match="batch_size: 8 is not a multiple of micro_batch_size"):
        train(config(tmp_path, "micro_batch_size=3"), progress=False)
    with pytest.raises(ConfigError, match="data.sampling.distance_pairs: 2 extra goal pairs per "
                                          "sample need model.distance_input: pair_encoder"):
        config(tmp_path, "data.sampling.distance_pairs=2")


def test_a_pair_encoder_run_trains_on_extra_pairs_and_its_policy_reads_the_pair(tmp_path):
    """``distance_input: pair_encoder`` with ``distance_pairs`` (and the second head on z):
    trains, logs both distance losses, validates and writes a
    checkpoint whose ``predict`` distance is the head's reading of the distance encoder's
    token of (current frame, goal), whatever the older history frames."""
    import numpy as np

    from xembody.deploy.policy import Policy

    run = config(tmp_path, "steps=2", "val_every=2", "ckpt_every=0", "log_every=1",
                 "model.distance_input=pair_encoder", "model.distance_bins=9",
                 "model.embedding_distance_head=true", "data.sampling.distance_pairs=2")
    metrics = train(run, progress=False)["metrics"]
    policy = Policy.from_pretrained(tmp_path / "checkpoints" / "last")
    assert policy.config.distance_input == "pair_encoder" and policy.config.embedding_distance_head
    assert metrics["train/embedding_distance_loss"] > 0
    assert metrics["train/loss"] == pytest.approx(
        metrics["train/diffusion_loss"] + policy.config.distance_weight
        * (metrics["train/distance_loss"] + metrics["train/embedding_distance_loss"]), rel=1e-5)
    s = policy.config.image_size
    rng = np.random.default_rng(0)
    obs = rng.integers(0, 256, (3, policy.config.num_frames, s, s, 3), dtype=np.uint8)
    goal = rng.integers(0, 256, (3, s, s, 3), dtype=np.uint8)
    older = obs.copy()
    older[:, 0] = 255 - older[:, 0]
    a = policy.predict(obs, goal, dataset="go_stanford", num_samples=0).distance
    b = policy.predict(older, goal, dataset="go_stanford", num_samples=0).distance
    with torch.no_grad():
        pair = policy.model.encode_distance_pair(torch.from_numpy(obs[:, -1]), torch.from_numpy(goal))
        want = policy.model.distance_head(pair).numpy()
    np.testing.assert_allclose(a, want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(b, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("device", [
    "cpu",  # gloo
    pytest.param("cuda", marks=pytest.mark.skipif(torch.cuda.device_count() < 2,
                                                  reason="NCCL DDP needs 2 CUDA GPUs")),
])
def test_two_process_ddp_matches_single_process(tmp_path, device):
    # fp32: the comparison is of the gradient all-reduce, not of bf16 rounding
    on = [f"device={device}", "precision=fp32"]
    single = tmp_path / "single"
    train(config(single, "steps=4", *on), progress=False)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port",
           "29531", "-m", "xembody.cli.main", "train", "--config", str(TINY), "--no-progress",
           *[arg for kv in ("steps=4", *on) for arg in ("--set", kv)], "--out", str(tmp_path / "ddp")]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    state = ckpt.load_train_state(ckpt.resolve(tmp_path / "ddp/checkpoints"))
    assert state["sampler_position"] == 4 * 4  # per rank: 4 steps x 4 samples
    # cuDNN picks its convolution algorithms per process: a looser bound on the GPU
    assert_close(weights(single), weights(tmp_path / "ddp"), atol=2e-5 if device == "cpu" else 2e-4)


class ZeroPolicy(torch.nn.Module):
    """Predicts all-zero actions and distance 0, so validation's errors have a known answer."""

    def encode_parts(self, obs, goal, goal_mask, dataset_id=None):
        return torch.zeros(obs.shape[0], 1), None

    def sample_actions(self, z, num_samples, generator=None):
        return torch.zeros(z.shape[0], num_samples, 8, 7)

    def predict_distance(self, z, pair_token=None):
        return torch.zeros(z.shape[0])


def test_validation_reports_each_domain(tmp_path):
    from xembody.data.loader import make_loader
    from xembody.data.mixture import Mixture, MixtureConfig
    from xembody.data.registry.spec import DOMAINS
    from xembody.train.loop import Runtime, validate

    cfg = config(tmp_path, "val_samples=24")
    mixture = Mixture(MixtureConfig.from_file(cfg.mixture_path()), cfg.sampling_config())
    out = validate(ZeroPolicy(), mixture, cfg, Runtime(0, 1, 0, torch.device("cpu"), None), 8)
    loader, _ = make_loader(mixture, 8, seed=cfg.seed, split="val", num_samples=24)
    batches = list(loader)
    actions = torch.cat([b["actions"] for b in batches])
    valid = ~torch.cat([b["action_pad"] for b in batches])
    distance = torch.cat([b["distance"] for b in batches])
    domain = torch.cat([b["domain_id"] for b in batches])
    seen = sorted({DOMAINS[int(d)] for d in domain})
    assert {"manipulation", "navigation"} <= set(seen)
    assert {k.split("/")[0] for k in out if "/" in k} == set(seen)
    for prefix, rows in [("", torch.ones_like(domain, dtype=torch.bool))] + [
            (f"{d}/", domain == DOMAINS.index(d)) for d in seen]:
        assert "distance_mae_place" not in out  # no dataset with runs through one place
        mse = (actions ** 2).mean(-1)[valid & rows[:, None]].mean()
        for name in ("goal", "no_goal"):  # a zero policy ignores the goal
            assert out[f"{prefix}action_mse_{name}"] == pytest.approx(float(mse), rel=1e-5)
            assert out[f"{prefix}distance_mae_{name}"] == pytest.approx(
                float(distance[rows].abs().mean()), rel=1e-5)


class HalfTurnPolicy(ZeroPolicy):
    """Predicts half of the labels' sideways motion: its turn gain is 0.5 by construction."""

    def __init__(self, labels):
        super().__init__()
        self.labels = iter(labels)

    def sample_actions(self, z, num_samples, generator=None):
        label = next(self.labels)
        out = torch.zeros(z.shape[0], num_samples, 8, 7)
        out[..., 1] = 0.5 * label[:, None, :, 1]
        out[..., 2] = 3.0  # forward motion does not enter the gain
        return out


def test_validation_turn_gain_is_the_slope_of_sideways_motion(tmp_path):
    from xembody.data.loader import make_loader
    from xembody.data.mixture import Mixture, MixtureConfig
    from xembody.train.loop import Runtime, validate

    cfg = config(tmp_path, "val_samples=24")
    mixture = Mixture(MixtureConfig.from_file(cfg.mixture_path()), cfg.sampling_config())
    loader, _ = make_loader(mixture, 8, seed=cfg.seed, split="val", num_samples=24)
    labels = [b["actions"] for b in loader]
    policy = HalfTurnPolicy([a for a in labels for _ in ("goal", "no_goal")])
    out = validate(policy, mixture, cfg, Runtime(0, 1, 0, torch.device("cpu"), None), 8)
    assert out["navigation/turn_gain_goal"] == pytest.approx(0.5, rel=1e-5)
    assert out["navigation/turn_gain_no_goal"] == pytest.approx(0.5, rel=1e-5)
    assert "turn_gain_goal" not in out and "manipulation/turn_gain_goal" not in out
    out = validate(ZeroPolicy(), mixture, cfg, Runtime(0, 1, 0, torch.device("cpu"), None), 8)
    assert out["navigation/turn_gain_goal"] == 0.0


class GoalShadePolicy(ZeroPolicy):
    """Reads the goal image's mean grey level as the distance."""

    def encode_parts(self, obs, goal, goal_mask, dataset_id=None):
        return goal.float().mean(dim=(1, 2, 3))[:, None], None

    def predict_distance(self, z, pair_token=None):
        return z[:, 0]


def test_validation_reads_distances_to_other_held_out_runs_at_the_place(tmp_path):
    from tests.data.test_places import write_place_runs

    from xembody.data.formats.gnm import write_gnm_splits
    from xembody.data.loader import make_loader
    from xembody.data.mixture import Mixture, MixtureConfig, MixtureEntry
    from xembody.data.sampling import SamplingConfig
    from xembody.train.loop import Runtime, validate

    write_place_runs(tmp_path / "sim_locobot_indoor")
    write_gnm_splits(tmp_path, "sim_locobot_indoor", {"train": ["c", "e"],
                                                      "test": ["a", "b", "d"]})
    mixture = Mixture(MixtureConfig(data_root=str(tmp_path), datasets=[
        MixtureEntry(spec="sim_locobot", name="sim_locobot_indoor", path="sim_locobot_indoor")]),
        SamplingConfig(context=1, chunk_size=8, navigation_goal_range=(0, 5),
                       navigation_place_radius=(0.08, 0.3), image_size=(16, 16),
                       short_episodes="keep"), use_cache=False)
    assert mixture.has_place_goals("val") and not mixture.has_place_goals("train")
    cfg = config(tmp_path / "run", "val_samples=32")
    out = validate(GoalShadePolicy(), mixture, cfg, Runtime(0, 1, 0, torch.device("cpu"), None), 8)
    place = mixture.with_sampling(navigation_place_goal_prob=1.0, goal_mask_prob=0.0)
    loader, _ = make_loader(place, 8, seed=cfg.seed, split="val", num_samples=32)
    batches = list(loader)
    rows = torch.cat([b["place_goal"] for b in batches])
    assert rows.float().mean() > 0.5  # a and b pass the same places (0.05 m apart)
    shade = torch.cat([b["goal"].float().mean(dim=(1, 2, 3)) for b in batches])[rows]
    distance = torch.cat([b["distance"] for b in batches])[rows]
    expected = float((shade - distance).abs().mean())
    assert out["distance_mae_place"] == pytest.approx(expected, rel=1e-5)
    assert out["navigation/distance_mae_place"] == pytest.approx(expected, rel=1e-5)
    # the ordinary pass kept its own-run goals: the same samples as with place goals off
    own = mixture.with_sampling(navigation_place_goal_prob=0.0)
    loader, _ = make_loader(own, 8, seed=cfg.seed, split="val", num_samples=32)
    assert not any(bool(b["place_goal"].any()) for b in loader)
