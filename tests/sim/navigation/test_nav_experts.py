"""The scripted navigation experts reach their goals without collisions."""

from __future__ import annotations

import numpy as np
import pytest

from xembody.sim.expert_eval import mobile_expert_success as expert_success
from xembody.sim.gallery import navigation_pairs
from xembody.sim.navigation.env import NavigationEnv
from xembody.sim.navigation.expert import PathFollower
from xembody.sim.navigation.robots import get_robot

QUICK = [("locobot", "indoor"), ("jackal", "sidewalk"), ("go1", "offroad"), ("jackal", "trail"),
         ("car", "road"), ("tello", "eval_hallway"), ("go1", "eval_kitchen"),
         ("mobile_aloha", "egg_kitchen")]


@pytest.mark.parametrize("embodiment,scene", QUICK)
def test_expert_solves_three_seeds_per_scene_family(embodiment, scene):
    row = expert_success(embodiment, scene, 3, seed_start=100)
    assert row["successes"] == 3, row["failed_seeds"]
    assert row["collision_episodes"] == 0
    if embodiment == "mobile_aloha":
        assert row["phases"] == {"navigate": 3, "pick": 3, "place": 3}


@pytest.mark.slow
@pytest.mark.parametrize("embodiment,scene", navigation_pairs())
def test_expert_solves_95_percent_of_20_seeds(embodiment, scene):
    row = expert_success(embodiment, scene, 20)
    assert row["successes"] >= 19, row



def _drive(env, seed: int, excursion_rate: float):
    """The expert's run of ``seed``: distances (m) from the planned path at every step, the
    yaw rates it commanded (rad/s), and whether it reached the goal without a collision."""
    env.reset(seed=seed)
    expert = env.make_expert(excursion_rate=excursion_rate)
    off_path, yaw_rates, info = [], [], {}
    while not expert.done and env.steps < env.max_steps:
        forward, lateral, yaw_rate = expert.command()  # what act() sends, kept for the test
        _, _, _, _, info = env.step(expert.robot.raw_action(forward, yaw_rate, lateral))
        yaw_rates.append(yaw_rate)
        off_path.append(np.linalg.norm(env.path - env.pose()[:2], axis=1).min())
    return np.array(off_path), np.array(yaw_rates), info["is_success"] and info["collisions"] == 0


def test_excursions_leave_the_path_and_steer_back():
    env = NavigationEnv("locobot", "indoor", render=False, terminate_on_success=False)
    try:
        runs = {rate: [_drive(env, seed, rate) for seed in range(6)] for rate in (0.0, 0.5)}
        with pytest.raises(ValueError, match="excursion_rate: must be >= 0"):
            env.make_expert(excursion_rate=-1.0)
    finally:
        env.close()
    steady = np.concatenate([off for off, _, _ in runs[0.0]])
    drifting = np.concatenate([off for off, _, _ in runs[0.5]])
    # measured over 60 seeds: without excursions 90% of steps are within 5 cm of the path
    assert np.percentile(steady, 90) < 0.08 and np.percentile(drifting, 90) > 0.12
    assert all(ok for _, _, ok in runs[0.0]) and sum(ok for _, _, ok in runs[0.5]) >= 4
    # ... and back: the last second of every successful run is on the path again
    assert all(off[-4:].max() < 0.2 for off, _, ok in runs[0.5] if ok)
    # an excursion holds 30-60% of the yaw-rate limit; pursuit rarely asks for that much
    limit = get_robot("locobot").max_angular
    held = np.concatenate([np.abs(w) for _, w, _ in runs[0.5]]) / limit
    assert np.mean((held >= 0.3 - 1e-9) & (held <= 0.6 + 1e-9)) > 0.1


def test_the_expert_flags_exactly_the_held_turns_of_its_excursions():
    env = NavigationEnv("locobot", "indoor", render=False, terminate_on_success=False)
    try:
        env.reset(seed=3)
        expert = env.make_expert(excursion_rate=0.5)
        flags, yaw_rates = [], []
        while not expert.done and env.steps < env.max_steps:
            forward, lateral, yaw_rate = expert.command()
            flags.append(expert.drifting)
            yaw_rates.append(yaw_rate)
            env.step(expert.robot.raw_action(forward, yaw_rate, lateral))
    finally:
        env.close()
    flags, yaw_rates = np.array(flags), np.abs(yaw_rates) / get_robot("locobot").max_angular
    assert 0 < flags.sum() < len(flags)
    # a held turn is 30-60% of the yaw-rate limit; the expert's own steering is what is left
    assert np.all((yaw_rates[flags] >= 0.3 - 1e-9) & (yaw_rates[flags] <= 0.6 + 1e-9))


def _excursions(flags: np.ndarray) -> list[tuple[int, int]]:
    """(first, last + 1) step of every run of True in ``flags``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int), [0]])))
    return list(zip(edges[0::2], edges[1::2]))


def test_a_sidestep_ends_beside_the_path_facing_along_it():
    env = NavigationEnv("locobot", "indoor", render=False, terminate_on_success=False)
    try:
        shapes = {}
        for share in (0.0, 1.0):
            turned, aside = [], []
            for seed in range(4):
                env.reset(seed=seed)
                expert = env.make_expert(excursion_rate=0.5, sidestep_share=share)
                flags, poses, rates = [], [env.pose()], []
                while not expert.done and env.steps < env.max_steps:
                    forward, lateral, yaw_rate = expert.command()
                    flags.append(expert.drifting)
                    rates.append(yaw_rate)
                    env.step(expert.robot.raw_action(forward, yaw_rate, lateral))
                    poses.append(env.pose())
                poses, rates = np.array(poses), np.array(rates)
                for first, end in _excursions(np.array(flags)):
                    if end == len(flags):  # cut short by the episode's step limit
                        continue
                    # the yaw the held turns commanded, net, and how far they took the robot
                    turned.append(abs(rates[first:end].sum()) / env.control_rate_hz)
                    aside.append(np.linalg.norm(env.path - poses[end, :2], axis=1).min())
            shapes[share] = np.array(turned), np.array(aside)
        with pytest.raises(ValueError, match="sidestep_share: must be in"):
            env.make_expert(excursion_rate=0.5, sidestep_share=1.5)
    finally:
        env.close()
    turns, sidesteps = shapes[0.0], shapes[1.0]
    assert len(turns[0]) >= 4 and len(sidesteps[0]) >= 4
    # a held turn ends turned by 0.1-1.4 rad; a sidestep's second half undoes its first
    assert np.median(turns[0]) > 0.2 and np.all(sidesteps[0] < 1e-6)
    # ... and leaves the robot beside the path (ended by the path's end or a wall: not all)
    assert np.median(sidesteps[1]) > 0.05


def test_a_look_turns_on_the_spot_and_back_all_of_it_drift():
    env = NavigationEnv("locobot", "indoor", render=False, terminate_on_success=False)
    try:
        looks = []
        for seed in range(3):
            env.reset(seed=seed)
            expert = env.make_expert(excursion_rate=0.5, look_share=1.0)
            while not expert.done and env.steps < env.max_steps:
                before = expert._excursion
                forward, lateral, yaw_rate = expert.command()
                steps, _, flip, look = expert._excursion
                if look and (steps > 0 or before[0] > 0):
                    looks.append((steps, flip, forward, yaw_rate, expert.drifting))
                env.step(expert.robot.raw_action(forward, yaw_rate, lateral))
        with pytest.raises(ValueError, match="sidestep_share \\+ look_share"):
            env.make_expert(excursion_rate=0.5, look_share=0.6, sidestep_share=0.5)
    finally:
        env.close()
    rows = np.array(looks)
    assert len(rows) >= 20
    steps, flip, forward, yaw_rate, drifting = rows.T
    assert np.all(forward == 0.0)  # on the spot
    assert np.all(drifting == 1.0)  # a look teaches the distance head, not the action head
    # back as far as away: per look, the commanded yaw sums to zero; 0.2-0.6 rad each way
    ends = np.flatnonzero(steps == 0)
    starts = np.r_[0, ends[:-1] + 1]
    for a, b in zip(starts, ends + 1):
        rates = yaw_rate[a:b]
        assert abs(rates.sum()) < 1e-9
        assert 0.15 <= abs(rates[rates * rates[0] > 0].sum()) / env.control_rate_hz <= 0.7


def test_corner_weight_starts_excursions_where_the_path_turns():
    env = NavigationEnv("locobot", "indoor", render=False, terminate_on_success=False)
    try:
        env.reset(seed=0)
        plain = env.make_expert()
        # an L: 4 m east, then 4 m north, points 5 cm apart
        leg = np.linspace(0.0, 4.0, 81)
        path = np.concatenate([np.c_[leg, 0 * leg], np.c_[4 + 0 * leg[1:], leg[1:]]])
        weights = PathFollower(env, path, np.random.default_rng(0), corner_weight=4.0,
                               excursion_rate=0.2)._start_weight
        straight = PathFollower(env, path[:81], np.random.default_rng(0), corner_weight=4.0,
                                excursion_rate=0.2)._start_weight
        assert plain._start_weight is None  # the default draws as before
        assert np.allclose(straight, 1.0)
        assert weights.mean() == pytest.approx(1.0)  # as many excursions per run
        corner = 80
        # the point a second of driving before the corner sees it; the start of the first
        # leg and the end of the second do not
        ahead = int(round(plain.speed / 0.05))
        assert weights[corner - ahead // 2] > 2.0
        assert weights[10] == pytest.approx(1 / 5) and weights[-10] == pytest.approx(1 / 5)
        starts = {}
        for w in (0.0, 4.0):
            bends = []
            for seed in range(6):
                env.reset(seed=seed)
                expert = env.make_expert(excursion_rate=0.3, corner_weight=w)
                bend = expert._corner_weights(1.0)  # 1 + bend/mean over 2: > 1 where it bends more
                while not expert.done and env.steps < env.max_steps:
                    idle = expert._excursion[0] == 0
                    env.step(expert.act())
                    if idle and expert._excursion[0] > 0:
                        bends.append(bend[expert.index] > 1.0)
            starts[w] = np.mean(bends)
        with pytest.raises(ValueError, match="corner_weight: must be >= 0"):
            env.make_expert(excursion_rate=0.2, corner_weight=-1.0)
    finally:
        env.close()
    assert starts[4.0] > starts[0.0] + 0.2, starts
