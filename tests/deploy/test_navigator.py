import json

import numpy as np
import pytest

from tests.deploy.conftest import node_image
from xembody.config import ConfigError
from xembody.data.alignment import unified_to_navigation
from xembody.data.episode import DataError
from xembody.data.formats.topomap import TopologicalMap
from xembody.deploy.controller import WaypointController, waypoint_dt
from xembody.deploy.navigator import NavigatorConfig, TopologicalNavigator, run_navigation
from xembody.deploy.robot import BaseLimits, CameraInfo, RobotInfo, VelocityCommand


def make_map(n: int, rate_hz: float = 1.0) -> TopologicalMap:
    """One node per second, so the navigator follows every node at its 1 s default."""
    return TopologicalMap(images=[node_image(i) for i in range(n)], camera="image", rate_hz=rate_hz)


def route_distance(state: dict, steps_per_node: float = 2.0, behind: float = 10.0):
    """Scripted distance head: steps from the robot at ``state['pos']`` (in nodes) to each goal
    node; nodes behind the robot look far (the model never saw goals in the past)."""
    def fn(obs, goal):
        nodes = goal[:, 0, 0, 0].astype(float)
        ahead = nodes - state["pos"]
        d = np.where(ahead >= 0, ahead * steps_per_node, behind - ahead * steps_per_node)
        return d + state.get("noise", lambda n: 0.0)(len(nodes))
    return fn


def distance_calls(policy):
    return [c for c in policy.calls if c["num_samples"] == 0]


def test_localizes_within_radius_in_one_batched_call(scripted):
    state = {"pos": 9.0}  # the robot is far ahead of where the navigator thinks it is
    policy = scripted(distance_fn=route_distance(state))
    nav = TopologicalNavigator(policy, make_map(12), NavigatorConfig(dataset="nav"))
    image = np.full((8, 8, 3), 200, np.uint8)
    nodes = [nav.step(image).node for _ in range(6)]
    assert nodes == [0, 4, 4, 8, 8, 9]  # radius 4 bounds each jump; patience 2 delays it
    calls = distance_calls(policy)
    assert len(calls) == 6
    windows = [list(c["goal"][:, 0, 0, 0]) for c in calls]
    assert windows[0] == [0, 1, 2, 3, 4]
    assert windows[2] == list(range(0, 9))
    assert windows[4] == list(range(4, 12))  # clipped at the final node 11
    for call in calls:  # the history is repeated once per candidate node
        assert call["obs"].shape == (len(call["goal"]), 2, 8, 8, 3)
        assert (call["obs"] == call["obs"][:1]).all()


def test_node_spacing_follows_one_node_per_spacing_and_the_final_one(scripted):
    state = {"pos": 9.0}
    policy = scripted(distance_fn=route_distance(state, steps_per_node=1.0))
    nav = TopologicalNavigator(policy, make_map(14, rate_hz=4.0),  # 0.75 s at 4 Hz: every 3rd
                               NavigatorConfig(dataset="nav", node_spacing_s=0.75, radius=2))
    image = np.zeros((8, 8, 3), np.uint8)
    first = nav.step(image)
    np.testing.assert_array_equal(first.candidates, [0, 3, 6])  # map indices, 2 followed nodes out
    assert list(distance_calls(policy)[0]["goal"][:, 0, 0, 0]) == [0, 3, 6]
    steps = [nav.step(image) for _ in range(3)]
    assert [s.node for s in steps] == [6, 6, 9]  # radius counts followed nodes: 0 -> 6 -> 9
    assert steps[-1].subgoal == 12  # d(node 9) = 0 < 3: the next FOLLOWED node
    assert policy.calls[-1]["goal"][0, 0, 0, 0] == 12  # waypoints are sampled towards node 12
    np.testing.assert_array_equal(nav.step(image).candidates, [3, 6, 9, 12, 13])  # 13: the final
    nav.reset(start_node=7)
    assert (nav.node, nav.subgoal) == (6, 6)  # the last followed node at or before 7
    every = TopologicalNavigator(policy, make_map(14, rate_hz=4.0),
                                 NavigatorConfig(dataset="nav", node_spacing_s=0))
    np.testing.assert_array_equal(every.step(image).candidates, [0, 1, 2, 3, 4])
    with pytest.raises(ConfigError, match="node_spacing_s"):
        NavigatorConfig(dataset="nav", node_spacing_s=-1)


def test_subgoal_advances_under_threshold_and_never_falls_back(scripted):
    state = {"pos": 3.0}
    policy = scripted(distance_fn=route_distance(state))
    nav = TopologicalNavigator(policy, make_map(8), NavigatorConfig(dataset="nav"))
    nav.reset(start_node=3)
    image = np.zeros((8, 8, 3), np.uint8)
    step = nav.step(image)
    assert (step.node, step.subgoal) == (3, 4)  # d(node 3) = 0 < 3: aim at the next node
    assert policy.calls[-1]["num_samples"] == 8
    assert policy.calls[-1]["goal"][0, 0, 0, 0] == 4  # waypoints are sampled towards node 4
    state["pos"] = 3.6  # just passed node 3: its distance jumps to 11.2 (behind)
    step = nav.step(image)
    assert (step.node, step.subgoal) == (3, 4)  # NoMaD would aim back at node 3 here
    step = nav.step(image)
    assert (step.node, step.subgoal) == (4, 5)  # node 4 won twice by >= 1 step


def test_far_node_keeps_the_subgoal_on_the_node(scripted):
    policy = scripted(distance_fn=lambda obs, goal: np.full(len(goal), 5.0) - (goal[:, 0, 0, 0] == 0))
    nav = TopologicalNavigator(policy, make_map(6), NavigatorConfig(dataset="nav"))
    step = nav.step(np.zeros((8, 8, 3), np.uint8))
    assert (step.node, step.subgoal) == (0, 0)  # d = 4 >= 3: keep aiming at node 0
    np.testing.assert_allclose(step.distances, [4, 5, 5, 5, 5])
    assert step.final_distance is None  # node 5 is outside the radius


def test_subgoal_lead_aims_that_many_followed_nodes_beyond_nomads_subgoal(scripted):
    state = {"pos": 2.0}
    policy = scripted(distance_fn=route_distance(state))
    config = NavigatorConfig(dataset="nav", subgoal_lead=1)
    nav = TopologicalNavigator(policy, make_map(8), config)
    nav.reset(start_node=2)
    image = np.zeros((8, 8, 3), np.uint8)
    step = nav.step(image)
    assert (step.node, step.subgoal) == (2, 4)  # d(node 2) = 0 < 3: NoMaD's 3, one on
    assert policy.calls[-1]["goal"][0, 0, 0, 0] == 4  # waypoints are sampled towards node 4
    state["pos"] = 1.0  # node 2 now reads 2 steps ahead: still close, the subgoal holds
    assert nav.step(image).subgoal == 4
    far = TopologicalNavigator(policy, make_map(6), config)
    policy.distance_fn = lambda obs, goal: np.full(len(goal), 5.0) - (goal[:, 0, 0, 0] == 0)
    assert far.step(image).subgoal == 1  # d(node 0) = 4 >= 3: NoMaD's node 0, one on
    state["pos"] = 7.0
    policy.distance_fn = route_distance(state)
    end = TopologicalNavigator(policy, make_map(8), NavigatorConfig(dataset="nav", subgoal_lead=3))
    end.reset(start_node=7)
    assert end.step(image).subgoal == 7  # never past the final node
    with pytest.raises(ConfigError, match="subgoal_lead"):
        NavigatorConfig(dataset="nav", subgoal_lead=-1)


def test_goal_reached_needs_consecutive_steps_and_latches(scripted):
    current = {}
    policy = scripted(
        distance_fn=lambda obs, goal: np.where(goal[:, 0, 0, 0] == 4, current["d"], 8.0))
    nav = TopologicalNavigator(policy, make_map(5), NavigatorConfig(dataset="nav"))
    nav.reset(start_node=3)
    controller = WaypointController(BaseLimits(1.0, 1.0), dt=0.75)
    image = np.zeros((8, 8, 3), np.uint8)
    reached = []
    for d in [5.0, 2.0, 5.0, 2.0, 2.0, 2.0, 9.0]:  # one noisy 2.0, then three in a row
        current["d"] = d
        step = nav.step(image)
        reached.append(step.reached)
        assert step.final_distance == d
    assert reached == [False, False, False, False, False, True, True]  # 3 in a row, then latched
    assert step.waypoints is None and not step.waypoint.any()
    assert controller.command(step.waypoint, goal_reached=step.reached) == VelocityCommand()
    assert len(policy.calls) == 7 + 5  # no waypoints sampled once reached
    nav.reset()
    assert not nav.reached


def test_no_flicker_while_standing_still_with_noisy_distances(scripted):
    rng = np.random.default_rng(0)
    # standing halfway between nodes 3 and 4: both truly 1 step away, noise up to +-0.4
    state = {"pos": 3.5, "noise": lambda n: rng.uniform(-0.4, 0.4, n)}

    def symmetric(obs, goal):
        nodes = goal[:, 0, 0, 0].astype(float)
        return np.abs(nodes - state["pos"]) * 2.0 + state["noise"](len(nodes))

    def run(config):
        policy = scripted(distance_fn=symmetric)
        nav = TopologicalNavigator(policy, make_map(10), config)
        nav.reset(start_node=3)
        steps = [nav.step(np.zeros((8, 8, 3), np.uint8)) for _ in range(200)]
        return steps

    steps = run(NavigatorConfig(dataset="nav"))
    assert {s.node for s in steps} == {3}
    assert {s.subgoal for s in steps} == {4}
    raw_argmin = [int(s.candidates[np.argmin(s.distances)]) for s in steps]
    flips = sum(a != b for a, b in zip(raw_argmin, raw_argmin[1:]))
    assert flips > 50  # what NoMaD's arg-min would have done
    nomad = run(NavigatorConfig(dataset="nav", switch_margin=0.0, switch_patience=1))
    changes = sum(a.node != b.node for a, b in zip(nomad, nomad[1:]))
    assert changes > 50


def test_waypoint_choice_units_and_seeds(scripted):
    raw = np.zeros((8, 7))
    raw[:, 2] = -np.arange(1, 9) / 8  # forward, in units of the dataset's waypoint spacing
    raw[:, 1] = 0.25  # left
    policy = scripted(chunk_fn=lambda i, obs, goal: np.repeat(raw[None], len(obs), 0),
                      distance_fn=lambda obs, goal: np.full(len(goal), 10.0), spacing=0.5)
    nav = TopologicalNavigator(policy, make_map(3), NavigatorConfig(dataset="nav", seed=100))
    step = nav.step(np.zeros((8, 8, 3), np.uint8))
    expected = np.cumsum(unified_to_navigation(raw, 0.5), axis=0)
    np.testing.assert_allclose(step.waypoints[0], expected, rtol=1e-6)
    np.testing.assert_allclose(step.waypoint, expected[2], rtol=1e-6)  # NoMaD's waypoint index
    assert step.waypoints.shape == (8, 8, 2)
    assert [c["seed"] for c in policy.calls] == [None, 101]  # localizing draws no samples
    # a robot with another spacing: the same unit-step actions, scaled by its own metres/step
    nav = TopologicalNavigator(policy, make_map(3),
                               NavigatorConfig(dataset="nav", waypoint_spacing=0.1))
    step = nav.step(np.zeros((8, 8, 3), np.uint8))
    np.testing.assert_allclose(step.waypoint, np.cumsum(unified_to_navigation(raw, 0.1), 0)[2],
                               rtol=1e-6)
    nav = TopologicalNavigator(policy, make_map(3), NavigatorConfig(dataset="arm"))
    with pytest.raises(ConfigError, match="not a navigation dataset"):
        nav.step(np.zeros((8, 8, 3), np.uint8))


def test_lost_navigator_searches_every_node_ahead_in_one_call(scripted):
    state = {"pos": 14.0}  # the robot drove on; the navigator still thinks it is at node 0

    def far_trained(obs, goal):  # a head trained with far goals: beyond 4 nodes it reads 20
        ahead = goal[:, 0, 0, 0].astype(float) - state["pos"]
        return np.where(np.abs(ahead) <= 4, np.abs(ahead) * 2.0, 20.0)

    image = np.zeros((8, 8, 3), np.uint8)
    nomad = TopologicalNavigator(scripted(distance_fn=far_trained), make_map(20),
                                 NavigatorConfig(dataset="nav"))
    assert [nomad.step(image).node for _ in range(6)] == [0] * 6  # never catches up

    policy = scripted(distance_fn=far_trained)
    nav = TopologicalNavigator(policy, make_map(20),
                               NavigatorConfig(dataset="nav", lost_distance=15))
    first, second = nav.step(image), nav.step(image)
    assert not first.searched and first.node == 0  # one far step is not yet lost
    assert second.searched and second.node == 14  # the second is: search, jump to the nearest
    np.testing.assert_array_equal(second.candidates, np.arange(0, 20))  # node 0 .. the goal
    assert second.final_distance == 20.0  # the goal (node 19, 5 ahead) was a candidate
    calls = distance_calls(policy)
    assert [len(c["goal"]) for c in calls] == [5, 5, 20]  # the search is ONE batched call
    assert second.subgoal == 15  # d(node 14) = 0 < 3: aim at the next node
    assert policy.calls[-1]["goal"][0, 0, 0, 0] == 15  # waypoints sampled towards it
    third = nav.step(image)
    assert not third.searched and (third.node, third.subgoal) == (14, 15)
    np.testing.assert_array_equal(third.candidates, np.arange(10, 19))  # the window again

    state["pos"] = 40.0  # off the end of the map: everything reads far, the search finds nothing
    steps = [nav.step(image) for _ in range(4)]
    assert [s.searched for s in steps] == [False, True, False, True]  # retried every 2 steps
    assert [s.node for s in steps] == [14] * 4
    bounded = TopologicalNavigator(scripted(distance_fn=far_trained), make_map(20),
                                   NavigatorConfig(dataset="nav", lost_distance=15, search_ahead=10))
    state["pos"] = 14.0
    second = [bounded.step(image) for _ in range(2)][-1]
    np.testing.assert_array_equal(second.candidates, np.arange(0, 11))  # 10 nodes past node 0
    assert second.node == 10  # the nearest it searched: 4 nodes short, 8 steps < 15
    with pytest.raises(ConfigError, match="search_ahead"):
        NavigatorConfig(dataset="nav", search_ahead=0)
    with pytest.raises(ConfigError, match="lost_distance"):
        NavigatorConfig(dataset="nav", lost_distance=0)
    with pytest.raises(ConfigError, match="lost_patience"):
        NavigatorConfig(dataset="nav", lost_distance=15, lost_patience=0)


def test_config_validation():
    with pytest.raises(ConfigError, match="radius"):
        NavigatorConfig(dataset="nav", radius=0)
    with pytest.raises(ConfigError, match="switch_patience"):
        NavigatorConfig(dataset="nav", switch_patience=0)


class LineRobot:
    """A base on a straight corridor; map nodes every 0.25 m; its camera shows nothing useful
    (the scripted distance head reads its position)."""

    def __init__(self):
        cam = CameraInfo("image", "forward", 8, 8)
        self.info = RobotInfo("line", {"image": cam}, control_rate_hz=4.0,
                              base=BaseLimits(max_linear=0.5, max_angular=1.0))
        self.x = 0.0
        self.commands = []

    def reset(self):
        self.x = 0.0

    def observe(self):
        return {"image": np.full((8, 8, 3), 7, np.uint8)}

    def apply(self, command):
        self.commands.append(command)
        self.x += command.linear / self.info.control_rate_hz


def test_run_navigation_reaches_the_goal_and_stops(scripted):
    robot = LineRobot()
    state = {}

    def distance(obs, goal):
        state["pos"] = robot.x / 0.25
        return route_distance(state)(obs, goal)

    forward = np.zeros((8, 7))
    forward[:, 2] = -1.0  # one spacing (0.5 m) forward per step
    policy = scripted(distance_fn=distance, spacing=0.5,
                      chunk_fn=lambda i, obs, goal: np.repeat(forward[None], len(obs), 0))
    nav = TopologicalNavigator(policy, make_map(8), NavigatorConfig(dataset="nav"))
    controller = WaypointController(robot.info.base, dt=waypoint_dt(2, 4.0))
    steps = run_navigation(robot, nav, controller, max_steps=60)
    assert steps[-1].reached and len(steps) < 60
    assert robot.commands[-1] == VelocityCommand()
    assert all(c.linear == pytest.approx(0.5) for c in robot.commands[:-1])  # 2 m/s clipped
    nodes = [s.node for s in steps]
    assert nodes == sorted(nodes) and nodes[-1] >= 6
    assert 1.5 <= robot.x <= 2.0


def smooth_image(seed: int) -> np.ndarray:
    y, x = np.mgrid[0:24, 0:32]
    return np.stack([x * 8, y * 10, np.full_like(x, 40 * seed)], -1).astype(np.uint8)


def test_map_round_trip_and_atomic_replace(tmp_path):
    poses = np.array([[0.0, 0.0, 0.0], [0.5, 0.1, 0.2], [1.0, 0.3, 0.4]])
    topo = TopologicalMap(camera="image", robot="locobot", rate_hz=4.0)
    for i in range(3):
        topo.add(smooth_image(i), pose=poses[i])
    path = topo.save(tmp_path / "route")
    assert sorted(p.name for p in path.iterdir()) == ["000000.jpg", "000001.jpg", "000002.jpg",
                                                      "map.json"]
    meta = json.loads((path / "map.json").read_text())
    assert meta["format"] == "xembody-topomap" and meta["nodes"][1]["pose"] == [0.5, 0.1, 0.2]
    back = TopologicalMap.load(path)
    assert len(back) == 3 and back.camera == "image" and back.robot == "locobot"
    np.testing.assert_array_equal(back.poses, poses)
    for a, b in zip(topo.images, back.images):
        assert a.shape == b.shape and np.abs(a.astype(int) - b).mean() < 2  # JPEG q95
    shorter = TopologicalMap(images=[smooth_image(5)], rate_hz=2.0)
    shorter.save(path)
    again = TopologicalMap.load(path)
    assert len(again) == 1 and again.poses is None and again.rate_hz == 2.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["route"]  # no temp folders left
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "keep.txt").write_text("x")
    with pytest.raises(DataError, match="not a topological map"):
        shorter.save(tmp_path / "data")


def test_map_errors_name_file_node_and_key(tmp_path):
    path = TopologicalMap(images=[smooth_image(0), smooth_image(1)],
                          poses=np.zeros((2, 3))).save(tmp_path / "m")
    meta = json.loads((path / "map.json").read_text())
    meta["nodes"][1]["pose"] = [1, 2]
    (path / "map.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match=r"map.json: node 1: 'pose'"):
        TopologicalMap.load(path)
    meta["nodes"][1] = {"image": "000009.jpg"}
    (path / "map.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match=r"node 1: 'image': cannot read .*000009.jpg"):
        TopologicalMap.load(path)
    meta["version"] = 99
    (path / "map.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="version"):
        TopologicalMap.load(path)
    (path / "000001.jpg").write_bytes(b"not a jpeg")
    meta = {"format": "xembody-topomap", "version": 1,
            "nodes": [{"image": "000000.jpg"}, {"image": "000001.jpg"}]}
    (path / "map.json").write_text(json.dumps(meta))
    with pytest.raises(DataError, match="000001.jpg"):
        TopologicalMap.load(path)
    with pytest.raises(DataError, match="unreadable"):
        TopologicalMap.load(tmp_path / "missing")
    with pytest.raises(ValueError, match="pose for every node"):
        TopologicalMap(images=[smooth_image(0)]).add(smooth_image(1), pose=[0, 0, 0])


def test_real_checkpoint_through_navigator_and_runner(tiny_checkpoint):
    from xembody.deploy.manipulation import ManipulationConfig, ManipulationRunner
    from xembody.deploy.policy import Policy

    policy = Policy.from_pretrained(tiny_checkpoint)
    rng = np.random.default_rng(1)
    images = [rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for _ in range(4)]
    nav = TopologicalNavigator(policy, TopologicalMap(images=images, rate_hz=1.0),
                               NavigatorConfig(dataset="go_stanford", seed=0))
    frame = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    step = nav.step(frame)
    assert step.waypoints.shape == (8, 8, 2) and np.isfinite(step.waypoints).all()
    np.testing.assert_array_equal(step.candidates, [0, 1, 2, 3])
    # the same numbers as predicting on the raw images directly: one transform, applied once
    direct = policy.predict(np.stack([np.stack([frame, frame])] * 4), np.stack(images),
                            dataset="go_stanford", seed=1)
    np.testing.assert_allclose(step.distances, direct.distance, rtol=1e-5)
    runner = ManipulationRunner(policy, ManipulationConfig(dataset="bridge"), goal=images[0])
    action = runner.step(frame)
    assert action.shape == (7,) and np.isfinite(action).all() and -1 <= action[6] <= 1


def test_warns_when_the_distance_head_never_saw_short_goals(tiny_checkpoint, caplog):
    from xembody.deploy.policy import Policy

    policy = Policy.from_pretrained(tiny_checkpoint)
    assert policy.trained_goal_range(navigation=True) is None  # this checkpoint does not say
    cases = [({"goal_min": 20, "goal_max": 40}, True),  # the paper's range for every dataset
             ({"goal_min": 20, "goal_max": 40, "navigation_goal_range": [1, 20]}, False)]
    for sampling, warns in cases:
        policy.sampling = sampling
        caplog.clear()
        with caplog.at_level("WARNING", logger="xembody.deploy.navigator"):
            TopologicalNavigator(policy, make_map(3), NavigatorConfig(dataset="nav"))
        assert ("trained on goals 20-40 steps ahead" in caplog.text) is warns
    assert policy.trained_goal_range(navigation=True) == (1, 20)
    assert policy.trained_goal_range(navigation=False) == (20, 40)


def test_a_camera_image_of_another_size_than_the_map_is_refused(scripted):
    policy = scripted(distance_fn=route_distance({"pos": 0.0}))
    nav = TopologicalNavigator(policy, make_map(6), NavigatorConfig(dataset="nav"))
    with pytest.raises(ValueError, match=r"camera gives \[16, 16, 3\], the map's node images "
                                         r"are \[8, 8, 3\] \(camera 'image'\)"):
        nav.step(np.zeros((16, 16, 3), np.uint8))
    assert policy.calls == []  # refused before any prediction
    assert nav.step(np.zeros((8, 8, 3), np.uint8)).node == 0


def test_waypoints_follow_the_first_sample_or_the_samples_mean(scripted):
    class Scattered(scripted):
        """Sample s of every chunk is the scripted one shifted s * 0.1 m to the left."""

        def predict(self, *args, **kwargs):
            out = super().predict(*args, **kwargs)
            if out.waypoints is not None:
                shift = 0.1 * np.arange(out.waypoints.shape[1])
                out.waypoints[..., 1] += shift[None, :, None]
            return out

    raw = np.zeros((8, 7))
    raw[:, 2] = -1.0  # one waypoint spacing forward per step
    policy = Scattered(chunk_fn=lambda i, obs, goal: np.repeat(raw[None], len(obs), 0),
                       distance_fn=lambda obs, goal: np.full(len(goal), 10.0), spacing=0.5)
    first = TopologicalNavigator(policy, make_map(3), NavigatorConfig(dataset="nav"))
    mean = TopologicalNavigator(policy, make_map(3), NavigatorConfig(dataset="nav",
                                                                     waypoints="mean"))
    image = np.zeros((8, 8, 3), np.uint8)
    np.testing.assert_allclose(first.step(image).waypoint, [1.5, 0.0], atol=1e-6)
    step = mean.step(image)
    np.testing.assert_allclose(step.waypoint, [1.5, 0.35], atol=1e-6)  # mean of 0, 0.1 .. 0.7
    assert step.waypoints.shape == (8, 8, 2)  # every sample is still reported
    with pytest.raises(ConfigError, match=r"waypoints: expected one of \['first', 'mean'\]"):
        NavigatorConfig(dataset="nav", waypoints="median")


def test_view_shifts_find_a_turned_view_of_a_node_and_aim_at_the_unshifted_image(scripted):
    from xembody.data.augment import shift_frames

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (8, 8, 3), dtype=np.uint8) for _ in range(6)]
    topomap = TopologicalMap(images=images, camera="image", rate_hz=1.0)
    view = shift_frames(images[3][None], 0, 2)[0]  # node 3's place, the camera turned a little

    def exact_match(obs, goal):  # a head that knows a place only from its exact view
        return np.where((goal == obs[:, -1]).all(axis=(1, 2, 3)), 0.0, 10.0)

    plain = TopologicalNavigator(scripted(distance_fn=exact_match), topomap,
                                 NavigatorConfig(dataset="nav"))
    assert [plain.step(view).node for _ in range(3)] == [0, 0, 0]
    policy = scripted(distance_fn=exact_match)
    nav = TopologicalNavigator(policy, topomap,
                               NavigatorConfig(dataset="nav", view_shift_max=2, view_shift_step=2))
    assert nav.view_shifts == [-2, 0, 2]
    steps = [nav.step(view) for _ in range(3)]
    assert [s.node for s in steps] == [0, 3, 3]  # patience 2, then node 3 reads 0
    assert steps[-1].distances[3] == 0.0 and steps[-1].distances[0] == 10.0
    calls = distance_calls(policy)
    assert len(calls) == 3 and len(calls[0]["goal"]) == 3 * 5  # 3 shifts x 5 candidates, one call
    waypoint_goal = policy.calls[-1]["goal"][0]
    assert policy.calls[-1]["num_samples"] > 0
    assert any(np.array_equal(waypoint_goal, image) for image in images)  # never shifted
    with pytest.raises(ConfigError, match="view_shift_max"):
        NavigatorConfig(dataset="nav", view_shift_max=-1)
