"""RldsReader on the OXE fixtures written by tests/fixtures/rlds/make_oxe_fixtures.py (TFDS itself
wrote them; ``expected_oxe.json`` is TFDS's own read-back): berkeley_autolab_ur5 with its float32
``image_with_depth``, toto, nyu_door_opening_surprising_effectiveness, roboturk, and
``tfds_image_dtypes`` (float32 + uint16 Images and two features the reader cannot decode)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from xembody.cli.main import main
from xembody.data.alignment import AlignedActions
from xembody.data.episode import DataError
from xembody.data.formats.rlds import RldsReader
from xembody.data.formats.tfds_features import decode_tfds_image
from xembody.data.index import DatasetIndex
from xembody.data.registry import get_spec
from xembody.data.registry.spec import DatasetSpec, parse_signed_axes

RLDS = Path(__file__).resolve().parents[1] / "fixtures" / "rlds"
EXPECTED = json.loads((RLDS / "expected_oxe.json").read_text())["datasets"]
OXE = {  # fixture folder -> built-in spec
    "berkeley_autolab_ur5/0.1.0": "berkeley_autolab_ur5",
    "toto/0.1.0": "toto",
    "nyu_door_opening_surprising_effectiveness/0.1.0": "nyu_door_opening",
    "roboturk/0.1.0": "roboturk",
}
DTYPES = RLDS / "tfds_image_dtypes" / "1.0.0"


def _tfds_steps(folder: str, split: str, index: int, key: str) -> np.ndarray:
    return np.asarray(EXPECTED[folder]["decoded"][split][index]["actions"][key], dtype=np.float64)


@pytest.mark.parametrize("folder", sorted(OXE))
def test_oxe_fixture_opens_with_its_spec_and_reads_what_tfds_reads(folder):
    spec = get_spec(OXE[folder])
    assert spec.source.default_path == folder
    reader = RldsReader(RLDS / folder)
    splits = reader.splits()
    want = EXPECTED[folder]["splits"]
    assert sorted(splits) == sorted(want)
    for split, refs in splits.items():
        assert [r.length for r in refs] == want[split]["num_steps_per_episode"]
        for i, ref in enumerate(refs):
            ep = reader.read(ref)
            for key, values in EXPECTED[folder]["decoded"][split][i]["actions"].items():
                got = ep.steps[key]
                np.testing.assert_array_equal(got, np.asarray(values, got.dtype).reshape(got.shape))
            assert ep.language == want[split]["episodes"][i]["instruction"]
            for camera in spec.cameras:
                frame = ep.images[camera.key][0]
                assert frame.dtype == np.uint8
                assert list(frame.shape) == EXPECTED[folder]["features"][f"steps/{camera.key}"]["shape"]
                mean = want[split]["episodes"][i]["first_frame_mean"][camera.key]
                assert abs(float(frame.mean()) - mean) < 1.5  # JPEG decoders differ by ~1 level


@pytest.mark.parametrize("folder", sorted(OXE))
def test_oxe_unified_actions_are_aligned_from_the_tfds_values(folder):
    """Unified [T, 7]: position and rotation mapped by the spec's axes from what TFDS reads, and
    the scripted grasp (open before step T // 2, closed from it on) whatever the raw encoding."""
    spec = get_spec(OXE[folder])
    m = spec.manipulation
    reader = RldsReader(RLDS / folder)
    for split, refs in reader.splits().items():
        for i, ref in enumerate(refs):
            actions = AlignedActions.from_episode(reader.read(ref), spec).per_step
            assert actions.shape == (ref.length, 7) and actions.dtype == np.float32
            for part, cols in ((m.position, slice(0, 3)), (m.rotation, slice(3, 6))):
                raw = _tfds_steps(folder, split, i, part.key)[:, part.start:part.start + 3]
                index, sign = parse_signed_axes(part.axes, part.key)
                np.testing.assert_allclose(actions[:, cols], raw[:, index] * sign, rtol=1e-6,
                                           atol=1e-9)
            grasp = ref.length // 2
            want = np.where(np.arange(ref.length) < grasp, -1.0, 1.0)
            np.testing.assert_array_equal(actions[:, 6], want)


def test_oxe_fixtures_build_a_dataset_index_with_their_specs(tmp_path, monkeypatch):
    monkeypatch.setenv("XEMBODY_CACHE_DIR", str(tmp_path))
    for folder, name in OXE.items():
        index = DatasetIndex(get_spec(name), RLDS / folder, chunk_size=4, short_episodes="keep",
                             use_cache=False)
        entries = index.entries["train"] + index.entries["val"]
        assert entries and all(e.cameras == tuple(c.key for c in index.spec.cameras) for e in entries)


def test_ur5_float32_depth_is_unused_but_decodes_exactly_as_tfds():
    folder = "berkeley_autolab_ur5/0.1.0"
    reader = RldsReader(RLDS / folder)
    info = reader.features()["steps/observation/image_with_depth"]
    assert (info.dtype, info.shape, info.kind) == ("float32", (48, 64, 1), "image")
    assert info.extra["status"] == "unused" and info.extra["encoding_format"] == "png"
    for split, refs in reader.splits().items():
        for i, ref in enumerate(refs):
            ep = reader.read(ref)
            assert "observation/image_with_depth" not in ep.steps
            want = EXPECTED[folder]["decoded"][split][i]["observation/image_with_depth"]
            frames = reader.read_image_feature(ref, "observation/image_with_depth")
            depth = frames.decode_all()
            assert depth.dtype == np.float32 and depth.shape == (ref.length, 48, 64, 1)
            assert [hashlib.sha256(d.tobytes()).hexdigest() for d in depth] == want["sha256"]
            assert float(depth[0].astype(np.float64).sum()) == want["first_frame_sum"]
            assert depth.min() > 0.8 and depth.max() < 1.2  # metres, as written


def test_float32_and_uint16_images_round_trip_to_tfds_values():
    want = EXPECTED["tfds_image_dtypes/1.0.0"]["decoded"]["train"]
    reader = RldsReader(DTYPES)
    refs = reader.splits()["train"]
    assert len(refs) == len(want) == 2
    for ref, w in zip(refs, want):
        for key, dtype in (("observation/depth_f32", np.float32), ("observation/depth_u16", np.uint16)):
            frames = reader.read_image_feature(ref, key)
            arrays = frames.decode_all()
            assert arrays.dtype == dtype and arrays.shape == (ref.length, 12, 16, 1)
            assert [hashlib.sha256(a.tobytes()).hexdigest() for a in arrays] == w[key]["sha256"]
            np.testing.assert_array_equal(arrays[0][..., 0], np.asarray(w[key]["first_frame"], dtype))
    first = reader.read_image_feature(refs[0], "observation/depth_f32")
    assert np.signbit(first[0][0, 0, 0]) and first[0][0, 0, 0] == 0  # -0.0 kept bit-exactly
    assert 0 < first[1][0, 0, 0] < np.finfo(np.float32).tiny  # a subnormal, bit-exactly
    assert reader.read_image_feature(refs[0], "observation/depth_u16")[1][0, 0, 0] == 60001


def test_decoding_checks_the_encoding_against_the_declared_dtype():
    reader = RldsReader(DTYPES)
    ref = reader.splits()["train"][0]
    jpeg = reader.read_camera(ref, "observation/rgb").encoded(0)
    with pytest.raises(DataError, match=r"here: a float32 Image must be an 8-bit RGBA PNG"):
        decode_tfds_image(jpeg, "float32", (12, 16, 1), "here")
    png16 = reader.read_image_feature(ref, "observation/depth_u16").encoded(0)
    with pytest.raises(DataError, match=r"decoded uint16 image of shape \[12, 16, 1\], "
                                        r"features.json declares \[16, 12, 1\]"):
        decode_tfds_image(png16, "uint16", (16, 12, 1), "here")


def test_unreadable_features_not_used_by_the_spec_leave_the_dataset_readable():
    reader = RldsReader(DTYPES)
    unused = reader.unused_features()
    assert sorted(unused) == ["steps/observation/depth_f32", "steps/observation/depth_u16",
                              "steps/observation/packed", "steps/observation/points"]
    assert "encoding 'zlib'" in unused["steps/observation/packed"]
    assert "encoding 'bytes'" in unused["steps/observation/points"]
    ep = reader.read(reader.splits()["train"][1])
    assert sorted(ep.steps) == ["action", "is_first", "is_last", "is_terminal", "reward"]
    assert sorted(ep.images) == ["observation/rgb"]
    want = EXPECTED["tfds_image_dtypes/1.0.0"]["decoded"]["train"][1]["actions"]["action"]
    np.testing.assert_array_equal(ep.steps["action"], np.asarray(want, np.float32))
    with pytest.raises(DataError, match=r"key 'observation/packed': no Image step feature"):
        reader.read_image_feature(reader.splits()["train"][0], "observation/packed")
    with pytest.raises(DataError, match=r"record 1 .*key 'steps/observation/points'.*"
                                        r"encoding 'bytes' \(only 'none'\); expected a Tensor"):
        ep.step_field("observation/points")
    with pytest.raises(KeyError):  # a key that is not in the dataset at all stays a plain miss
        ep.steps["observation/nothing"]


def test_data_inspect_json_lists_the_unused_features(capsys):
    assert main(["data", "inspect", "--json", str(DTYPES)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["splits"]["train"]["num_episodes"] == 2
    unused = report["unused"]
    assert unused["steps/observation/depth_f32"]["dtype"] == "float32"
    assert unused["steps/observation/depth_f32"]["shape"] == [12, 16, 1]
    assert unused["steps/observation/depth_u16"]["dtype"] == "uint16"
    assert unused["steps/observation/packed"]["shape"] == [4]
    assert unused["steps/observation/points"]["shape"] == [-1, 2]
    assert "zlib" in unused["steps/observation/packed"]["reason"]
    assert "steps/observation/rgb" not in unused and "steps/action" not in unused
    assert report["features"]["steps/observation/packed"]["status"] == "unused"


def _dtypes_spec(tmp_path: Path, position: str, camera: str) -> DatasetSpec:
    text = f"""
name: dtypes_probe
format: rlds
domain: manipulation
robot: test
control_rate_hz: 10.0
description: probe
source: {{default_path: tfds_image_dtypes/1.0.0, version: 1.0.0}}
cameras:
  - {{key: {camera}, role: third_person}}
manipulation:
  position: {{key: {position}, start: 0, axes: [x, y, z]}}
  gripper: {{key: reward, mode: absolute, open_value: 0.0, closed_value: 1.0}}
"""
    path = tmp_path / "probe.yaml"
    path.write_text(text)
    return DatasetSpec.from_file(path)


def test_a_spec_using_an_unreadable_feature_gets_an_error_naming_file_key_and_expectation(
        tmp_path, monkeypatch):
    monkeypatch.setenv("XEMBODY_CACHE_DIR", str(tmp_path))
    spec = _dtypes_spec(tmp_path, "observation/packed", "observation/rgb")
    with pytest.raises(DataError) as err:
        DatasetIndex(spec, DTYPES, chunk_size=2, short_episodes="keep", use_cache=False)
    msg = str(err.value)
    assert "tfds_image_dtypes-train.tfrecord-00000-of-00001" in msg
    assert "key 'steps/observation/packed'" in msg and "features.json" in msg
    assert "encoding 'zlib'" in msg and "expected a Tensor / Scalar / Text feature with encoding 'none'" in msg

    spec = _dtypes_spec(tmp_path, "action", "observation/depth_f32")
    with pytest.raises(DataError) as err:
        DatasetIndex(spec, DTYPES, chunk_size=2, short_episodes="keep", use_cache=False)
    msg = str(err.value)
    assert "tfds_image_dtypes-train.tfrecord-00000-of-00001" in msg
    assert "key 'steps/observation/depth_f32'" in msg and "float32 Image" in msg
    assert "expected a uint8 Image feature [H, W, 3]" in msg

    reader = RldsReader(DTYPES)
    with pytest.raises(DataError, match=r"key 'steps/observation/depth_u16'.*expected a uint8 Image"):
        reader.read_camera(reader.splits()["train"][0], "observation/depth_u16")


def test_data_inspect_text_names_the_unused_features(capsys):
    assert main(["data", "inspect", str(RLDS / "berkeley_autolab_ur5" / "0.1.0")]) == 0
    out = capsys.readouterr().out
    assert "present but unused" in out
    assert "steps/observation/image_with_depth  float32 [48, 64, 1]" in out
