"""Navigation and mobile-manipulation episodes, run through the deploy runtime, and the
recorded maps they follow (:func:`map_for`, :func:`map_env`). Importing this module imports
MuJoCo.

As in the paper's "Navigation Details": a topological map is recorded once per robot and
evaluation scene by driving the expert along the route at 4 Hz; every episode starts near the
map's first node (a per-seed offset of 0.15 m / 0.1 rad) and the robot navigates by the map
with the :class:`~xembody.deploy.navigator.TopologicalNavigator`, the
:class:`~xembody.deploy.controller.WaypointController` and the simulator's
:class:`~xembody.deploy.robot.Robot` adapter: the code that would drive a real robot. Success
is the simulator's verdict (the final node's place reached within the robot's goal radius),
not the navigator's.

The expert reference navigates with :class:`~xembody.eval.oracles.OraclePolicy`
(distances and waypoints from the true pose); the random one with random distances and
waypoints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from xembody.data.episode import DataError
from xembody.data.formats.topomap import TopologicalMap
from xembody.deploy.controller import WaypointController, waypoint_dt
from xembody.deploy.manipulation import ManipulationConfig, ManipulationRunner
from xembody.deploy.mobile_manipulation import MobileManipulator, run_mobile_manipulation
from xembody.deploy.navigator import NavigatorConfig, TopologicalNavigator, run_navigation
from xembody.eval.agents import (
    AgentSpec,
    RandomArmPolicy,
    RandomNavigationPolicy,
    default_dataset,
    load_policy,
)
from xembody.eval.oracles import ArmOraclePolicy, HalfOraclePolicy, OraclePolicy
from xembody.eval.sim_robots import SimMobileManipulator, SimNavRobot, base_limits
from xembody.sim.envs import mobile_env_class
from xembody.sim.navigation.record import read_map_sidecar, record_map
from xembody.sim.navigation.scenes import EVALUATION_SCENES, WORLD_VERSION

MAP_LAYOUT_SEED = 0  # one fixed layout per evaluation scene, like the paper's two real places
EGG_SCENE = "egg_kitchen"


class _Recorder:
    """Wraps a Robot adapter and keeps the frames it shows (for rollout videos)."""

    def __init__(self, robot, keys: list[str]):
        self.robot, self.keys, self.frames = robot, keys, []
        self.info = robot.info

    def observe(self):
        images = self.robot.observe()
        self.frames.append(np.concatenate([images[k] for k in self.keys], axis=1))
        return images

    def apply(self, command):
        self.robot.apply(command)

    def reset(self):
        self.robot.reset()


def pose_to_node_distances(poses, map_poses) -> np.ndarray:
    """float [T, N] metres from each of T robot poses (x, y, yaw) to each of N map nodes."""
    xy = np.asarray(poses, dtype=np.float64)[:, None, :2]
    return np.linalg.norm(xy - np.asarray(map_poses, dtype=np.float64)[None, :, :2], axis=-1)


def route_progress(to_nodes: np.ndarray, radius_m: float = 0.5) -> float:
    """How far along the map's route the robot got, from :func:`pose_to_node_distances`.

    The index of the furthest map node whose place the robot came within ``radius_m`` of, over
    the last node's index: 1.0 at the goal, 0.0 for a robot that never passed node 0's
    neighbourhood. A success rate of 0 says nothing of a policy that drives half the route;
    this does. Nodes are taken in route order, so a robot that cuts a corner still counts the
    nodes beyond it.
    """
    passed = np.flatnonzero((to_nodes <= radius_m).any(axis=0))
    furthest = int(passed[-1]) if passed.size else 0
    return furthest / max(1, to_nodes.shape[1] - 1)


# The paper evaluated the Tello (a wide distorting lens, never in training data) in scenes with
# bright objects marking the corners, the other robots in the everyday ones.
CORNER_MARKER_ROBOTS = ("tello",)


def evaluation_scene(embodiment: str, scene: str) -> str:
    """The scene name ``embodiment`` is evaluated in: ``scene+corner_markers`` for the Tello
    in an evaluation scene, as in the paper, ``scene`` otherwise."""
    if embodiment in CORNER_MARKER_ROBOTS and scene in EVALUATION_SCENES:
        return f"{scene}+corner_markers"
    return scene


def map_for(embodiment: str, scene: str, image_size: int, maps_dir: Path) -> Path:
    """The evaluation map of (robot, scene), recorded on first use and reused afterwards (in
    :func:`evaluation_scene`: the Tello's with corner markers)."""
    scene = evaluation_scene(embodiment, scene)
    folder = maps_dir / f"{embodiment}_{scene.replace('+', '_')}_{image_size}px"
    try:  # a map of an older world, or recorded under the scene's own look: record anew
        meta = read_map_sidecar(folder)
        current = (meta.get("randomize") is True and meta.get("scene") == scene
                   and meta.get("world_version") == WORLD_VERSION)
    except DataError:
        current = False
    if not current or not (folder / "map.json").exists():
        summary = record_map(embodiment, scene, MAP_LAYOUT_SEED, folder,
                             image_size=(image_size, image_size))
        if not summary["success"]:
            raise RuntimeError(f"the expert could not record a clean map of {scene} with "
                               f"{embodiment}: {summary}")
    return folder


def map_env(map_dir: str | Path, *, embodiment: str | None = None,
            image_size: tuple[int, int] | None = None,
            start_noise: tuple[float, float] = (0.15, 0.1), max_steps: int | None = None,
            render: bool = True):
    """The evaluation env of a recorded map: its scene layout, start at node 0 (perturbed by
    ``start_noise`` per episode seed), goal at the last node's place, and a step limit of twice
    the map's length plus 20 steps unless ``max_steps``. ``embodiment`` may differ from the
    robot that recorded the map."""
    meta = read_map_sidecar(map_dir)
    topomap = TopologicalMap.load(map_dir)
    if topomap.poses is None:
        raise DataError(f"{map_dir}: the map has no poses to score a run against")
    size = image_size or tuple(meta.get("image_size", (96, 96)))
    limit = max_steps or 2 * len(topomap) + 20
    embodiment = embodiment or meta["embodiment"]
    return mobile_env_class(embodiment)(embodiment, meta["scene"], image_size=size,
                                        layout_seed=meta["layout_seed"], start=topomap.poses[0],
                                        goal=topomap.poses[-1][:2], start_noise=start_noise,
                                        max_steps=limit, render=render)


def _navigation_policy(spec: AgentSpec, robot, topomap, embodiment: str, seed: int):
    """(policy, dataset name) for the navigator."""
    if spec.kind == "expert":
        return OraclePolicy(robot.pose, topomap), "oracle"
    if spec.kind == "random":
        return RandomNavigationPolicy(seed), "random"
    policy = load_policy(spec.checkpoint, spec.device)
    dataset = spec.dataset or default_dataset(policy, embodiment, navigation=True)
    if spec.oracle is not None:
        policy = HalfOraclePolicy(policy, OraclePolicy(robot.pose, topomap), spec.oracle)
    return policy, dataset


def _parts(robot, spec, topomap, embodiment, seed):
    policy, dataset = _navigation_policy(spec, robot, topomap, embodiment, seed)
    config = NavigatorConfig(dataset=dataset, seed=seed, node_spacing_s=spec.node_spacing_s,
                             lost_distance=spec.lost_distance, search_ahead=spec.search_ahead,
                             close_threshold=spec.close_threshold, waypoints=spec.waypoints,
                             subgoal_lead=spec.subgoal_lead,
                             waypoint_spacing=spec.waypoint_spacing,
                             view_shift_max=spec.view_shift_max)
    navigator = TopologicalNavigator(policy, topomap, config)
    controller = WaypointController(base_limits(robot.env.robot),
                                    dt=waypoint_dt(config.waypoint_index, topomap.rate_hz))
    return navigator, controller


def navigation_episode(embodiment: str, scene: str, spec: AgentSpec, seed: int, image_size: int,
                       maps_dir: Path, record: bool) -> dict:
    """One navigation run by the map; returns success, collisions, steps, route progress (see
    :func:`route_progress`), the navigator trace and frames."""
    folder = map_for(embodiment, scene, image_size, maps_dir)
    topomap = TopologicalMap.load(folder)
    robot = SimNavRobot(map_env(folder), seed=seed)
    robot.reset(seed)
    navigator, controller = _parts(robot, spec, topomap, embodiment, seed)
    runner = _Recorder(robot, ["image"]) if record else robot
    poses = [robot.pose()]

    def moved_and_ended() -> bool:
        poses.append(robot.pose())
        return robot.ended

    steps = run_navigation(runner, navigator, controller, max_steps=robot.env.max_steps,
                           stop=moved_and_ended)
    result = robot.result()
    success = bool(result["success"])
    to_nodes = pose_to_node_distances(poses, topomap.poses)
    frames = navigation_video_frames(runner.frames, steps, topomap) if record else []
    trace = navigation_trace(steps, poses, to_nodes)
    return {"success": success, "collisions": int(result.get("collisions", 0)),
            "steps": int(result["steps"]), "progress": 1.0 if success else route_progress(to_nodes),
            "localized": localized_share(trace), "trace": trace,
            "frames": frames, "fps": topomap.rate_hz}


LOCALIZED_NODES = 8  # 2 s of route at the maps' 4 Hz: two followed nodes at the default 1 s


def localized_share(trace: list[dict], tolerance: int = LOCALIZED_NODES) -> float:
    """Share of a run's navigator steps whose localized node lies within ``tolerance`` recorded
    nodes of the map node nearest the robot (``trace`` as :func:`navigation_trace` writes it).

    A run can reach the goal with the navigator lost, by following the corridor it is in; this
    says whether the map guided it. NaN for an empty trace.
    """
    if not trace:
        return float("nan")
    return float(np.mean([abs(row["node"] - row["true_node"]) <= tolerance for row in trace]))


VIDEO_SCALE = 3  # 64 px frames are too small to read; nearest-neighbour keeps the pixels


def navigation_video_frames(frames: list[np.ndarray], steps, topomap) -> list[np.ndarray]:
    """Rollout video frames: the camera view, the subgoal's map image and the localized
    node's map image side by side, each captioned, scaled ``VIDEO_SCALE`` x.

    ``frames`` uint8 [H, W, 3] are what the robot saw before each of the navigator's
    ``steps`` (one each; a last frame after the final step is kept with the last decision).
    Returns uint8 [3 H', 3 W' + ..., 3] frames, one per input frame.
    """
    if not steps:
        return []
    out = []
    for t, frame in enumerate(frames):
        step = steps[min(t, len(steps) - 1)]
        panels = [(frame, f"camera t={t}"),
                  (topomap.images[step.subgoal], f"subgoal {step.subgoal}"),
                  (topomap.images[step.node], f"localized {step.node}")]
        tiles = []
        for image, caption in panels:
            h, w = image.shape[:2]
            big = Image.fromarray(image).resize((w * VIDEO_SCALE, h * VIDEO_SCALE),
                                                Image.NEAREST)
            canvas = Image.new("RGB", (big.width, big.height + 14), (0, 0, 0))
            canvas.paste(big, (0, 14))
            ImageDraw.Draw(canvas).text((2, 1), caption, fill=(255, 255, 255))
            tiles.append(np.asarray(canvas))
        spacer = np.zeros((tiles[0].shape[0], 4, 3), dtype=np.uint8)
        out.append(np.concatenate([tiles[0], spacer, tiles[1], spacer, tiles[2]], axis=1))
    return out


def navigation_trace(steps, poses, to_nodes: np.ndarray) -> list[dict]:
    """One JSON-ready row per navigator step: what it decided next to where the robot was.

    ``poses`` are the true poses before each step, ``to_nodes`` their
    :func:`pose_to_node_distances`. ``true_node`` is the map node nearest the robot, so
    ``node - true_node`` is the localization error in nodes; ``distances`` are the predicted
    steps to ``candidates``.
    """
    rows = []
    for t, (step, pose) in enumerate(zip(steps, poses)):
        rows.append({
            "t": t, "pose": [round(float(v), 4) for v in pose[:3]],
            "true_node": int(np.argmin(to_nodes[t])),
            "node": int(step.node), "subgoal": int(step.subgoal),
            "candidates": [int(c) for c in step.candidates],
            "distances": [round(float(d), 3) for d in step.distances],
            "searched": bool(step.searched),
            "reached": bool(step.reached),
            "waypoint": [round(float(v), 4) for v in step.waypoint],
        })
    return rows


def egg_episode(spec: AgentSpec, seed: int, image_size: int, maps_dir: Path,
                record: bool) -> dict:
    """One Egg Nav/Pick/Place run: the base by the map, then the arm on the wrist camera.

    Returns the phase outcomes (``navigate``, ``pick``, ``place``) besides the totals.
    """
    folder = map_for("mobile_aloha", EGG_SCENE, image_size, maps_dir)
    topomap = TopologicalMap.load(folder)
    robot = SimMobileManipulator(map_env(folder, start_noise=(0.05, 0.05)), seed=seed)
    robot.reset(seed)
    env = robot.env
    navigator, controller = _parts(robot, spec, topomap, "mobile_aloha", seed)
    if spec.kind == "policy":
        arm_policy = load_policy(spec.checkpoint, spec.device)
        arm_dataset = default_dataset(arm_policy, "widowx")  # the paper: zero-shot from tabletop data
        n_execute = spec.n_execute
    elif spec.kind == "expert":
        arm_policy, arm_dataset, n_execute = ArmOraclePolicy(env), "oracle", 1
    else:
        arm_policy, arm_dataset, n_execute = RandomArmPolicy(seed), "random", 1
    runner = ManipulationRunner(arm_policy, ManipulationConfig(dataset=arm_dataset,
                                                               n_execute=n_execute, seed=seed))
    switcher = MobileManipulator(navigator, controller, runner, arm_goal=env.arm_goal_image())
    keys = [k for k in robot.info.cameras]
    stepper = _Recorder(robot, keys) if record else robot
    run_mobile_manipulation(stepper, switcher, steps=env.max_steps, stop=lambda: robot.ended)
    result = robot.result()
    phases = {k: bool(v) for k, v in result.get("phases", {}).items()}
    return {"success": bool(result["success"]), "collisions": int(result.get("collisions", 0)),
            "steps": int(result["steps"]), "phases": phases,
            "frames": stepper.frames if record else [], "fps": topomap.rate_hz}
