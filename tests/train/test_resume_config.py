"""A resume with another seed, batch size, learning rate or schedule is refused unless asked
for, and then recorded; folders of checkpoint writes a kill interrupted are removed."""

import json
from pathlib import Path

import pytest

from xembody.cli.main import main
from xembody.config import ConfigError
from xembody.train import checkpoint as ckpt
from xembody.train.config import TrainConfig
from xembody.train.loop import train
from xembody.train.resume import config_changes

TINY = Path(__file__).resolve().parents[2] / "configs/train/fixtures_tiny.yaml"


def config(run, *overrides):
    return TrainConfig.from_file(TINY, [f"out_dir={run}", "ckpt_every=0", "val_every=0",
                                        *overrides])


def test_config_changes_lists_every_differing_leaf():
    saved = {"seed": 0, "optim": {"lr": 3e-4, "betas": [0.9, 0.95]}, "data": {"mixture": "a"}}
    current = {"seed": 1, "optim": {"lr": 1e-3, "betas": [0.9, 0.95]}, "data": {"mixture": "a"}}
    assert config_changes(saved, current) == ["seed: 0 -> 1", "optim.lr: 0.0003 -> 0.001"]
    assert config_changes(saved, saved) == []


@pytest.mark.parametrize("change,named", [("seed=5", "seed: 0 -> 5"),
                                          ("batch_size=4", "batch_size: 8 -> 4"),
                                          ("optim.lr=0.001", "optim.lr: 0.0003 -> 0.001")])
def test_resume_with_a_changed_config_is_refused(tmp_path, change, named):
    train(config(tmp_path, "steps=4"), progress=False, stop_after=2)
    with pytest.raises(ConfigError, match="--allow-config-change") as err:
        train(config(tmp_path, "steps=4", change), resume=True, progress=False)
    assert named in str(err.value)


def test_allowed_change_is_recorded_in_the_checkpoints(tmp_path):
    train(config(tmp_path, "steps=4"), progress=False, stop_after=2)
    result = train(config(tmp_path, "steps=4", "optim.lr=0.001"), resume=True, progress=False,
                   allow_config_change=True)
    assert result["step"] == 4
    saved = ckpt.read_config(ckpt.resolve(tmp_path / "checkpoints"))
    assert saved["resumed_with_changes"] == [{"step": 2, "changes": ["optim.lr: 0.0003 -> 0.001"]}]


def test_cli_resume_names_the_flag(tmp_path, capsys):
    train(config(tmp_path, "steps=4"), progress=False, stop_after=2)
    code = main(["train", "--config", str(TINY), "--out", str(tmp_path), "--set", "steps=4",
                 "--set", "ckpt_every=0", "--set", "val_every=0", "--set", "seed=9",
                 "--resume", "--no-progress"])
    assert code == 1 and "seed: 0 -> 9" in capsys.readouterr().err


def test_unfinished_checkpoint_folders_are_removed_on_the_next_run(tmp_path):
    train(config(tmp_path, "steps=2"), progress=False, stop_after=1)
    root = tmp_path / "checkpoints"
    for i in range(3):  # what kills during checkpoint writes leave
        (root / f".step_000000{i}.0123456789ab.tmp").mkdir()
        (root / f".step_000000{i}.0123456789ab.tmp" / ckpt.MODEL_FILE).write_bytes(b"x" * 100)
    keep = root / "notes"
    keep.mkdir()
    train(config(tmp_path, "steps=2"), resume=True, progress=False)
    assert not list(root.glob(".step_*.tmp")) and keep.is_dir()
    assert ckpt.resolve(root).name == "step_0000002"


def test_a_checkpoint_without_its_model_config_is_refused_by_name(tmp_path):
    train(config(tmp_path, "steps=4"), progress=False, stop_after=2)
    config_file = ckpt.resolve(tmp_path / "checkpoints") / ckpt.CONFIG_FILE
    written = json.loads(config_file.read_text())
    del written["model"]  # not read as the default model config
    config_file.write_text(json.dumps(written))
    with pytest.raises(ckpt.CheckpointError, match=r"config\.json: bad model config"):
        train(config(tmp_path, "steps=4"), resume=True, progress=False)
