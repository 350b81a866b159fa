"""Scripted experts: grasp planning, and success on seeded episodes of every task."""

from __future__ import annotations

import numpy as np
import pytest

from xembody.sim.expert_eval import expert_success
from xembody.sim.manipulation.arms import EMBODIMENTS
from xembody.sim.manipulation.expert import (
    Obstacle,
    finger_target,
    grasp_clearance,
    grasp_yaws,
    gripper_command,
    plan_grasp,
)
from xembody.sim.manipulation.objects import get_object
from xembody.sim.manipulation.tasks import TASKS
from xembody.stats import wilson_interval


def test_grasp_yaws_follow_the_object_symmetry():
    cube = get_object("red_cube")
    assert sorted(grasp_yaws(cube, 0.3)) == pytest.approx(sorted([0.3, 0.3 - np.pi / 2]))
    capsule = get_object("yellow_capsule")
    assert grasp_yaws(capsule, 2.0) == pytest.approx([2.0 - np.pi])
    assert len(grasp_yaws(get_object("green_ball"), 0.0)) == 24  # round: any yaw


def test_plan_grasp_turns_the_fingers_away_from_a_neighbour():
    cube = get_object("red_cube")
    xy = np.array([0.35, 0.0])
    # a neighbour 6 cm to the left (+y): fingers opening along y would hit it
    neighbour = [Obstacle((0.35, 0.06), top=0.05, radius=0.02)]
    yaw, clearance = plan_grasp(cube, xy, 0.0, 0.02, 0.075, neighbour)
    assert abs(abs(yaw) - np.pi / 2) < 1e-6 and clearance > 0.01
    assert grasp_clearance(xy, 0.0, 0.02, 0.075, neighbour) < 0
    # a low obstacle (below the fingertips) does not matter
    assert grasp_clearance(xy, 0.0, 0.05, 0.075, [Obstacle((0.35, 0.06), top=0.03,
                                                           radius=0.02)]) == np.inf


def test_gripper_command_and_finger_target_are_inverse():
    for gap in (0.03, 0.06, 0.09):
        assert 2 * finger_target(gripper_command(gap)) == pytest.approx(gap)
    assert gripper_command(1.0) == -1.0  # wider than the gripper: fully open


def test_wilson_interval_known_values():
    low, high = wilson_interval(19, 20)
    assert low == pytest.approx(0.7639, abs=1e-3) and high == pytest.approx(0.9911, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


@pytest.mark.parametrize("task", sorted(TASKS))
def test_widowx_expert_solves_20_seeds(task):
    result = expert_success("widowx", task, 20)
    assert result["successes"] >= 19, result  # >= 95% of 20 seeds
    assert result["collision_episodes"] <= 1


@pytest.mark.parametrize("name", sorted(set(EMBODIMENTS) - {"widowx"}))
def test_other_arms_expert_quick(name):
    result = expert_success(name, "cluttered_grasp", 3)
    assert result["successes"] == 3, result


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(EMBODIMENTS) - {"widowx"}))
@pytest.mark.parametrize("task", sorted(TASKS))
def test_other_arms_expert_solves_20_seeds(name, task):
    result = expert_success(name, task, 20)
    assert result["successes"] >= 19, result
