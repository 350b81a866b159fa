"""``NavigationEnv``: one mobile robot in one navigation scene, as a gymnasium environment.

Observation: ``{"image": uint8 [H, W, 3]}``, the forward camera (the dataset key ``image`` of
the GNM specs). Action: the robot's RAW action (see :mod:`.robots`: ``[v, w]`` for the bases,
``[vx, vy, w]`` for the quadruped and the drone, ``[speed, steering]`` for the car), applied
for one control step at 4 Hz. ``info`` carries ``pose`` (x m, y m, yaw rad: the true pose, for
recording and scoring only), ``collision`` (the robot touched something solid during this
step), ``collisions`` (collision events so far: steps with contact after a step without),
``distance_to_goal`` (m, straight line) and ``is_success`` (within the robot's goal radius).

Scenes: a training scene (``indoor``, ``sidewalk``, ``offroad``, ``trail``, ``road``) is built
anew from every episode seed, so every episode has its own layout, looks and route (start and
goal drawn on the occupancy grid at a path length in the scene's range; the car's route is a
lane-following drive with random turns). With ``layout_seed`` the layout stays fixed and only
the route, lights and camera jitter change with the episode seed: that is how the evaluation
scenes run (their route is fixed by the layout; ``start``/``goal`` override it, e.g. with the
poses of a recorded map, and ``start_noise`` perturbs the start per episode). Each layout is
compiled once; its renderers live until the layout changes.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from xembody.config import ConfigError
from xembody.sim.engine import mujoco
from xembody.sim.engine.env import MujocoEnv
from xembody.sim.engine.geometry import quat_from_yaw, quat_mul, wrap_angle
from xembody.sim.engine.mjcf import Mjcf
from xembody.sim.engine.randomize import ModelDefaults, jitter_camera, randomize_lights
from xembody.sim.navigation import grid as occ
from xembody.sim.navigation.expert import PathFollower
from xembody.sim.navigation.lens import LensRemap
from xembody.sim.navigation.robots import MobileRobot, build_robot, get_robot
from xembody.sim.navigation.scenes import Scene, make_scene

TIMESTEP = 0.01  # s; the bases are first-order velocity servos, 25 physics steps per control step
CLEARANCE_MARGIN = 0.06  # planned paths keep at least the robot's radius plus this from obstacles
PREFERRED_CLEARANCE = 0.45  # ... and prefer this much more where there is room


class NavigationEnv(MujocoEnv):
    """A simulated mobile robot in a navigation scene (module docstring).

    Args:
        embodiment: robot name (``locobot``, ``jackal``, ``go1``, ``tello``, ``car``).
        scene: scene name (see :mod:`.scenes`).
        image_size: ``(H, W)`` of the forward camera, pixels.
        render: render the camera into observations (False: ``{}``, for fast expert runs).
        layout_seed: keep this layout for every episode (None: the episode seed's layout).
        randomize: per-episode light and camera jitter.
        redraw_rate: with ``randomize``, the lights and the camera jitter are drawn anew about
            this often per second of the episode (Poisson, from their own random stream), so
            frames a few seconds apart differ the way a map and a later run do; 0 (the
            default) keeps one draw per episode and draws nothing more.
        start: fixed start ``(x, y, yaw)`` instead of the route's.
        goal: fixed goal ``(x, y)`` instead of the route's.
        start_noise: standard deviation ``(metres, radians)`` of a per-episode start offset.
        max_steps: step limit (default: three times the expert's time on the route, plus 10 s).
        terminate_on_success: end the episode once the goal is reached.
    """

    def __init__(self, embodiment: str, scene: str, *, image_size: tuple[int, int] = (96, 96),
                 render: bool = True, layout_seed: int | None = None, randomize: bool = True,
                 start=None, goal=None, start_noise: tuple[float, float] = (0.0, 0.0),
                 max_steps: int | None = None, terminate_on_success: bool = True,
                 redraw_rate: float = 0.0):
        if not redraw_rate >= 0:
            raise ValueError(f"redraw_rate: must be >= 0 per second, got {redraw_rate!r}")
        if redraw_rate and not randomize:
            raise ValueError("redraw_rate: needs randomize=True (it redraws the randomization)")
        self.redraw_rate = float(redraw_rate)
        self._redraw_rng = None
        self.robot: MobileRobot = self._robot_spec(embodiment)
        self.family = scene
        self.layout_seed = layout_seed
        self.render_obs = render
        self.randomize = randomize
        self.fixed_start = None if start is None else np.asarray(start, dtype=float).reshape(3)
        self.fixed_goal = None if goal is None else np.asarray(goal, dtype=float).reshape(2)
        self.start_noise = tuple(float(x) for x in start_noise)
        self.step_limit = max_steps
        self.terminate_on_success = terminate_on_success
        self.lens = (LensRemap(self.robot.camera.lens, tuple(image_size))
                     if self.robot.camera.lens is not None else None)
        self._image_size = (int(image_size[0]), int(image_size[1]))
        self.scene: Scene | None = None
        self._load(0 if layout_seed is None else int(layout_seed))
        low, high = self.robot.action_limits()
        self.action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32))
        spaces = {"image": gym.spaces.Box(0, 255, (*self._image_size, 3), np.uint8)} if render else {}
        self.observation_space = gym.spaces.Dict(spaces)
        self.path = np.zeros((0, 2))
        self.goal = np.zeros(2)

    # --- layout (subclasses with more in the scene override the three hooks) ------------
    timestep = TIMESTEP

    def _robot_spec(self, embodiment: str) -> MobileRobot:
        return get_robot(embodiment)

    def _make_scene(self, layout_seed: int) -> Scene:
        return make_scene(self.family, layout_seed)

    def _build_more(self, mjcf: Mjcf) -> None:
        """Add what the scene and the robot do not have (nothing here)."""

    def _load(self, layout_seed: int) -> None:
        """Build and compile the layout of ``layout_seed`` (and new renderers for it)."""
        if self.scene is not None and self.scene.seed == layout_seed:
            return
        if self.scene is not None:
            self.renderers.close()
        self.scene = self._make_scene(layout_seed)
        mjcf = Mjcf(f"{self.robot.name}_{self.family}_{layout_seed}", timestep=self.timestep)
        self.scene.build(mjcf)
        build_robot(mjcf, self.robot,
                    render_fovy=self.lens.source_fovy if self.lens is not None else None)
        self._build_more(mjcf)
        # (re)initialize the engine's part (model, data, renderers, defaults) for this layout
        MujocoEnv.__init__(self, mjcf.to_xml(), control_rate_hz=self.robot.control_rate_hz,
                           image_size=self._image_size, render_camera="forward",
                           max_steps=self.step_limit)
        m = self.model
        ids = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
        self._qpos = [m.jnt_qposadr[ids(mujoco.mjtObj.mjOBJ_JOINT, f"base_{a}")]
                      for a in ("x", "y", "yaw")]
        self._qvel = [m.jnt_dofadr[ids(mujoco.mjtObj.mjOBJ_JOINT, f"base_{a}")]
                      for a in ("x", "y", "yaw")]
        self._servo = [ids(mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo_{a}") for a in ("x", "y", "yaw")]
        self._camera = ids(mujoco.mjtObj.mjOBJ_CAMERA, "forward")
        trunk = ids(mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self._trunk = m.body_mocapid[trunk] if trunk >= 0 else None
        robot_geom = ids(mujoco.mjtObj.mjOBJ_GEOM, "robot_collision")
        self._robot_mask = self.geom_mask([robot_geom])
        self._solid_mask = self.geom_mask(
            [g for g in range(m.ngeom) if m.geom_contype[g] & 1 and g != robot_geom])
        self._costmap: occ.CostMap | None = None
        self._ids_more()

    def _ids_more(self) -> None:
        """Look up the ids of what :meth:`_build_more` added (after every compile)."""

    @property
    def costmap(self) -> occ.CostMap:
        """Where this robot may drive in the current layout (built on first use)."""
        if self._costmap is None:
            r = self.robot.radius
            grid = self.scene.occupancy(self.robot.z_band)
            self._costmap = occ.CostMap.build(grid, r + CLEARANCE_MARGIN,
                                              r + CLEARANCE_MARGIN + PREFERRED_CLEARANCE)
        return self._costmap

    # --- episode ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (the same ``seed`` gives the same episode, bit for bit).

        ``options`` may give ``start`` ``(x, y, yaw)`` and ``goal`` ``(x, y)`` for this episode,
        and ``layout_seed`` (this episode's layout, instead of the constructor's or the seed's).
        """
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        layout = (options or {}).get("layout_seed", self.layout_seed)
        self._load(int(seed) if layout is None else int(layout))
        return super().reset(seed=seed, options=options)

    def _reset_scene(self, rng, options):
        if self.randomize:  # its own stream: the route does not depend on it
            self._randomize(self.episode_rng(2))
        self._redraw_rng = self.episode_rng(3) if self.redraw_rate else None
        start, goal, path = self._route(rng, options)
        d = self.data
        d.qpos[self._qpos] = start
        self.goal = goal
        self.path = path
        self.start_pose = start.copy()
        self._cmd = np.zeros(3)
        self._gait = [0.0, 0.0]  # phase (rad), level (0 standing .. 1 full trot)
        self._collided = False
        self._touching = False
        self.collisions = 0
        if self.step_limit is None:
            seconds = 3.0 * max(occ.path_length(path), 1.0) / self.robot.speed + 10.0
            self.max_steps = int(math.ceil(seconds * self.robot.control_rate_hz))
        mujoco.mj_forward(self.model, d)
        self._pose_trunk()

    def _route(self, rng, options) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Start pose, goal and the planned path of this episode."""
        scene = self.scene
        start = options.get("start", self.fixed_start)
        goal = options.get("goal", self.fixed_goal)
        if scene.lanes is not None and start is None and goal is None:
            path, _ = scene.lanes.drive(rng, rng.uniform(120.0, 200.0))
            return _pose_along(path), path[-1].copy(), path
        if start is None and scene.route is not None:
            start = _pose_along(scene.route)
        if goal is None and scene.route is not None:
            goal = scene.route[-1]
        if start is not None:
            start = np.asarray(start, dtype=float).copy()
            noise_m, noise_rad = self.start_noise
            start[:2] += rng.normal(0.0, noise_m, 2)
            start[2] = float(wrap_angle(start[2] + rng.normal(0.0, noise_rad)))
        try:
            path = plan_route(self.costmap, rng, scene, start=start, goal=goal)
        except NoRouteError as exc:
            raise NoRouteError(f"robot {self.robot.name!r} (footprint radius {self.robot.radius:.2f} m) "
                               f"has no route in scene {scene.family!r}: {exc}; scenes it is "
                               f"trained in: {', '.join(self.robot.training_scenes)}") from None
        if start is None:  # facing roughly along the path, as a driver starts out
            heading = _pose_along(path)[2]
            start = np.array([*path[0], wrap_angle(heading + rng.normal(0.0, 0.3))])
        return start, np.asarray(path[-1], dtype=float).copy(), path

    def _randomize(self, rng) -> None:
        m = self.model
        randomize_lights(m, rng, self.defaults, pos_std=1.0, diffuse=(0.3, 0.75),
                         headlight=(0.25, 0.45))
        cam = self.robot.camera
        jitter_camera(m, self._camera, rng, self.defaults, pos_std=cam.jitter_pos,
                      angle_std=cam.jitter_angle)

    # --- control ------------------------------------------------------------------------
    def _set_action(self, action):
        self._cmd = self.robot.body_velocity(action)
        self._collided = False
        if self._redraw_rng is not None and self._redraw_rng.random() < -math.expm1(
                -self.redraw_rate / self.robot.control_rate_hz):
            self._randomize(self._redraw_rng)

    def _before_substep(self, fraction):
        forward, left, yaw_rate = self._cmd
        yaw = self.data.qpos[self._qpos[2]]
        c, s = math.cos(yaw), math.sin(yaw)
        self.data.ctrl[self._servo[0]] = c * forward - s * left
        self.data.ctrl[self._servo[1]] = s * forward + c * left
        self.data.ctrl[self._servo[2]] = yaw_rate
        gait = self.robot.gait
        if gait is not None:
            r = self.robot
            effort = max(math.hypot(forward, left) / (0.5 * r.max_linear),
                         abs(yaw_rate) / (0.5 * r.max_angular))
            dt = self.model.opt.timestep
            self._gait[1] += (min(1.0, effort) - self._gait[1]) * min(1.0, dt / 0.15)
            if self._gait[1] > 1e-3:
                self._gait[0] = (self._gait[0] + 2 * math.pi * gait.frequency_hz * dt) % (
                    2 * math.pi)
            self._pose_trunk()

    def _after_substep(self):
        if self.touching(self._robot_mask, self._solid_mask):
            self._collided = True

    def _pose_trunk(self) -> None:
        """Place the legged robot's trunk (and camera) for the current gait phase."""
        if self._trunk is None:
            return
        gait = self.robot.gait
        x, y, yaw = self.pose()
        phase, level = self._gait
        heave = gait.bob * level * math.sin(phase)
        pitch = gait.pitch * level * math.sin(phase)
        self.data.mocap_pos[self._trunk] = (x, y, self.robot.base_z + heave)
        # yaw, then pitch about the body's y axis (positive: nose down)
        pitch_q = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
        self.data.mocap_quat[self._trunk] = quat_mul(quat_from_yaw(yaw), pitch_q)

    # --- queries ------------------------------------------------------------------------
    def pose(self) -> np.ndarray:
        """True pose ``(x m, y m, yaw rad)`` of the robot, yaw in [-pi, pi)."""
        q = self.data.qpos[self._qpos]
        return np.array([q[0], q[1], float(wrap_angle(q[2]))])

    def velocity(self) -> np.ndarray:
        """Body-frame ``(forward m/s, left m/s, yaw rate rad/s)``."""
        vx, vy, w = self.data.qvel[self._qvel]
        yaw = self.data.qpos[self._qpos[2]]
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * vx + s * vy, -s * vx + c * vy, w])

    def distance_to_goal(self) -> float:
        return float(np.linalg.norm(self.pose()[:2] - self.goal))

    def make_expert(self, excursion_rate: float = 0.0, path_offset: float = 0.0,
                    sidestep_share: float = 0.0, nominal_speed: float | None = None,
                    look_share: float = 0.0, corner_weight: float = 0.0):
        """The scripted expert of this episode (plans were made at reset); ``excursion_rate``:
        its drifts off the path per second, for recovery data, ``sidestep_share`` of them
        sidesteps and ``look_share`` looks, ``corner_weight`` drawing more of them where the
        path turns (see :mod:`.expert`); ``path_offset``: metres to the left (negative: right)
        of the planned path that it drives, where free (:func:`~.grid.offset_path`);
        ``nominal_speed``: m/s it cruises at instead of the robot's own (see :mod:`.expert`)."""
        path = occ.offset_path(self.path, self.costmap, path_offset) if path_offset else self.path
        return PathFollower(self, path, self.episode_rng(1), excursion_rate=excursion_rate,
                            sidestep_share=sidestep_share, nominal_speed=nominal_speed,
                            look_share=look_share, corner_weight=corner_weight)

    def make_route_expert(self, noise: float = 0.3):
        """A steadier expert at the robot's nominal speed, for recording topological maps."""
        return PathFollower(self, self.path, self.episode_rng(1), speed=self.robot.speed,
                            noise=noise)

    def render_forward(self) -> np.ndarray:
        """The forward camera image, uint8 [H, W, 3] (through the lens where there is one)."""
        if self.lens is None:
            return self.render_camera(self._camera)
        return self.lens(self.render_camera(self._camera, self.lens.source_size))

    def render(self):
        return self.render_forward()

    def _observation(self):
        return {"image": self.render_forward()} if self.render_obs else {}

    def _evaluate(self):
        # one event per run of control steps with contact: counted per step, not per physics
        # substep, where a robot grazing a wall flickers in and out of contact
        if self._collided and not self._touching:
            self.collisions += 1
        self._touching = self._collided
        distance = self.distance_to_goal()
        success = distance < self.robot.goal_radius
        info = {"pose": self.pose(), "collision": self._collided, "collisions": self.collisions,
                "distance_to_goal": distance, "is_success": bool(success)}
        return float(success), bool(success and self.terminate_on_success), info

    def _reset_info(self) -> dict:
        return {"pose": self.pose(), "collision": False, "collisions": 0,
                "distance_to_goal": self.distance_to_goal(), "is_success": False,
                "goal": self.goal.copy(), "layout_seed": self.scene.seed}

    def _get_extra_state(self):
        # the randomized fields as they are now (redraw_rate changes them mid-episode)
        return (self._cmd.copy(), list(self._gait), self._collided, self._touching,
                self.collisions, ModelDefaults(self.model))

    def _set_extra_state(self, extra):
        cmd, gait, self._collided, self._touching, self.collisions, look = extra
        self._cmd, self._gait = cmd.copy(), list(gait)
        look.restore(self.model)
        self._pose_trunk()


class NoRouteError(ConfigError, RuntimeError):
    """A robot cannot drive in a scene: no free cell for its footprint, or no path from its
    start to the goal. A ConfigError, so the CLI prints it as an error naming the robot and
    the scene instead of a traceback."""


def plan_route(costmap: occ.CostMap, rng, scene: Scene, *, start=None, goal=None) -> np.ndarray:
    """A smooth collision-free path ``[N, 2]`` (points every 0.1 m) for an episode.

    With ``start`` and ``goal`` given, the cheapest path between them. Otherwise the start is
    drawn among the free cells (near ``scene.start_near`` when set) and the goal among the
    cells reachable at a path length within ``scene.route_length`` (the farthest reachable
    cell when none is that far). Raises :class:`NoRouteError` when there is no such path.
    """
    free = np.argwhere(costmap.free)
    if len(free) == 0:
        raise NoRouteError(f"{scene.family} seed {scene.seed}: no free cell for the robot")
    if start is not None:
        s_cell = costmap.snap(start[:2])
        if s_cell is None:
            raise NoRouteError(f"{scene.family} seed {scene.seed}: start {start[:2]} is not "
                               "in free space")
    else:
        candidates = free
        if scene.start_near is not None:
            centres = costmap.grid.centre(free[:, 0], free[:, 1])
            near = np.linalg.norm(centres - scene.start_near, axis=1) < 3.0
            candidates = free[near] if near.any() else free
        s_cell = tuple(int(v) for v in candidates[int(rng.integers(len(candidates)))])
    dist, parent = occ.shortest_paths(costmap, s_cell)
    if goal is not None:
        g_cell = costmap.snap(goal)
        if g_cell is None or not np.isfinite(dist[g_cell]):
            raise NoRouteError(f"{scene.family} seed {scene.seed}: goal {list(goal)} is not "
                               "reachable from the start")
    else:
        # the cost is metres weighted by the clearance penalty: where paths have room (where
        # they mostly run) it is the path length
        length = dist
        lo, hi = scene.route_length
        ok = np.argwhere((length >= lo) & (length <= hi))
        if len(ok) == 0:
            finite = np.where(np.isfinite(length), length, -1.0)
            ok = np.argwhere(finite == finite.max())
        g_cell = tuple(int(v) for v in ok[int(rng.integers(len(ok)))])
    cells = occ.extract_path(costmap, parent, g_cell)
    if start is not None:
        cells = np.vstack([np.asarray(start[:2]), cells[1:]]) if len(cells) > 1 else cells
    if goal is not None:
        cells = np.vstack([cells[:-1], np.asarray(goal)]) if len(cells) > 1 else cells
    path = occ.shortcut(costmap, cells)
    path = occ.resample(path, 0.1)
    return occ.smooth(path, costmap)


def _pose_along(path: np.ndarray) -> np.ndarray:
    """``(x, y, yaw)`` at the start of ``path``, facing along its first metre."""
    ahead = path[min(len(path) - 1, 10)] - path[0]
    yaw = math.atan2(ahead[1], ahead[0]) if np.linalg.norm(ahead) > 1e-9 else 0.0
    return np.array([path[0][0], path[0][1], yaw])
