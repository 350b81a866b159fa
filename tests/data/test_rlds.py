"""RldsReader against five RLDS datasets written by TensorFlow Datasets and TFDS's own read-back."""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from xembody.data.episode import DataError, EncodedFrames
from xembody.data.formats import reader_class
from xembody.data.formats import rlds as rlds_module
from xembody.data.formats.rlds import RldsReader
from xembody.data.formats.tf_example import parse_example, serialize_example
from xembody.data.formats.tfrecord import iter_records, write_records

RLDS = Path(__file__).resolve().parents[1] / "fixtures" / "rlds"
EXPECTED = json.loads((RLDS / "expected.json").read_text())["datasets"]
DATASETS = sorted(EXPECTED)
BRIDGE = RLDS / "bridge" / "0.1.0"
BRIDGE_SHARD = "bridge-train.tfrecord-00000-of-00001"


@pytest.fixture(scope="module")
def episodes():
    """Every fixture episode, read once: ``{dataset: {split: [Episode, ...]}}``."""
    out = {}
    for name in DATASETS:
        reader = RldsReader(RLDS / name)
        out[name] = {
            split: [reader.read(ref) for ref in refs] for split, refs in reader.splits().items()
        }
    return out


def _all_episodes():
    for name in DATASETS:
        for split, info in EXPECTED[name]["splits"].items():
            for want in info["episodes"]:
                yield name, split, want


@pytest.mark.parametrize("name", DATASETS)
def test_feature_table_matches_tfds(name):
    want = EXPECTED[name]["features"]
    got = RldsReader(RLDS / name).features()
    assert sorted(got) == sorted(want)
    for path, info in want.items():
        feature = got[path]
        assert list(feature.shape) == info["shape"], path
        assert feature.dtype == info["dtype"], path
        assert feature.extra["class"] == info["class"], path
        assert feature.extra["level"] == ("step" if path.startswith("steps/") else "episode")
        if info["class"] == "Image":
            assert feature.kind == "image"
            assert feature.extra["encoding_format"] == info["encoding_format"]
        else:
            assert feature.kind == ("text" if info["dtype"] == "string" else "tensor"), path
    # the taco_play depth maps are plain float tensors, not images
    if name.startswith("taco_play"):
        assert got["steps/observation/depth_static"].kind == "tensor"


@pytest.mark.parametrize("name", DATASETS)
def test_splits_counts_ids_and_shards(name):
    reader = RldsReader(RLDS / name)
    splits = reader.splits()
    info_splits = json.loads((RLDS / name / "dataset_info.json").read_text())["splits"]
    assert list(splits) == [s["name"] for s in info_splits]  # dataset_info.json order
    assert sorted(splits) == sorted(EXPECTED[name]["splits"])
    for split, info in EXPECTED[name]["splits"].items():
        refs = splits[split]
        assert len(refs) == info["num_episodes"]
        assert [r.length for r in refs] == info["num_steps_per_episode"]
        assert [r.episode_id for r in refs] == [f"{split}/{i:05d}" for i in range(len(refs))]
        assert [r.index for r in refs] == list(range(len(refs)))
        assert [r.locator[0] for r in refs] == [
            info["shard_files"][e["shard"]] for e in info["episodes"]
        ]
    files = {p.name for p in reader.data_files()}
    shards = {f for info in EXPECTED[name]["splits"].values() for f in info["shard_files"]}
    assert files == shards | {"features.json", "dataset_info.json"}


@pytest.mark.parametrize(
    "name, split, want",
    list(_all_episodes()),
    ids=lambda x: x if isinstance(x, str) else str(x["index"]),
)
def test_episode_values_match_tfds(episodes, name, split, want):
    ep = episodes[name][split][want["index"]]
    info = EXPECTED[name]
    assert ep.length == want["num_steps"] and ep.split == split
    assert ep.episode_id == f"{split}/{want['index']:05d}"
    shard = info["splits"][split]["shard_files"][want["shard"]]
    assert ep.source.startswith(str(RLDS / name / shard) + "#record ")
    # first-step action: exact float32 values
    action = want["first_step_action"]
    parts = action if info["action_is_dict"] else {"": action}
    for key, value in parts.items():
        got = ep.steps[f"action/{key}" if key else "action"]
        assert got.shape[0] == ep.length
        np.testing.assert_array_equal(got[0], np.asarray(value, dtype=got.dtype))
    if info["features"].get("steps/action/terminate_episode", {}).get("dtype") == "int32":
        assert ep.steps["action/terminate_episode"].dtype == np.int32
    for flags, t in (("first_step_flags", 0), ("last_step_flags", -1)):
        for key, value in want[flags].items():
            assert ep.steps[key].dtype == np.bool_
            assert bool(ep.steps[key][t]) is value
    assert float(ep.steps["reward"].astype(np.float64).sum()) == want["reward_sum"]
    for key, value in want["first_step_observation"].items():
        got = ep.steps[key]
        if isinstance(value, dict):  # embeddings and depth maps as shape + sum
            assert list(got.shape[1:]) == value["shape"]
            assert float(got[0].astype(np.float64).sum()) == pytest.approx(value["sum"], rel=1e-9)
        elif isinstance(value, str):
            assert got.dtype == object and got[0] == value
            assert all(s == value for s in got)  # the same instruction on every step
        else:
            np.testing.assert_array_equal(got[0], np.asarray(value, dtype=got.dtype))
    assert ep.language == (want["instruction"] or None)
    assert ep.metadata == want.get("episode_fields", {})
    for key, mean in want["first_frame_mean"].items():
        frames = ep.images[key]
        assert isinstance(frames, EncodedFrames) and len(frames) == ep.length
        frame = frames[0]
        assert list(frame.shape) == info["image_shapes"][f"steps/{key}"] and frame.dtype == np.uint8
        assert abs(float(frame.mean()) - mean) <= 1.5, key
    assert not any(k.startswith("observation/image") and k in ep.steps for k in ep.images)


@pytest.mark.parametrize("name", DATASETS)
def test_first_record_raw_keys(episodes, name):
    raw = EXPECTED[name]["first_record_raw_keys"]
    _, payload = next(iter_records(RLDS / name / raw["shard_file"]))
    parsed = parse_example(payload)
    assert {k: (f.kind, len(f)) for k, f in parsed.items()} == {
        k: (v["kind"], v["num_values"]) for k, v in raw["keys"].items()
    }
    first = episodes[name]["train"][0]
    for key, value in raw["keys"].items():
        if "sha256_of_step0_bytes" in value:
            assert (
                hashlib.sha256(parsed[key].values[0]).hexdigest() == value["sha256_of_step0_bytes"]
            )
            frames = first.images[key.removeprefix("steps/")]
            assert hashlib.sha256(frames.encoded(0)).hexdigest() == value["sha256_of_step0_bytes"]


def test_rlds_relations_hold(episodes):
    """The README's physical relations: the reader hands back consistent trajectories."""
    for name, splits in episodes.items():
        for ep in (e for eps in splits.values() for e in eps):
            T = ep.length
            np.testing.assert_array_equal(ep.steps["is_first"], np.arange(T) == 0)
            np.testing.assert_array_equal(ep.steps["is_last"], np.arange(T) == T - 1)
            np.testing.assert_array_equal(ep.steps["is_terminal"], np.arange(T) == T - 1)
            np.testing.assert_array_equal(
                ep.steps["reward"], (np.arange(T) == T - 1).astype(np.float32)
            )
            s = ep.steps
            if name.startswith("bridge"):
                np.testing.assert_array_equal(
                    s["observation/state"][1:, :6],
                    s["observation/state"][:-1, :6] + s["action"][:-1, :6],
                )
            elif name.startswith("fractal"):
                pose = s["observation/base_pose_tool_reached"]
                np.testing.assert_array_equal(
                    pose[1:, :3], pose[:-1, :3] + s["action/world_vector"][:-1]
                )
                one_hot = np.tile([0, 1, 0], (T, 1))
                one_hot[-1] = [1, 0, 0]
                np.testing.assert_array_equal(s["action/terminate_episode"], one_hot)
            elif name.startswith("jaco"):
                pose = s["observation/end_effector_cartesian_pos"]
                np.testing.assert_array_equal(
                    pose[1:, :3], pose[:-1, :3] + s["action/world_vector"][:-1]
                )
            elif name.startswith("taco"):
                np.testing.assert_array_equal(
                    s["action/actions"][:-1, :6], s["observation/robot_obs"][1:, :6]
                )
            elif name.startswith("viola"):
                ee = s["observation/ee_states"]
                np.testing.assert_allclose(
                    ee[1:, 12:15], ee[:-1, 12:15] + s["action/world_vector"][:-1], atol=1e-6
                )


def test_can_read_and_registry():
    assert reader_class("rlds") is RldsReader
    assert RldsReader.can_read(BRIDGE)
    assert not RldsReader.can_read(BRIDGE.parent)
    assert not RldsReader.can_read(BRIDGE / BRIDGE_SHARD)


def test_reader_pickles_and_refs_survive(tmp_path):
    reader = RldsReader(BRIDGE)
    ref = reader.splits()["train"][1]
    clone = pickle.loads(pickle.dumps(reader))
    a, b = reader.read(ref), clone.read(ref)
    assert sorted(a.steps) == sorted(b.steps)
    for key in a.steps:
        np.testing.assert_array_equal(a.steps[key], b.steps[key])
    assert a.images["observation/image_0"].encoded(5) == b.images["observation/image_0"].encoded(5)
    assert reader.fingerprint() == clone.fingerprint()
    # steps are fresh writable arrays, not views of the record
    a.steps["action"][0, 0] = 99.0
    assert reader.read(ref).steps["action"][0, 0] != 99.0


# -- bad data ----------------------------------------------------------------------------------


def _copy_bridge(tmp_path) -> Path:
    dst = tmp_path / "bridge" / "0.1.0"
    shutil.copytree(BRIDGE, dst, ignore=shutil.ignore_patterns(".*"))
    for path in dst.iterdir():
        path.chmod(0o644)
    return dst


def _rewrite_records(folder: Path, edit) -> None:
    """Re-serialize every record of the bridge shard through ``edit(index, features)``."""
    shard = folder / BRIDGE_SHARD
    payloads = []
    for i, (_, payload) in enumerate(iter_records(shard)):
        features = parse_example(payload)
        edit(i, features)
        payloads.append(serialize_example(features))
    write_records(shard, payloads)


def test_corrupt_record_raises_or_is_skipped_with_stable_ids(tmp_path):
    folder = _copy_bridge(tmp_path)
    offsets = [ref.locator[1] for ref in RldsReader(folder).splits()["train"]]
    shard = folder / BRIDGE_SHARD
    data = bytearray(shard.read_bytes())
    data[offsets[1] + 500] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(DataError) as err:
        RldsReader(folder).splits()
    assert str(shard) in str(err.value) and "record 1" in str(err.value)
    assert f"offset {offsets[1]}" in str(err.value)
    reader = RldsReader(folder, skip_bad=True)
    refs = reader.splits()["train"]
    assert [r.episode_id for r in refs] == ["train/00000", "train/00002"]
    assert [r.length for r in refs] == [12, 23]
    assert len(reader.skips) == 1
    assert reader.read(refs[1]).length == 23


def test_truncated_shard(tmp_path):
    folder = _copy_bridge(tmp_path)
    shard = folder / BRIDGE_SHARD
    offsets = [ref.locator[1] for ref in RldsReader(folder).splits()["train"]]
    shard.write_bytes(shard.read_bytes()[: offsets[2] + 1000])
    with pytest.raises(DataError, match=rf"record 2 at byte offset {offsets[2]}: truncated"):
        RldsReader(folder).splits()
    reader = RldsReader(folder, skip_bad=True)
    assert [r.length for r in reader.splits()["train"]] == [12, 18]
    assert len(reader.skips) == 1


def test_missing_key_raises_or_is_skipped(tmp_path):
    folder = _copy_bridge(tmp_path)
    _rewrite_records(folder, lambda i, f: f.pop("steps/observation/state") if i == 0 else None)
    with pytest.raises(DataError) as err:
        RldsReader(folder).splits()
    assert "record 0" in str(err.value) and "'steps/observation/state' missing" in str(err.value)
    reader = RldsReader(folder, skip_bad=True)
    assert [r.episode_id for r in reader.splits()["train"]] == ["train/00001", "train/00002"]
    assert "steps/observation/state" in reader.skips.skipped[0]


def test_value_count_mismatch_names_file_record_and_key(tmp_path):
    folder = _copy_bridge(tmp_path)

    def drop_one(i, features):
        if i == 1:
            action = features["steps/action"]
            features["steps/action"] = type(action)(action.kind, action.values[:-1])

    _rewrite_records(folder, drop_one)
    with pytest.raises(DataError) as err:
        RldsReader(folder).splits()
    message = str(err.value)
    assert BRIDGE_SHARD in message and "record 1" in message and "'steps/action'" in message
    assert "125 values, expected 126" in message


def test_wrong_list_kind_is_reported(tmp_path):
    folder = _copy_bridge(tmp_path)

    def as_floats(i, features):
        flag = features["steps/is_first"]
        features["steps/is_first"] = type(flag)("float_list", flag.values.astype(np.float32))

    _rewrite_records(folder, as_floats)
    with pytest.raises(
        DataError, match=r"'steps/is_first': stored as float_list, expected int64_list"
    ):
        RldsReader(folder).splits()


def test_a_record_rewritten_after_indexing_is_detected(tmp_path):
    folder = _copy_bridge(tmp_path)
    reader = RldsReader(folder)
    refs = reader.splits()["train"]
    (folder / BRIDGE_SHARD).write_bytes(b"")
    with pytest.raises(DataError, match="end of file"):
        reader.read(refs[0])


def test_bad_jpeg_fails_only_when_decoded(tmp_path):
    folder = _copy_bridge(tmp_path)

    def garble(i, features):
        image = features["steps/observation/image_1"]
        image.values[3] = b"not a jpeg"

    _rewrite_records(folder, garble)
    reader = RldsReader(folder)
    ep = reader.read(reader.splits()["train"][0])
    assert ep.images["observation/image_1"][2].shape == (64, 64, 3)
    with pytest.raises(DataError, match=r"image_1.*frame 3.*cannot decode"):
        ep.images["observation/image_1"][3]


def _edit_json(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def test_unsupported_tensor_encoding_is_reported_not_a_refusal(tmp_path):
    """A feature the reader cannot decode leaves the rest readable; using it names the reason."""
    folder = _copy_bridge(tmp_path)

    def zlib(tree):
        steps = tree["featuresDict"]["features"]["steps"]["sequence"]["feature"]
        steps["featuresDict"]["features"]["action"]["tensor"]["encoding"] = "zlib"

    _edit_json(folder / "features.json", zlib)
    reader = RldsReader(folder)
    info = reader.features()["steps/action"]
    assert info.extra["status"] == "unused"
    assert info.extra["unused_reason"] == "not decoded by this reader: feature encoding 'zlib' (only 'none')"
    ep = reader.read(reader.splits()["train"][0])
    assert "action" not in ep.steps and ep.steps["observation/state"].shape == (ep.length, 7)
    with pytest.raises(
        DataError,
        match=r"bridge-train.tfrecord-00000-of-00001#record 0 .*key 'steps/action': the dataset "
        r"declares a float32 Tensor \[7\] in .*features.json, which is not decoded by this reader: "
        r"feature encoding 'zlib' \(only 'none'\); expected a Tensor / Scalar / Text feature",
    ):
        ep.step_field("action")


def test_missing_shard_and_wrong_shard_lengths(tmp_path):
    folder = _copy_bridge(tmp_path)
    _edit_json(folder / "dataset_info.json", lambda d: d["splits"][0].update(shardLengths=["4"]))
    with pytest.raises(DataError, match="3 records, dataset_info.json declares 4"):
        RldsReader(folder).splits()
    _edit_json(folder / "dataset_info.json", lambda d: d["splits"][0].update(shardLengths=["2"]))
    with pytest.raises(DataError, match=r"record 2 .*more records than the 2"):
        RldsReader(folder).splits()
    (folder / BRIDGE_SHARD).unlink()
    with pytest.raises(DataError, match="shard file missing"):
        RldsReader(folder).splits()
    reader = RldsReader(folder, skip_bad=True)
    assert reader.splits() == {"train": []} and len(reader.skips) == 1


def test_unfinished_write_folder_is_refused(tmp_path):
    folder = tmp_path / "bridge" / ".0.1.0.incomplete-1a2b3c"
    shutil.copytree(BRIDGE, folder, ignore=shutil.ignore_patterns(".*"))
    assert not RldsReader.can_read(folder)
    with pytest.raises(DataError, match="unfinished"):
        RldsReader(folder)


def test_missing_json_files(tmp_path):
    folder = _copy_bridge(tmp_path)
    (folder / "dataset_info.json").unlink()
    assert not RldsReader.can_read(folder)
    with pytest.raises(DataError, match=r"dataset_info.json: missing"):
        RldsReader(folder)


# -- frame reads by position -------------------------------------------------------------------


def test_a_cameras_second_read_fetches_only_the_frames_asked_for(monkeypatch):
    reader = RldsReader(BRIDGE)
    refs = reader.splits()["train"]
    first = {ref.index: {cam: reader.read_camera(ref, cam) for cam in reader.read(ref).images}
             for ref in refs}

    def no_record(*args, **kwargs):
        raise AssertionError("read the whole record again")

    monkeypatch.setattr(rlds_module, "read_record_at", no_record)
    for ref in refs:
        for camera, frames in first[ref.index].items():
            again = reader.read_camera(ref, camera)
            assert len(again) == len(frames) == ref.length
            assert again.where == frames.where
            assert [again.encoded(t) for t in range(ref.length)] == \
                   [frames.encoded(t) for t in range(ref.length)]
            np.testing.assert_array_equal(again[ref.length - 1], frames[ref.length - 1])


def test_frame_positions_are_forgotten_oldest_first(monkeypatch):
    monkeypatch.setattr(rlds_module, "FRAME_SPANS_KEPT", 1)
    reader = RldsReader(BRIDGE)
    a, b = reader.splits()["train"][:2]
    camera = next(iter(reader.read(a).images))
    expected = reader.read_camera(a, camera).encoded(0)
    reader.read_camera(b, camera)
    assert len(reader._frame_spans) == 1
    assert reader.read_camera(a, camera).encoded(0) == expected  # read again from the record


def test_a_shard_changed_after_its_frames_were_located_is_refused(tmp_path):
    folder = _copy_bridge(tmp_path)
    reader = RldsReader(folder)
    ref = reader.splits()["train"][0]
    camera = next(iter(reader.read(ref).images))
    reader.read_camera(ref, camera)
    frames = reader.read_camera(ref, camera)  # by position from now on
    assert frames.encoded(0)[:2] == b"\xff\xd8"
    shard = folder / BRIDGE_SHARD
    shard.write_bytes(shard.read_bytes() + b"\0" * 16)
    with pytest.raises(DataError, match="changed on disk after this process read it") as err:
        frames.encoded(0)
    assert str(shard) in str(err.value)
