"""`xembody model probe-fit`: the distance head read on pairs of recorded navigation episodes,
per goal offset, from route steps and from drift steps."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from xembody.cli.main import main
from xembody.config import ConfigError
from xembody.data.formats.gnm import write_gnm_splits, write_gnm_trajectory
from xembody.data.mixture import Mixture, MixtureConfig
from xembody.data.sampling import SamplingConfig
from xembody.eval.distance_fit import DistanceFitConfig, distance_fit, format_fit

LEVEL = 8  # frame i is a flat image of grey level LEVEL * i: the frame's index survives JPEG
LENGTH = 30
DRIFT = range(10, 16)


class IndexReadingModel:
    """Stands in for a trained model whose distance head reads the truth: z is the goal
    frame's index minus the current frame's, recovered from the grey levels."""

    def encode_parts(self, obs, goal, goal_mask, dataset_id=None):
        assert not goal_mask.any() and dataset_id is None
        current = obs[:, -1].float().mean(dim=(1, 2, 3)) / LEVEL
        return (goal.float().mean(dim=(1, 2, 3)) / LEVEL - current).unsqueeze(1), None

    def predict_distance(self, z, pair_token=None):
        return z[:, 0]


def _recording(root):
    """Two LoCoBot-spec episodes of LENGTH flat frames turning 0.1 rad a step, the first
    drifting at DRIFT; both in the train split."""
    names = ["run_a", "run_b"]
    for k, name in enumerate(names):
        frames = [np.full((16, 16, 3), LEVEL * i, dtype=np.uint8) for i in range(LENGTH)]
        yaw = 0.1 * np.arange(LENGTH)
        position = np.cumsum(np.stack([np.cos(yaw), np.sin(yaw)], -1) * 0.2, axis=0)
        drift = np.zeros(LENGTH, dtype=bool)
        if k == 0:
            drift[list(DRIFT)] = True
        write_gnm_trajectory(root / "sim_locobot_indoor" / name, position, yaw, frames,
                             {"drift": drift})
    write_gnm_splits(root, "sim_locobot_indoor", {"train": names, "test": []})
    mixture_file = root / "mixture.yaml"
    mixture_file.write_text(f"data_root: {root}\ndatasets:\n  - {{spec: sim_locobot, name: "
                            "sim_locobot_indoor, path: sim_locobot_indoor, weight: 1.0}\n")
    return mixture_file


def test_readings_per_offset_and_kind_are_the_models(tmp_path):
    sampling = SamplingConfig(context=1, chunk_size=4, image_size=(16, 16), val_fraction=0.0)
    mixture = Mixture(MixtureConfig.from_file(_recording(tmp_path)), sampling)
    policy = SimpleNamespace(model=IndexReadingModel(), config=SimpleNamespace(image_size=16, context=1),
                             device=torch.device("cpu"), checkpoint="stand-in",
                             dataset_ids=lambda name, n: None)
    config = DistanceFitConfig(episodes=2, per_episode=4, offsets=(0, 2, 5, 20))
    result = distance_fit(policy, mixture, config)
    (row,) = result["datasets"]
    assert row["dataset"] == "sim_locobot_indoor" and row["episodes"] == 2 and row["drift_flags"]
    for kind in ("path", "drift"):
        for g in (0, 2, 5):
            cell = row["readings"][kind][str(g)]
            assert cell["median"] == pytest.approx(g, abs=0.05) and cell["mae"] < 0.05
            assert cell["turn_deg"] == pytest.approx(np.degrees(0.1 * g), abs=1e-6)
    # 4 route steps in each run, 4 drift steps in the first only; pairs past the end skipped
    assert row["readings"]["path"]["0"]["pairs"] == 8
    assert row["readings"]["drift"]["0"]["pairs"] == 4
    assert "20" not in row["readings"]["drift"]  # drift steps 10-15: t + 20 is past the end
    far = row["readings"]["path"].get("20")
    assert far is None or (far["pairs"] <= 8 and far["median"] == pytest.approx(20, abs=0.05))
    # reproducible for a seed, and the table shows each kind
    assert distance_fit(policy, mixture, config) == result
    table = format_fit(result)
    assert "sim_locobot_indoor: 2 episodes" in table and "  path" in table and "  drift" in table
    with pytest.raises(ConfigError, match=r"dataset 'nope': not in the mixture"):
        distance_fit(policy, mixture, DistanceFitConfig(datasets=("nope",)))
    with pytest.raises(ConfigError, match=r"split: expected 'train' or 'val', got 'test'"):
        distance_fit(policy, mixture, DistanceFitConfig(split="test"))


def test_cli_reads_a_checkpoint_on_its_own_training_mixture(trained, capsys):
    checkpoint = str(trained[0])
    assert main(["model", "probe-fit", "--checkpoint", checkpoint, "--dataset", "go_stanford",
                 "--episodes", "2", "--per-episode", "2", "--offsets", "0", "4", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    (row,) = result["datasets"]
    assert row["dataset"] == "go_stanford" and not row["drift_flags"]
    assert set(row["readings"]) == {"path"}  # GNM's own data marks no drift
    assert all(np.isfinite(c["median"]) for c in row["readings"]["path"].values())
    assert result["mixture"].endswith("fixtures.yaml")
    assert main(["model", "probe-fit", "--checkpoint", checkpoint, "--dataset", "bridge"]) == 1
    assert "dataset 'bridge': not a navigation dataset" in capsys.readouterr().err
