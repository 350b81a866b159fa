"""``ManipulationEnv``: one arm, one tabletop task, as a gymnasium environment.

Observation (a dict): one uint8 ``[H, W, 3]`` image per camera of the arm (``wrist`` and/or
``third_person``) and ``state`` (float32 [7]: TCP position and rotation vector relative to
"pointing down", in the arm's raw frame and units, then the raw gripper state). Action: the
arm's RAW 7-D action (its own convention, see :mod:`.arms`). ``info`` carries ``is_success``,
``collision`` (the gripper touched the table or a fixture during this step), ``grasped``,
``target`` and, after ``reset``, the goal images.

Goal images: at ``reset`` (when ``goal_images=True``) the scripted expert is run from the
initial state to the goal, the cameras are rendered there, and the simulation is put back to
the initial state exactly; the expert used for that is the one :meth:`make_expert` returns.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from xembody.sim.engine import mujoco
from xembody.sim.engine.env import MujocoEnv
from xembody.sim.engine.geometry import (
    quat_from_rotvec,
    quat_from_yaw,
    quat_mul,
    quat_to_mat,
    quat_z_to,
    rotvec_from_quat,
    yaw_of,
)
from xembody.sim.engine.mjcf import Mjcf
from xembody.sim.engine.randomize import jitter_camera, randomize_lights, tint
from xembody.sim.manipulation.arms import (
    FINGER_OPEN_MAX,
    arm_handles,
    arm_link_poses,
    build_arm,
    get_embodiment,
    signed_axes_matrix,
)
from xembody.sim.manipulation.expert import ScriptedExpert, finger_target
from xembody.sim.manipulation.scenes import FIXTURE_PREFIXES, build_room
from xembody.sim.manipulation.tasks import TaskState, make_task

TIMESTEP = 0.004  # s, physics step (why not 2 ms: docs/sim.md, "Speed")
MAX_TILT = 0.6  # radians between the gripper axis and the vertical
WINDUP = 0.03  # the target never runs further than this ahead of the gripper (m)


class ManipulationEnv(MujocoEnv):
    """A simulated arm at a table doing one task.

    Args:
        embodiment: arm name (``widowx``, ``google_robot``, ``jaco``, ``franka``).
        task: task name (see :mod:`.tasks`).
        image_size: ``(H, W)`` of the camera images, pixels.
        cameras: roles to render into observations (default: all the arm's cameras; ``()``
            renders none, for fast state-only runs).
        randomize: domain randomization (lights, table colour and texture, camera jitter).
        goal_images: run the expert to the goal at reset and keep its final camera images.
        terminate_on_success: end the episode (``terminated``) once the task is solved.
        max_steps: step limit (default: the task's time limit times the control rate).
    """

    def __init__(self, embodiment: str = "widowx", task: str = "cluttered_grasp", *,
                 image_size: tuple[int, int] = (64, 64), cameras: tuple[str, ...] | None = None,
                 randomize: bool = True, goal_images: bool = True,
                 terminate_on_success: bool = True, max_steps: int | None = None):
        self.arm = get_embodiment(embodiment)
        self.task = make_task(task)
        mjcf = Mjcf(f"{self.arm.name}_{self.task.name}", timestep=TIMESTEP)
        self._table_materials = build_room(mjcf, self.arm)
        build_arm(mjcf, self.arm)
        self.task.build(mjcf)
        roles = self.arm.roles if cameras is None else list(cameras)
        for role in roles:
            self.arm.camera(role)  # raises for a camera the arm does not have
        self.cameras = tuple(roles)
        limit = max_steps or int(round(self.task.time_limit_s * self.arm.control_rate_hz))
        super().__init__(mjcf.to_xml(), control_rate_hz=self.arm.control_rate_hz,
                         image_size=image_size, render_camera=self.arm.cameras[-1].role,
                         max_steps=limit)
        self.randomize = randomize
        self.want_goal_images = goal_images
        self.terminate_on_success = terminate_on_success
        self._ids()
        height, width = self.image_size
        spaces = {role: gym.spaces.Box(0, 255, (height, width, 3), np.uint8) for role in roles}
        spaces["state"] = gym.spaces.Box(-np.inf, np.inf, (7,), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = self._raw_action_space()
        self.task_state: TaskState | None = None
        self.goal_images: dict[str, np.ndarray] = {}
        self.goal_reached: bool | None = None  # whether the expert's goal run solved the task
        self._render_obs = True

    # --- construction helpers ----------------------------------------------------------
    def _ids(self) -> None:
        m = self.model
        name = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
        body, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
        bind_arm_handles(self)
        fixtures = [g for g in range(m.ngeom)
                    if (mujoco.mj_id2name(m, geom, g) or "").startswith(FIXTURE_PREFIXES)]
        self._fixture_mask = self.geom_mask(fixtures)
        self._objects = {}
        for obj in self.task.objects:
            b = name(body, f"obj_{obj.name}")
            self._objects[obj.name] = (b, m.jnt_qposadr[m.body_jntadr[b]],
                                       self.geom_mask(self.body_geoms([b])))
        self._table_geom = name(geom, "table")
        self._material_ids = [name(mujoco.mjtObj.mjOBJ_MATERIAL, n) for n in self._table_materials]
        self._camera_ids = {r: name(mujoco.mjtObj.mjOBJ_CAMERA, r) for r in self.arm.roles}

    def _raw_action_space(self) -> gym.spaces.Box:
        conv, arm = self.arm.convention, self.arm
        motion = np.array([arm.max_step_m * conv.position_scale] * 3
                          + [arm.max_step_rad * conv.rotation_scale] * 3)
        if conv.clip is not None:
            motion = np.minimum(motion, conv.clip)
        g = sorted((conv.gripper.open_value, conv.gripper.closed_value))
        low = np.concatenate([-motion, [g[0]]]).astype(np.float32)
        high = np.concatenate([motion, [g[1]]]).astype(np.float32)
        return gym.spaces.Box(low, high, dtype=np.float32)

    # --- placing things (used by tasks at reset) ---------------------------------------
    def place_object(self, name: str, pos, yaw: float) -> None:
        """Put object ``name`` with its resting point at ``pos`` (m), turned by ``yaw`` (rad)."""
        _, qpos, _ = self._objects[name]
        self.data.qpos[qpos:qpos + 3] = pos
        self.data.qpos[qpos + 3:qpos + 7] = quat_from_yaw(yaw)

    def place_fixture(self, body: str, pos, yaw: float) -> None:
        """Move static body ``body`` (kitchen, shelf, plate) for this episode."""
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        self.model.body_pos[b] = pos
        self.model.body_quat[b] = quat_from_yaw(yaw)

    # --- state queries (privileged; for experts, tasks and tests) ----------------------
    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool centre point position (m) and orientation matrix, in the unified frame."""
        return self.data.xpos[self._gripper].copy(), self.data.xmat[self._gripper].reshape(3, 3).copy()

    def tcp_yaw(self) -> float:
        return yaw_of(self.tcp_pose()[1])

    def object_pose(self, name: str) -> tuple[np.ndarray, float]:
        """Resting-point position (m) and yaw (rad) of object ``name``."""
        b, _, _ = self._objects[name]
        return self.data.xpos[b].copy(), yaw_of(self.data.xmat[b].reshape(3, 3))

    @property
    def object_names(self) -> list[str]:
        return list(self._objects)

    def object_geoms(self, name: str) -> np.ndarray:
        """Geom ids of object ``name``."""
        return np.nonzero(self._objects[name][2])[0]

    def gripper_geoms(self) -> np.ndarray:
        """Geom ids of the gripper (the parts that touch the world)."""
        return np.nonzero(self._gripper_mask)[0]

    def lift_height(self, name: str) -> float:
        """How far object ``name`` is above where it rested at the start (m)."""
        return float(self.object_pose(name)[0][2] - self._rest_z[name])

    def finger_contact(self, name: str) -> int:
        """Number of fingers (0-2) touching object ``name``."""
        mask = self._objects[name][2]
        return sum(self.touching(self.geom_mask([g]), mask) for g in self._finger_geoms)

    def grasped(self, name: str) -> bool:
        return self.finger_contact(name) == 2

    @property
    def gripper_state(self) -> float:
        """Unified gripper command in force (-1 open .. +1 closed)."""
        return self._gripper_cmd

    def to_raw(self, unified: np.ndarray) -> np.ndarray:
        """A unified 7-D action in this arm's raw convention (float32)."""
        return self.arm.convention.to_raw(unified, self._gripper_cmd)

    def make_expert(self) -> ScriptedExpert:
        """The scripted expert of this episode (the same one that made the goal images)."""
        return ScriptedExpert(self, self.episode_rng(1))

    # --- episode -----------------------------------------------------------------------
    def _reset_scene(self, rng, options):
        """``options`` may fix the start pose: ``tcp`` (x, y, z in m) and ``yaw`` (rad)."""
        m, d = self.model, self.data
        if self.randomize:  # its own stream: a seed lays out the same scene with or without it
            self._randomize(self.episode_rng(2))
        start = np.array([rng.uniform(0.2, 0.3), rng.uniform(-0.08, 0.08), rng.uniform(0.17, 0.24)])
        yaw = rng.uniform(-0.3, 0.3)
        start = np.asarray(options.get("tcp", start), dtype=float)
        quat = quat_from_yaw(float(options.get("yaw", yaw)))
        d.qpos[self._gripper_qpos:self._gripper_qpos + 3] = start
        d.qpos[self._gripper_qpos + 3:self._gripper_qpos + 7] = quat
        d.mocap_pos[self._target_mocap] = start
        d.mocap_quat[self._target_mocap] = quat
        for q in self._finger_qpos:
            d.qpos[q] = FINGER_OPEN_MAX
        self._gripper_cmd = -1.0
        d.ctrl[self._fingers] = finger_target(self._gripper_cmd)
        self._target = (start.copy(), quat.copy())
        self._path = (start, start, quat, quat)
        self.task_state = self.task.layout(self, rng)
        # let the objects settle on their supports before the episode starts
        mujoco.mj_forward(m, d)
        for _ in range(int(0.2 / TIMESTEP)):
            mujoco.mj_step(m, d)
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self._rest_z = {name: self.object_pose(name)[0][2] for name in self._objects}
        self._collided = False
        self.collided_ever = False
        self._pose_arm()
        self.goal_images = self._goal_images() if self.want_goal_images else {}

    def _randomize(self, rng) -> None:
        m = self.model
        material = self._material_ids[int(rng.integers(len(self._material_ids)))]
        m.geom_matid[self._table_geom] = material
        m.mat_rgba[material] = tint(rng, np.array(self.arm.look.table_rgb), hue=0.04,
                                    saturation=(0.6, 1.3), value=(0.75, 1.15))
        randomize_lights(m, rng, self.defaults)
        for role, cam in self._camera_ids.items():
            mount = self.arm.camera(role)
            jitter_camera(m, cam, rng, self.defaults, pos_std=mount.jitter_pos,
                          angle_std=mount.jitter_angle)

    def _goal_images(self) -> dict[str, np.ndarray]:
        snapshot = self.snapshot()
        expert = self.make_expert()
        self._render_obs = False
        try:
            while not expert.done and self.steps < self.max_steps:
                self.step(expert.act())
            self.goal_reached = self.task.success(self)
            images = {role: self.render_camera(role) for role in self.arm.roles}
        finally:
            self._render_obs = True
            self.restore(snapshot)
        return images

    def _reset_info(self) -> dict:
        return {"target": self.task_state.target, "instruction": self.task_state.instruction,
                "goal_images": self.goal_images, "is_success": False, "collision": False}

    def _set_action(self, action):
        arm = self.arm
        if not np.all(np.isfinite(action)):
            raise ValueError(f"{arm.name}: non-finite action {action.tolist()}")
        unified = arm.convention.to_unified(action, self._gripper_cmd)
        dpos = np.clip(unified[:3], -arm.max_step_m, arm.max_step_m)
        drot = np.clip(unified[3:6], -arm.max_step_rad, arm.max_step_rad)
        self._gripper_cmd = float(unified[6])
        pos0, quat0 = self._target
        tcp, _ = self.tcp_pose()
        pos = pos0 + dpos
        ahead = pos - tcp
        if np.linalg.norm(ahead) > WINDUP:  # blocked (e.g. pressing on the table): no wind-up
            pos = tcp + ahead / np.linalg.norm(ahead) * WINDUP
        bounds = np.asarray(arm.workspace)
        pos = np.clip(pos, bounds[:, 0], bounds[:, 1])
        quat = limit_tilt(quat_mul(quat_from_rotvec(drot), quat0))
        self._path = (pos0, pos, quat0, quat)
        self._target = (pos, quat)
        self.data.ctrl[self._fingers] = finger_target(self._gripper_cmd)
        self._collided = False

    def _before_substep(self, fraction):
        # the target moves during the first 80% of the control step, then holds
        f = min(1.0, fraction / 0.8)
        pos0, pos1, quat0, quat1 = self._path
        self.data.mocap_pos[self._target_mocap] = pos0 + f * (pos1 - pos0)
        if np.dot(quat0, quat1) < 0:
            quat1 = -quat1
        quat = (1 - f) * quat0 + f * quat1
        self.data.mocap_quat[self._target_mocap] = quat / np.linalg.norm(quat)

    def _after_substep(self):
        if not self._collided and self.touching(self._gripper_mask, self._fixture_mask):
            self._collided = True
            self.collided_ever = True

    def _pose_arm(self) -> None:
        tcp, mat = self.tcp_pose()
        for link, (centre, direction) in arm_link_poses(self.arm.look, tcp, mat).items():
            mocap = self._link_mocap[link]
            self.data.mocap_pos[mocap] = centre
            self.data.mocap_quat[mocap] = quat_z_to(direction)
        mujoco.mj_kinematics(self.model, self.data)

    def _evaluate(self):
        self._pose_arm()
        success = self.task.success(self)
        failed = self.task.failed(self)
        state = self.task_state
        info = {"is_success": success, "collision": self._collided, "failed": failed,
                "grasped": state.kind != "reach" and self.grasped(state.target),
                "target": state.target}
        terminated = failed or (success and self.terminate_on_success)
        return float(success), bool(terminated), info

    def _observation(self):
        obs = {}
        if self._render_obs:
            for role in self.cameras:
                obs[role] = self.render_camera(role)
        obs["state"] = self.raw_state()
        return obs

    def raw_state(self) -> np.ndarray:
        """float32 [7]: TCP position and rotation vector (from pointing down) in the arm's raw
        frame and units, then the gripper command in the arm's raw gripper code."""
        conv = self.arm.convention
        tcp, _ = self.tcp_pose()
        quat = self.data.xquat[self._gripper]
        raw = np.empty(7)
        raw[:3] = signed_axes_matrix(conv.position_axes) @ tcp * conv.position_scale
        raw[3:6] = signed_axes_matrix(conv.rotation_axes) @ rotvec_from_quat(quat) * conv.rotation_scale
        code = conv.gripper
        raw[6] = code.open_value + (self._gripper_cmd + 1) / 2 * (code.closed_value - code.open_value)
        return raw.astype(np.float32)

    def _get_extra_state(self):
        return (self._target, self._path, self._gripper_cmd, self._collided, self.collided_ever)

    def _set_extra_state(self, extra):
        self._target, self._path, self._gripper_cmd, self._collided, self.collided_ever = extra
        self._pose_arm()


def bind_arm_handles(env) -> None:
    """Give ``env`` (a MujocoEnv whose model :func:`build_arm` built) the arm's MuJoCo ids as
    ``_gripper``, ``_gripper_qpos``, ``_target_mocap``, ``_link_mocap``, ``_fingers``,
    ``_finger_qpos``, ``_finger_geoms``, and ``_gripper_mask`` (the gripper's and fingers'
    geoms, for contact checks). Shared by the table arms and the mobile manipulator."""
    m = env.model
    ids = arm_handles(m)
    env._gripper, env._gripper_qpos = ids["gripper"], ids["gripper_qpos"]
    env._target_mocap, env._link_mocap = ids["target_mocap"], ids["link_mocap"]
    env._fingers, env._finger_qpos = ids["fingers"], ids["finger_qpos"]
    env._finger_geoms = ids["finger_geoms"]
    gripper_bodies = {env._gripper} | {int(m.geom_bodyid[g]) for g in env._finger_geoms}
    env._gripper_mask = env.geom_mask(env.body_geoms(gripper_bodies))


def limit_tilt(quat: np.ndarray) -> np.ndarray:
    """``quat`` with its axis tilted at most MAX_TILT from the vertical (yaw kept)."""
    axis = quat_to_mat(quat)[:, 2]
    tilt = float(np.arccos(np.clip(axis[2], -1.0, 1.0)))
    if tilt <= MAX_TILT:
        return quat
    correction = np.cross(axis, [0.0, 0.0, 1.0])
    correction *= (tilt - MAX_TILT) / max(np.linalg.norm(correction), 1e-12)
    return quat_mul(quat_from_rotvec(correction), quat)
