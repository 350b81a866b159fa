"""A policy with one navigation output from the oracle: which part comes from where."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.data.formats.topomap import TopologicalMap
from xembody.eval.agents import AgentSpec
from xembody.eval.oracles import BEHIND, HalfOraclePolicy, OraclePolicy
from xembody.policy_output import PolicyOutput

NODES = 6


class StubPolicy:
    """Distances 7 + the goal's fill value, waypoints straight ahead at 0.3 m per step."""

    config = SimpleNamespace(num_frames=1, chunk=4, image_size=8)
    datasets = {"nav": None}

    def __init__(self):
        self.calls = []

    def preprocess(self, frames):
        return np.asarray(frames)

    def trained_goal_range(self, navigation):
        return (0, 20)

    def predict(self, obs_history, goal=None, *, dataset, num_samples=1, goal_mask=None, seed=None):
        self.calls.append(num_samples)
        b = len(goal)
        distance = 7.0 + np.asarray(goal)[:, 0, 0, 0].astype(np.float32)
        raw = np.full((b, num_samples, 4, 7), 0.5, np.float32)
        waypoints = np.tile(0.3 * np.arange(1, 5)[:, None] * [1.0, 0.0], (b, num_samples, 1, 1))
        return PolicyOutput(raw, raw, distance, np.ones((b, 3), np.float32),
                            waypoints if num_samples else None)


def _map() -> TopologicalMap:
    images = [np.full((8, 8, 3), i, np.uint8) for i in range(NODES)]
    poses = np.array([[0.25 * i, 0.0, 0.0] for i in range(NODES)])
    return TopologicalMap(images=images, poses=poses)


def _half(part: str):
    topomap = _map()
    robot_pose = np.array([0.5, 0.0, 0.0])  # at node 2, facing along the route
    oracle = OraclePolicy(lambda: robot_pose, topomap)
    policy = StubPolicy()
    return HalfOraclePolicy(policy, oracle, part), policy, np.stack(topomap.images)


def test_oracle_distances_localize_and_the_policys_waypoints_drive():
    half, policy, goals = _half("distances")
    obs = np.zeros((NODES, 1, 8, 8, 3), np.uint8)
    out = half.predict(obs, goals, dataset="nav", num_samples=0)
    # nodes 0, 1 are behind the robot at node 2: BEHIND + steps back; ahead: steps ahead
    np.testing.assert_allclose(out.distance, [BEHIND + 2, BEHIND + 1, 0, 1, 2, 3])
    assert policy.calls == []  # localizing asks nothing of the model
    out = half.predict(obs[:1], goals[4:5], dataset="nav", num_samples=2, seed=3)
    np.testing.assert_allclose(out.distance, [2.0])
    np.testing.assert_allclose(out.waypoints[0, 1], [[0.3, 0], [0.6, 0], [0.9, 0], [1.2, 0]])
    assert policy.calls == [2]


def test_policy_distances_localize_and_the_oracles_waypoints_drive():
    half, policy, goals = _half("waypoints")
    obs = np.zeros((NODES, 1, 8, 8, 3), np.uint8)
    out = half.predict(obs, goals, dataset="nav", num_samples=0)
    np.testing.assert_allclose(out.distance, 7.0 + np.arange(NODES))
    out = half.predict(obs[:1], goals[4:5], dataset="nav", num_samples=2)
    np.testing.assert_allclose(out.distance, [11.0])
    np.testing.assert_allclose(out.embedding, np.ones((1, 3)))  # the model's, not the oracle's
    # the oracle follows the route along +x at the map's spacing from the robot's place (0.5 m)
    # and stops at the final node (1.25 m)
    np.testing.assert_allclose(out.waypoints[0, 0, :, 0], np.minimum(0.25 * np.arange(1, 9), 0.75),
                               atol=1e-9)
    np.testing.assert_allclose(out.waypoints[0, 0, :, 1], 0.0, atol=1e-9)
    assert policy.calls == [0, 0]  # the model gave distances only


def test_half_oracle_and_agent_spec_refuse_unknown_parts(capsys):
    with pytest.raises(ValueError, match="oracle part: expected one of"):
        _half("actions")
    with pytest.raises(ValueError, match="a policy agent takes one of"):
        AgentSpec("expert", oracle="waypoints")
    with pytest.raises(ValueError, match="a policy agent takes one of"):
        AgentSpec("policy", checkpoint="ck", oracle="both")
    spec = AgentSpec("policy", checkpoint="ck", oracle="distances")
    assert spec.label == "policy (ck) + oracle distances"
    assert spec.trace_name == "policy+oracle_distances"
    assert AgentSpec("policy", checkpoint="ck").trace_name == "policy"
    code = main(["eval", "--agent", "expert", "--suite", "navigation", "--oracle", "waypoints"])
    assert code == 1 and "--oracle: replaces an output of a policy" in capsys.readouterr().err
    code = main(["eval", "--checkpoint", "missing-ck", "--suite", "manipulation",
                 "--oracle", "distances"])
    err = capsys.readouterr().err
    assert code == 1 and "use --suite navigation" in err and "widowx/" in err
