import dataclasses
import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from xembody.data.episode import DataError, EncodedFrames, Episode
from xembody.data.formats import open_dataset
from xembody.data.formats import video as V
from xembody.data.formats.lerobot import EpisodeLocator, LeRobotReader
from xembody.data.formats.lerobot_writer import write_lerobot_dataset
from xembody.data.formats.video import VideoFrames

HERE = Path(__file__).parents[1] / "fixtures" / "lerobot"
EXPECTED = json.loads((HERE / "expected.json").read_text())
DATASETS = ["sim_arm_images", "sim_arm_video"]
CAMERAS = ["observation.images.wrist", "observation.images.front"]
# AV1 decodes of one file by two FFmpeg builds (lerobot's torchcodec, our PyAV) agree closely
# but not bit for bit; PNG images must match exactly.
VIDEO_MEAN_TOL = 1.0


@pytest.fixture(scope="module", params=DATASETS)
def dataset(request):
    reader = LeRobotReader(HERE / request.param)
    episodes = [reader.read(ref) for ref in reader.splits()["train"]]
    return request.param, reader, episodes


def test_splits_and_metadata(dataset):
    name, reader, episodes = dataset
    exp = EXPECTED[name]
    splits = reader.splits()
    assert list(splits) == ["train"]
    refs = splits["train"]
    assert [r.length for r in refs] == exp["frames_per_episode"]
    assert [r.episode_id for r in refs] == ["episode_000000", "episode_000001", "episode_000002"]
    assert sum(r.length for r in refs) == exp["num_frames"] and len(refs) == exp["num_episodes"]
    assert reader.fps == exp["fps"] and reader.info["robot_type"] == exp["robot_type"]
    assert reader.info["codebase_version"] == exp["codebase_version"]
    assert reader.camera_keys() == exp["camera_keys"]
    assert reader.camera_keys("video") == exp["video_keys"]
    assert reader.camera_keys("image") == exp["image_keys"]
    assert {v: k for k, v in reader.tasks().items()} == exp["tasks"]
    files = {str(p.relative_to(reader.path)) for p in reader.data_files()}
    assert files == set(exp["files"])


def test_features(dataset):
    name, reader, _ = dataset
    feats = reader.features()
    assert list(feats) == list(EXPECTED[name]["features"])
    for key, exp in EXPECTED[name]["features"].items():
        info = feats[key]
        assert info.extra["names"] == exp["names"]
        if exp["dtype"] in ("image", "video"):
            assert info.kind == exp["dtype"] and info.dtype == "uint8"
            assert info.shape == tuple(exp["shape"])
        else:
            assert info.dtype == exp["dtype"]
            # shape [1] features are scalar columns: [T] arrays, per-step shape ()
            assert info.shape == (() if exp["shape"] == [1] else tuple(exp["shape"]))
    if name == "sim_arm_video":
        assert feats[CAMERAS[0]].extra["info"] == EXPECTED[name]["video_info"][CAMERAS[0]]


def test_episodes_match_lerobot(dataset):
    name, reader, episodes = dataset
    exp_eps = EXPECTED[name]["episodes"]
    for ep, exp in zip(episodes, exp_eps):
        assert ep.length == exp["length"] and ep.metadata["tasks"] == exp["tasks"]
        assert ep.language == exp["tasks"][0]
        assert ep.metadata["episode_index"] == exp["episode_index"]
        np.testing.assert_array_equal(
            ep.steps["index"], np.arange(exp["dataset_from_index"], exp["dataset_to_index"]))
        np.testing.assert_array_equal(ep.steps["frame_index"], np.arange(ep.length))
        np.testing.assert_array_equal(ep.steps["episode_index"], exp["episode_index"])
        for key, dtype, shape in (("action", np.float32, (7,)),
                                  ("observation.state", np.float32, (7,)),
                                  ("timestamp", np.float32, ()), ("task_index", np.int64, ())):
            assert ep.steps[key].dtype == dtype and ep.steps[key].shape == (ep.length, *shape)
        for which, t in (("first_frame", 0), ("last_frame", ep.length - 1)):
            frame = exp[which]
            assert ep.steps["index"][t] == frame["index"]
            assert ep.steps["frame_index"][t] == frame["frame_index"]
            assert float(ep.steps["timestamp"][t]) == frame["timestamp"]
            assert ep.steps["task_index"][t] == frame["task_index"]
            assert reader.tasks()[int(ep.steps["task_index"][t])] == frame["task"]
            assert ep.steps["action"][t].tolist() == frame["action"]
            assert ep.steps["observation.state"][t].tolist() == frame["observation.state"]
            for cam, c in frame["cameras"].items():
                img = ep.images[cam][t]
                assert img.shape == (c["decoded_shape_chw"][1], c["decoded_shape_chw"][2], 3)
                assert img.dtype == np.uint8
                channels = img.reshape(-1, 3).mean(axis=0)
                if name == "sim_arm_images":
                    assert isinstance(ep.images[cam], EncodedFrames)
                    assert img.mean() == pytest.approx(c["source_mean_255"], abs=1e-9)
                    np.testing.assert_allclose(channels, c["channel_mean_255"], atol=1e-4)
                else:
                    assert isinstance(ep.images[cam], VideoFrames)
                    assert img.mean() == pytest.approx(c["mean_255"], abs=VIDEO_MEAN_TOL)
                    np.testing.assert_allclose(channels, c["channel_mean_255"], atol=1.5)
                    assert img.mean() == pytest.approx(c["source_mean_255"], abs=3.0)


def test_reader_pickles_for_worker_processes(dataset):
    _, reader, episodes = dataset
    clone = pickle.loads(pickle.dumps(reader))
    ref = clone.splits()["train"][2]
    ep = clone.read(ref)
    np.testing.assert_array_equal(ep.steps["action"], episodes[2].steps["action"])
    np.testing.assert_array_equal(ep.images[CAMERAS[0]][5], episodes[2].images[CAMERAS[0]][5])


def test_rows_are_in_step_order(dataset):
    _, _, episodes = dataset
    for ep in episodes:
        state, action = ep.steps["observation.state"], ep.steps["action"]
        np.testing.assert_array_equal(state[1:, :6], state[:-1, :6] + action[:-1, :6])
        np.testing.assert_array_equal(state[1:, 6], action[:-1, 6])


def test_stats_json_agrees_with_the_data(dataset):
    _, reader, episodes = dataset
    stats = reader.stats()
    state = np.concatenate([ep.steps["observation.state"] for ep in episodes]).astype(np.float64)
    np.testing.assert_array_equal(stats["observation.state"]["min"], state.min(axis=0))
    np.testing.assert_array_equal(stats["observation.state"]["max"], state.max(axis=0))
    np.testing.assert_allclose(stats["observation.state"]["mean"], state.mean(axis=0), atol=1e-7)
    assert stats["action"]["count"].tolist() == [49]


def test_video_frames_sit_at_from_timestamp_plus_timestamp():
    reader = LeRobotReader(HERE / "sim_arm_video")
    probe = EXPECTED["sim_arm_video"]["mp4_probe"]
    for cam in CAMERAS:
        rel = f"videos/{cam}/chunk-000/file-000.mp4"
        path = HERE / "sim_arm_video" / rel
        info = V.probe(path)
        assert info.codec == probe[rel]["decoder"] == "libdav1d"  # AV1 through PyAV's dav1d
        assert (info.width, info.height, info.fps) == (probe[rel]["width"], probe[rel]["height"], 10)
        times = V.frame_times(path)
        assert len(times) == probe[rel]["decoded_frames"]
        np.testing.assert_allclose(times, probe[rel]["frame_pts_seconds"], atol=1e-12)
    for ref in reader.splits()["train"]:
        ep = reader.read(ref)
        exp = EXPECTED["sim_arm_video"]["episodes"][ref.locator[0]]
        for cam in CAMERAS:
            frames = ep.images[cam]
            start = exp["videos"][cam]["from_timestamp"]
            np.testing.assert_allclose(frames.timestamps, start + ep.steps["timestamp"], atol=1e-12)
            assert frames.path == HERE / "sim_arm_video" / exp["videos"][cam]["file"]
            rows = [0, 1, ep.length - 1]
            by_index = V.decode_indices(frames.path, [int(ep.steps["index"][t]) for t in rows])
            for got, want in zip(frames.decode_many(rows), by_index):
                np.testing.assert_array_equal(got, want)


@pytest.fixture
def copy(tmp_path):
    def make(name):
        shutil.copytree(HERE / name, tmp_path / name)
        return tmp_path / name
    return make


def _edit_info(root, **changes):
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    info.update(changes)
    path.write_text(json.dumps(info))


def test_older_versions_are_refused(copy):
    root = copy("sim_arm_images")
    _edit_info(root, codebase_version="v2.1")
    with pytest.raises(DataError, match=r"info\.json: key 'codebase_version' is 'v2.1'.*v3\.0"):
        LeRobotReader(root)
    with pytest.raises(DataError, match="no meta/info.json"):
        LeRobotReader(root / "meta")


def test_splits_ranges_are_honoured(copy):
    root = copy("sim_arm_images")
    _edit_info(root, splits={"train": "0:2", "test": "2:3"})
    splits = LeRobotReader(root).splits()
    assert {k: [r.episode_id for r in v] for k, v in splits.items()} == {
        "train": ["episode_000000", "episode_000001"], "test": ["episode_000002"]}
    assert splits["test"][0].split == "test" and splits["test"][0].index == 0
    _edit_info(root, splits={"train": "0:2", "test": "1:3"})
    with pytest.raises(DataError, match="overlap"):
        LeRobotReader(root).splits()
    _edit_info(root, splits={"train": "first half"})
    with pytest.raises(DataError, match=r"splits\.train': expected 'start:stop'"):
        LeRobotReader(root).splits()


def test_splits_read_only_episode_metadata(copy):
    root = copy("sim_arm_video")
    data = root / "data" / "chunk-000" / "file-000.parquet"
    data.unlink()
    reader = LeRobotReader(root)
    refs = reader.splits()["train"]
    assert [r.length for r in refs] == [12, 17, 20]
    with pytest.raises(DataError, match=f"{data}: parquet file does not exist"):
        reader.read(refs[0])


def test_reads_files_without_statistics_and_other_row_groups(copy):
    root = copy("sim_arm_images")
    data = root / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(data)
    pq.write_table(table, data, row_group_size=7, write_statistics=False)
    assert pq.ParquetFile(data).metadata.num_row_groups == 7
    reference = LeRobotReader(HERE / "sim_arm_images")
    reader = LeRobotReader(root)
    for ref in reader.splits()["train"]:
        ep, want = reader.read(ref), reference.read(ref)
        for key in want.steps:
            np.testing.assert_array_equal(ep.steps[key], want.steps[key])
        assert ep.images[CAMERAS[1]].encoded(3) == want.images[CAMERAS[1]].encoded(3)


def test_bad_rows_are_reported(copy):
    root = copy("sim_arm_images")
    episodes = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(episodes)
    length = table.column("length").to_pylist()
    length[1] = 16
    pq.write_table(table.set_column(table.column_names.index("length"), "length",
                                    [length]), episodes)
    with pytest.raises(DataError, match=r"episode 1: dataset_to_index - dataset_from_index = 17 "
                                        r"but length = 16"):
        LeRobotReader(root).splits()
    reader = LeRobotReader(root, skip_bad=True)
    assert [r.episode_id for r in reader.splits()["train"]] == ["episode_000000", "episode_000002"]
    assert len(reader.skips) == 1


def test_missing_video_names_file_and_time(copy):
    root = copy("sim_arm_video")
    video = root / f"videos/{CAMERAS[0]}/chunk-000/file-000.mp4"
    video.unlink()
    reader = LeRobotReader(root)
    ep = reader.read(reader.splits()["train"][1])
    with pytest.raises(DataError, match=r"file-000\.mp4 \(episode_000001\) key "
                                        r"'observation.images.wrist': frames \[0\]: .*does not "
                                        r"exist \(decoding t = 1\.2000 s\)"):
        ep.images[CAMERAS[0]][0]
    assert ep.images[CAMERAS[1]][0].shape == (48, 64, 3)  # the other camera still decodes


def _user_features(reader):
    return {k: v for k, v in reader.info["features"].items()
            if k not in ("timestamp", "frame_index", "episode_index", "index", "task_index")}


def test_writer_round_trip_is_exact(tmp_path):
    source = LeRobotReader(HERE / "sim_arm_images")
    episodes = [source.read(ref) for ref in source.splits()["train"]]
    root = write_lerobot_dataset(tmp_path / "copy", 10, _user_features(source), episodes,
                                 robot_type="sim_arm")
    assert sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()) == sorted(
        EXPECTED["sim_arm_images"]["files"])
    assert [p.name for p in tmp_path.iterdir()] == ["copy"]  # no temp folder left
    info = json.loads((root / "meta/info.json").read_text())
    assert list(info) == list(source.info) and info["features"] == source.info["features"]
    assert {k: info[k] for k in ("total_episodes", "total_frames", "total_tasks", "splits")} == {
        "total_episodes": 3, "total_frames": 49, "total_tasks": 3, "splits": {"train": "0:3"}}
    written = pq.read_schema(root / "data/chunk-000/file-000.parquet")
    fixture = pq.read_schema(HERE / "sim_arm_images/data/chunk-000/file-000.parquet")
    assert [str(f.type).replace("item", "element") for f in written] == [
        str(f.type) for f in fixture]
    reader = open_dataset(root, format="lerobot")
    assert reader.tasks() == source.tasks()
    assert reader.features() == source.features()
    for ref, want in zip(reader.splits()["train"], episodes):
        got = reader.read(ref)
        assert (got.episode_id, got.length, got.language) == (want.episode_id, want.length,
                                                              want.language)
        assert list(got.steps) == list(want.steps)
        for key in want.steps:
            assert got.steps[key].dtype == want.steps[key].dtype
            np.testing.assert_array_equal(got.steps[key], want.steps[key])
        for cam in CAMERAS:
            for t in range(want.length):
                np.testing.assert_array_equal(got.images[cam][t], want.images[cam][t])
    stats = reader.stats()
    np.testing.assert_array_equal(stats["observation.state"]["max"],
                                  source.stats()["observation.state"]["max"])
    # dataset stats are aggregated from per-episode ones: exact mean / std / count
    action = np.concatenate([ep.steps["action"] for ep in episodes]).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], action.mean(axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(stats["action"]["std"], action.std(axis=0), rtol=0, atol=1e-12)
    assert stats["action"]["count"].tolist() == [49]
    pixels = np.concatenate([np.stack(ep.images[CAMERAS[0]][:]) for ep in episodes]) / 255.0
    assert stats[CAMERAS[0]]["mean"].shape == (3, 1, 1)
    np.testing.assert_allclose(stats[CAMERAS[0]]["mean"][:, 0, 0],
                               pixels.reshape(-1, 3).mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(stats[CAMERAS[0]]["std"][:, 0, 0],
                               pixels.reshape(-1, 3).std(axis=0), atol=1e-12)
    ep_meta = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet")
    assert ep_meta.column("stats/action/count").to_pylist() == [[12], [17], [20]]


def test_writer_video_round_trip(tmp_path):
    source = LeRobotReader(HERE / "sim_arm_images")
    episodes = [source.read(ref) for ref in source.splits()["train"]]
    features = _user_features(source)
    for cam in CAMERAS:
        features[cam] = dict(features[cam], dtype="video")
    root = write_lerobot_dataset(tmp_path / "vid", 10, features, episodes)
    reader = LeRobotReader(root)
    assert reader.camera_keys("video") == CAMERAS
    assert reader.info["features"][CAMERAS[0]]["info"]["video.codec"] == "av1"
    for ref, want in zip(reader.splits()["train"], episodes):
        got = reader.read(ref)
        np.testing.assert_array_equal(got.steps["action"], want.steps["action"])
        frames = got.images[CAMERAS[1]]
        assert isinstance(frames, VideoFrames)
        for t, img in zip(range(got.length), frames.decode_many(range(got.length))):
            source_img = want.images[CAMERAS[1]][t]
            assert abs(img.mean() - source_img.mean()) < 3.0  # AV1 is lossy
    # a failure half way (an episode without the camera) leaves nothing behind
    broken = Episode("bad", "train", 2, steps={"action": np.zeros((2, 7), np.float32),
                                               "observation.state": np.zeros((2, 7), np.float32)})
    with pytest.raises(DataError, match="missing camera"):
        write_lerobot_dataset(tmp_path / "vid2", 10, features, [episodes[0], broken])
    assert [p.name for p in tmp_path.iterdir()] == ["vid"]


def test_writer_rejects_bad_input(tmp_path):
    ep = Episode("e", "train", 2, steps={"action": np.zeros((2, 3), np.float32)})
    with pytest.raises(DataError, match=r"key 'action': expected \[T, 7\], got \[2, 3\]"):
        write_lerobot_dataset(tmp_path / "x", 10, {"action": {"dtype": "float32", "shape": [7]}},
                              [ep])
    with pytest.raises(DataError, match="missing step field"):
        write_lerobot_dataset(tmp_path / "x", 10, {"state": {"dtype": "float32", "shape": [3]}},
                              [ep])
    with pytest.raises(DataError, match="unknown dtype 'float33'"):
        write_lerobot_dataset(tmp_path / "x", 10, {"action": {"dtype": "float33", "shape": [3]}},
                              [ep])
    with pytest.raises(DataError, match="no episodes"):
        write_lerobot_dataset(tmp_path / "x", 10, {"action": {"dtype": "float32", "shape": [3]}},
                              [])
    assert list(tmp_path.iterdir()) == []


def test_a_deleted_video_is_named_by_the_fingerprint(copy):
    root = copy("sim_arm_video")
    video = root / f"videos/{CAMERAS[0]}/chunk-000/file-000.mp4"
    video.unlink()
    with pytest.raises(DataError, match=r"file-000\.mp4: a data file of .* cannot be read"):
        LeRobotReader(root).fingerprint()


def test_an_info_file_with_bytes_that_are_not_utf8_is_named(copy):
    root = copy("sim_arm_video")
    info = root / "meta/info.json"
    info.write_bytes(info.read_bytes() + b"\xff")
    with pytest.raises(DataError, match="meta/info.json: cannot read"):
        LeRobotReader(root)


@pytest.mark.parametrize("change, message", [
    (lambda ts: ts + 0.5, r"row 0 is at 0\.500000 s, expected 0\.000000 s"),
    (lambda ts: ts[::-1], r"key 'timestamp': row 0 is at"),
])
def test_timestamps_off_the_frame_rate_are_refused(copy, change, message):
    root = copy("sim_arm_video")
    data = root / "data" / "chunk-000" / "file-000.parquet"
    import pyarrow as pa

    table = pq.read_table(data)
    episodes = table.column("episode_index").to_numpy()
    ts = table.column("timestamp").to_numpy().astype(np.float64)
    first = episodes == episodes[0]
    ts[first] = change(ts[first])
    table = table.set_column(table.schema.get_field_index("timestamp"), "timestamp",
                             pa.array(ts.astype(np.float32)))
    pq.write_table(table, data)
    reader = LeRobotReader(root)
    with pytest.raises(DataError, match=message) as err:
        reader.read(reader.splits()["train"][0])
    assert "episode_000000" in str(err.value) and "video frames would be other frames" in str(err.value)


@pytest.mark.parametrize("fps", [0, -10, "fast", None])
def test_a_frame_rate_that_is_not_positive_is_refused(copy, fps):
    root = copy("sim_arm_video")
    _edit_info(root, fps=fps)
    with pytest.raises(DataError, match=r"info\.json: key 'fps': expected a rate > 0"):
        LeRobotReader(root)


def test_an_action_column_of_strings_is_named(copy):
    import pyarrow as pa

    root = copy("sim_arm_images")
    data = root / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(data)
    key = "action"
    n = table.num_rows
    table = table.set_column(table.schema.get_field_index(key), key,
                             pa.array([["fast", "left"]] * n, type=pa.list_(pa.string())))
    pq.write_table(table, data)
    reader = LeRobotReader(root)
    with pytest.raises(DataError, match=r"key 'action': declared dtype float32 but the column "
                                        r"holds string values"):
        reader.read(reader.splits()["train"][0])


def test_a_locator_back_from_the_index_cache_reads_the_same_episode(dataset):
    # The index cache stores a locator as JSON lists; the reader takes it back by name.
    _, reader, episodes = dataset
    ref = reader.splits()["train"][1]
    assert ref.locator.stop - ref.locator.start == ref.length
    stored = dataclasses.replace(ref, locator=tuple(json.loads(json.dumps(list(ref.locator)))))
    assert EpisodeLocator.of(stored.locator) == ref.locator
    ep = reader.read(stored)
    np.testing.assert_array_equal(ep.steps["action"], episodes[1].steps["action"])
    assert reader.data_files() == LeRobotReader(reader.path).data_files()
