"""The steering probe (`xembody model probe-steering`): the fit's known answer, the oracle's
reference on the simulator, a head that drives straight on, and the errors a user meets."""

import json
import re
from types import SimpleNamespace

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.config import ConfigError
from xembody.eval.steering_probe import (
    SteeringProbeConfig,
    format_steering,
    probe_steering,
    steering_gains,
)


def test_gains_are_the_least_squares_fit():
    yaw, lateral = np.meshgrid([-0.4, 0.0, 0.4], [-0.25, 0.0, 0.25])
    y = -0.6 * yaw - 0.9 * lateral + 0.01
    g = steering_gains(yaw.ravel(), lateral.ravel(), y.ravel())
    assert g["yaw_gain"] == pytest.approx(-0.6) and g["lateral_gain"] == pytest.approx(-0.9)
    assert g["bias"] == pytest.approx(0.01)
    one = steering_gains([-0.4, 0.4], [0.0, 0.0], [0.2, -0.2])  # no lateral spread: no gain
    assert one["yaw_gain"] == pytest.approx(-0.5) and one["lateral_gain"] is None


class StraightOnPolicy:
    """A stand-in for a Policy whose waypoints go straight ahead whatever it sees."""

    def __init__(self, navigation=True):
        spec = SimpleNamespace(is_navigation=navigation, name="sim_locobot")
        self.datasets = {"sim_locobot": SimpleNamespace(spec=spec)}
        self.config = SimpleNamespace(image_size=32, num_frames=2)
        self.checkpoint = "straight-on"
        self.calls = 0

    def dataset(self, name):
        return self.datasets[name]

    def predict(self, obs_history, goal, *, dataset, num_samples, seed=None):
        assert obs_history.shape == (1, 2, 32, 32, 3) and goal.shape == (1, 32, 32, 3)
        self.calls += 1
        steps = 0.087 * np.arange(1, 9)
        chunk = np.stack([steps, np.zeros(8)], axis=1)
        # its distance: the mean grey-level difference of the view and the goal image
        difference = np.abs(obs_history[:, -1].astype(float) - goal.astype(float)).mean()
        return SimpleNamespace(waypoints=np.tile(chunk, (1, num_samples, 1, 1)) if num_samples
                               else None, distance=np.array([difference]))


def test_a_head_that_drives_straight_on_recovers_nothing_and_the_oracle_steers_back():
    policy = StraightOnPolicy()
    config = SteeringProbeConfig(scene="calibration", place_stride=12, yaw_offsets=(-0.3, 0.3),
                                 lateral_offsets=(-0.2, 0.2), samples=2)
    result = probe_steering(policy, config, progress=False)
    assert result["poses"] > 0 and policy.calls == 2 * result["poses"]  # waypoints, distance
    assert result["poses"] + result["skipped_in_walls"] == 4 * len(
        {r["node"] for r in result["rows"]})
    assert result["policy"]["yaw_gain"] == pytest.approx(0.0, abs=1e-12)
    assert result["recovery"] == pytest.approx(0.0, abs=1e-12)
    # turned left (yaw > 0) the route is to the right; set to the left of it, likewise
    assert result["oracle"]["yaw_gain"] < -0.2 and result["oracle"]["lateral_gain"] < -0.5
    text = format_steering(result)
    assert re.search(r"recovery \(policy's yaw gain / oracle's\): -?0\.00 ", text)


def test_probe_refuses_bad_input():
    with pytest.raises(ConfigError, match="trained without navigation data"):
        probe_steering(StraightOnPolicy(navigation=False), SteeringProbeConfig(scene="calibration"),
                       progress=False)
    with pytest.raises(ConfigError, match="--scene 'moon'"):
        probe_steering(StraightOnPolicy(), SteeringProbeConfig(scene="moon"), progress=False)
    with pytest.raises(ConfigError, match="yaw_offsets"):
        SteeringProbeConfig(yaw_offsets=(0.0,)).validate()
    with pytest.raises(ConfigError, match="place_stride"):
        SteeringProbeConfig(place_stride=0).validate()


def test_cli_probe_steering_runs_a_checkpoint(trained, tmp_path, capsys):
    checkpoint, _ = trained
    out = tmp_path / "steer.json"
    code = main(["model", "probe-steering", "--checkpoint", str(checkpoint), "--scene",
                 "calibration", "--place-stride", "40", "--out", str(out)])
    assert code == 0
    assert "steering probe: locobot in calibration" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["poses"] > 0 and np.isfinite(result["policy"]["yaw_gain"])


def test_the_distance_to_the_robots_own_node_is_read_per_offset():
    """A turned or shifted camera sees the node's place differently: a pixel-difference
    "head" reads it further than from the route itself, and the table says so."""
    config = SteeringProbeConfig(scene="calibration", place_stride=12,
                                 yaw_offsets=(-0.35, 0.0, 0.35), lateral_offsets=(0.0,), samples=1)
    result = probe_steering(StraightOnPolicy(), config, progress=False)
    cells = {c["yaw"]: c for c in result["here_by_offset"]}
    assert set(cells) == {-0.35, 0.0, 0.35}
    assert sum(c["poses"] for c in cells.values()) == result["poses"]
    assert cells[0.0]["median"] < cells[0.35]["median"] and cells[0.0]["median"] < cells[-0.35]["median"]
    assert all(np.isfinite(r["here_distance"]) for r in result["rows"])
    text = format_steering(result)
    assert "reading of the node the robot is at" in text
    assert re.search(r"\+0\.00 m\s+\d+\.\d\s+\d+\.\d\s+\d+\.\d", text)
