"""``MobileManipulationEnv``: the paper's "Egg Nav/Pick/Place" with a Mobile ALOHA-like robot.

The robot (a differential base with a tall frame, the forward navigation camera high at the
front, and one arm with a wrist camera: the right arm of Mobile ALOHA, as in the paper) starts
in a kitchen, drives to a table by the map, then the arm picks an egg and places it on a plate.

Action: float [9] = ``[v m/s, w rad/s]`` for the base (the nav robots' convention) followed by
one UNIFIED 7-D arm action ``[dx, dy, dz, droll, dpitch, dyaw, gripper]`` in the arm's frame
(x forward from the arm's base, y left, z up; metres and radians per control step; gripper -1
open .. +1 closed), at 4 Hz. Observation: ``{"image": forward camera, "wrist_image": wrist
camera}``. ``info`` has everything :class:`~xembody.sim.navigation.env.NavigationEnv` reports
for the base, ``phases`` = ``{"navigate", "pick", "place"}`` (each True once achieved) and
``is_success`` = the egg rests on the plate, released.

Phases (success criteria):

- ``navigate``: the arm's base is within 0.15 m and 0.2 rad of the docking pose facing the
  table (from there the egg is well inside the arm's reach);
- ``pick``: the egg is held by both fingers and lifted 4 cm above where it rested;
- ``place``: the egg rests on the plate (within the plate's radius less 1.5 cm, 1 cm of its
  top) and no finger touches it.

The arm is part 1's arm (:func:`~xembody.sim.manipulation.arms.build_arm`: a gripper welded to
a mocap target, drawn links) mounted on the base: its target lives in the arm's frame and is
carried along with the base, so driving does not move the gripper relative to the robot. The
controller follows :class:`~xembody.sim.manipulation.env.ManipulationEnv`'s (target at most 3
cm ahead of the gripper, kept in the workspace, gripper axis within 0.6 rad of vertical). The
arm frame's origin is at table height (the arm is mounted at 0.74 m), so the tabletop expert
(:class:`~xembody.sim.manipulation.expert.ScriptedExpert`) plans the pick and place unchanged,
on a view of the env in the arm's frame (:class:`ArmFrameView`).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from xembody.sim.engine import mujoco
from xembody.sim.engine.geometry import (
    quat_from_rotvec,
    quat_from_yaw,
    quat_mul,
    quat_z_to,
    wrap_angle,
    yaw_of,
)
from xembody.sim.engine.mjcf import Mjcf, fmt
from xembody.sim.manipulation.arms import (
    FINGER_OPEN_MAX,
    ActionConvention,
    ArmLook,
    CameraMount,
    Embodiment,
    GripperCode,
    arm_link_poses,
    build_arm,
)
from xembody.sim.manipulation.env import WINDUP, bind_arm_handles, limit_tilt
from xembody.sim.manipulation.expert import ScriptedExpert, finger_target
from xembody.sim.manipulation.objects import add_object, get_object
from xembody.sim.manipulation.scenes import PLATE_RADIUS, PLATE_TOP, add_plate
from xembody.sim.manipulation.tasks import LIFT_SUCCESS, TaskState
from xembody.sim.mobile_manipulation import EMBODIMENT, SCENE
from xembody.sim.navigation import grid as occ
from xembody.sim.navigation import scenes as sc
from xembody.sim.navigation.env import NavigationEnv
from xembody.sim.navigation.expert import PathFollower
from xembody.sim.navigation.robots import MOBILE_ALOHA_BASE, MobileRobot

TABLE_HEIGHT = 0.74  # m: the arm is mounted at this height, so the arm frame's z = 0 is the top
ARM_MOUNT = (0.24, -0.12)  # the arm frame's origin in the base frame (x forward, y left), m
TABLE_GAP = 0.12  # the table's near edge at this distance in front of the arm's base, m
APPROACH = 0.8  # the final straight approach to the docking pose, m
STOW = (0.2, 0.0, 0.3)  # TCP while driving, arm frame, m
ARM_STEPS = 120  # steps the arm gets after docking (30 s)
EGG = get_object("orange_egg")

ALOHA_ARM = Embodiment(
    name=EMBODIMENT,
    description="the right arm of the mobile manipulator (ViperX-like), wrist camera looking "
                "down between the fingers; unified delta end-effector actions",
    stands_in_for="Mobile ALOHA's right ViperX 300 arm",
    control_rate_hz=4.0,
    convention=ActionConvention(position_axes=("x", "y", "z"), rotation_axes=("x", "y", "z"),
                                position_scale=1.0, rotation_scale=1.0,
                                gripper=GripperCode("absolute", open_value=-1.0,
                                                    closed_value=1.0)),
    cameras=(CameraMount("wrist", "wrist_image", (0.0, 0.0, 0.066), (0.0, 0.0, -0.2), 90.0,
                         jitter_pos=0.003, jitter_angle=0.015),),
    look=ArmLook(link_rgba=(0.12, 0.12, 0.13, 1), joint_rgba=(0.32, 0.32, 0.34, 1),
                 palm_rgba=(0.1, 0.1, 0.11, 1), finger_rgba=(0.55, 0.55, 0.58, 1),
                 link_radius=0.02, upper_arm=0.3, forearm=0.3, wrist_link=0.07,
                 shoulder=(-0.02, 0.0, 0.1), table_rgb=(0.62, 0.46, 0.3),
                 table_textures=("plain",), table_extent=(0.0, 0.0, 0.0, 0.0)),
)


def egg_scene(seed: int) -> sc.Scene:
    """A kitchen with counters, an island, and a table against the east wall with an egg and a
    plate on it; ``scene.route`` ends where the final approach starts. ``scene.extras``:
    ``dock`` (the base's docking pose ``(x, y, yaw)``), ``table``, ``egg`` (world
    ``(xy, yaw)``) and ``plate`` (world xy)."""
    rng = np.random.default_rng([int(seed), 0, 9001])
    cell = float(rng.uniform(2.5, 2.8))
    cells = {(i, j) for i in range(3) for j in range(3)}
    passages = {frozenset((a, b)) for a in cells for b in cells
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1}
    plan = sc.Floorplan(cells, passages, cell)
    scene = sc.Scene(SCENE, int(seed), plan.bounds(0.3), 0.1,
                     description=f"kitchen {3 * cell:.1f} m square with the egg table")
    scene.allowed = plan.contains
    sc.sky_and_sun(scene, rng, indoor=True)
    sc.add_office(scene, plan, rng, clutter=0.0)
    sc.add_kitchen_fixtures(scene, plan, rng, table=False)
    w = d = 3 * cell
    half = (0.42, 0.6)
    centre = (w - 0.06 - half[0] - 0.03, d * rng.uniform(0.42, 0.58))
    table = sc.add_table(scene, rng, centre, half, chairs=False, height=TABLE_HEIGHT)
    # docking pose: facing +x, the arm's base TABLE_GAP short of the table's west edge
    arm_x = centre[0] - half[0] - TABLE_GAP
    arm_y = centre[1] + rng.uniform(-0.2, 0.2)
    dock = np.array([arm_x - ARM_MOUNT[0], arm_y - ARM_MOUNT[1], 0.0])
    start = np.array([rng.uniform(1.25, 2.0), rng.uniform(0.9, 1.3)])
    scene.route = np.stack([start, dock[:2] - np.array([APPROACH, 0.0])])
    # the egg and the plate, in the arm frame of the docking pose
    egg = np.array([rng.uniform(0.3, 0.38), rng.uniform(-0.08, 0.08)])
    side = rng.choice([-1.0, 1.0])
    plate = np.array([rng.uniform(0.3, 0.4), egg[1] + side * rng.uniform(0.17, 0.21)])
    scene.extras.update(dock=dock, table=table,
                        egg=(np.array([arm_x, arm_y]) + egg, float(rng.uniform(-0.5, 0.5))),
                        plate=np.array([arm_x, arm_y]) + plate)
    return scene


class MobileManipulationEnv(NavigationEnv):
    """Egg Nav/Pick/Place (module docstring).

    Args:
        embodiment, scene: ``mobile_aloha`` and ``egg_kitchen`` (the only pair).
        image_size: ``(H, W)`` of both cameras.
        max_steps: the navigation part's step limit (default: three times the expert's time);
            the arm gets :data:`ARM_STEPS` more.
        Others as :class:`~xembody.sim.navigation.env.NavigationEnv`.
    """

    timestep = 0.005  # 50 physics steps per 4 Hz control step; grasping needs this fine a step

    def __init__(self, embodiment: str = EMBODIMENT, scene: str = SCENE, *,
                 image_size: tuple[int, int] = (96, 96), render: bool = True,
                 layout_seed: int | None = None, randomize: bool = True, start=None, goal=None,
                 start_noise: tuple[float, float] = (0.0, 0.0), max_steps: int | None = None,
                 terminate_on_success: bool = True):
        if (embodiment, scene) != (EMBODIMENT, SCENE):
            raise ValueError(f"the mobile manipulation task is {EMBODIMENT} in {SCENE}, got "
                             f"{embodiment} in {scene}")
        del goal  # the docking pose is the scene's
        self.arm = ALOHA_ARM
        super().__init__(embodiment, scene, image_size=image_size, render=render,
                         layout_seed=layout_seed, randomize=randomize, start=start,
                         start_noise=start_noise, max_steps=max_steps,
                         terminate_on_success=terminate_on_success)
        low, high = self.robot.action_limits()
        motion = np.array([self.arm.max_step_m] * 3 + [self.arm.max_step_rad] * 3 + [1.0])
        self.action_space = gym.spaces.Box(np.concatenate([low, -motion]).astype(np.float32),
                                           np.concatenate([high, motion]).astype(np.float32))
        if render:
            box = gym.spaces.Box(0, 255, (*self._image_size, 3), np.uint8)
            self.observation_space = gym.spaces.Dict({"image": box, "wrist_image": box})

    # --- building -----------------------------------------------------------------------
    def _robot_spec(self, embodiment: str) -> MobileRobot:
        return MOBILE_ALOHA_BASE

    def _make_scene(self, layout_seed: int) -> sc.Scene:
        return egg_scene(layout_seed)

    def _build_more(self, mjcf: Mjcf) -> None:
        build_arm(mjcf, self.arm)
        # mount the arm's (drawn) base on the robot: re-parent build_arm's static arm_base
        world = mjcf.worldbody
        arm_base = world.find("body[@name='arm_base']")
        world.remove(arm_base)
        shoulder = self.arm.look.shoulder
        arm_base.set("pos", fmt((ARM_MOUNT[0] + shoulder[0], ARM_MOUNT[1] + shoulder[1],
                                 TABLE_HEIGHT - self.robot.base_z)))
        world.find("body[@name='base']").append(arm_base)
        add_plate(mjcf)
        world.find("body[@name='plate']").set("pos", fmt((*self.scene.extras["plate"], TABLE_HEIGHT)))
        add_object(mjcf, EGG, (0.0, 0.0, -1.0))

    def _ids_more(self) -> None:
        m = self.model
        name = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
        body = mujoco.mjtObj.mjOBJ_BODY
        bind_arm_handles(self)
        self._scene_mask = self.geom_mask([g for g in range(m.ngeom)
                                           if m.geom_bodyid[g] == 0 and m.geom_contype[g] & 1])
        egg = name(body, f"obj_{EGG.name}")
        self._egg = egg
        self._egg_qpos = m.jnt_qposadr[m.body_jntadr[egg]]
        self._egg_mask = self.geom_mask(self.body_geoms([egg]))
        self._wrist_camera = name(mujoco.mjtObj.mjOBJ_CAMERA, "wrist")

    # --- frames -------------------------------------------------------------------------
    def arm_origin(self) -> tuple[np.ndarray, float]:
        """World position (m) of the arm frame's origin and the base's yaw (rad)."""
        x, y, yaw = self.pose()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + c * ARM_MOUNT[0] - s * ARM_MOUNT[1],
                         y + s * ARM_MOUNT[0] + c * ARM_MOUNT[1], TABLE_HEIGHT]), yaw

    def to_arm(self, point: np.ndarray) -> np.ndarray:
        """World point -> arm frame."""
        origin, yaw = self.arm_origin()
        c, s = math.cos(yaw), math.sin(yaw)
        d = np.asarray(point, dtype=float) - origin
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])

    def from_arm(self, point: np.ndarray) -> np.ndarray:
        """Arm-frame point -> world."""
        origin, yaw = self.arm_origin()
        c, s = math.cos(yaw), math.sin(yaw)
        p = np.asarray(point, dtype=float)
        return origin + np.array([c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]])

    def _arm_rotation(self) -> np.ndarray:
        _, yaw = self.arm_origin()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Tool centre point position (m) and orientation matrix in the arm frame."""
        pos = self.data.xpos[self._gripper]
        mat = self.data.xmat[self._gripper].reshape(3, 3)
        return self.to_arm(pos), self._arm_rotation().T @ mat

    def egg_pose(self) -> tuple[np.ndarray, float]:
        """The egg's resting-point position (world, m) and yaw (rad)."""
        return (self.data.xpos[self._egg].copy(),
                yaw_of(self.data.xmat[self._egg].reshape(3, 3)))

    @property
    def gripper_state(self) -> float:
        """Unified gripper command in force (-1 open .. +1 closed)."""
        return self._grip

    @property
    def dock(self) -> np.ndarray:
        """The base's docking pose ``(x m, y m, yaw rad)`` facing the table."""
        return self.scene.extras["dock"]

    # --- episode ------------------------------------------------------------------------
    def _reset_scene(self, rng, options):
        super()._reset_scene(rng, options)
        d = self.data
        approach = occ.resample(np.stack([self.path[-1], self.dock[:2]]), 0.1)
        self.path = np.vstack([self.path, approach[1:]])
        self.goal = self.dock[:2].copy()
        if self.step_limit is not None:
            self.max_steps = self.step_limit
        self.max_steps += ARM_STEPS
        (ex, ey), eyaw = self.scene.extras["egg"]
        d.qpos[self._egg_qpos:self._egg_qpos + 3] = (ex, ey, TABLE_HEIGHT)
        d.qpos[self._egg_qpos + 3:self._egg_qpos + 7] = quat_from_yaw(eyaw)
        for q in self._finger_qpos:
            d.qpos[q] = FINGER_OPEN_MAX
        self._grip = -1.0
        d.ctrl[self._fingers] = finger_target(self._grip)
        mujoco.mj_forward(self.model, d)
        quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._target = (np.array(STOW), quat)
        self._path_arm = (np.array(STOW), np.array(STOW), quat, quat)
        self._place_gripper()
        # let the egg settle on the table
        for _ in range(int(0.2 / self.timestep)):
            mujoco.mj_step(self.model, d)
        d.time = 0.0
        mujoco.mj_forward(self.model, d)
        self._rest_z = self.egg_pose()[0][2]
        self.phases = {"navigate": False, "pick": False, "place": False}
        self.arm_collisions = 0
        self._arm_touching = False
        self._arm_collided = False
        self._pose_links()

    def _place_gripper(self) -> None:
        """Put the gripper (and its target) at the arm-frame target, in world coordinates."""
        pos, quat = self._target
        world, wquat = self.from_arm(pos), quat_mul(quat_from_yaw(self.arm_origin()[1]), quat)
        self.data.qpos[self._gripper_qpos:self._gripper_qpos + 3] = world
        self.data.qpos[self._gripper_qpos + 3:self._gripper_qpos + 7] = wquat
        self.data.mocap_pos[self._target_mocap] = world
        self.data.mocap_quat[self._target_mocap] = wquat

    # --- control ------------------------------------------------------------------------
    def _set_action(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (9,) or not np.all(np.isfinite(action)):
            raise ValueError(f"{EMBODIMENT}: expected 9 finite numbers (base v, w; unified arm "
                             f"action 7-D), got {action.tolist()}")
        super()._set_action(action[:2])
        self._arm_collided = False
        arm = self.arm
        dpos = np.clip(action[2:5], -arm.max_step_m, arm.max_step_m)
        drot = np.clip(action[5:8], -arm.max_step_rad, arm.max_step_rad)
        self._grip = float(np.clip(action[8], -1.0, 1.0))
        pos0, quat0 = self._target
        tcp, _ = self.tcp_pose()
        pos = pos0 + dpos
        ahead = pos - tcp
        if np.linalg.norm(ahead) > WINDUP:  # blocked: no wind-up (as ManipulationEnv)
            pos = tcp + ahead / np.linalg.norm(ahead) * WINDUP
        bounds = np.asarray(arm.workspace)
        pos = np.clip(pos, bounds[:, 0], bounds[:, 1])
        quat = limit_tilt(quat_mul(quat_from_rotvec(drot), quat0))
        self._path_arm = (pos0, pos, quat0, quat)
        self._target = (pos, quat)
        self.data.ctrl[self._fingers] = finger_target(self._grip)

    def _before_substep(self, fraction):
        super()._before_substep(fraction)
        f = min(1.0, fraction / 0.8)  # the target moves during 80% of the step, then holds
        pos0, pos1, quat0, quat1 = self._path_arm
        if np.dot(quat0, quat1) < 0:
            quat1 = -quat1
        quat = (1 - f) * quat0 + f * quat1
        quat /= np.linalg.norm(quat)
        self.data.mocap_pos[self._target_mocap] = self.from_arm(pos0 + f * (pos1 - pos0))
        self.data.mocap_quat[self._target_mocap] = quat_mul(
            quat_from_yaw(self.arm_origin()[1]), quat)

    def _after_substep(self):
        super()._after_substep()
        if self.touching(self._gripper_mask, self._scene_mask):
            self._arm_collided = True
            self._collided = True

    def _pose_links(self) -> None:
        tcp, mat = self.tcp_pose()
        rot = self._arm_rotation()
        for link, (centre, direction) in arm_link_poses(self.arm.look, tcp, mat).items():
            mocap = self._link_mocap[link]
            self.data.mocap_pos[mocap] = self.from_arm(centre)
            self.data.mocap_quat[mocap] = quat_z_to(rot @ direction)
        mujoco.mj_kinematics(self.model, self.data)

    # --- evaluation ---------------------------------------------------------------------
    def finger_contact(self) -> int:
        """Number of fingers (0-2) touching the egg."""
        return sum(self.touching(self.geom_mask([g]), self._egg_mask) for g in self._finger_geoms)

    def docked(self) -> bool:
        """The base is within 0.15 m and 0.2 rad of the docking pose."""
        x, y, yaw = self.pose()
        return bool(np.hypot(x - self.dock[0], y - self.dock[1]) < 0.15
                    and abs(wrap_angle(yaw - self.dock[2])) < 0.2)

    def egg_on_plate(self) -> bool:
        pos, _ = self.egg_pose()
        on = np.linalg.norm(pos[:2] - self.scene.extras["plate"]) < PLATE_RADIUS - 0.015
        resting = abs(pos[2] - (TABLE_HEIGHT + PLATE_TOP)) < 0.01
        return bool(on and resting and not self.finger_contact())

    def _evaluate(self):
        self._pose_links()
        if self._arm_collided and not self._arm_touching:  # per step, as the base's
            self.arm_collisions += 1
        self._arm_touching = self._arm_collided
        _, _, info = super()._evaluate()
        phases = self.phases
        phases["navigate"] |= self.docked()
        lifted = self.egg_pose()[0][2] - self._rest_z > LIFT_SUCCESS
        phases["pick"] |= bool(lifted and self.finger_contact() == 2)
        placed = self.egg_on_plate()
        phases["place"] |= placed
        info.update(phases=dict(phases), is_success=placed, arm_collisions=self.arm_collisions,
                    docked=self.docked())
        return float(placed), bool(placed and self.terminate_on_success), info

    def _reset_info(self) -> dict:
        info = super()._reset_info()
        info.update(phases=dict(self.phases), is_success=False, arm_collisions=0, docked=False)
        return info

    def _observation(self):
        if not self.render_obs:
            return {}
        return {"image": self.render_forward(), "wrist_image": self.render_camera(
            self._wrist_camera)}

    def _get_extra_state(self):
        return (super()._get_extra_state(), self._target, self._path_arm, self._grip,
                dict(self.phases), self.arm_collisions, self._arm_touching)

    def _set_extra_state(self, extra):
        base, self._target, self._path_arm, self._grip, phases, self.arm_collisions, \
            self._arm_touching = extra
        self.phases = dict(phases)
        super()._set_extra_state(base)
        self._pose_links()

    # --- experts ------------------------------------------------------------------------
    def make_expert(self) -> MobileExpert:
        """The scripted expert of the whole task (drive, align, pick, place)."""
        return MobileExpert(self, self.episode_rng(1))

    def make_route_expert(self, noise: float = 0.3) -> MobileExpert:
        """The driving part only, at the nominal speed (for recording the map)."""
        return MobileExpert(self, self.episode_rng(1), noise=noise, arm=False)

    def arm_goal_image(self) -> np.ndarray:
        """The wrist image at the end of the expert's run from the current state (the
        manipulation goal image), uint8 [H, W, 3]; the simulation is restored exactly."""
        snapshot = self.snapshot()
        render = self.render_obs
        self.render_obs = False
        try:
            expert = self.make_expert()
            while not expert.done and self.steps < self.max_steps:
                self.step(expert.act())
            return self.render_camera(self._wrist_camera)
        finally:
            self.render_obs = render
            self.restore(snapshot)


class ArmFrameView:
    """The env as seen from the arm's base: what :class:`ScriptedExpert` reads of a
    :class:`~xembody.sim.manipulation.env.ManipulationEnv`, in the arm frame."""

    def __init__(self, env: MobileManipulationEnv):
        self.env = env
        self.arm = env.arm
        self.control_rate_hz = env.control_rate_hz
        plate = env.to_arm(np.array([*env.scene.extras["plate"], TABLE_HEIGHT]))
        self.task_state = TaskState("pick_place", EGG, "put the egg on the plate", 0.0,
                                    safe_height=0.13, lift_height=0.1, place_xy=plate[:2],
                                    place_z=PLATE_TOP)

    def tcp_pose(self):
        return self.env.tcp_pose()

    def tcp_yaw(self) -> float:
        return yaw_of(self.env.tcp_pose()[1])

    def object_pose(self, name: str) -> tuple[np.ndarray, float]:
        pos, yaw = self.env.egg_pose()
        return self.env.to_arm(pos), float(wrap_angle(yaw - self.env.arm_origin()[1]))

    def to_raw(self, unified: np.ndarray) -> np.ndarray:
        return np.asarray(unified, dtype=np.float32)


class MobileExpert:
    """Drive to the docking pose (pure pursuit, then the straight final approach), turn to
    face the table, then pick and place with the tabletop expert. ``act()`` returns the 9-D
    action; ``phase`` is ``drive``, ``align``, ``arm`` or ``done``."""

    def __init__(self, env: MobileManipulationEnv, rng: np.random.Generator, *,
                 noise: float = 1.0, arm: bool = True):
        self.env = env
        self.rng = rng
        self.with_arm = arm
        self.driver = PathFollower(env, env.path, rng, speed=env.robot.speed * (
            rng.uniform(0.85, 1.05) if noise >= 1.0 else 1.0), noise=noise, stop_distance=0.03)
        self.arm_expert: ScriptedExpert | None = None
        self.phase = "drive"

    @property
    def done(self) -> bool:
        return self.phase == "done"

    def act(self) -> np.ndarray:
        env = self.env
        base = np.zeros(2, dtype=np.float32)
        arm = np.zeros(7, dtype=np.float32)
        arm[6] = -1.0
        if self.phase == "drive":
            base = self.driver.act()
            if self.driver.done:
                self.phase = "align"
        if self.phase == "align":
            error = float(wrap_angle(env.dock[2] - env.pose()[2]))
            if abs(error) < 0.02 and abs(env.velocity()[2]) < 0.05:
                self.phase = "arm" if self.with_arm else "done"
                base = np.zeros(2, dtype=np.float32)
            else:
                base = env.robot.raw_action(0.0, float(np.clip(2.0 * error, -0.5, 0.5)))
        if self.phase == "arm":
            if self.arm_expert is None:
                self.arm_expert = ScriptedExpert(ArmFrameView(env), self.rng)
            arm = self.arm_expert.act()
            if self.arm_expert.done:
                self.phase = "done"
        return np.concatenate([base, arm]).astype(np.float32)
