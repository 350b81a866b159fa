"""The simulator's embodiments behind the deploy runtime's :class:`~xembody.deploy.robot.Robot`
interface, so the runtime drives a simulated robot exactly as it drives a real one (the
evaluation's closed loop; the simulator itself knows nothing of the runtime).

| adapter | env | cameras (key: role) | commands |
|---|---|---|---|
| :class:`SimNavRobot` | :class:`~xembody.sim.navigation.env.NavigationEnv` | ``image``: forward | :class:`VelocityCommand` |
| :class:`SimArmRobot` | :class:`~xembody.sim.manipulation.env.ManipulationEnv` | ``wrist_image``: wrist, ``image``: third-person | :class:`ArmCommand` |
| :class:`SimMobileManipulator` | :class:`~xembody.sim.mobile_manipulation.env.MobileManipulationEnv` | ``image``: forward, ``wrist_image``: wrist | both |

``apply`` runs one control step of the simulation (the timing contract of a simulator). A
velocity command becomes the robot's raw action (a car steers for the asked yaw rate; a base
that cannot strafe ignores ``lateral``, which the runtime never sends it); an arm command is a
unified 7-D action in metres/radians per step with the gripper -1 open .. +1 closed, turned into
the arm's raw convention. A mobile manipulator holds its arm still (gripper as it is) while it
drives and its base still while the arm moves. Each adapter keeps the env's last ``info`` and
sums up the episode in :meth:`SimRobot.result` (for scoring a run).
"""

from __future__ import annotations

import numpy as np

from xembody.deploy.robot import (
    ArmCommand,
    ArmLimits,
    BaseLimits,
    CameraInfo,
    Command,
    RobotInfo,
    VelocityCommand,
)
from xembody.sim.envs import make_env
from xembody.sim.manipulation.env import ManipulationEnv
from xembody.sim.mobile_manipulation.env import MobileManipulationEnv
from xembody.sim.navigation.env import NavigationEnv

ARM_CAMERA_KEYS = {"wrist": "wrist_image", "third_person": "image"}


class SimRobot:
    """Common part of the adapters: episodes, observations and the run's summary.

    Args:
        env: the simulation environment.
        info: what the runtime needs to know about the robot.
        seed: the episode seed of the first :meth:`reset` without a seed (then the next ones).
    """

    def __init__(self, env, info: RobotInfo, seed: int = 0):
        self.env = env
        self.info = info
        self.next_seed = int(seed)
        self.last_info: dict = {}
        self._obs: dict | None = None
        self.steps = 0
        self.succeeded = False
        self.ended = False

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (``seed``, or the next seed in turn)."""
        if seed is None:
            seed, self.next_seed = self.next_seed, self.next_seed + 1
        self._obs, self.last_info = self.env.reset(seed=int(seed))
        self.steps = 0
        self.succeeded = False
        self.ended = False

    def observe(self) -> dict[str, np.ndarray]:
        """The latest image of every camera, by key (uint8 [H, W, 3])."""
        if self._obs is None:
            raise RuntimeError(f"robot {self.info.name!r}: observe() before reset()")
        return self._images(self._obs)

    def _images(self, obs: dict) -> dict[str, np.ndarray]:
        return {key: obs[key] for key in self.info.cameras}

    def apply(self, command: Command) -> None:
        """Run one control step with ``command``."""
        if self._obs is None:
            raise RuntimeError(f"robot {self.info.name!r}: apply() before reset()")
        self._obs, _, terminated, truncated, self.last_info = self.env.step(self._action(command))
        self.steps += 1
        self.succeeded = self.succeeded or bool(self.last_info.get("is_success"))
        self.ended = self.ended or bool(terminated or truncated)

    def _action(self, command: Command) -> np.ndarray:
        raise NotImplementedError

    def result(self) -> dict:
        """The episode so far: ``success`` (the task was solved at some step), ``steps``,
        ``ended`` (the env's episode is over) and the env's last ``info`` entries that are
        plain numbers or flags (collisions, distance to goal, phases...)."""
        plain = {k: v for k, v in self.last_info.items()
                 if isinstance(v, (bool, int, float, np.floating, np.integer, dict))}
        return {**plain, "success": self.succeeded, "steps": self.steps, "ended": self.ended}

    def _wrong(self, command: Command) -> TypeError:
        return TypeError(f"robot {self.info.name!r} cannot execute a "
                         f"{type(command).__name__}")


def base_limits(robot) -> BaseLimits:
    """:class:`BaseLimits` of a :class:`~xembody.sim.navigation.robots.MobileRobot`."""
    return BaseLimits(max_linear=robot.max_linear, max_angular=robot.max_angular,
                      max_lateral=robot.max_lateral, reverse=robot.reverse)


class SimNavRobot(SimRobot):
    """A :class:`~xembody.sim.navigation.env.NavigationEnv` robot (``image``: forward camera)."""

    def __init__(self, env, seed: int = 0):
        height, width = env.image_size
        robot = env.robot
        info = RobotInfo(robot.name, {"image": CameraInfo("image", "forward", height, width)},
                         robot.control_rate_hz, base=base_limits(robot))
        super().__init__(env, info, seed)

    def _action(self, command: Command) -> np.ndarray:
        if not isinstance(command, VelocityCommand):
            raise self._wrong(command)
        return self.env.robot.raw_action(command.linear, command.angular, command.lateral)

    def pose(self) -> np.ndarray:
        """True pose ``(x, y, yaw)`` (for scoring; the runtime never reads it)."""
        return self.env.pose()


class SimArmRobot(SimRobot):
    """A :class:`~xembody.sim.manipulation.env.ManipulationEnv` arm (its cameras by the RLDS
    keys of its recordings: ``wrist_image``, ``image``)."""

    def __init__(self, env, seed: int = 0):
        height, width = env.image_size
        cameras = {ARM_CAMERA_KEYS[role]: CameraInfo(ARM_CAMERA_KEYS[role], role, height, width)
                   for role in env.cameras}
        arm = env.arm
        info = RobotInfo(arm.name, cameras, arm.control_rate_hz,
                         arm=ArmLimits(max_translation=arm.max_step_m,
                                       max_rotation=arm.max_step_rad))
        super().__init__(env, info, seed)

    def _images(self, obs: dict) -> dict[str, np.ndarray]:
        return {ARM_CAMERA_KEYS[role]: obs[role] for role in self.env.cameras}

    def _action(self, command: Command) -> np.ndarray:
        if isinstance(command, VelocityCommand) and command.is_stop:
            command = ArmCommand(np.r_[np.zeros(6), self.env.gripper_state])
        if not isinstance(command, ArmCommand):
            raise self._wrong(command)
        return self.env.to_raw(command.action)


class SimMobileManipulator(SimRobot):
    """A :class:`~xembody.sim.mobile_manipulation.env.MobileManipulationEnv` robot."""

    def __init__(self, env, seed: int = 0):
        height, width = env.image_size
        cameras = {"image": CameraInfo("image", "forward", height, width),
                   "wrist_image": CameraInfo("wrist_image", "wrist", height, width)}
        arm = env.arm
        info = RobotInfo(env.robot.name, cameras, env.robot.control_rate_hz,
                         base=base_limits(env.robot),
                         arm=ArmLimits(max_translation=arm.max_step_m,
                                       max_rotation=arm.max_step_rad))
        super().__init__(env, info, seed)

    def _action(self, command: Command) -> np.ndarray:
        hold = np.r_[np.zeros(6), self.env.gripper_state]
        if isinstance(command, VelocityCommand):
            base = self.env.robot.raw_action(command.linear, command.angular)
            return np.concatenate([base, hold]).astype(np.float32)
        if isinstance(command, ArmCommand):
            return np.concatenate([np.zeros(2), command.action]).astype(np.float32)
        raise self._wrong(command)

    def pose(self) -> np.ndarray:
        return self.env.pose()


ADAPTERS: dict[type, type[SimRobot]] = {ManipulationEnv: SimArmRobot,
                                        NavigationEnv: SimNavRobot,
                                        MobileManipulationEnv: SimMobileManipulator}


def make_robot(embodiment: str, task: str, *, seed: int = 0, **env_kwargs) -> SimRobot:
    """The adapter for ``embodiment`` doing ``task`` (an arm task, a navigation scene, or
    ``egg_kitchen`` for ``mobile_aloha``; :mod:`xembody.sim.envs`); ``env_kwargs`` go to the
    env."""
    env = make_env(embodiment, task, **env_kwargs)
    return ADAPTERS[type(env)](env, seed)
