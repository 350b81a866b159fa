"""NavigationEnv: determinism, action conventions, collisions, layouts, the lens and the bob."""

from __future__ import annotations

import numpy as np
import pytest

from xembody.sim.navigation.env import NavigationEnv
from xembody.sim.navigation.lens import LensRemap
from xembody.sim.navigation.robots import ROBOTS, Lens


def _run(env, seed, steps):
    obs, info = env.reset(seed=seed)
    expert = env.make_expert()
    trace = [(obs["image"], info["pose"])]
    for _ in range(steps):
        obs, _, _, _, info = env.step(expert.act())
        trace.append((obs["image"], info["pose"]))
    return trace


@pytest.mark.parametrize("embodiment,scene", [("go1", "indoor"), ("car", "road")])
def test_same_seed_same_episode_bit_for_bit(embodiment, scene):
    a = NavigationEnv(embodiment, scene, image_size=(48, 48))
    b = NavigationEnv(embodiment, scene, image_size=(48, 48))
    _run(b, 11, 3)  # an earlier episode (another layout) must not leak into the next one
    first, second = _run(a, 4, 6), _run(b, 4, 6)
    for (img1, pose1), (img2, pose2) in zip(first, second):
        assert np.array_equal(img1, img2) and np.array_equal(pose1, pose2)
    assert not np.array_equal(first[-1][1], first[0][1])  # it moved
    other = _run(a, 5, 0)[0][0]
    assert not np.array_equal(other, first[0][0])  # another seed, another layout
    assert a.observation_space.contains({"image": first[0][0]})


def test_fixed_layout_varies_only_route_lights_and_start():
    env = NavigationEnv("locobot", "eval_hallway", image_size=(32, 32), layout_seed=2,
                        start_noise=(0.1, 0.1))
    _, i1 = env.reset(seed=0)
    xml, route = env.xml, env.scene.route.copy()
    _, i2 = env.reset(seed=1)
    assert env.xml == xml and np.array_equal(env.scene.route, route)
    assert i1["layout_seed"] == i2["layout_seed"] == 2
    assert 0.01 < np.linalg.norm(i1["pose"][:2] - i2["pose"][:2]) < 0.6
    assert np.allclose(i1["goal"], route[-1]) and np.allclose(i2["goal"], route[-1])
    still = NavigationEnv("locobot", "eval_hallway", image_size=(32, 32), layout_seed=2)
    _, i3 = still.reset(seed=7)
    assert np.allclose(i3["pose"][:2], route[0])  # no start noise: the route's start


def test_redraws_change_the_look_mid_episode_and_nothing_else():
    kw = dict(image_size=(32, 32), layout_seed=3)
    plain = NavigationEnv("locobot", "indoor", **kw)
    redraw = NavigationEnv("locobot", "indoor", redraw_rate=2.0, **kw)
    a = _run(plain, 5, 40)
    redraw.reset(seed=5)
    looks = [redraw.model.light_diffuse.copy()]
    expert, b = redraw.make_expert(), []
    for _ in range(40):
        obs, _, _, _, info = redraw.step(expert.act())
        b.append((obs["image"], info["pose"]))
        looks.append(redraw.model.light_diffuse.copy())
    changes = sum(not np.array_equal(x, y) for x, y in zip(looks, looks[1:]))
    assert 6 <= changes <= 30  # p = 1 - exp(-2 / 4 Hz) = 0.39 per step: about 16 in 40
    for (_, pose_a), (_, pose_b) in zip(a[1:], b):  # its own stream: the same drive
        np.testing.assert_array_equal(pose_a, pose_b)
    differs = [np.abs(ia.astype(int) - ib).mean() > 1.0 for (ia, _), (ib, _) in zip(a[1:], b)]
    assert sum(differs) >= 20  # the view changes with the look
    # snapshot/restore brings the look back with the state
    snap = redraw.snapshot()
    kept = redraw.model.light_diffuse.copy(), redraw.model.cam_quat.copy()
    for _ in range(12):
        redraw.step(expert.act())
    redraw.restore(snap)
    np.testing.assert_array_equal(redraw.model.light_diffuse, kept[0])
    np.testing.assert_array_equal(redraw.model.cam_quat, kept[1])
    with pytest.raises(ValueError, match="redraw_rate: needs randomize"):
        NavigationEnv("locobot", "indoor", redraw_rate=1.0, randomize=False, **kw)
    with pytest.raises(ValueError, match="redraw_rate: must be >= 0"):
        NavigationEnv("locobot", "indoor", redraw_rate=-1.0, **kw)


def _drive(env, action, steps, start=(0.0, 0.0, 0.0)):
    env.reset(seed=0, options={"start": start, "goal": (0.0, 0.0)})
    for _ in range(steps):
        _, _, _, _, info = env.step(action)
    return info


@pytest.mark.parametrize("name", ["locobot", "jackal", "go1", "tello", "car"])
def test_raw_actions_move_the_robot_the_documented_way(name):
    robot = ROBOTS[name]
    env = NavigationEnv(name, "calibration", render=False, terminate_on_success=False)
    speed = min(robot.speed, 0.5)
    info = _drive(env, robot.raw_action(speed, 0.0), 8, start=(0.0, -2.0, np.pi / 2))
    x, y, yaw = info["pose"]
    assert y + 2.0 == pytest.approx(speed * 2.0, rel=0.2)  # 2 s forward along the heading (+y)
    assert abs(x) < 0.02 and yaw == pytest.approx(np.pi / 2, abs=0.02)
    assert env.velocity()[0] == pytest.approx(speed, rel=0.05)
    rate = 0.4 if robot.kind != "ackermann" else 0.9 * speed * np.tan(robot.max_steer) / 2.7
    turn = _drive(env, robot.raw_action(speed, rate), 8, start=(-1.0, -2.0, 0.0))
    assert turn["pose"][2] > 0.6 * 2 * rate  # counter-clockwise for a positive yaw rate
    assert turn["pose"][1] > -2.0 + 0.01  # an arc to the left
    if robot.max_lateral > 0:
        side = _drive(env, robot.raw_action(0.0, 0.0, 0.3), 8)
        assert side["pose"][1] == pytest.approx(0.6, rel=0.2) and abs(side["pose"][0]) < 0.02
    low, high = robot.action_limits()
    assert np.allclose(robot.body_velocity(high * 10), robot.body_velocity(high))  # clipped
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.full(robot.action_size, np.nan))
    with pytest.raises(ValueError, match="expected a raw action"):
        env.step(np.zeros(robot.action_size + 1))


def test_car_steering_follows_the_bicycle_model():
    car = ROBOTS["car"]
    env = NavigationEnv("car", "calibration", render=False, terminate_on_success=False)
    speed, steer = 1.0, 0.2
    info = _drive(env, np.array([speed, steer]), 8, start=(-2.0, -2.0, 0.0))
    rate = env.velocity()[2]
    assert rate == pytest.approx(speed * np.tan(steer) / car.wheelbase, rel=0.05)
    assert abs(env.velocity()[1]) < 0.02 * speed  # next to no side slip (servo lag only)
    assert info["collisions"] == 0 and info["pose"][2] > 0.1
    assert np.allclose(car.raw_action(speed, rate), [speed, steer], atol=0.01)
    assert car.raw_action(0.0, 0.5)[1] == 0.0  # a standing car cannot turn


def test_driving_into_a_wall_stops_the_robot_and_counts_one_collision():
    env = NavigationEnv("jackal", "calibration", render=False, terminate_on_success=False)
    env.reset(seed=0, options={"start": (3.0, 0.0, 0.0), "goal": (-3.0, 0.0)})
    hits = []
    for _ in range(20):  # 1 m/s for 5 s towards the wall 2 m ahead
        _, _, _, _, info = env.step(np.array([1.0, 0.0]))
        hits.append(info["collision"])
    x = info["pose"][0]
    wall = 5.0 - 0.06  # the wall's inner face
    assert wall - 0.3 < x < wall - 0.2  # stopped by it: the collision box's half length is 0.26
    assert hits[:4] == [False] * 4 and all(hits[-5:])  # touching while it pushes
    assert info["collisions"] == 1  # one event, however long it pushes


def test_the_drone_holds_its_height():
    env = NavigationEnv("tello", "eval_kitchen", render=False, terminate_on_success=False)
    env.reset(seed=0)
    expert = env.make_expert()
    for _ in range(10):
        env.step(expert.act())
    z = env.data.xpos[env.model.body("base").id][2]
    assert z == pytest.approx(ROBOTS["tello"].base_z, abs=1e-9)


def _floor_wall_rows(image: np.ndarray) -> np.ndarray:
    """Per column, the row where the calibration room's floor starts (floor below, wall
    above): the floor is the colour of the bottom row."""
    img = image.astype(float)
    floor, wall = img[-1, img.shape[1] // 2], img[img.shape[0] // 4, img.shape[1] // 2]
    is_floor = np.linalg.norm(img - floor, axis=-1) < np.linalg.norm(img - wall, axis=-1)
    return img.shape[0] - is_floor.sum(axis=0)


def test_lens_remap_bends_straight_lines_outwards_and_keeps_the_centre():
    lens = Lens(fovy=70.0, k1=0.35, k2=0.05)
    remap = LensRemap(lens, (64, 64))
    assert remap.source_size == (96, 96) and remap.source_fovy > 70.0
    hs, ws = remap.source_size
    source = np.zeros((hs, ws, 3), np.uint8)
    source[72:, :] = 255  # a straight horizontal edge below the centre
    out = remap(source)
    rows = 64 - (out[..., 0] > 127).sum(axis=0)
    assert rows[28:36].mean() - np.r_[rows[:4], rows[-4:]].mean() > 2.0  # barrel: bows out
    centre = np.zeros((hs, ws, 3), np.uint8)
    centre[hs // 2 - 1:hs // 2 + 1, ws // 2 - 1:ws // 2 + 1] = 255
    assert np.unravel_index(remap(centre)[..., 0].argmax(), (64, 64)) in {(31, 31), (31, 32),
                                                                         (32, 31), (32, 32)}
    with pytest.raises(ValueError, match="render"):
        remap(np.zeros((64, 64, 3), np.uint8))


def test_tello_images_show_barrel_distortion_and_pinhole_robots_do_not():
    bends = {}
    for name in ("tello", "jackal"):  # facing the calibration room's wall 1.8 m ahead
        env = NavigationEnv(name, "calibration", image_size=(96, 96), randomize=False,
                            start=(3.2, 0.0, 0.0), terminate_on_success=False)
        rows = _floor_wall_rows(env.reset(seed=0)[0]["image"])
        bends[name] = rows[40:56].mean() - np.r_[rows[:6], rows[-6:]].mean()
    assert bends["tello"] > 3.0  # the floor line sags towards the centre at the borders
    assert abs(bends["jackal"]) < 0.5  # a pinhole camera keeps it straight


def _bob_spectrum(name: str) -> tuple[np.ndarray, np.ndarray]:
    env = NavigationEnv(name, "calibration", image_size=(96, 96), randomize=False,
                        start=(-3.0, 0.0, 0.0), terminate_on_success=False)
    env.reset(seed=0)
    rows = []
    for _ in range(40):  # walking at 0.6 m/s towards the wall, images at 4 Hz
        obs, *_ = env.step(env.robot.raw_action(0.6, 0.0))
        rows.append(_floor_wall_rows(obs["image"])[30:66].mean())
    series = np.asarray(rows[8:])  # the first 2 s: the gait and the speed settle
    t = np.arange(len(series))
    residual = series - np.polyval(np.polyfit(t, series, 2), t)  # minus the approach
    spectrum = np.abs(np.fft.rfft(residual)) * 2 / len(residual)
    return np.fft.rfftfreq(len(residual), d=1 / env.control_rate_hz), spectrum


def test_go1_gait_bob_oscillates_the_horizon_at_the_gait_frequency():
    freqs, go1 = _bob_spectrum("go1")
    # the trunk heaves and pitches at 3 Hz; sampled at 4 Hz that shows at |3 - 4| = 1 Hz
    alias = abs(ROBOTS["go1"].gait.frequency_hz - 4.0)
    peak = int(np.argmax(go1))
    assert freqs[peak] == pytest.approx(alias)
    assert go1[peak] > 2.0  # pixels of amplitude at 96 px
    assert go1[peak] > 3 * np.median(go1)
    _, jackal = _bob_spectrum("jackal")
    assert jackal[peak] < 0.5  # wheels: no bob
