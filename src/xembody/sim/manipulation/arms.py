"""The simulated arms: one reference arm (``widowx``) and three stand-ins for Open X-Embodiment
datasets, each with its own build, colours, table, cameras, control rate and RAW action
convention.

Control (all arms): the gripper is a free body welded to a mocap target by a soft weld
constraint, and each control step moves the target by the commanded end-effector delta,
interpolated over the physics steps. The links of the arm are drawn for looks only: mocap
capsules placed by a two-link inverse kinematics on the gripper's actual pose, without
collisions. Why: a delta end-effector controller is what the datasets record, the mocap weld
reproduces its behaviour exactly and cheaply at any control rate, and a joint-level arm would
add IK failures and joint limits that the policy under test never sees. Only the gripper
(fingers, rail, wrist housing) touches the world; its contacts with the table and the
fixtures are reported as collisions.

Raw action conventions are written here as the arm's own frame (where each raw axis points,
in the unified frame: x forward/away from the base, y left, z up), its units and its gripper
code. They are deliberately NOT derived from the registry specs in ``registry/specs/sim_*.yaml``:
the specs are independent declarations, and the tests check the two agree, on the numbers and
in the camera images.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from xembody.sim.engine import mujoco
from xembody.sim.engine.geometry import look_at_xyaxes
from xembody.sim.engine.mjcf import Mjcf, sub

AXIS_INDEX = {"x": 0, "y": 1, "z": 2}

# Gripper geometry (metres, gripper frame: origin at the tool centre point between the finger
# pads, z up along the wrist, fingers opening along y). The middle stays open above the
# fingers so that a wrist camera on the axis sees down between them.
FINGER_HALF = (0.011, 0.005, 0.022)  # x, y (thickness), z
FINGER_Z = 0.010  # finger pad centre above the TCP: tips 12 mm below the TCP
FINGER_TIP_BELOW_TCP = FINGER_HALF[2] - FINGER_Z
KNUCKLE_HALF = (0.011, 0.005, 0.019)  # finger part above the pad, up to the rail
FINGER_OPEN_MAX = 0.045  # inner face distance from the centre line, fully open
FINGER_CLOSED = 0.002
RAIL_POS = (-0.017, 0.0, 0.082)  # the bar the fingers slide on: behind and above them, out of
# the view of a wrist camera under it
RAIL_HALF = (0.006, 0.064, 0.012)
HOUSING_HALF = (0.024, 0.017)  # wrist housing cylinder (radius, half height) on the axis
GRIPPER_TOP = 0.107  # top of the wrist housing above the TCP (the arm's flange)


def gripper_parts(gap: float) -> list[tuple[tuple[float, float], tuple[float, float], float]]:
    """The gripper seen from above with the fingers ``gap`` apart: ``(centre_xy, half_xy,
    bottom_z)`` boxes in the gripper frame, bottoms relative to the TCP (for grasp planning)."""
    finger_y = gap / 2 + FINGER_HALF[1]
    fingers = [((0.0, s * finger_y), FINGER_HALF[:2], -FINGER_TIP_BELOW_TCP) for s in (-1, 1)]
    rail = ((RAIL_POS[0], RAIL_POS[1]), RAIL_HALF[:2], RAIL_POS[2] - RAIL_HALF[2])
    housing = ((0.0, 0.0), (HOUSING_HALF[0], HOUSING_HALF[0]), GRIPPER_TOP - 2 * HOUSING_HALF[1])
    return [*fingers, rail, housing]


def signed_axes_matrix(axes: tuple[str, str, str]) -> np.ndarray:
    """Matrix ``F`` with ``raw = F @ unified`` for ``axes[i]`` = the unified axis raw axis i
    points along (``("y", "-x", "z")``: raw x points left, raw y backwards, raw z up)."""
    matrix = np.zeros((3, 3))
    for i, entry in enumerate(axes):
        matrix[i, AXIS_INDEX[entry.lstrip("-")]] = -1.0 if entry.startswith("-") else 1.0
    if sorted(np.abs(matrix).argmax(axis=1)) != [0, 1, 2]:
        raise ValueError(f"{axes} is not a signed permutation of x, y, z")
    return matrix


@dataclass(frozen=True)
class GripperCode:
    """How the raw gripper value encodes the gripper.

    ``absolute``: the raw value is the commanded opening, ``open_value`` fully open,
    ``closed_value`` fully closed, linear in between. ``relative``: the raw value is an event,
    ``closed_value`` = close now, ``open_value`` = open now, anything between = keep.
    """

    mode: Literal["absolute", "relative"]
    open_value: float
    closed_value: float


@dataclass(frozen=True)
class ActionConvention:
    """An arm's raw 7-D action ``[p0, p1, p2, r0, r1, r2, g]``.

    Attributes:
        position_axes: where raw position axes 0, 1, 2 point, in unified terms.
        rotation_axes: the same for the rotation-vector components.
        position_scale: raw units per metre of end-effector motion.
        rotation_scale: raw units per radian.
        clip: raw motion components are clipped to ``[-clip, clip]`` (None: no clip).
        gripper: the gripper code.
    """

    position_axes: tuple[str, str, str]
    rotation_axes: tuple[str, str, str]
    position_scale: float
    rotation_scale: float
    gripper: GripperCode
    clip: float | None = None

    def to_raw(self, unified: np.ndarray, gripper_state: float) -> np.ndarray:
        """Unified 7-D action (metres, radians, gripper -1 open .. +1 closed) -> raw float32.

        ``gripper_state`` is the arm's current unified gripper state (for relative codes).
        """
        unified = np.asarray(unified, dtype=np.float64)
        raw = np.empty(7)
        raw[:3] = signed_axes_matrix(self.position_axes) @ unified[:3] * self.position_scale
        raw[3:6] = signed_axes_matrix(self.rotation_axes) @ unified[3:6] * self.rotation_scale
        if self.clip is not None:
            raw[:6] = np.clip(raw[:6], -self.clip, self.clip)
        g = float(np.clip(unified[6], -1.0, 1.0))
        code = self.gripper
        if code.mode == "absolute":
            raw[6] = code.open_value + (g + 1.0) / 2.0 * (code.closed_value - code.open_value)
        else:
            want_closed, is_closed = g > 0.0, gripper_state > 0.0
            if want_closed == is_closed:
                raw[6] = (code.open_value + code.closed_value) / 2.0
            else:
                raw[6] = code.closed_value if want_closed else code.open_value
        return raw.astype(np.float32)

    def to_unified(self, raw: np.ndarray, gripper_state: float) -> np.ndarray:
        """Raw 7-D action -> unified 7-D action; the gripper entry is the new gripper state."""
        raw = np.asarray(raw, dtype=np.float64)
        if raw.shape != (7,):
            raise ValueError(f"expected a raw 7-D action, got shape {list(raw.shape)}")
        unified = np.empty(7)
        unified[:3] = signed_axes_matrix(self.position_axes).T @ raw[:3] / self.position_scale
        unified[3:6] = signed_axes_matrix(self.rotation_axes).T @ raw[3:6] / self.rotation_scale
        code = self.gripper
        fraction = (raw[6] - code.open_value) / (code.closed_value - code.open_value)
        if code.mode == "absolute":
            unified[6] = float(np.clip(2.0 * fraction - 1.0, -1.0, 1.0))
        elif fraction >= 0.75:
            unified[6] = 1.0
        elif fraction <= 0.25:
            unified[6] = -1.0
        else:
            unified[6] = gripper_state
        return unified


@dataclass(frozen=True)
class CameraMount:
    """A camera of an arm.

    ``role`` ``wrist``: ``pos`` and ``target`` are in the gripper frame (metres from the TCP;
    x forward, z up) and the image's up is the gripper's forward direction. ``third_person``:
    world coordinates, image up is world up. ``key`` is the RLDS observation key.
    """

    role: Literal["wrist", "third_person"]
    key: str
    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float
    jitter_pos: float = 0.01
    jitter_angle: float = 0.02


@dataclass(frozen=True)
class ArmLook:
    """Colours and build of an arm and its table."""

    link_rgba: tuple[float, float, float, float]
    joint_rgba: tuple[float, float, float, float]
    palm_rgba: tuple[float, float, float, float]
    finger_rgba: tuple[float, float, float, float]
    link_radius: float
    upper_arm: float
    forearm: float
    wrist_link: float
    shoulder: tuple[float, float, float]  # shoulder joint position (world)
    table_rgb: tuple[float, float, float]
    table_textures: tuple[str, ...]  # names in scenes.TABLE_TEXTURES
    table_extent: tuple[float, float, float, float]  # x0, x1, y0, y1 of the table top


@dataclass(frozen=True)
class Embodiment:
    """One simulated arm: its build, cameras, control rate and raw action convention."""

    name: str
    description: str
    control_rate_hz: float
    convention: ActionConvention
    cameras: tuple[CameraMount, ...]
    look: ArmLook
    stands_in_for: str = ""
    # unified motion limits per control step, before conversion
    max_step_m: float = 0.05
    max_step_rad: float = 0.3
    workspace: tuple[tuple[float, float], ...] = field(
        default=((0.10, 0.65), (-0.35, 0.35), (-0.03, 0.40)))

    def camera(self, role: str) -> CameraMount:
        for mount in self.cameras:
            if mount.role == role:
                return mount
        raise KeyError(f"{self.name} has no {role} camera; it has {[c.role for c in self.cameras]}")

    @property
    def roles(self) -> list[str]:
        return [c.role for c in self.cameras]


def _wrist(fovy: float, pos=(0.0, 0.0, 0.066), target=(0.0, 0.0, -0.2)) -> CameraMount:
    return CameraMount("wrist", "wrist_image", pos, target, fovy, jitter_pos=0.003,
                       jitter_angle=0.015)


EMBODIMENTS: dict[str, Embodiment] = {
    e.name: e
    for e in (
        Embodiment(
            name="widowx",
            description="6-DoF WidowX-like arm with a parallel gripper, wrist camera looking down "
                        "at the fingers and an over-the-shoulder camera (the project's own setup)",
            stands_in_for="the paper's own WidowX 250S data (Bridge-like conventions)",
            control_rate_hz=5.0,
            convention=ActionConvention(
                position_axes=("x", "y", "z"), rotation_axes=("x", "y", "z"),
                position_scale=1.0, rotation_scale=1.0,
                gripper=GripperCode("absolute", open_value=1.0, closed_value=0.0)),
            cameras=(
                _wrist(90.0),
                CameraMount("third_person", "image", (-0.08, 0.3, 0.55), (0.38, -0.03, 0.0), 55.0),
            ),
            look=ArmLook(
                link_rgba=(0.07, 0.07, 0.08, 1), joint_rgba=(0.25, 0.25, 0.27, 1),
                palm_rgba=(0.1, 0.1, 0.11, 1), finger_rgba=(0.55, 0.55, 0.58, 1),
                link_radius=0.018, upper_arm=0.30, forearm=0.30, wrist_link=0.07,
                shoulder=(0.0, 0.0, 0.12), table_rgb=(0.74, 0.6, 0.44),
                table_textures=("tiles", "plain", "checker"),
                table_extent=(-0.12, 0.75, -0.5, 0.5)),
        ),
        Embodiment(
            name="google_robot",
            description="tall mobile-manipulator-like arm with thick white links at a counter, "
                        "head camera only (no wrist view), slow 3 Hz control",
            stands_in_for="fractal20220817_data (RT-1)",
            control_rate_hz=3.0,
            convention=ActionConvention(
                position_axes=("y", "-x", "z"), rotation_axes=("y", "-x", "z"),
                position_scale=1.0, rotation_scale=1.0,
                gripper=GripperCode("absolute", open_value=0.0, closed_value=1.0)),
            cameras=(
                CameraMount("third_person", "image", (-0.22, 0.02, 0.82), (0.4, 0.0, 0.0), 50.0),
            ),
            look=ArmLook(
                link_rgba=(0.92, 0.92, 0.9, 1), joint_rgba=(0.12, 0.12, 0.12, 1),
                palm_rgba=(0.85, 0.85, 0.85, 1), finger_rgba=(0.15, 0.15, 0.15, 1),
                link_radius=0.036, upper_arm=0.34, forearm=0.32, wrist_link=0.08,
                shoulder=(-0.02, -0.3, 0.34), table_rgb=(0.86, 0.85, 0.8),
                table_textures=("plain", "dots"),
                table_extent=(-0.05, 0.8, -0.55, 0.55)),
        ),
        Embodiment(
            name="jaco",
            description="slim dark 6-DoF arm on a dark wooden table, wrist camera and a camera "
                        "facing the robot from the front-left; 10 Hz; raw frame turned 180 deg, "
                        "centimetres and degrees, gripper as open/close events",
            stands_in_for="jaco_play",
            control_rate_hz=10.0,
            convention=ActionConvention(
                position_axes=("-x", "-y", "z"), rotation_axes=("-x", "-y", "z"),
                position_scale=100.0, rotation_scale=float(np.degrees(1.0)),
                gripper=GripperCode("relative", open_value=-1.0, closed_value=1.0)),
            cameras=(
                _wrist(80.0, pos=(-0.008, 0.0, 0.07), target=(0.03, 0.0, -0.15)),
                CameraMount("third_person", "image", (0.9, 0.42, 0.46), (0.3, 0.0, 0.1), 52.0),
            ),
            look=ArmLook(
                link_rgba=(0.18, 0.2, 0.27, 1), joint_rgba=(0.7, 0.72, 0.75, 1),
                palm_rgba=(0.2, 0.22, 0.28, 1), finger_rgba=(0.05, 0.05, 0.05, 1),
                link_radius=0.02, upper_arm=0.32, forearm=0.31, wrist_link=0.07,
                shoulder=(-0.02, 0.0, 0.16), table_rgb=(0.36, 0.25, 0.17),
                table_textures=("tiles", "checker"),
                table_extent=(-0.1, 0.75, -0.5, 0.5)),
        ),
        Embodiment(
            name="franka",
            description="white 7-DoF-like arm with black joints on a grey-blue bench, wide-angle "
                        "wrist camera and a front agent-view camera; 8 Hz; raw frame with z "
                        "pointing down (x right, y backwards), motion normalized to +-1 per "
                        "2.5 cm / 0.1 rad",
            stands_in_for="viola",
            control_rate_hz=8.0,
            convention=ActionConvention(
                position_axes=("-y", "-x", "-z"), rotation_axes=("-y", "-x", "-z"),
                position_scale=40.0, rotation_scale=10.0, clip=1.0,
                gripper=GripperCode("absolute", open_value=-1.0, closed_value=1.0)),
            cameras=(
                _wrist(100.0, pos=(0.006, 0.008, 0.062), target=(0.015, 0.0, -0.15)),
                CameraMount("third_person", "image", (1.0, -0.06, 0.5), (0.3, 0.0, 0.1), 50.0),
            ),
            look=ArmLook(
                link_rgba=(0.95, 0.95, 0.95, 1), joint_rgba=(0.08, 0.08, 0.08, 1),
                palm_rgba=(0.9, 0.9, 0.9, 1), finger_rgba=(0.6, 0.62, 0.65, 1),
                link_radius=0.03, upper_arm=0.32, forearm=0.32, wrist_link=0.09,
                shoulder=(-0.04, 0.0, 0.2), table_rgb=(0.45, 0.5, 0.56),
                table_textures=("dots", "plain"),
                table_extent=(-0.1, 0.78, -0.52, 0.52)),
        ),
    )
}


def get_embodiment(name: str) -> Embodiment:
    try:
        return EMBODIMENTS[name]
    except KeyError:
        raise KeyError(f"unknown embodiment '{name}'; known: {sorted(EMBODIMENTS)}") from None


ARM_LINKS = ("arm_upper", "arm_fore", "arm_wrist")


def arm_handles(model) -> dict:
    """MuJoCo ids of the parts :func:`build_arm` creates, for the envs that drive the arm:
    ``gripper`` (body), ``gripper_qpos``, ``target_mocap``, ``link_mocap`` (per drawn link),
    ``fingers`` (actuator), ``finger_qpos`` and ``finger_geoms`` (left, right)."""
    name = lambda kind, n: mujoco.mj_name2id(model, kind, n)  # noqa: E731
    body = mujoco.mjtObj.mjOBJ_BODY
    gripper = name(body, "gripper")
    sides = ("left", "right")
    return {
        "gripper": gripper,
        "gripper_qpos": model.jnt_qposadr[model.body_jntadr[gripper]],
        "target_mocap": model.body_mocapid[name(body, "ee_target")],
        "link_mocap": {n: model.body_mocapid[name(body, n)] for n in ARM_LINKS},
        "fingers": name(mujoco.mjtObj.mjOBJ_ACTUATOR, "fingers"),
        "finger_qpos": [model.jnt_qposadr[name(mujoco.mjtObj.mjOBJ_JOINT, f"finger_{s}")]
                        for s in sides],
        "finger_geoms": [name(mujoco.mjtObj.mjOBJ_GEOM, f"finger_{s}") for s in sides],
    }


def build_arm(mjcf: Mjcf, arm: Embodiment) -> None:
    """Add the gripper (welded to the mocap ``ee_target``), the drawn arm and the cameras."""
    look = arm.look
    world = mjcf.worldbody
    start = (0.25, 0.0, 0.2)
    sub(world, "body", name="ee_target", mocap=True, pos=start)
    gripper = sub(world, "body", name="gripper", pos=start, gravcomp=1)
    sub(gripper, "freejoint", name="gripper_free")
    sub(gripper, "inertial", pos=(0, 0, 0.05), mass=0.4, diaginertia=(0.002, 0.002, 0.002))
    sub(gripper, "site", name="tcp", size=(0.004,), rgba=(1, 0, 0, 0), group=4)
    sub(gripper, "geom", name="rail", type="box", size=RAIL_HALF, pos=RAIL_POS,
        rgba=look.palm_rgba, mass=0)
    sub(gripper, "geom", name="wrist_housing", type="cylinder", size=HOUSING_HALF,
        pos=(0, 0, GRIPPER_TOP - HOUSING_HALF[1]), rgba=look.palm_rgba, mass=0)
    if "wrist" in arm.roles:
        mount = arm.camera("wrist")
        sub(gripper, "camera", name="wrist", pos=mount.pos, fovy=mount.fovy,
            xyaxes=look_at_xyaxes(mount.pos, mount.target, up=(1.0, 0.0, 0.0)))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        finger = sub(gripper, "body", name=f"finger_{side}")
        sub(finger, "joint", name=f"finger_{side}", type="slide", axis=(0, sign, 0),
            range=(FINGER_CLOSED, FINGER_OPEN_MAX), damping=40.0, armature=0.01)
        sub(finger, "geom", name=f"finger_{side}", type="box", size=FINGER_HALF,
            pos=(0, sign * FINGER_HALF[1], FINGER_Z), rgba=look.finger_rgba, mass=0.03,
            friction=(1.5, 0.01, 0.0005), condim=4, solref=(0.004, 1))
        sub(finger, "geom", name=f"knuckle_{side}", type="box", size=KNUCKLE_HALF,
            pos=(0, sign * FINGER_HALF[1], FINGER_Z + FINGER_HALF[2] + KNUCKLE_HALF[2]),
            rgba=look.palm_rgba, mass=0.01)
    # one actuator, fingers coupled like a real parallel-jaw gripper (which centres the object)
    sub(mjcf.actuator, "position", name="fingers", joint="finger_left", kp=400.0,
        ctrlrange=(FINGER_CLOSED, FINGER_OPEN_MAX), forcerange=(-10.0, 10.0))
    sub(mjcf.equality, "joint", joint1="finger_right", joint2="finger_left",
        polycoef=(0, 1, 0, 0, 0), solref=(0.005, 1))
    sub(mjcf.equality, "weld", body1="ee_target", body2="gripper", solref=(0.02, 1),
        relpose=(0, 0, 0, 1, 0, 0, 0))
    # Drawn arm: mocap bodies posed each step by ManipulationEnv from the gripper's pose.
    base = sub(world, "body", name="arm_base", pos=(look.shoulder[0], look.shoulder[1], 0))
    sub(base, "geom", type="cylinder", size=(0.055, look.shoulder[2] / 2),
        pos=(0, 0, look.shoulder[2] / 2), rgba=look.link_rgba, contype=0, conaffinity=0)
    lengths = {"arm_upper": look.upper_arm, "arm_fore": look.forearm, "arm_wrist": look.wrist_link}
    for name, length in lengths.items():
        link = sub(world, "body", name=name, mocap=True, pos=(0, 0, -1))
        sub(link, "geom", type="capsule", size=(look.link_radius, length / 2),
            rgba=look.link_rgba, contype=0, conaffinity=0)
        if name != "arm_wrist":  # a joint ball at the shoulder and at the elbow
            sub(link, "geom", type="sphere", size=(look.link_radius * 1.35,),
                pos=(0, 0, -length / 2), rgba=look.joint_rgba, contype=0, conaffinity=0)
    for mount in arm.cameras:
        if mount.role == "third_person":
            sub(world, "camera", name="third_person", pos=mount.pos, fovy=mount.fovy,
                xyaxes=look_at_xyaxes(mount.pos, mount.target))


def arm_link_poses(look: ArmLook, tcp_pos: np.ndarray, tcp_mat: np.ndarray):
    """Poses ``{link: (centre, z_axis)}`` of the drawn links for a gripper pose.

    Two-link inverse kinematics (elbow up) in the vertical plane through the shoulder and the
    wrist joint; the wrist joint sits ``wrist_link`` above the gripper top along its axis.
    Out of reach, the elbow straightens towards the wrist.
    """
    shoulder = np.asarray(look.shoulder, dtype=float)
    axis = tcp_mat[:, 2]
    flange = tcp_pos + axis * GRIPPER_TOP
    wrist = flange + axis * look.wrist_link
    to_wrist = wrist - shoulder
    horizontal = np.array([to_wrist[0], to_wrist[1], 0.0])
    planar = np.linalg.norm(horizontal)
    heading = horizontal / planar if planar > 1e-9 else np.array([1.0, 0.0, 0.0])
    dist = float(np.linalg.norm(to_wrist))
    a, b = look.upper_arm, look.forearm
    reach = float(np.clip(dist, abs(a - b) + 1e-6, a + b - 1e-6))
    # angle at the shoulder between the shoulder-wrist line and the upper arm (law of cosines)
    inner = np.arccos(np.clip((a * a + reach * reach - b * b) / (2 * a * reach), -1.0, 1.0))
    elevation = np.arctan2(to_wrist[2], planar)
    angle = elevation + inner
    elbow = shoulder + a * (np.cos(angle) * heading + np.array([0, 0, np.sin(angle)]))
    fore_dir = wrist - elbow
    fore_dir /= max(np.linalg.norm(fore_dir), 1e-9)
    upper_dir = (elbow - shoulder) / a
    return {
        "arm_upper": (shoulder + upper_dir * a / 2, upper_dir),
        "arm_fore": (elbow + fore_dir * b / 2, fore_dir),
        "arm_wrist": ((flange + wrist) / 2, axis),
    }
