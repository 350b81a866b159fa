"""Recording: GNM and BDD100K datasets read back by the project's readers give the simulator's
true poses; topological maps in the navigator's layout."""

from __future__ import annotations

import functools
import json
import pickle

import numpy as np
import pytest

from xembody.data.alignment import AlignedActions, waypoint_deltas
from xembody.data.episode import DataError
from xembody.data.formats.bdd100k import Bdd100kReader
from xembody.data.formats.gnm import GnmReader
from xembody.data.formats.topomap import TopologicalMap
from xembody.data.registry import get_spec
from xembody.eval.mobile import map_env
from xembody.sim.navigation.record import (
    NavRecordConfig,
    check_pair,
    read_map_sidecar,
    record_bdd100k_dataset,
    record_gnm_dataset,
    record_map,
    record_trajectory,
    to_lat_lon,
)

K = 8  # chunk length for the waypoint comparison


@functools.cache
def _env(embodiment: str, scene: str):
    return NavRecordConfig(embodiment, scene, (48, 48)).make_env()


@functools.cache
def _true(embodiment: str, scene: str, seed: int) -> dict:
    """The episode as the simulator ran it (a recording is a pure function of the seed)."""
    return record_trajectory(_env(embodiment, scene), seed)


def _all_deltas(position, yaw) -> np.ndarray:
    return np.concatenate([waypoint_deltas(position, yaw, t, K) for t in range(len(yaw) - 1)])


@pytest.fixture(scope="module")
def gnm(tmp_path_factory):
    root = tmp_path_factory.mktemp("gnm")
    return root, record_gnm_dataset("go1", "indoor", 3, root, image_size=(48, 48),
                                    progress=False)


def test_gnm_dataset_reads_back_the_true_poses_exactly(gnm):
    root, path = gnm
    assert path == root / "sim_go1_indoor"
    reader = GnmReader(path)
    assert reader.split_dir == root / "data_splits" / "sim_go1_indoor"
    refs = reader.splits()["train"]
    assert [r.episode_id for r in refs] == ["seed_0000000", "seed_0000001", "seed_0000002"]
    assert reader.splits()["test"] == []
    spec = get_spec("sim_go1")
    for ref in refs:
        episode = reader.read(ref)
        true = _true("go1", "indoor", int(ref.episode_id.split("_")[1]))
        assert episode.length == len(true["yaw"]) == len(episode.images["image"])
        # written as float64: the read-back poses ARE the true ones
        assert np.array_equal(episode.steps["position"], true["position"])
        assert np.array_equal(episode.steps["yaw"], true["yaw"])
        aligned = AlignedActions.from_episode(episode, spec)
        assert np.array_equal(_all_deltas(aligned.positions, aligned.yaw),
                              _all_deltas(true["position"], true["yaw"]))
        chunk, pad = aligned.chunk(0, K)
        assert not pad.any() and chunk[:, 2].mean() < 0  # forward = into the image (-z)
        frames = episode.images["image"]
        assert frames[0].shape == (48, 48, 3)
        error = np.abs(frames[-1].astype(int) - true["images"][-1].astype(int)).mean()
        assert error < 6.0  # the same picture, through JPEG
    info = json.loads((path / "sim_info.json").read_text())
    assert [e["seed"] for e in info["episodes"]] == [0, 1, 2]
    assert all(e["success"] and e["collisions"] == 0 for e in info["episodes"])


def test_gnm_dataset_is_refused_twice_and_leaves_no_temporaries(gnm):
    root, path = gnm
    with pytest.raises(FileExistsError):
        record_gnm_dataset("go1", "indoor", 1, root, progress=False)
    assert not [p for p in root.iterdir() if p.name.startswith(".")]
    with open(path / "seed_0000000" / "traj_data.pkl", "rb") as handle:
        data = pickle.load(handle)
    assert set(data) == {"position", "yaw", "drift"} and data["position"].dtype == np.float64
    # no excursions, no drift; the last frame has no step after it
    assert data["drift"].dtype == bool and data["drift"].shape == data["yaw"].shape
    assert not data["drift"].any()


def test_recording_refuses_evaluation_scenes_and_zero_shot_robots():
    with pytest.raises(ValueError, match="held out for evaluation"):
        check_pair("locobot", "eval_hallway")
    with pytest.raises(ValueError, match="never in training data"):
        check_pair("tello", "indoor")
    with pytest.raises(ValueError, match="records in"):
        check_pair("car", "indoor")
    with pytest.raises(ValueError, match="unknown scene"):
        check_pair("jackal", "moon")


def test_spec_spacing_is_the_robots_mean_step():
    """The registry's metric_waypoint_spacing of each recorded robot is its mean 4 Hz step."""
    for name, scene in (("locobot", "trail"), ("jackal", "offroad"), ("go1", "sidewalk"),
                        ("car", "road")):
        env = NavRecordConfig(name, scene, (16, 16)).make_env()
        env.render_obs = False
        steps = []
        for seed in range(3):
            env.reset(seed=seed)
            expert = env.make_expert()
            poses = [env.pose()]
            while not expert.done and env.steps < env.max_steps:
                env.step(expert.act())
                poses.append(env.pose())
            steps += np.linalg.norm(np.diff(np.asarray(poses)[:, :2], axis=0), axis=1).tolist()
        spacing = get_spec(f"sim_{name}").navigation.metric_waypoint_spacing
        assert np.mean(steps) == pytest.approx(spacing, rel=0.15), name


def test_lat_lon_inverts_the_readers_projection():
    from xembody.data.formats.bdd100k import gps_track

    xy = np.array([[0.0, 0.0], [120.0, -35.0], [-250.0, 400.0]])
    lat_lon = to_lat_lon(xy)
    info = {"startTime": 0, "locations": [
        {"timestamp": 1000 * k, "latitude": la, "longitude": lo, "course": 0.0, "speed": 1.0}
        for k, (la, lo) in enumerate(lat_lon)]}
    track = gps_track(info, "test")
    assert np.abs(track.xy - (xy - xy[0])).max() < 5e-3  # 5 mm over 500 m


@pytest.fixture(scope="module")
def bdd(tmp_path_factory):
    root = tmp_path_factory.mktemp("bdd")
    exact = record_bdd100k_dataset(2, root / "exact", image_size=(48, 48), progress=False)
    release = record_bdd100k_dataset(2, root / "release", image_size=(48, 48), gps_rate_hz=1.0,
                                     progress=False)
    return exact, release


@functools.cache
def _bdd_errors(path):
    spec = get_spec("sim_car")
    reader = Bdd100kReader(path, **spec.source.reader_options)
    refs = reader.splits()["train"]
    assert len(refs) == 2
    out = []
    for ref in refs:
        episode = reader.read(ref)
        true = _true("car", "road", int(ref.episode_id.split("-")[1]))
        t = episode.length
        position = true["position"][:t] - true["position"][0]  # the reader's origin: 1st fix
        yaw_error = np.abs(np.angle(np.exp(1j * (episode.steps["yaw"] - true["yaw"][:t]))))
        aligned = AlignedActions.from_episode(episode, spec)
        delta_error = np.abs(_all_deltas(aligned.positions, aligned.yaw)
                             - _all_deltas(position, true["yaw"][:t]))
        out.append((np.linalg.norm(episode.steps["position"] - position, axis=1), yaw_error,
                    delta_error, episode, true))
    return out


def test_bdd100k_clips_read_back_the_true_poses(bdd):
    exact, _ = bdd
    for position_error, yaw_error, delta_error, episode, true in _bdd_errors(exact):
        assert episode.length >= 80  # 20 s drives and more
        assert episode.length == len(true["yaw"])  # a GPS fix at every step: nothing cut
        # the reader projects with the first fix's latitude, the writer with the origin's:
        # a millimetre over the drive; the rest is float rounding
        assert position_error.max() < 2e-3
        assert yaw_error.max() < 1e-4
        assert delta_error.max() < 2e-3
        frames = episode.images["video"]
        assert frames[0].shape == (48, 48, 3)
        assert np.abs(frames[5].astype(int) - true["images"][5].astype(int)).mean() < 10.0
        assert episode.steps["speed"][10] == pytest.approx(true["speed"][10], abs=1e-6)


def test_bdd100k_release_rate_gps_interpolates_within_a_bound(bdd):
    _, release = bdd
    for position_error, yaw_error, delta_error, episode, true in _bdd_errors(release):
        t = episode.length
        assert (t - 1) % 4 == 0 and len(true["yaw"]) - 4 < t  # ends on a whole second
        assert position_error[::4].max() < 2e-3 and yaw_error[::4].max() < 1e-4  # at the fixes
        assert position_error.mean() < 0.05 and position_error.max() < 0.35
        assert np.median(delta_error) < 0.02 and delta_error.max() < 0.6


def test_bdd100k_turns_give_waypoints_to_their_side(bdd):
    exact, _ = bdd
    spec = get_spec("sim_car")
    sides = []
    for *_, episode, true in _bdd_errors(exact):
        aligned = AlignedActions.from_episode(episode, spec)
        turn = np.convolve(np.diff(np.unwrap(true["yaw"])), np.ones(K), mode="valid")
        for t in np.flatnonzero(np.abs(turn) > 0.6):  # chunks turning by more than 0.6 rad
            chunk, _ = aligned.chunk(int(t), K)
            sides.append((np.sign(turn[t]), np.sign(chunk[:, 1].sum())))
    assert {s for s, _ in sides} == {-1.0, 1.0}  # the two drives turn both ways
    assert all(a == b for a, b in sides)  # a left turn is unified +y (left), a right one -y


def test_record_map_saves_a_topological_map_and_rebuilds_its_scene(tmp_path):
    summary = record_map("locobot", "eval_kitchen", 4, tmp_path / "route", image_size=(32, 32))
    assert summary["success"] and summary["collisions"] == 0
    topomap = TopologicalMap.load(tmp_path / "route")
    assert len(topomap) == summary["nodes"] > 20
    assert topomap.rate_hz == 4.0 and topomap.camera == "image" and topomap.robot == "locobot"
    assert topomap.images[0].shape == (32, 32, 3)
    steps = np.linalg.norm(np.diff(topomap.poses[:, :2], axis=0), axis=1)
    assert steps.sum() == pytest.approx(summary["length_m"])
    meta = read_map_sidecar(tmp_path / "route")
    assert (meta["scene"], meta["layout_seed"]) == ("eval_kitchen", 4)
    env = map_env(tmp_path / "route", start_noise=(0.0, 0.0))
    _, info = env.reset(seed=123)
    assert env.scene.seed == 4 and np.allclose(info["pose"], topomap.poses[0])
    assert np.allclose(env.goal, topomap.poses[-1][:2])
    assert env.max_steps == 2 * len(topomap) + 20
    other = map_env(tmp_path / "route", embodiment="go1")  # another robot on the same map
    assert other.robot.name == "go1" and other.scene.seed == 4
    with pytest.raises(DataError, match="not a simulator map"):
        read_map_sidecar(tmp_path)


def test_maps_are_drawn_looks_and_the_evaluation_replaces_scene_look_maps(tmp_path):
    from xembody.eval.mobile import map_for

    scene_look = record_map("jackal", "eval_kitchen", 0, tmp_path / "own", image_size=(24, 24),
                            randomize=False)
    drawn = record_map("jackal", "eval_kitchen", 0, tmp_path / "drawn", image_size=(24, 24))
    assert (scene_look["randomize"], drawn["randomize"]) == (False, True)
    own, new = TopologicalMap.load(tmp_path / "own"), TopologicalMap.load(tmp_path / "drawn")
    np.testing.assert_array_equal(own.poses, new.poses)  # the same drive ...
    assert np.abs(own.images[0].astype(int) - new.images[0]).mean() > 3  # ... another look
    # the evaluation records its map anew where an old (scene-look) one lies, else reuses it
    folder = tmp_path / "maps" / "jackal_eval_kitchen_24px"
    own.save(folder)
    (folder / "sim.json").write_text((tmp_path / "own" / "sim.json").read_text())
    assert map_for("jackal", "eval_kitchen", 24, tmp_path / "maps") == folder
    assert read_map_sidecar(folder)["randomize"] is True
    np.testing.assert_array_equal(TopologicalMap.load(folder).images[0], new.images[0])
    stamp = (folder / "map.json").stat().st_mtime_ns
    map_for("jackal", "eval_kitchen", 24, tmp_path / "maps")
    assert (folder / "map.json").stat().st_mtime_ns == stamp
    (folder / "sim.json").write_text("{not json")  # a broken sidecar: recorded anew too
    map_for("jackal", "eval_kitchen", 24, tmp_path / "maps")
    assert read_map_sidecar(folder)["randomize"] is True


def test_gnm_recording_does_not_depend_on_the_worker_count(tmp_path):
    one = record_gnm_dataset("jackal", "offroad", 3, tmp_path / "one", workers=1,
                             image_size=(24, 24), progress=False)
    two = record_gnm_dataset("jackal", "offroad", 3, tmp_path / "two", workers=2,
                             image_size=(24, 24), progress=False)
    files = sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert len(files) > 3 * 20
    for name in files:
        assert (one / name).read_bytes() == (two / name).read_bytes(), name


def test_a_robot_without_a_route_in_the_scene_is_named_not_a_traceback(tmp_path, capsys):
    from xembody.cli.main import main
    from xembody.sim.navigation.env import NoRouteError

    with pytest.raises(NoRouteError, match="robot 'car' .* no route in scene 'eval_hallway'"):
        record_map("car", "eval_hallway", 0, tmp_path / "map", image_size=(16, 16))
    assert not (tmp_path / "map").exists()  # nothing half-written
    code = main(["sim", "record-map", "--embodiment", "car", "--scene", "eval_hallway",
                 "--out", str(tmp_path / "map2")])
    err = capsys.readouterr().err
    # exit status 2, as for the sim commands' other bad arguments
    assert code == 2 and "error: robot 'car'" in err and "trained in: road" in err
    assert "Traceback" not in err


def test_expert_speed_sets_the_step_and_keeps_the_rest_of_the_run():
    """``expert_speed``: the Jackal driven at the LoCoBot's cruising speed steps about as far
    per 4 Hz step as the LoCoBot; the same seed's route and look are unchanged."""
    env = _env("jackal", "indoor")
    fast = record_trajectory(env, 3)
    slow = record_trajectory(env, 3, expert_speed=0.35)
    step = {name: np.linalg.norm(np.diff(run["position"], axis=0), axis=1).mean()
            for name, run in (("fast", fast), ("slow", slow))}
    locobot = get_spec("sim_locobot").navigation.metric_waypoint_spacing
    assert step["slow"] == pytest.approx(locobot, rel=0.2)
    assert step["fast"] > 1.8 * step["slow"]
    np.testing.assert_array_equal(fast["images"][0], slow["images"][0])  # same place, same look
    assert np.linalg.norm(fast["position"][-1] - slow["position"][-1]) < 0.5  # same goal
    with pytest.raises(ValueError, match="expert_speed: must be > 0 m/s"):
        NavRecordConfig("jackal", "indoor", expert_speed=0.0)
