"""``model.dataset_tokens``: one learned token per dataset of the mixture, read from the
sample's ``dataset_id`` in training and from the dataset ``predict`` is asked for at
deployment; 0 (the paper's model) ignores the id."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from xembody.config import ConfigError, from_dict, to_dict
from xembody.deploy.policy import Policy
from xembody.models.config import ModelConfig
from xembody.models.policy_model import PolicyModel
from xembody.train import checkpoint as ckpt
from xembody.train.config import TrainConfig
from xembody.train.loop import train

TINY = Path(__file__).resolve().parents[2] / "configs/train/fixtures_tiny.yaml"
FIXTURE_DATASETS = 8  # configs/mixtures/fixtures.yaml


def _z(model, batch, ids):
    with torch.no_grad():
        return model.encode(batch["obs"], batch["goal"], batch["goal_mask"], dataset_id=ids)


def test_the_token_is_one_more_transformer_input_and_changes_the_embedding(tiny_cfg, make_batch):
    cfg = tiny_cfg.replace(dataset_tokens=3)
    assert cfg.num_tokens == tiny_cfg.num_tokens + 1
    torch.manual_seed(0)
    model = PolicyModel(cfg).eval()
    assert tuple(model.dataset_embedding.weight.shape) == (3, cfg.embed_dim)
    batch = make_batch(cfg, 3)
    zeros = torch.zeros(3, dtype=torch.long)
    z0, z2 = _z(model, batch, zeros), _z(model, batch, torch.full((3,), 2))
    assert z0.shape == (3, cfg.embed_dim)
    assert (z0 - z2).abs().amax(dim=1).min() > 1e-4  # every sample moves with its id
    assert torch.equal(z0, _z(model, batch, zeros))  # and only with it
    # per sample: sample 1's id changes sample 1 only
    mixed = _z(model, batch, torch.tensor([0, 2, 0]))
    assert torch.equal(mixed[0], z0[0]) and torch.equal(mixed[2], z0[2])
    assert torch.allclose(mixed[1], z2[1], atol=1e-6)
    # the training loss reads the batch's dataset_id
    loss = model(batch, generator=torch.Generator().manual_seed(1))["loss"]
    other = model({**batch, "dataset_id": torch.full((3,), 1)},
                  generator=torch.Generator().manual_seed(1))["loss"]
    assert not torch.equal(loss, other)


def test_a_model_without_tokens_ignores_the_dataset_id(tiny, make_batch):
    batch = make_batch(tiny.config, 3)
    assert tiny.dataset_embedding is None
    assert torch.equal(_z(tiny, batch, None), _z(tiny, batch, torch.full((3,), 5)))


def test_missing_or_bad_dataset_ids_are_refused_by_name(tiny_cfg, make_batch):
    model = PolicyModel(tiny_cfg.replace(dataset_tokens=2)).eval()
    batch = make_batch(model.config, 2)
    with pytest.raises(ValueError, match="dataset_id: this model has a token per dataset"):
        _z(model, batch, None)
    with pytest.raises(ValueError, match=r"tokens for datasets 0\.\.1"):
        _z(model, batch, torch.tensor([0, 2]))
    with pytest.raises(ValueError, match=r"integer tensor \[2\]"):
        _z(model, batch, torch.tensor([0.0, 1.0]))
    no_id = {k: v for k, v in batch.items() if k != "dataset_id"}
    with pytest.raises(ValueError, match=r"missing key\(s\) \['dataset_id'\]"):
        model.check_targets(no_id)
    with pytest.raises(ConfigError, match="dataset_tokens"):
        tiny_cfg.replace(dataset_tokens=-1)


def test_a_config_written_before_the_field_reads_as_none():
    saved = to_dict(ModelConfig())
    del saved["dataset_tokens"]
    assert from_dict(ModelConfig, saved).dataset_tokens == 0


def _config(run, *overrides):
    return TrainConfig.from_file(TINY, [f"out_dir={run}", "steps=3", "val_every=3",
                                        "ckpt_every=0", *overrides])


def test_a_trained_checkpoint_acts_as_the_dataset_predict_is_asked_for(tmp_path):
    result = train(_config(tmp_path, f"model.dataset_tokens={FIXTURE_DATASETS}"), progress=False)
    assert np.isfinite(result["metrics"]["val/action_mse_goal"])
    policy = Policy.from_pretrained(result["checkpoint"])
    assert policy.config.dataset_tokens == FIXTURE_DATASETS
    rng = np.random.default_rng(0)
    s = policy.config.image_size
    obs = rng.integers(0, 256, (2, policy.config.num_frames, s, s, 3), dtype=np.uint8)
    goal = rng.integers(0, 256, (2, s, s, 3), dtype=np.uint8)
    nav = policy.predict(obs, goal, dataset="go_stanford", num_samples=0)
    arm = policy.predict(obs, goal, dataset="bridge", num_samples=0)
    assert not np.allclose(nav.embedding, arm.embedding)
    # predict's embedding is the model's with that dataset's id (go_stanford: id 6)
    ids = policy.dataset_ids("go_stanford", 2)
    assert ids.tolist() == [6, 6] == [policy.dataset("go_stanford").dataset_id] * 2
    with torch.no_grad():
        z = policy.model.encode(torch.from_numpy(policy.preprocess(obs.reshape(-1, s, s, 3))
                                                 .reshape(obs.shape)),
                                torch.from_numpy(policy.preprocess(goal)),
                                torch.zeros(2, dtype=torch.bool), dataset_id=ids)
    np.testing.assert_allclose(nav.embedding, z.numpy(), atol=1e-5)
    with pytest.raises(ValueError, match="not trained on it"):
        policy.dataset_ids("sim_locobot_indoor", 1)


def test_a_token_count_other_than_the_mixture_is_refused_by_name(tmp_path):
    with pytest.raises(ConfigError, match=r"model.dataset_tokens: 3, but the mixture .* has 8"):
        train(_config(tmp_path, "model.dataset_tokens=3"), progress=False)


def test_a_checkpoint_from_before_the_field_resumes(tmp_path):
    train(_config(tmp_path, "steps=4"), progress=False, stop_after=2)
    saved = ckpt.resolve(tmp_path / "checkpoints")
    config_file = saved / ckpt.CONFIG_FILE
    written = json.loads(config_file.read_text())
    del written["model"]["dataset_tokens"]  # as every checkpoint before the field
    config_file.write_text(json.dumps(written))
    assert train(_config(tmp_path, "steps=4"), resume=True, progress=False)["step"] == 4
