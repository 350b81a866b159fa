"""The embedding analysis (paper's "Embedding Analysis"): R^2 of a linear read-out of the
temporal distance, in-sample and on held-out episodes."""

import json
from pathlib import Path

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.eval.embedding import distance_r2, linear_r2
from xembody.models.config import get_preset

ROOT = Path(__file__).resolve().parents[2]


def test_linear_read_out_has_the_known_r2():
    rng = np.random.default_rng(0)
    n, d = 4000, 16
    x = rng.normal(size=(n, d))
    signal = x @ rng.normal(size=d)
    noise = rng.normal(scale=signal.std(), size=n)  # half the variance: R^2 = 0.5
    y = signal + noise + 30.0
    episode = np.arange(n) // 20
    r2 = distance_r2(x, y, episode)
    assert r2["r2_in_sample"] == pytest.approx(0.5, abs=0.03)
    assert r2["r2_held_out"] == pytest.approx(0.5, abs=0.03)
    every = np.ones(n, dtype=bool)
    pred, exact = linear_r2(x, signal + 30.0, every, every)
    assert exact > 0.999 and np.allclose(pred, signal + 30.0, atol=0.05)


def test_held_out_r2_sees_through_memorization():
    """Features unrelated to the distance: a 64-dimensional fit on 100 pairs explains most of
    them in-sample; on the other episodes it explains nothing."""
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(100, 64)), rng.uniform(1, 40, size=100)
    r2 = distance_r2(x, y, np.arange(100) // 5)
    assert r2["r2_in_sample"] > 0.5
    assert r2["r2_held_out"] < 0.0


def test_cli_probes_each_dataset_reproducibly(trained, tmp_path, capsys):
    args = ["model", "embedding", "--checkpoint", str(trained[0]), "--mixture",
            str(ROOT / "configs/mixtures/fixtures.yaml"), "--split", "train", "--dataset",
            "bridge", "--dataset", "go_stanford", "--episodes", "3", "--per-episode", "4"]
    assert main([*args, "--out", str(tmp_path / "a.json")]) == 0
    assert "in-sample R2 from fewer than 4 x D pairs" in capsys.readouterr().out
    assert main([*args, "--out", str(tmp_path / "b.json"), "--json"]) == 0
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads(capsys.readouterr().out)
    assert a == b  # same seed, same pairs, same figures
    rows = {r["dataset"]: r for r in a["rows"]}
    assert set(rows) == {"bridge", "go_stanford"}
    assert rows["bridge"]["episodes"] == 3 and rows["bridge"]["samples"] == 12
    assert rows["go_stanford"]["samples"] == 4 * rows["go_stanford"]["episodes"]
    for r in rows.values():
        assert r["embedding_dim"] == get_preset("cpu-tiny").embed_dim
        assert r["r2_in_sample"] <= 1.0 and np.isfinite(r["r2_held_out"])
        assert 0 <= r["distance_min"] <= r["distance_max"] <= 8  # fixtures_tiny: goals 4-8


def test_cli_names_an_unknown_dataset(trained, capsys):
    code = main(["model", "embedding", "--checkpoint", str(trained[0]), "--mixture",
                 str(ROOT / "configs/mixtures/fixtures.yaml"), "--dataset", "nope"])
    assert code == 1
    err = capsys.readouterr().err
    assert "--dataset nope: not in" in err and "'bridge'" in err
