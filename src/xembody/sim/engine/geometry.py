"""Rotations as MuJoCo stores them: unit quaternions ``(w, x, y, z)`` and 3x3 matrices."""

from __future__ import annotations

import numpy as np

from xembody.sim.engine import mujoco


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation by ``|rotvec|`` radians about ``rotvec``."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = rotvec / angle
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def rotvec_from_quat(quat: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle in radians, angle in [0, pi]) of a unit quaternion."""
    quat = np.asarray(quat, dtype=float)
    quat = quat / np.linalg.norm(quat)
    if quat[0] < 0:
        quat = -quat
    sin_half = float(np.linalg.norm(quat[1:]))
    if sin_half < 1e-12:
        return np.zeros(3)
    angle = 2 * np.arctan2(sin_half, quat[0])
    return quat[1:] / sin_half * angle


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.asarray(mat, dtype=float).ravel())
    return out


def quat_from_yaw(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def look_at_xyaxes(pos, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """MJCF ``xyaxes`` of a camera at ``pos`` looking at ``target`` with ``up`` kept upright.

    A MuJoCo camera looks along its -z axis with +y up in the image and +x to the right.
    """
    forward = np.asarray(target, dtype=float) - np.asarray(pos, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=float))
    if np.linalg.norm(right) < 1e-9:  # looking straight along `up`: any right vector will do
        right = np.cross(forward, [1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    image_up = np.cross(right, forward)
    return np.concatenate([right, image_up])


def xyaxes_to_quat(xyaxes: np.ndarray) -> np.ndarray:
    x, y = np.asarray(xyaxes[:3], dtype=float), np.asarray(xyaxes[3:], dtype=float)
    z = np.cross(x, y)
    return mat_to_quat(np.stack([x, y, z], axis=1))


def wrap_angle(angle):
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def quat_z_to(direction: np.ndarray) -> np.ndarray:
    """Quaternion of the shortest rotation that turns +z onto ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    axis = np.cross([0.0, 0.0, 1.0], d)
    sin = float(np.linalg.norm(axis))
    cos = float(d[2])
    if sin < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if cos > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    return quat_from_rotvec(axis / sin * np.arctan2(sin, cos))


def yaw_of(mat: np.ndarray) -> float:
    """Heading (radians) of a frame's x axis projected on the ground plane."""
    return float(np.arctan2(mat[1, 0], mat[0, 0]))
