"""Alignment: known motions for every axis convention give the same unified actions."""

import numpy as np
import pytest

from xembody.config import ConfigError, from_dict
from xembody.data.alignment import (
    AlignedActions,
    manipulation_actions,
    unified_to_navigation,
    waypoint_deltas,
)
from xembody.data.episode import DataError, Episode
from xembody.data.registry.spec import DatasetSpec, parse_signed_axes


def arm_spec(position=None, rotation=None, gripper=None, name="arm"):
    return from_dict(DatasetSpec, {
        "name": name, "format": "rlds", "domain": "manipulation", "robot": "test arm",
        "control_rate_hz": 5.0, "cameras": [{"key": "image", "role": "wrist"}],
        "source": {"default_path": "x"},
        "manipulation": {"position": position, "rotation": rotation, "gripper": gripper},
    })


def nav_spec(spacing=0.5):
    return from_dict(DatasetSpec, {
        "name": "nav", "format": "gnm", "domain": "navigation", "robot": "test base",
        "control_rate_hz": 4.0, "cameras": [{"key": "image", "role": "forward"}],
        "source": {"default_path": "x"}, "navigation": {"metric_waypoint_spacing": spacing},
    })


def episode(**steps):
    length = len(next(iter(steps.values())))
    return Episode(episode_id="e0", split="train", length=length, steps=steps, source="mem.tfrecord")


def test_identity_mapping_keeps_every_axis():
    unified = np.eye(3, dtype=np.float32).repeat(2, axis=0)  # +x, +x, +y, +y, +z, +z
    raw = np.concatenate([unified, -unified, np.ones((6, 1))], axis=1).astype(np.float32)
    spec = arm_spec({"key": "action"}, {"key": "action", "start": 3},
                    {"key": "action", "index": 6, "open_value": 1.0, "closed_value": 0.0})
    out = manipulation_actions(episode(action=raw), spec)
    np.testing.assert_allclose(out[:, :3], unified)
    np.testing.assert_allclose(out[:, 3:6], -unified)
    np.testing.assert_allclose(out[:, 6], -1.0)  # raw 1 = open -> unified -1


def test_swapped_and_flipped_dataset_matches_after_mapping():
    rng = np.random.default_rng(0)
    unified = rng.normal(size=(20, 3)).astype(np.float32)
    # a robot whose x is our -y and whose y is our -x, z down
    raw = np.stack([-unified[:, 1], -unified[:, 0], -unified[:, 2]], axis=1)
    spec = arm_spec({"key": "world_vector", "axes": ["-y", "-x", "-z"]})
    out = manipulation_actions(episode(world_vector=raw), spec)
    np.testing.assert_allclose(out[:, :3], unified, rtol=1e-6)
    reference = manipulation_actions(episode(world_vector=unified), arm_spec({"key": "world_vector"}))
    np.testing.assert_allclose(out, reference, rtol=1e-6)


def test_absolute_poses_become_deltas_and_euler_wraps():
    pose = np.array([[0, 0, 0, 3.10], [0.1, 0, 0, -3.10], [0.1, 0.2, 0, -3.0]])
    spec = arm_spec({"key": "pose", "mode": "absolute"}, {"key": "pose", "start": 1, "mode": "absolute",
                                                           "axes": ["z", "x", "y"]})
    out = manipulation_actions(episode(pose=np.pad(pose, ((0, 0), (0, 1)))), spec)
    np.testing.assert_allclose(out[:, :3], [[0.1, 0, 0], [0, 0.2, 0], [0, 0, 0]], atol=1e-6)
    # rotation component "z" of the source slice [1:4] is pose[:, 3]: 3.10 -> -3.10 is +0.083 rad
    np.testing.assert_allclose(out[0, 3], 2 * np.pi - 6.2, atol=1e-5)
    np.testing.assert_allclose(out[2], 0.0)


@pytest.mark.parametrize("raw, open_v, closed_v, mode, expected", [
    ([1, 1, 0, 0], 1.0, 0.0, "absolute", [-1, -1, 1, 1]),           # bridge: 1 open .. 0 closed
    ([-1, -1, 1, 1], -1.0, 1.0, "absolute", [-1, -1, 1, 1]),        # viola: -1 open, +1 close
    ([1, 0, -1], 1.0, -1.0, "absolute", [-1, 0, 1]),               # taco: 1 open, -1 close
    ([0, 0, 1, 0, 0], -1.0, 1.0, "relative", [-1, -1, 1, 1, 1]),    # jaco: +1 on the grasp step only
    ([0, 0, 1, 1, -1, 0], -1.0, 1.0, "relative", [-1, -1, 1, 1, -1, -1]),  # RT-1 style commands
    ([0, 0, 0], -1.0, 1.0, "relative", [-1, -1, -1]),                # never commanded: open
])
def test_gripper_conventions(raw, open_v, closed_v, mode, expected):
    spec = arm_spec(gripper={"key": "g", "mode": mode, "open_value": open_v, "closed_value": closed_v})
    out = manipulation_actions(episode(g=np.asarray(raw, dtype=np.float32)), spec)
    np.testing.assert_allclose(out[:, 6], expected)
    np.testing.assert_allclose(out[:, :6], 0.0)


def test_bool_gripper_field():
    spec = arm_spec(gripper={"key": "open_gripper", "open_value": 1.0, "closed_value": 0.0})
    out = manipulation_actions(episode(open_gripper=np.array([True, False])), spec)
    np.testing.assert_allclose(out[:, 6], [-1, 1])


def test_nan_action_names_key_and_step():
    raw = np.zeros((5, 3), dtype=np.float32)
    raw[3, 1] = np.nan
    with pytest.raises(DataError, match=r"mem.tfrecord: episode e0: key 'world_vector'.*step 3"):
        manipulation_actions(episode(world_vector=raw), arm_spec({"key": "world_vector"}))


def test_missing_key_and_short_vector_are_named():
    with pytest.raises(DataError, match="key 'nope'.*missing step field; available: \\['action'\\]"):
        manipulation_actions(episode(action=np.zeros((3, 7))), arm_spec({"key": "nope"}))
    with pytest.raises(DataError, match="at least 6 components"):
        manipulation_actions(episode(action=np.zeros((3, 4))), arm_spec({"key": "action", "start": 3}))


def test_two_axes_onto_one_is_rejected():
    with pytest.raises(ConfigError, match="maps two unified axes onto source axis 'x'"):
        arm_spec({"key": "action", "axes": ["x", "-x", "z"]})
    with pytest.raises(ConfigError, match="'w' is not one of"):
        parse_signed_axes(["x", "w", "z"], "axes")


def straight_line(yaw, direction, steps=10, step=0.5):
    """A robot with constant heading ``yaw`` moving ``step`` m per step along world angle ``direction``."""
    t = np.arange(steps)[:, None]
    pos = t * step * np.array([[np.cos(direction), np.sin(direction)]])
    return pos, np.full(steps, yaw)


@pytest.mark.parametrize("yaw", [0.0, 0.7, np.pi / 2, -2.5, np.pi])
def test_navigation_forward_is_minus_z_and_left_is_plus_y(yaw):
    spec = nav_spec(spacing=0.5)
    pos, yaws = straight_line(yaw, yaw)  # driving forward
    chunk, pad = AlignedActions.from_episode(episode(position=pos, yaw=yaws), spec).chunk(0, 4)
    np.testing.assert_allclose(chunk[:, 2], -1.0, atol=1e-6)  # 0.5 m / 0.5 m spacing, into the image
    np.testing.assert_allclose(np.delete(chunk, 2, axis=1), 0.0, atol=1e-6)
    assert not pad.any()
    pos, yaws = straight_line(yaw, yaw + np.pi / 2)  # sliding to the robot's left
    chunk, _ = AlignedActions.from_episode(episode(position=pos, yaw=yaws), spec).chunk(0, 4)
    np.testing.assert_allclose(chunk[:, 1], 1.0, atol=1e-6)
    np.testing.assert_allclose(np.delete(chunk, 1, axis=1), 0.0, atol=1e-6)


def test_navigation_chunk_is_in_the_frame_of_t_and_pads_with_zero_motion():
    # drive 1 m east, then turn left and drive north; at t=0 (facing east) the later
    # deltas point left (+y), in the frame of t, not of each step
    pos = np.array([[0, 0], [1, 0], [1, 1], [1, 2]], dtype=np.float64)
    yaw = np.array([0, np.pi / 2, np.pi / 2, np.pi / 2])
    aligned = AlignedActions.from_episode(episode(position=pos, yaw=yaw), nav_spec(spacing=1.0))
    chunk, pad = aligned.chunk(0, 5)
    np.testing.assert_allclose(chunk[:3, [1, 2]], [[0, -1], [1, 0], [1, 0]], atol=1e-9)
    np.testing.assert_array_equal(pad, [False, False, False, True, True])
    np.testing.assert_allclose(chunk[3:], 0.0)
    # summing the deltas back gives the waypoints in the robot frame
    np.testing.assert_allclose(np.cumsum(unified_to_navigation(chunk[:3], 1.0), axis=0),
                               [[1, 0], [1, 1], [1, 2]], atol=1e-9)
    np.testing.assert_allclose(waypoint_deltas(pos, yaw, 1, 2), [[1, 0], [1, 0]], atol=1e-9)


def test_manipulation_chunk_pads_with_last_gripper_in_raw_space():
    raw = np.zeros((3, 7), dtype=np.float32)
    raw[:, 0] = [0.1, 0.2, 0.3]
    raw[:, 6] = [1, 1, 0]  # ends closed
    spec = arm_spec({"key": "a"}, None, {"key": "a", "index": 6, "open_value": 1, "closed_value": 0})
    chunk, pad = AlignedActions.from_episode(episode(a=raw), spec).chunk(1, 4)
    np.testing.assert_allclose(chunk[:, 0], [0.2, 0.3, 0, 0], rtol=1e-6)
    np.testing.assert_allclose(chunk[:, 6], [-1, 1, 1, 1])
    np.testing.assert_array_equal(pad, [False, False, True, True])


def test_chunk_sideways_sums_each_chunks_labelled_sideways_motion():
    # the L-shaped drive above: from t=0 (facing east) the chunk ends 2 m to the left
    pos = np.array([[0, 0], [1, 0], [1, 1], [1, 2]], dtype=np.float64)
    yaw = np.array([0, np.pi / 2, np.pi / 2, np.pi / 2])
    aligned = AlignedActions(4, positions=pos, yaw=yaw, spacing=0.5)
    np.testing.assert_allclose(aligned.chunk_sideways(5), [4.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(aligned.chunk_sideways(2), [2.0, 0.0, 0.0], atol=1e-9)
    # a random wander with drift marks: the same as summing every chunk, drift cuts included
    rng = np.random.default_rng(3)
    n = 40
    yaw = np.cumsum(rng.normal(0, 0.3, n))
    pos = np.cumsum(np.stack([np.cos(yaw), np.sin(yaw)], -1) * 0.2, axis=0)
    aligned = AlignedActions(n, positions=pos, yaw=yaw, spacing=0.2, drift=rng.random(n) < 0.15)
    for imitate in (False, True):
        reference = [aligned.chunk(t, 6, imitate)[0][:, 1].sum() for t in range(n - 1)]
        np.testing.assert_allclose(aligned.chunk_sideways(6, imitate), reference, atol=1e-5)
    assert not np.allclose(aligned.chunk_sideways(6, False), aligned.chunk_sideways(6, True))
    with pytest.raises(ValueError, match="only navigation"):
        AlignedActions(3, per_step=np.zeros((3, 7))).chunk_sideways(2)
