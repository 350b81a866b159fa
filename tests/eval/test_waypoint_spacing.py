"""``--waypoint-spacing``: the metres per step a policy's waypoints are driven with, per run."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.data.formats.topomap import TopologicalMap
from xembody.eval.agents import AgentSpec

pytest.importorskip("mujoco")
from xembody.eval.mobile import _parts  # noqa: E402  (imports MuJoCo)


def _robot():
    base = SimpleNamespace(max_linear=0.5, max_angular=1.5, max_lateral=0.0, reverse=False)
    return SimpleNamespace(env=SimpleNamespace(robot=base), pose=lambda: np.zeros(3))


def _map() -> TopologicalMap:
    return TopologicalMap(images=[np.zeros((8, 8, 3), np.uint8)] * 4,
                          poses=np.array([[0.25 * i, 0.0, 0.0] for i in range(4)]))


def test_the_agents_spacing_reaches_the_navigator_and_its_label():
    spec = AgentSpec("expert", waypoint_spacing=0.1)
    navigator, controller = _parts(_robot(), spec, _map(), "go1", seed=3)
    assert navigator.config.waypoint_spacing == 0.1
    assert controller.limits.max_linear == 0.5  # the robot's limits are untouched
    default, _ = _parts(_robot(), AgentSpec("expert"), _map(), "go1", seed=3)
    assert default.config.waypoint_spacing is None  # the training dataset's spacing
    assert AgentSpec("policy", checkpoint="ck", waypoint_spacing=0.1).label == \
        "policy (ck, 0.1 m/step)"
    assert AgentSpec("policy", checkpoint="ck").label == "policy (ck)"


def test_a_spacing_that_is_not_positive_is_refused(capsys):
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="waypoint_spacing: must be > 0"):
            AgentSpec("policy", checkpoint="ck", waypoint_spacing=bad)
    code = main(["eval", "--agent", "expert", "--suite", "navigation",
                 "--waypoint-spacing", "0"])
    assert code == 1 and "--waypoint-spacing: must be > 0 metres" in capsys.readouterr().err
