"""Occupancy grids, shortest paths and the procedural scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from xembody.sim.engine.mjcf import Mjcf
from xembody.sim.navigation import grid as occ
from xembody.sim.navigation.env import CLEARANCE_MARGIN
from xembody.sim.navigation.robots import ROBOTS
from xembody.sim.navigation.scenes import (
    EVALUATION_SCENES,
    SCENES,
    TRAINING_SCENES,
    make_scene,
)


def test_rasterize_blocks_footprints_and_outside_the_allowed_area():
    grid = occ.rasterize((0.0, 4.0, 0.0, 2.0), 0.1, boxes=[((1.0, 1.0), (0.3, 0.2), 0.0)],
                         discs=[((3.0, 1.0), 0.25)], allowed=lambda p: p[..., 1] < 1.8)
    assert grid.shape == (20, 40)
    assert grid.free_at(np.array([[0.5, 0.5], [2.0, 1.0]])).all()
    # box interior, disc interior, the disallowed strip, and outside the grid
    assert not grid.free_at(np.array([[1.0, 1.0], [1.25, 1.15], [3.0, 1.2], [2.0, 1.9],
                                      [-1.0, 0.5]])).any()
    # a post thinner than a cell still blocks its cell (conservative rasterization)
    thin = occ.rasterize((0.0, 1.0, 0.0, 1.0), 0.1, discs=[((0.52, 0.48), 0.02)])
    assert not thin.free_at(np.array([[0.52, 0.48]]))[0]
    turned = occ.rasterize((-1.0, 1.0, -1.0, 1.0), 0.05,
                           boxes=[((0.0, 0.0), (0.5, 0.05), math.pi / 2)])
    assert not turned.free_at(np.array([[0.0, 0.4]]))[0] and turned.free_at(
        np.array([[0.4, 0.0]]))[0]


def test_clearance_is_euclidean_distance_to_the_nearest_blocked_cell():
    blocked = np.zeros((41, 41), dtype=bool)
    blocked[20, 20] = True
    grid = occ.OccupancyGrid(blocked, (0.0, 0.0), 0.1)
    clear = grid.clearance(0.75)
    assert clear[20, 20] == 0.0
    assert clear[20, 23] == pytest.approx(0.3)
    assert clear[23, 24] == pytest.approx(0.5)  # 3-4-5
    assert clear[20, 28] == pytest.approx(0.75)  # 0.8 m away: capped
    assert clear[0, 20] == pytest.approx(0.1)  # next to the outside, which counts as blocked


def test_shortest_paths_known_answers_and_no_corner_cutting():
    free = np.ones((10, 30), dtype=bool)
    free[0:8, 15] = False  # a wall with a gap at the top (rows 8, 9)
    grid = occ.OccupancyGrid(~free, (0.0, 0.0), 0.1)
    costmap = occ.CostMap(grid, np.ones(free.shape), free, np.ones(free.shape), 0.0)
    dist, parent = occ.shortest_paths(costmap, (0, 0))
    assert dist[0, 10] == pytest.approx(1.0)  # straight along a row: 10 cells of 0.1 m
    assert dist[5, 5] == pytest.approx(5 * 0.1 * math.sqrt(2))  # diagonal
    # around the wall through the gap: up 8 rows (diagonally), across, down again
    assert dist[0, 29] > 2.9 and np.isfinite(dist[0, 29])
    path = occ.extract_path(costmap, parent, (0, 29))
    assert np.allclose(path[0], grid.centre(0, 0)) and np.allclose(path[-1], grid.centre(0, 29))
    assert grid.free_at(path).all() and (np.linalg.norm(np.diff(path, axis=0), axis=1)
                                          < 0.1 * math.sqrt(2) + 1e-9).all()
    assert (path[:, 1] >= 0.8).any()  # it went through the gap
    straight = occ.shortcut(costmap, path)
    assert len(straight) < len(path) / 5
    assert all(costmap.segment_free(a, b) for a, b in zip(straight[:-1], straight[1:]))
    walled = np.ones((5, 5), dtype=bool)
    walled[:, 2] = False
    cm = occ.CostMap(occ.OccupancyGrid(~walled, (0, 0), 0.1), np.ones((5, 5)), walled,
                     np.ones((5, 5)), 0.0)
    assert np.isinf(occ.shortest_paths(cm, (0, 0))[0][0, 4])
    with pytest.raises(ValueError, match="not free"):
        occ.shortest_paths(cm, (0, 2))


def test_costmap_prefers_the_middle_of_a_corridor():
    blocked = np.zeros((30, 60), dtype=bool)
    blocked[[0, -1], :] = True  # a corridor 2.8 m wide
    grid = occ.OccupancyGrid(blocked, (0.0, 0.0), 0.1)
    cm = occ.CostMap.build(grid, 0.3, 0.9)
    assert not cm.free[2, 30] and cm.free[3, 30]  # 0.3 m from the wall cells is allowed
    assert cm.cost[15, 30] == 1.0 and cm.cost[4, 30] == pytest.approx(1 + 3 * 0.5 / 0.6)
    dist, parent = occ.shortest_paths(cm, (5, 2))
    path = occ.extract_path(cm, parent, (5, 57))
    # it moved out to the preferred 0.9 m from the wall rather than hugging it
    assert path[0, 1] == pytest.approx(0.55) and path[:, 1].max() >= 0.9


def test_offset_path_shifts_left_tapers_at_the_ends_and_narrows_where_blocked():
    blocked = np.zeros((30, 100), dtype=bool)  # x 0-10 m, y 0-3 m, walls at the long sides
    blocked[[0, -1], :] = True
    blocked[20:, 45:55] = True  # a pillar from the north wall: the corridor narrows at x 4.5-5.5
    grid = occ.OccupancyGrid(blocked, (0.0, 0.0), 0.1)
    cm = occ.CostMap.build(grid, 0.3, 0.3)
    path = np.stack([np.linspace(1.0, 9.0, 81), np.full(81, 1.5)], axis=1)  # eastwards
    left = occ.offset_path(path, cm, 0.6, taper=1.0, window=0.2)
    assert left.shape == path.shape and np.allclose(left[:, 0], path[:, 0])
    at = {x: int(round((x - 1.0) / 0.1)) for x in (1.0, 1.5, 3.0, 5.0, 7.0, 9.0)}
    assert left[at[1.0], 1] == pytest.approx(1.5) and left[at[9.0], 1] == pytest.approx(1.5)
    assert left[at[1.5], 1] == pytest.approx(1.5 + 0.3, abs=0.02)  # half way up the ramp
    assert left[at[3.0], 1] == pytest.approx(2.1) and left[at[7.0], 1] == pytest.approx(2.1)
    # beside the pillar (free up to y 1.7) the shift shrinks to the largest that stays free
    assert 1.5 <= left[at[5.0], 1] <= 1.7 + 1e-9
    assert cm.allows(left).all()
    right = occ.offset_path(path, cm, -0.6, taper=1.0, window=0.2)
    assert right[at[5.0], 1] == pytest.approx(0.9)  # the south side is open
    assert np.array_equal(occ.offset_path(path, cm, 0.0), path)


@pytest.mark.parametrize("family", SCENES)
def test_every_scene_is_seeded_compiles_and_has_a_sensible_grid(family):
    a, b, c = make_scene(family, 5), make_scene(family, 5), make_scene(family, 6)
    xml = []
    for scene in (a, b, c):
        mjcf = Mjcf(family)
        scene.build(mjcf)
        xml.append(mjcf.to_xml())
    assert xml[0] == xml[1]
    assert (xml[0] != xml[2]) == (family != "calibration")  # the calibration room is fixed
    model = Mjcf(family)
    a.build(model)
    assert model.compile().ngeom == len(a.prims) + 1  # the floor
    robot = ROBOTS["car" if family == "road" else "jackal"]
    grid = a.occupancy(robot.z_band)
    free = (~grid.blocked).mean()
    assert 0.05 < free < 0.97, free
    assert (family in EVALUATION_SCENES) == a.evaluation
    if family in TRAINING_SCENES:
        assert a.route is None  # drawn per episode


@pytest.mark.parametrize("family", [*EVALUATION_SCENES, "calibration"])
def test_fixed_routes_start_and_end_in_free_space_for_every_robot(family):
    for seed in range(4):
        scene = make_scene(family, seed)
        for robot in ROBOTS.values():
            if robot.kind == "ackermann":
                continue
            cm = occ.CostMap.build(scene.occupancy(robot.z_band),
                                   robot.radius + CLEARANCE_MARGIN, robot.radius + 0.5)
            i, j = cm.grid.cell(scene.route[[0, -1]])
            assert cm.free[i, j].all(), (family, seed, robot.name)


def _turns(route: np.ndarray) -> int:
    heading = np.arctan2(*np.diff(route, axis=0).T[::-1])
    return int((np.abs(np.diff(np.unwrap(heading))) > 0.5).sum())


def test_hallway_has_two_corners_and_the_kitchen_is_open():
    for seed in range(6):
        assert _turns(make_scene("eval_hallway", seed).route) == 2
        kitchen = make_scene("eval_kitchen", seed)
        grid = kitchen.occupancy(ROBOTS["locobot"].z_band)
        inside = kitchen.allowed(grid.cell_centres())
        assert (~grid.blocked[inside]).mean() > 0.75  # mostly open floor
    hallway = make_scene("eval_hallway", 0)
    inside = hallway.allowed(hallway.occupancy((0.0, 0.4)).cell_centres())
    assert inside.mean() < 0.6  # a corridor, not a room


def test_road_drives_follow_the_right_lane_with_turns():
    scene = make_scene("road", 3)
    lanes = scene.lanes
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(6):
        path, turns = lanes.drive(rng, 150.0)
        seen |= set(turns)
        length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        assert 148.0 < length <= 151.0
        assert scene.allowed(path).all()  # on the streets
        # right-hand traffic: the road centre line is on the driver's left
        d = np.gradient(path, axis=0)
        left = np.stack([-d[:, 1], d[:, 0]], 1) / np.linalg.norm(d, axis=1, keepdims=True)
        probe = path + 1.75 * left
        near_centre = np.minimum(np.min(np.abs(probe[:, :1] - lanes.xs), axis=1),
                                 np.min(np.abs(probe[:, 1:] - lanes.ys), axis=1))
        assert np.median(near_centre) < 0.05
    assert {"left", "right"} <= seen
