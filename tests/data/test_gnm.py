import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from xembody.data.episode import DataError, FileFrames
from xembody.data.formats import open_dataset
from xembody.data.formats.gnm import GnmReader, write_gnm_dataset, write_gnm_trajectory
from xembody.data.formats.safe_pickle import safe_load

GNM = Path(__file__).parents[1] / "fixtures" / "gnm"
EXPECTED = json.loads((GNM / "expected.json").read_text())
JPEG_MEAN_TOL = 1.0  # grey levels: JPEG decoders may differ by about one level


@pytest.fixture(scope="module")
def reader():
    return GnmReader(GNM / "go_stanford")


@pytest.fixture(scope="module")
def episodes(reader):
    return {ref.episode_id: reader.read(ref) for refs in reader.splits().values() for ref in refs}


def test_splits_follow_the_split_files(reader):
    splits = reader.splits()
    assert list(splits) == ["train", "test"]
    for split, names in EXPECTED["split"].items():
        refs = splits[split]
        assert [r.episode_id for r in refs] == names
        assert [r.index for r in refs] == list(range(len(names)))
        assert [r.length for r in refs] == [EXPECTED["trajectories"][n]["T"] for n in names]
        assert all(r.split == split and r.locator == (r.episode_id,) for r in refs)
    assert len(reader.skips) == 0


def test_episodes_match_what_gnm_reads(episodes):
    assert sorted(episodes) == sorted(EXPECTED["trajectories"])
    for name, exp in EXPECTED["trajectories"].items():
        ep = episodes[name]
        T = exp["T"]
        assert ep.length == T and ep.episode_id == name
        pos, yaw = ep.steps["position"], ep.steps["yaw"]
        assert pos.dtype == np.float64 and list(pos.shape) == exp["position_shape"]
        assert yaw.dtype == np.float64 and list(yaw.shape) == exp["yaw_shape"]
        assert pos[0].tolist() == exp["position_0"] and pos[-1].tolist() == exp["position_last"]
        assert yaw[0] == exp["yaw_0"] and yaw[-1] == exp["yaw_last"]
        steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        assert steps.mean() == pytest.approx(exp["mean_step_m"], rel=1e-12)
        frames = ep.images["image"]
        assert isinstance(frames, FileFrames) and len(frames) == exp["num_jpg"]
        first = frames[0]
        w, h = exp["image_size_wh"]
        assert first.shape == (h, w, 3) and first.dtype == np.uint8
        assert first.astype(np.float64).mean() == pytest.approx(exp["first_image_mean_255"],
                                                                 abs=JPEG_MEAN_TOL)
        assert frames[-1].shape == (h, w, 3)
        # frame t is t.jpg, numerically (10.jpg after 9.jpg, not after 1.jpg)
        from PIL import Image
        with Image.open(GNM / "go_stanford" / name / "10.jpg") as img:
            assert np.array_equal(frames[10], np.asarray(img.convert("RGB")))


def test_features(reader):
    feats = reader.features()
    assert feats["position"].shape == (2,) and feats["position"].dtype == "float64"
    assert feats["yaw"].shape == () and feats["yaw"].dtype == "float64"
    assert feats["image"].shape == (120, 160, 3) and feats["image"].kind == "image"
    names = {p.name for p in reader.data_files()}
    assert {"traj_data.pkl", "0.jpg", "17.jpg", "traj_names.txt"} <= names


def _vint_samples(episodes, names, context=5, horizon=5):
    """(traj, t, raw action label [5, 2] m, dyaw [5]) for every sample ViNT_Dataset yields."""
    out = []
    for name in names:
        ep = episodes[name]
        pos, yaw = ep.steps["position"], ep.steps["yaw"]
        for t in range(context, ep.length - horizon):
            c, s = np.cos(yaw[t]), np.sin(yaw[t])
            d = pos[t + 1:t + 1 + horizon] - pos[t]
            local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
            out.append((name, t, local, yaw[t + 1:t + 1 + horizon] - yaw[t]))
    return out


@pytest.mark.parametrize("split", ["train", "test"])
def test_reproduces_vint_action_labels(episodes, split):
    raw = EXPECTED["vint_dataset_raw"][split]
    norm = EXPECTED["vint_dataset"][split]
    spacing = EXPECTED["metric_waypoint_spacing"]
    ours = _vint_samples(episodes, raw["traj_names"])
    assert len(ours) == raw["len"] == norm["len"] == len(raw["samples"])
    for (name, t, local, dyaw), r, n in zip(ours, raw["samples"], norm["samples"]):
        assert (name, t) == (r["traj_name"], r["curr_time"]) == (n["traj_name"], n["curr_time"])
        # GNM returns float32 tensors: compare at float32 resolution
        np.testing.assert_allclose(local, r["action_label"], rtol=0, atol=2e-7)
        expected = np.asarray(n["action_label"])
        np.testing.assert_allclose(local / spacing, expected[:, :2], rtol=0, atol=2e-6)
        np.testing.assert_allclose(np.cos(dyaw), expected[:, 2], rtol=0, atol=2e-7)
        np.testing.assert_allclose(np.sin(dyaw), expected[:, 3], rtol=0, atol=2e-7)


@pytest.fixture
def copy(tmp_path):
    shutil.copytree(GNM / "go_stanford", tmp_path / "go_stanford")
    shutil.copytree(GNM / "data_splits", tmp_path / "data_splits")
    return tmp_path


def test_missing_frame_is_named(copy):
    name = "gs_lab_2019-05-02-10-41-03_0"
    (copy / "go_stanford" / name / "7.jpg").unlink()
    with pytest.raises(DataError, match=r"gs_lab_2019-05-02-10-41-03_0.*expected 13 JPEGs.*"
                                        r"missing frame indices \[7\]"):
        GnmReader(copy / "go_stanford").splits()
    skipping = GnmReader(copy / "go_stanford", skip_bad=True)
    assert [r.episode_id for r in skipping.splits()["train"]] == ["gs_hall_2019-04-24-14-15-37_1"]
    assert len(skipping.skips) == 1 and "7" in skipping.skips.skipped[0]


def test_split_entry_without_folder_names_file_line_and_trajectory(copy):
    shutil.rmtree(copy / "go_stanford" / "gs_lab_2019-05-02-10-41-03_0")
    split_file = copy / "data_splits" / "go_stanford" / "train" / "traj_names.txt"
    with pytest.raises(DataError) as err:
        GnmReader(copy / "go_stanford").splits()
    assert f"{split_file}:2" in str(err.value)
    assert "'gs_lab_2019-05-02-10-41-03_0' is listed" in str(err.value)
    skipping = GnmReader(copy / "go_stanford", skip_bad=True)
    assert [len(v) for v in skipping.splits().values()] == [1, 1]
    assert len(skipping.skips) == 1


@pytest.mark.parametrize(
    "data, message",
    [
        ({"position": np.zeros((18, 2))}, r"missing key\(s\) \['yaw'\]"),
        ({"position": np.zeros((18, 3)), "yaw": np.zeros(18)}, r"'position': expected shape \[T, 2\]"),
        ({"position": np.zeros((18, 2)), "yaw": np.zeros(17)}, r"'yaw': expected shape \[18\]"),
        ({"position": np.full((18, 2), np.nan), "yaw": np.zeros(18)}, r"'position': non-finite"),
        ([1, 2], "expected a dict"),
    ],
)
def test_bad_pickle_contents(copy, data, message):
    path = copy / "go_stanford" / "gs_hall_2019-04-24-14-15-37_0" / "traj_data.pkl"
    path.write_bytes(pickle.dumps(data, protocol=4))
    with pytest.raises(DataError, match=message) as err:
        GnmReader(copy / "go_stanford").splits()
    assert str(path) in str(err.value)


def test_yaw_column_vector_is_squeezed_and_float32_widened(copy):
    path = copy / "go_stanford" / "gs_hall_2019-04-24-14-15-37_0" / "traj_data.pkl"
    data = safe_load(path)
    path.write_bytes(pickle.dumps({"position": data["position"].astype(np.float32),
                                   "yaw": data["yaw"][:, None]}, protocol=2))
    reader = GnmReader(copy / "go_stanford")
    ep = reader.read(reader.splits()["test"][0])
    assert ep.steps["yaw"].shape == (18,) and ep.steps["yaw"].dtype == np.float64
    np.testing.assert_array_equal(ep.steps["yaw"], data["yaw"])
    np.testing.assert_allclose(ep.steps["position"], data["position"], atol=1e-6)


def test_without_split_files_everything_is_train_sorted(copy):
    shutil.rmtree(copy / "data_splits")
    reader = GnmReader(copy / "go_stanford")
    assert reader.split_dir is None
    assert list(reader.splits()) == ["train"]
    assert [r.episode_id for r in reader.splits()["train"]] == sorted(EXPECTED["trajectories"])
    with pytest.raises(DataError, match="split folder does not exist"):
        GnmReader(copy / "go_stanford", split_dir=copy / "nowhere")


def test_reader_pickles_for_worker_processes(reader):
    clone = pickle.loads(pickle.dumps(reader))
    ref = reader.splits()["train"][1]
    np.testing.assert_array_equal(clone.read(ref).steps["yaw"], reader.read(ref).steps["yaw"])
    np.testing.assert_array_equal(clone.read(ref).images["image"][4], reader.read(ref).images["image"][4])


def test_format_registry_and_detection():
    assert GnmReader.can_read(GNM / "go_stanford")
    assert not GnmReader.can_read(GNM / "data_splits")
    assert isinstance(open_dataset(GNM / "go_stanford", format="gnm"), GnmReader)


def _smooth_frames(T, h=48, w=64, seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    frames = []
    for t in range(T):
        base = rng.uniform(40, 200, size=3)
        img = base + 30 * np.sin(xx[..., None] / 9.0 + t) + 20 * np.cos(yy[..., None] / 7.0)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    return np.stack(frames)


def test_writer_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    trajs = {}
    for name, T in (("run_a_0", 9), ("run_b_0", 12)):
        pos = np.cumsum(rng.normal(0, 0.1, size=(T, 2)), axis=0)
        yaw = rng.uniform(-np.pi, np.pi, size=T)
        trajs[name] = (pos, yaw, _smooth_frames(T, seed=T))
    root = write_gnm_dataset(tmp_path, "ds", trajs, {"train": ["run_b_0"], "test": ["run_a_0"]})
    assert root == tmp_path / "ds"
    assert (tmp_path / "data_splits/ds/train/traj_names.txt").read_text() == "run_b_0\n"
    raw = (root / "run_a_0" / "traj_data.pkl").read_bytes()
    assert raw[:2] == b"\x80\x04"  # protocol 4
    assert set(safe_load(root / "run_a_0" / "traj_data.pkl")) == {"position", "yaw"}
    reader = GnmReader(root)
    splits = reader.splits()
    assert {k: [r.episode_id for r in v] for k, v in splits.items()} == {
        "train": ["run_b_0"], "test": ["run_a_0"]}
    for refs in splits.values():
        ep = reader.read(refs[0])
        pos, yaw, frames = trajs[ep.episode_id]
        np.testing.assert_array_equal(ep.steps["position"], pos)
        np.testing.assert_array_equal(ep.steps["yaw"], yaw)
        back = np.stack(ep.images["image"][:])
        assert back.shape == frames.shape
        assert np.abs(back.astype(int) - frames).mean() < 2.0  # JPEG, smooth images
    assert reader.features()["image"].shape == (48, 64, 3)
    # Rewriting replaces the folder atomically and leaves no temp folders behind.
    pos, yaw, frames = trajs["run_a_0"]
    write_gnm_trajectory(root / "run_a_0", pos[:5], yaw[:5], frames[:5])
    assert sorted(p.name for p in (root / "run_a_0").iterdir()) == sorted(
        [f"{t}.jpg" for t in range(5)] + ["traj_data.pkl"])
    assert sorted(p.name for p in root.iterdir()) == ["run_a_0", "run_b_0"]


def test_writer_rejects_bad_input(tmp_path):
    frames = _smooth_frames(3)
    with pytest.raises(DataError, match="expected position"):
        write_gnm_trajectory(tmp_path / "t", np.zeros((3, 3)), np.zeros(3), frames)
    with pytest.raises(DataError, match="2 images for T = 3"):
        write_gnm_trajectory(tmp_path / "t", np.zeros((3, 2)), np.zeros(3), frames[:2])
    with pytest.raises(DataError, match="expected uint8"):
        write_gnm_trajectory(tmp_path / "t", np.zeros((3, 2)), np.zeros(3), frames.astype(float))
    assert list(tmp_path.iterdir()) == []  # nothing half written
    with pytest.raises(DataError, match="without trajectory"):
        write_gnm_dataset(tmp_path, "ds", {}, {"train": ["ghost"]})


def test_more_per_step_fields_travel_through_the_pickle(tmp_path):
    frames = _smooth_frames(4)
    drift = np.array([False, True, True, False])
    write_gnm_trajectory(tmp_path / "ds" / "t0", np.zeros((4, 2)), np.zeros(4), frames,
                         {"drift": drift})
    with open(tmp_path / "ds" / "t0" / "traj_data.pkl", "rb") as handle:
        stored = pickle.load(handle)
    assert sorted(stored) == ["drift", "position", "yaw"]
    # a value that is not one entry per step is the episode's metadata, not dropped
    stored["operator"] = "sim"
    with open(tmp_path / "ds" / "t0" / "traj_data.pkl", "wb") as handle:
        pickle.dump(stored, handle)
    reader = GnmReader(tmp_path / "ds")
    episode = reader.read(reader.splits()["train"][0])
    assert episode.steps["drift"].dtype == bool
    np.testing.assert_array_equal(episode.steps["drift"], drift)
    assert episode.metadata == {"operator": "sim"}
    with pytest.raises(DataError, match="extra step field 'drift': expected an array of T = 4"):
        write_gnm_trajectory(tmp_path / "t1", np.zeros((4, 2)), np.zeros(4), frames,
                             {"drift": drift[:3]})
    with pytest.raises(DataError, match="extra step field 'yaw'"):
        write_gnm_trajectory(tmp_path / "t1", np.zeros((4, 2)), np.zeros(4), frames,
                             {"yaw": np.zeros(4)})
    assert not (tmp_path / "t1").exists()
