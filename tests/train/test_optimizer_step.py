"""One optimizer step: targets checked on the CPU copy only, counts from the model, no weight
change when a batch is refused."""

import math
from pathlib import Path

import pytest
import torch

from xembody.models.policy_model import PolicyModel, pad_value
from xembody.train.config import TrainConfig
from xembody.train.loop import Learner, optimizer_step
from xembody.train.runtime import Runtime

ROOT = Path(__file__).resolve().parents[2]
CPU = Runtime(0, 1, 0, torch.device("cpu"), None)


def _setup(tmp_path):
    config = TrainConfig.from_file(ROOT / "configs/train/fixtures_tiny.yaml",
                                   [f"out_dir={tmp_path}", "device=cpu", "precision=fp32"])
    model_config = config.model_config()
    learner = Learner.create(config, model_config, CPU)
    learner.wrap(config, CPU)
    return config, model_config, learner


def _batch(cfg, b: int, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    s = cfg.image_size
    pad = torch.zeros(b, cfg.chunk, dtype=torch.bool)
    pad[0, -3:] = True
    return {"obs": torch.randint(0, 256, (b, cfg.num_frames, s, s, 3), dtype=torch.uint8,
                                 generator=g),
            "goal": torch.randint(0, 256, (b, s, s, 3), dtype=torch.uint8, generator=g),
            "goal_mask": torch.arange(b) % 2 == 1,
            "actions": pad_value(torch.rand(b, cfg.chunk, 7, generator=g) * 2 - 1, pad),
            "action_pad": pad,
            "distance": torch.randint(4, 9, (b,), generator=g).float(),
            "noise": torch.randn(b, cfg.noise_draws, cfg.chunk, 7, generator=g),
            "timesteps": torch.randint(cfg.diffusion_iters, (b, cfg.noise_draws), generator=g)}


def test_targets_are_checked_once_per_micro_batch_on_the_cpu(tmp_path, monkeypatch):
    config, model_config, learner = _setup(tmp_path)
    seen, forward_checks = [], []
    check, forward = PolicyModel.check_targets, PolicyModel.forward

    def recording_check(self, batch):
        seen.append(batch["actions"].device.type)
        return check(self, batch)

    def recording_forward(self, batch, *args, checked=False, **kwargs):
        forward_checks.append(checked)
        return forward(self, batch, *args, checked=checked, **kwargs)

    monkeypatch.setattr(PolicyModel, "check_targets", recording_check)
    monkeypatch.setattr(PolicyModel, "forward", recording_forward)
    batches = [_batch(model_config, 4, 1), _batch(model_config, 4, 2)]
    result = optimizer_step(learner, batches, 0, config, model_config, CPU)
    assert seen == ["cpu", "cpu"] and forward_checks == [True, True]
    assert all(math.isfinite(v) for v in (result.loss, result.grad_norm, result.lr))
    assert result.loss == pytest.approx(
        result.action_loss + model_config.distance_weight * result.distance_loss)


def test_the_counts_are_the_models(tmp_path):
    _, model_config, learner = _setup(tmp_path)
    batch = _batch(model_config, 4, 1)
    actions, visible, on_z = learner.model.loss_counts(batch)
    assert (actions.item(), visible.item(), on_z.item()) == ((4 * model_config.chunk - 3) * 7, 2, 0)
    terms = learner.model({k: v for k, v in batch.items() if k not in ("noise", "timesteps")},
                          reduction="sum")
    assert terms["action_count"].item() == actions.item()
    assert terms["distance_count"].item() == visible.item()


def test_a_nan_target_is_refused_before_the_weights_change(tmp_path):
    config, model_config, learner = _setup(tmp_path)
    bad = _batch(model_config, 4, 2)
    bad["actions"][1, 3, 2] = float("nan")
    before = {k: v.clone() for k, v in learner.model.state_dict().items()}
    with pytest.raises(ValueError, match=r"actions: non-finite value \(NaN/inf\) at "
                                         r"\[sample, step, dim\] = \[1, 3, 2\]"):
        optimizer_step(learner, [_batch(model_config, 4, 1), bad], 0, config, model_config,
                       CPU)
    after = learner.model.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
    assert all(p.grad is None for p in learner.model.parameters())
