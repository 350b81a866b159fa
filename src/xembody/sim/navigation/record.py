"""Record navigation data from the simulator in the real datasets' layouts.

- :func:`record_gnm_dataset`: a mobile robot's expert episodes in the GNM layout
  (``OUT/sim_<robot>_<scene>/<trajectory>/{traj_data.pkl, 0.jpg ..}`` and
  ``OUT/data_splits/sim_<robot>_<scene>/{train,test}/traj_names.txt``), read by
  :class:`~xembody.data.formats.gnm.GnmReader`. ``position`` and ``yaw`` are the simulator's
  true poses at 4 Hz, so read-back waypoints equal the true ones exactly (float64).
- :func:`record_bdd100k_dataset`: the car's drives in the BDD100K layout
  (``OUT/sim_car_road/videos/100k/<split>/<clip>.mov`` at 4 fps and
  ``info/100k/<split>/<clip>.json`` with a GPS track), read by
  :class:`~xembody.data.formats.bdd100k.Bdd100kReader`. Sim x/y metres become latitude /
  longitude around :data:`GPS_ORIGIN` by the inverse of the reader's projection
  (equirectangular on the 6378137 m sphere), ``course`` is degrees clockwise from north and
  ``speed`` m/s. By default there is a fix at every 4 Hz step, so the reader's poses equal
  the true ones up to a shift to its origin (the first fix); ``gps_rate_hz=1`` writes the
  release's 1 Hz track instead, and the reader then interpolates between fixes (a few
  centimetres on average, a few tenths of a metre at the exit of a turn).
- :func:`record_map`: drive the expert along an evaluation scene's route and save the
  topological map (4 Hz images with the poses kept for scoring) in
  :class:`~xembody.data.formats.topomap.TopologicalMap`'s layout, plus ``sim.json`` naming
  the scene (:func:`read_map_sidecar`) so that the evaluation
  (:func:`xembody.eval.mobile.map_env`) can rebuild it.

Trajectory ``i`` is the ``i``-th seed from ``seed_start`` whose expert reached the goal without
a collision (``keep_failures`` keeps every seed). Every tenth trajectory (index 9, 19, ...)
goes to the ``test`` split (GNM) or ``val`` split (BDD100K); with ``runs_per_route`` (GNM),
every tenth layout, with all its runs. Datasets are assembled in a
hidden temporary folder and renamed into place when complete. Recording uses the same worker
pool as the arm recordings (:func:`xembody.sim.record.record_episodes`), so the output does
not depend on ``workers``.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xembody.atomic import remove_abandoned, replace_dir, temp_dir_beside, write_json_atomic
from xembody.data.episode import DataError
from xembody.data.formats.bdd100k import write_bdd100k_clip
from xembody.data.formats.gnm import write_gnm_splits, write_gnm_trajectory
from xembody.data.formats.topomap import TopologicalMap
from xembody.data.places import write_places
from xembody.sim.envs import mobile_env_class
from xembody.sim.navigation.env import NavigationEnv
from xembody.sim.navigation.expert import check_excursion_shares
from xembody.sim.navigation.grid import path_length
from xembody.sim.navigation.robots import get_robot
from xembody.sim.navigation.scenes import EVALUATION_SCENES, SCENES, TRAINING_SCENES, WORLD_VERSION
from xembody.sim.record import record_episodes

log = logging.getLogger(__name__)

GPS_ORIGIN = (37.8719, -122.2585)  # latitude, longitude of the sim's x = y = 0 (Berkeley)
EARTH_RADIUS_M = 6378137.0  # the sphere of the BDD100K reader's projection
START_TIME_MS = 1_500_000_000_000  # clip start times: this plus one minute per seed
TEST_EVERY = 10
SIM_INFO = "sim_info.json"
# What a GNM recording holds; bump when it changes, so that caches recorded before are not
# read as if they held it (2: traj_data.pkl carries the expert's ``drift`` flags).
RECORDING_FORMAT = 2
MAP_SIDECAR = "sim.json"


def dataset_name(embodiment: str, scene: str) -> str:
    return f"sim_{embodiment}_{scene}"


def check_pair(embodiment: str, scene: str) -> None:
    """Refuse robot/scene pairs that must not make training data (ValueError saying why)."""
    robot = get_robot(embodiment)
    if scene not in SCENES:
        raise ValueError(f"unknown scene '{scene}'; known: {list(SCENES)}")
    if scene in EVALUATION_SCENES:
        raise ValueError(f"scene '{scene}' is held out for evaluation and never recorded as "
                         f"training data; training scenes: {list(TRAINING_SCENES)}")
    if not robot.training_scenes:
        raise ValueError(f"'{embodiment}' is a zero-shot embodiment and never in training data")
    if scene not in robot.training_scenes:
        raise ValueError(f"'{embodiment}' records in {list(robot.training_scenes)}, not in "
                         f"'{scene}'")


@dataclass(frozen=True)
class NavRecordConfig:
    """What to record (everything that changes the trajectories' content)."""

    embodiment: str
    task: str  # the scene (named ``task`` like the arm recordings' config)
    image_size: tuple[int, int] = (96, 96)
    randomize: bool = True
    excursion_rate: float = 0.0  # the expert's excursions per second (see .expert)
    redraw_rate: float = 0.0  # lights and camera jitter drawn anew per second (see .env)
    runs_per_route: int = 1  # consecutive seeds that drive one layout's route (route_options)
    routes_per_layout: int = 1  # consecutive seeds on one layout, own routes (layout_options)
    route_spread: float = 0.0  # m: a later run of a route drives up to this far beside it
    sidestep_share: float = 0.0  # the share of excursions that are sidesteps (see .expert)
    expert_speed: float | None = None  # m/s the expert cruises at; None: the robot's own
    look_share: float = 0.0  # the share of excursions that are looks (see .expert)
    corner_weight: float = 0.0  # more of the excursions where the path turns (see .expert)

    def __post_init__(self):
        # here, not only in the expert and the env, so that a bad rate fails before any
        # worker starts
        for name in ("excursion_rate", "redraw_rate"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}: must be >= 0 per second, got {getattr(self, name)}")
        if self.redraw_rate and not self.randomize:
            raise ValueError("redraw_rate: needs randomize (it redraws the randomization)")
        for name in ("runs_per_route", "routes_per_layout"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
        if self.runs_per_route > 1 and self.routes_per_layout > 1:
            raise ValueError("routes_per_layout: groups seeds by layout as runs_per_route does "
                             "by route; use one of them")
        check_excursion_shares(self.sidestep_share, self.look_share)
        if not self.corner_weight >= 0:
            raise ValueError(f"corner_weight: must be >= 0, got {self.corner_weight}")
        for name in ("sidestep_share", "look_share"):
            if getattr(self, name) and not self.excursion_rate:
                raise ValueError(f"{name}: a share of the excursions; needs excursion_rate > 0")
        if self.corner_weight and not self.excursion_rate:
            raise ValueError("corner_weight: says where excursions start; needs "
                             "excursion_rate > 0")
        if self.expert_speed is not None and not self.expert_speed > 0:
            raise ValueError(f"expert_speed: must be > 0 m/s, got {self.expert_speed}")
        if not self.route_spread >= 0:
            raise ValueError(f"route_spread: must be >= 0 m, got {self.route_spread}")
        if self.route_spread and self.runs_per_route < 2:
            raise ValueError("route_spread: spreads the later runs of a route; needs "
                             "runs_per_route >= 2")

    def make_env(self):
        return NavigationEnv(self.embodiment, self.task, image_size=self.image_size,
                             randomize=self.randomize, terminate_on_success=False,
                             redraw_rate=self.redraw_rate)

    def record(self, env, seed: int) -> dict:
        return record_trajectory(env, seed, excursion_rate=self.excursion_rate,
                                 options=route_options(env, seed, self.runs_per_route)
                                 or layout_options(seed, self.routes_per_layout),
                                 path_offset=route_offset(seed, self.runs_per_route,
                                                          self.route_spread),
                                 sidestep_share=self.sidestep_share,
                                 expert_speed=self.expert_speed, look_share=self.look_share,
                                 corner_weight=self.corner_weight)


ROUTE_START_NOISE = (0.15, 0.1)  # m, rad: a later run's start off the route's (as map_env's)


def route_options(env, seed: int, runs_per_route: int) -> dict:
    """The reset options of episode ``seed`` when groups of ``runs_per_route`` consecutive
    seeds drive one route: the group's first seed ``f`` is an ordinary episode (layout and
    route of seed ``f``); the others drive that layout from the same goal, starting within
    :data:`ROUTE_START_NOISE` of its start, each with its own look and expert noise. That is
    what a map and a later run of it are to each other, so frames of different runs show the
    same places (:mod:`xembody.data.places`). ``{}`` when ``runs_per_route`` is 1.
    """
    first = seed - seed % runs_per_route
    if runs_per_route == 1 or seed == first:
        return {}
    start, goal = _group_route(env, first)
    rng = np.random.default_rng([seed, 0x5EED])
    noisy = start.copy()
    for _ in range(20):  # a start the planner accepts: in the robot's free space
        draw = start + np.r_[rng.normal(0.0, ROUTE_START_NOISE[0], 2),
                             rng.normal(0.0, ROUTE_START_NOISE[1])]
        if env.costmap.free[env.costmap.grid.cell(draw[:2])]:
            noisy = draw
            break
    noisy[2] = math.remainder(noisy[2], 2 * math.pi)
    return {"layout_seed": first, "start": noisy, "goal": goal.copy()}


def layout_options(seed: int, routes_per_layout: int) -> dict:
    """The reset options of episode ``seed`` when groups of ``routes_per_layout`` consecutive
    seeds share the layout of the group's first seed, each run with a route of its own (start
    and goal drawn from its seed): one building's corridors driven between other places, in
    other directions, so that the same view leads on to more than one label and only the goal
    image says which. ``{}`` when ``routes_per_layout`` is 1."""
    if routes_per_layout == 1:
        return {}
    return {"layout_seed": seed - seed % routes_per_layout}


def route_offset(seed: int, runs_per_route: int, spread: float) -> float:
    """Metres to the left (negative: right) of its route that run ``seed`` drives: 0 for the
    first run of a group (the one a map would be), else uniform in ``[-spread, spread]`` from
    the seed, so a route's runs pass its places up to ``spread`` apart all along it, not only
    near the start (the expert narrows the offset where the free space does)."""
    if spread == 0 or seed % runs_per_route == 0:
        return 0.0
    return float(np.random.default_rng([seed, 0x0FF5E7]).uniform(-spread, spread))


@functools.lru_cache(maxsize=1)  # a worker records a group's runs one after another
def _group_route(env, first: int) -> tuple[np.ndarray, np.ndarray]:
    """Start pose and goal of the route of seed ``first`` (planned as for its own run)."""
    env.reset(seed=first)
    return env.start_pose.copy(), env.goal.copy()


def record_trajectory(env, seed: int, *, excursion_rate: float = 0.0,
                      options: dict | None = None, path_offset: float = 0.0,
                      sidestep_share: float = 0.0, expert_speed: float | None = None,
                      look_share: float = 0.0, corner_weight: float = 0.0) -> dict:
    """Run the expert of episode ``seed`` (with ``excursion_rate`` excursions per second,
    ``sidestep_share`` of them sidesteps and ``look_share`` looks, more of them in bends by
    ``corner_weight``, see :mod:`.expert`; ``options`` as
    :meth:`~.env.NavigationEnv.reset`'s; ``path_offset`` m beside the planned path, see
    :meth:`~.env.NavigationEnv.make_expert`; ``expert_speed`` m/s its cruising speed instead
    of the robot's own); its 4 Hz frames and true poses.

    Returns ``{"position": float64 [T, 2], "yaw": float64 [T], "speed": float64 [T],
    "images": uint8 [T, H, W, 3], "drift": bool [T - 1], "episode_metadata": {seed, success,
    collisions, length_m, layout_seed}}``; ``drift[t]``: the step from frame t to t + 1 was
    an excursion's held turn; ``success`` = the goal was reached without a collision.
    """
    obs, info = env.reset(seed=seed, options=options)
    expert = env.make_expert(excursion_rate=excursion_rate, path_offset=path_offset,
                             sidestep_share=sidestep_share, nominal_speed=expert_speed,
                             look_share=look_share, corner_weight=corner_weight)
    images, poses, speeds, drift = [obs["image"]], [info["pose"]], [0.0], []
    while not expert.done and env.steps < env.max_steps:
        obs, _, _, _, info = env.step(expert.act())
        drift.append(expert.drifting)
        images.append(obs["image"])
        poses.append(info["pose"])
        speeds.append(float(np.hypot(*env.velocity()[:2])))
    poses = np.asarray(poses)
    success = bool(info["is_success"] and info["collisions"] == 0)
    return {"position": poses[:, :2].copy(), "yaw": np.unwrap(poses[:, 2]),
            "speed": np.asarray(speeds), "images": np.stack(images),
            "drift": np.asarray(drift, dtype=bool),
            "episode_metadata": {"seed": int(seed), "success": success,
                                 "collisions": int(info["collisions"]),
                                 "length_m": path_length(poses[:, :2]),
                                 "layout_seed": int(env.scene.seed)}}


def _split_of(index: int) -> bool:
    """True when trajectory ``index`` goes to the held-out split."""
    return index % TEST_EVERY == TEST_EVERY - 1


def _summary(config: NavRecordConfig, metas: list[dict], steps: list[float], seed_start: int,
             keep_failures: bool) -> dict:
    robot = get_robot(config.embodiment)
    return {"format": "xembody-sim-navigation", "recording_format": RECORDING_FORMAT,
            "embodiment": config.embodiment,
            "scene": config.task, "rate_hz": robot.control_rate_hz,
            "image_size": list(config.image_size), "randomize": config.randomize,
            "excursion_rate": config.excursion_rate, "redraw_rate": config.redraw_rate,
            "runs_per_route": config.runs_per_route, "route_spread": config.route_spread,
            "routes_per_layout": config.routes_per_layout,
            "sidestep_share": config.sidestep_share, "look_share": config.look_share,
            "corner_weight": config.corner_weight,
            "expert_speed": config.expert_speed,
            "seed_start": seed_start,
            "keep_failures": keep_failures,
            "mean_step_m": float(np.mean(steps)) if steps else 0.0,
            "episodes": metas}


def _stage(out_dir: Path, name: str, overwrite: bool) -> Path:
    final = out_dir / name
    if final.exists() and not overwrite:
        raise FileExistsError(f"{final} exists")
    for left in remove_abandoned(out_dir, f".{name}.*.tmp"):
        log.info("removed %s, left by a killed recording", left)
    return temp_dir_beside(final)


def _record_into(stage: Path, name: str, config: NavRecordConfig, episodes: int,
                 write_episode, *, seed_start: int, workers: int, keep_failures: bool,
                 progress: bool) -> None:
    """Record ``episodes`` and hand each to ``write_episode(i, episode) -> (metadata row,
    positions written [T, 2])``, then write the dataset's summary into ``stage / name``."""
    metas, steps = [], []
    stream = record_episodes(config, episodes, seed_start=seed_start, workers=workers,
                             keep_failures=keep_failures, progress=progress)
    try:
        for i, episode in enumerate(stream):
            row, position = write_episode(i, episode)
            metas.append(row)
            steps += np.linalg.norm(np.diff(position, axis=0), axis=1).tolist()
    finally:
        stream.close()
    write_json_atomic(stage / name / SIM_INFO,
                      _summary(config, metas, steps, seed_start, keep_failures))


def record_gnm_dataset(embodiment: str, scene: str, episodes: int, out_dir: str | Path, *,
                       workers: int = 1, seed_start: int = 0,
                       image_size: tuple[int, int] = (96, 96), randomize: bool = True,
                       excursion_rate: float = 0.0, redraw_rate: float = 0.0,
                       runs_per_route: int = 1, route_spread: float = 0.0,
                       routes_per_layout: int = 1, sidestep_share: float = 0.0,
                       expert_speed: float | None = None,
                       look_share: float = 0.0, corner_weight: float = 0.0,
                       keep_failures: bool = False, overwrite: bool = False,
                       progress: bool = True) -> Path:
    """Record ``episodes`` trajectories into ``out_dir/sim_<embodiment>_<scene>`` (GNM layout,
    module docstring; ``excursion_rate``: the expert's excursions per second, for recovery
    data, ``sidestep_share`` of them sidesteps and ``look_share`` looks, ``corner_weight``
    drawing more of them where the path turns, see :mod:`.expert`; ``redraw_rate``: lights
    and camera jitter drawn anew per second, see :class:`~.env.NavigationEnv`;
    ``runs_per_route``: consecutive seeds that drive one layout's route, see
    :func:`route_options`; ``routes_per_layout``: consecutive seeds that share a layout, each
    with a route of its own, see :func:`layout_options`; ``route_spread``: metres beside the
    route a later run of it drives at most, see :func:`route_offset`; ``expert_speed``: m/s the
    expert cruises at instead of the robot's own, e.g. one speed for every robot so that a
    4 Hz step is the same distance for each); returns the dataset folder.

    Each ``traj_data.pkl`` holds, beside GNM's ``position`` and ``yaw``, ``drift`` bool [T]:
    True where the step from frame t to t + 1 was an excursion's held turn (the last entry is
    False), which the sampler leaves out of the waypoint labels (``sampling.imitate_drift``).
    ``places.json`` (:mod:`xembody.data.places`) groups the trajectories by layout: the poses
    of one layout's runs share its frame."""
    check_pair(embodiment, scene)
    if get_robot(embodiment).kind == "ackermann":
        raise ValueError("the car records driving data: use record_bdd100k_dataset")
    config = NavRecordConfig(embodiment, scene, tuple(image_size), randomize, excursion_rate,
                             redraw_rate, runs_per_route, routes_per_layout, route_spread,
                             sidestep_share, expert_speed, look_share, corner_weight)
    out_dir = Path(out_dir)
    name = dataset_name(embodiment, scene)
    stage = _stage(out_dir, name, overwrite)
    try:
        splits: dict[str, list[str]] = {"train": [], "test": []}
        layouts: dict[str, int] = {}
        held_out: dict[int, bool] = {}  # layout -> its runs are in the test split

        def write(i: int, episode: dict) -> tuple[dict, np.ndarray]:
            meta = episode["episode_metadata"]
            traj = f"seed_{meta['seed']:07d}"
            # a layout's runs go to one split: a held-out run must not share its places with
            # training runs (with runs_per_route 1, trajectory i's layout is the i-th)
            layout = meta["layout_seed"]
            if layout not in held_out:
                held_out[layout] = _split_of(len(held_out))
            write_gnm_trajectory(stage / name / traj, episode["position"], episode["yaw"],
                                 episode["images"],
                                 {"drift": np.append(episode["drift"], False)})
            splits["test" if held_out[layout] else "train"].append(traj)
            layouts[traj] = layout
            return {"trajectory": traj, **meta}, episode["position"]

        _record_into(stage, name, config, episodes, write, seed_start=seed_start,
                     workers=workers, keep_failures=keep_failures, progress=progress)
        write_places(stage / name, layouts)
        write_gnm_splits(stage, name, splits)
        # the split files first: the dataset folder appearing is the commit point
        replace_dir(stage / "data_splits" / name, _mkparent(out_dir / "data_splits" / name))
        return replace_dir(stage / name, out_dir / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _mkparent(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def to_lat_lon(xy: np.ndarray, origin: tuple[float, float] = GPS_ORIGIN) -> np.ndarray:
    """Sim metres ``[..., 2]`` (x east, y north of ``origin``) -> ``[..., 2]`` latitude,
    longitude in degrees: the inverse of the BDD100K reader's local projection."""
    xy = np.asarray(xy, dtype=np.float64)
    lat0, lon0 = origin
    lat = lat0 + np.degrees(xy[..., 1] / EARTH_RADIUS_M)
    lon = lon0 + np.degrees(xy[..., 0] / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return np.stack([lat, lon], axis=-1)


def bdd_info(name: str, seed: int, position: np.ndarray, yaw: np.ndarray, speed: np.ndarray,
             rate_hz: float, every: int = 1) -> dict:
    """The info JSON of a clip whose step ``k`` is at ``k / rate_hz`` s: GPS fixes
    (``timestamp`` ms, ``latitude``, ``longitude``, ``course`` degrees clockwise from north,
    ``speed`` m/s) from the true poses at every ``every``-th step."""
    start = START_TIME_MS + 60_000 * int(seed)
    idx = np.arange(0, len(position), every)
    lat_lon = to_lat_lon(position[idx])
    course = (90.0 - np.degrees(yaw[idx])) % 360.0
    duration_ms = int(round(1000 * (len(position) - 1) / rate_hz))
    locations = [{"timestamp": start + int(round(1000 * k / rate_hz)),
                  "latitude": float(la), "longitude": float(lo), "course": float(c),
                  "speed": float(v), "accuracy": 5.0}
                 for k, (la, lo), c, v in zip(idx, lat_lon, course, speed[idx])]
    return {"startTime": start, "endTime": start + duration_ms, "filename": f"{name}.mov",
            "id": name, "timelapse": False, "rideID": f"xembody-sim-{seed}",
            "locations": locations}


def record_bdd100k_dataset(episodes: int, out_dir: str | Path, *, embodiment: str = "car",
                           scene: str = "road", workers: int = 1, seed_start: int = 0,
                           image_size: tuple[int, int] = (96, 96), randomize: bool = True,
                           keep_failures: bool = False, overwrite: bool = False,
                           gps_rate_hz: float | None = None, progress: bool = True) -> Path:
    """Record ``episodes`` drives into ``out_dir/sim_<embodiment>_<scene>`` (BDD100K layout,
    module docstring; ``gps_rate_hz``: default the 4 Hz control rate); returns the dataset
    root."""
    check_pair(embodiment, scene)
    if image_size[0] % 2 or image_size[1] % 2:
        raise ValueError(f"image_size: video frames need even sizes, got {list(image_size)}")
    config = NavRecordConfig(embodiment, scene, tuple(image_size), randomize)
    rate = get_robot(embodiment).control_rate_hz
    every = int(round(rate / (gps_rate_hz or rate)))
    if every < 1 or abs(every * (gps_rate_hz or rate) - rate) > 1e-6:
        raise ValueError(f"gps_rate_hz: must divide the {rate:g} Hz control rate, got "
                         f"{gps_rate_hz}")
    out_dir = Path(out_dir)
    name = dataset_name(embodiment, scene)
    stage = _stage(out_dir, name, overwrite)
    try:
        def write(i: int, ep: dict) -> tuple[dict, np.ndarray]:
            meta = ep["episode_metadata"]
            # end on a GPS fix: the reader samples only where video and track overlap
            t = (len(ep["position"]) - 1) // every * every + 1
            clip = f"sim-{meta['seed']:07d}"
            info = bdd_info(clip, meta["seed"], ep["position"][:t], ep["yaw"][:t],
                            ep["speed"][:t], rate, every)
            split = "val" if _split_of(i) else "train"
            write_bdd100k_clip(stage / name, split, clip, ep["images"][:t], rate, info)
            return {"clip": f"{split}/{clip}", "steps": t, **meta}, ep["position"][:t]

        _record_into(stage, name, config, episodes, write, seed_start=seed_start,
                     workers=workers, keep_failures=keep_failures, progress=progress)
        return replace_dir(stage / name, out_dir / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def record_dataset(embodiment: str, scene: str, episodes: int, out_dir: str | Path,
                   **kwargs) -> Path:
    """GNM for the mobile robots, BDD100K for the car (see the two recorders)."""
    if get_robot(embodiment).kind == "ackermann":
        return record_bdd100k_dataset(episodes, out_dir, embodiment=embodiment, scene=scene,
                                      **kwargs)
    return record_gnm_dataset(embodiment, scene, episodes, out_dir, **kwargs)


# --- topological maps ----------------------------------------------------------------------
def record_map(embodiment: str, scene: str, seed: int, out: str | Path, *,
               image_size: tuple[int, int] = (96, 96), noise: float = 0.3,
               randomize: bool = True) -> dict:
    """Drive the expert along the route of ``scene``'s layout ``seed`` and save the map.

    The map's nodes are the forward images at 4 Hz from the start to the goal, with the true
    poses (for scoring only); ``out/sim.json`` records the scene, the layout seed, the robot,
    the image size and ``randomize``. With ``randomize`` (the default) the map is a run like
    any other: its lights and camera jitter are drawn from the seed, as every training and
    evaluation run's are; without it they are the scene's own, which is darker than every
    drawn look (the fill light is 0.25x the sun's, drawn 0.3-0.75 of full).
    ``mobile_aloha`` records in ``egg_kitchen``: the route ends facing the table, where the
    arm takes over. Returns a summary (path, nodes, length, collisions,
    success).
    """
    env = mobile_env_class(embodiment)(embodiment, scene, image_size=image_size,
                                       layout_seed=seed, randomize=randomize,
                                       terminate_on_success=False)
    try:
        obs, info = env.reset(seed=seed)
        expert = env.make_route_expert(noise)
        topomap = TopologicalMap(camera="image", robot=embodiment,
                                 rate_hz=env.robot.control_rate_hz)
        topomap.add(obs["image"], info["pose"])
        while not expert.done and env.steps < env.max_steps:
            obs, _, _, _, info = env.step(expert.act())
            topomap.add(obs["image"], info["pose"])
    finally:
        env.close()
    path = topomap.save(out)
    poses = topomap.poses
    summary = {"embodiment": embodiment, "scene": scene, "layout_seed": int(seed),
               "world_version": WORLD_VERSION,
               "image_size": list(image_size), "randomize": bool(randomize),
               "nodes": len(topomap),
               "length_m": path_length(poses[:, :2]),
               "collisions": int(info["collisions"]),
               "success": bool(expert.done and info["collisions"] == 0)}
    write_json_atomic(path / MAP_SIDECAR, summary)
    return {"path": str(path), **summary}


def read_map_sidecar(map_dir: str | Path) -> dict:
    """The ``sim.json`` of a simulator-recorded map (DataError when missing or malformed)."""
    file = Path(map_dir) / MAP_SIDECAR
    try:
        meta = json.loads(file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"{file}: not a simulator map ({exc}); record one with `xembody sim "
                        "record-map`") from None
    for key, kind in (("embodiment", str), ("scene", str), ("layout_seed", int)):
        if not isinstance(meta.get(key), kind):
            raise DataError(f"{file}: '{key}': expected {kind.__name__}, got {meta.get(key)!r}")
    return meta
