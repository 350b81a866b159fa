"""Check a registry spec's action alignment against the simulator, in the camera images.

For an arm and its spec, a unified command (+x forward, +y left) is turned into the arm's raw
action by inverting the spec's signed axis permutation (the spec alone decides the direction;
the simulator's own convention is not consulted), sent to the arm for a few steps, and the
motion is measured in the rendered images with segmentation masks:

- wrist camera: the scene must move right for +y and down for +x (the camera looks down
  with the gripper's forward direction up in the image);
- third-person camera: the gripper must move the way the camera's projection of the
  commanded direction says.

A wrong sign or a swapped axis in the spec fails the check.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from xembody.data.registry.spec import DatasetSpec, parse_signed_axes
from xembody.sim.engine import mujoco
from xembody.sim.manipulation.env import ManipulationEnv

AXES = {"x": 0, "y": 1, "z": 2}
WRIST_EXPECTED = {"x": (1.0, 0.0), "y": (0.0, 1.0)}  # (down, right) image direction of the scene


def raw_action_from_spec(spec: DatasetSpec, unified_motion, raw_magnitude) -> np.ndarray:
    """The 7-D raw action that ``spec`` maps onto ``unified_motion`` (6 numbers, any scale),
    gripper left open.

    ``raw_magnitude`` [6] sets the size in raw units per raw component (the spec declares
    directions, not units). The spec must read all parts from one 7-D ``action`` field.
    """
    manip = spec.manipulation
    raw = np.zeros(7)
    for part, offset in ((manip.position, 0), (manip.rotation, 3)):
        if part is None:
            continue
        index, sign = parse_signed_axes(part.axes, f"{spec.name}: {part.key} axes")
        for i in range(3):  # unified[i] = sign[i] * raw[index[i]]
            slot = part.start + index[i]
            raw[slot] = sign[i] * unified_motion[offset + i] * raw_magnitude[slot]
    gripper = manip.gripper
    if gripper is not None:
        keep = (gripper.open_value + gripper.closed_value) / 2
        raw[gripper.index if gripper.index is not None else 6] = (
            gripper.open_value if gripper.mode == "absolute" else keep)
    return raw.astype(np.float32)


@dataclass
class FrameCheck:
    """One measured command: the image motion (pixels, down and right) and its verdict."""

    embodiment: str
    spec: str
    camera: str
    axis: str
    shift: tuple[float, float]
    expected: tuple[float, float]
    cosine: float
    ok: bool

    def to_json(self) -> dict:
        return asdict(self)


def _project(env, camera: str, points: np.ndarray) -> np.ndarray:
    """Pixel (row, col) of world points [N, 3] in ``camera`` at the env's image size."""
    cam = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    pos, mat = env.data.cam_xpos[cam], env.data.cam_xmat[cam].reshape(3, 3)
    local = (points - pos) @ mat
    height, width = env.image_size
    focal = (height / 2) / np.tan(np.radians(env.model.cam_fovy[cam]) / 2)
    depth = -local[:, 2]
    return np.stack([height / 2 - focal * local[:, 1] / depth,
                     width / 2 + focal * local[:, 0] / depth], axis=1)


def _centroids(env, camera: str, groups: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Pixel centroid of each geom group that is in view and clear of the image border."""
    height, width = env.image_size
    ids = env.renderers.geom_ids(env.data, camera, height, width)
    out = {}
    for name, geoms in groups.items():
        mask = np.isin(ids, geoms)
        if mask.sum() < 4 or mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any():
            continue
        rows, cols = np.nonzero(mask)
        out[name] = np.array([rows.mean(), cols.mean()])
    return out


def check_frames(embodiment: str, spec: DatasetSpec, *, image_size: int = 96, steps: int = 3,
                 seed: int = 0) -> list[FrameCheck]:
    """Command unified +x and +y through ``spec`` on ``embodiment``; one result per camera
    and axis."""
    env = ManipulationEnv(embodiment, "cluttered_grasp", image_size=(image_size, image_size),
                          randomize=False, goal_images=False, terminate_on_success=False)
    magnitude = 0.6 * env.action_space.high[:6]
    objects = {name: env.object_geoms(name) for name in env.object_names}
    gripper = {"gripper": env.gripper_geoms()}
    results = []
    try:
        for axis in ("x", "y"):
            command = np.zeros(6)
            command[AXES[axis]] = 1.0
            raw = raw_action_from_spec(spec, command, magnitude)
            for camera in env.arm.roles:
                # gripper square to the base: the wrist image's up is then exactly +x
                env.reset(seed=seed, options={"yaw": 0.0})
                groups = objects if camera == "wrist" else gripper
                tcp_before = env.tcp_pose()[0]
                before = _centroids(env, camera, groups)
                for _ in range(steps):
                    env.step(raw)
                after = _centroids(env, camera, groups)
                common = sorted(set(before) & set(after))
                if not common:
                    raise RuntimeError(f"{embodiment}: nothing to track in the {camera} image")
                shift = np.median([after[k] - before[k] for k in common], axis=0)
                if camera == "wrist":
                    expected = np.array(WRIST_EXPECTED[axis])
                else:
                    step = np.zeros(3)
                    step[AXES[axis]] = 0.03
                    ends = _project(env, camera, np.stack([tcp_before, tcp_before + step]))
                    expected = ends[1] - ends[0]
                    expected /= np.linalg.norm(expected)
                cosine = float(shift @ expected / max(np.linalg.norm(shift), 1e-9))
                results.append(FrameCheck(embodiment, spec.name, camera, axis,
                                          (float(shift[0]), float(shift[1])),
                                          (float(expected[0]), float(expected[1])), cosine,
                                          bool(cosine > 0.9 and np.linalg.norm(shift) > 1.0)))
    finally:
        env.close()
    return results
