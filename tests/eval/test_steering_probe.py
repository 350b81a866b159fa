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

    def __init__(self, navigation=True, goal_drift=0.0):
        self.goal_drift = goal_drift  # m its last waypoint moves left when it sees the goal
        spec = SimpleNamespace(is_navigation=navigation, name="sim_locobot")
        self.datasets = {"sim_locobot": SimpleNamespace(spec=spec)}
        self.config = SimpleNamespace(image_size=32, num_frames=2)
        self.checkpoint = "straight-on"
        self.calls = 0

    def dataset(self, name):
        return self.datasets[name]

    def predict(self, obs_history, goal, *, dataset, num_samples, seed=None, goal_mask=None):
        assert obs_history.shape == (1, 2, 32, 32, 3) and goal.shape == (1, 32, 32, 3)
        self.calls += 1
        steps = 0.087 * np.arange(1, 9)
        shown = goal_mask is None or not goal_mask[0]
        chunk = np.stack([steps, np.linspace(0, self.goal_drift if shown else 0.0, 8)], axis=1)
        # its distance: the mean grey-level difference of the view and the goal image
        difference = np.abs(obs_history[:, -1].astype(float) - goal.astype(float)).mean()
        return SimpleNamespace(waypoints=np.tile(chunk, (1, num_samples, 1, 1)) if num_samples
                               else None, distance=np.array([difference]))


def test_a_head_that_drives_straight_on_recovers_nothing_and_the_oracle_steers_back():
    policy = StraightOnPolicy()
    config = SteeringProbeConfig(scene="calibration", place_stride=12, yaw_offsets=(-0.3, 0.3),
                                 lateral_offsets=(-0.2, 0.2), samples=2)
    result = probe_steering(policy, config, progress=False)
    # waypoints with the goal shown and hidden, the distance
    assert result["poses"] > 0 and policy.calls == 3 * result["poses"]
    assert result["poses"] + result["skipped_in_walls"] == 4 * len(
        {r["node"] for r in result["rows"]})
    assert result["policy"]["yaw_gain"] == pytest.approx(0.0, abs=1e-12)
    assert result["recovery"] == pytest.approx(0.0, abs=1e-12)
    # turned left (yaw > 0) the route is to the right; set to the left of it, likewise
    assert result["oracle"]["yaw_gain"] < -0.2 and result["oracle"]["lateral_gain"] < -0.5
    text = format_steering(result)
    assert re.search(r"recovery \(policy's yaw gain / oracle's\): -?0\.00 ", text)
    assert "per node" not in text


def test_the_goal_hidden_fit_and_the_fits_per_node():
    """A head that drifts 0.1 m left when it sees the goal: the bias of its fit with the goal
    shown, none with it hidden; per node the same, and the oracle's per-node gains steer back."""
    config = SteeringProbeConfig(scene="calibration", place_stride=12, yaw_offsets=(-0.3, 0.3),
                                 lateral_offsets=(-0.2, 0.2), samples=1)
    result = probe_steering(StraightOnPolicy(goal_drift=0.1), config, progress=False)
    assert result["policy"]["bias"] == pytest.approx(0.1)
    assert result["policy_goal_hidden"]["bias"] == pytest.approx(0.0, abs=1e-12)
    assert all(r["policy_y"] == pytest.approx(0.1) and r["policy_y_goal_hidden"] == 0.0
               for r in result["rows"])
    nodes = result["by_node"]
    assert [n["node"] for n in nodes] == sorted({r["node"] for r in result["rows"]})
    assert sum(n["poses"] for n in nodes) == result["poses"]
    full = [n for n in nodes if n["poses"] == 4]
    assert full and all(n["policy"]["bias"] == pytest.approx(0.1) for n in full)
    assert all(n["oracle"]["yaw_gain"] < 0 for n in full)
    text = format_steering(result, nodes=True)
    assert re.search(r"goal hidden\s+\+0\.000\s+\+0\.000\s+\+0\.000", text)
    assert f"{full[0]['node']:>6}{4:>6}" in text and "per node" in text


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
