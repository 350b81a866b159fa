"""``xembody model validate``: a checkpoint's validation figures, as training logged them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from xembody.cli.main import main

CONFIG = Path(__file__).resolve().parents[2] / "configs/train/fixtures_tiny.yaml"


def test_validate_reproduces_the_figures_training_logged(tmp_path, capsys):
    from xembody.train.config import TrainConfig
    from xembody.train.loop import train

    config = TrainConfig.from_file(CONFIG, [f"out_dir={tmp_path}", "steps=3", "val_every=0",
                                            "ckpt_every=0", "val_samples=16"])
    logged = {k[len("val/"):]: v for k, v in train(config, progress=False)["metrics"].items()
              if k.startswith("val/")}
    assert "action_mse_goal" in logged
    out = tmp_path / "val.json"
    assert main(["model", "validate", "--checkpoint", str(tmp_path), "--samples", "16",
                 "--batch", "8", "--out", str(out)]) == 0
    assert "action_mse_goal" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["step"] == 3 and result["samples"] == 16
    # the same held-out samples and EMA weights: the same figures (the sampler's fast path
    # sums in another order than training's, hence the tolerance)
    assert set(result["metrics"]) == set(logged)
    for key, value in logged.items():
        assert result["metrics"][key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    assert main(["model", "validate", "--checkpoint", str(tmp_path), "--samples", "0"]) == 1
    assert "--samples: must be >= 1" in capsys.readouterr().err
