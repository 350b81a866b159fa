"""Does a checkpoint's distance head localize? A probe in the simulator, without the navigator.

Topological navigation stands on one reading: the steps the distance head predicts from the
robot's history to a map node. The probe measures that reading directly, on layouts no
training run saw:

1. For each probed layout, the expert records the map (one run, its look drawn from the
   layout seed, as the navigation suite records its maps) and then drives ``runs`` more runs
   along the same route, each from a start perturbed like an evaluation episode's and under a
   look drawn from its own seed.
2. **Pair readings**: at every ``stride``-th step ``t`` of a run and for each offset ``g``, the
   head reads the steps from the run's history at ``t`` to a goal ``g`` steps on: the run's
   own frame ``t + g`` (``own``), and the map's node ``g`` nodes past the node the robot is at
   (``map``: another run through the same place, what the navigator compares against).
3. **Localization**: at the same steps the head reads the distance to every node of the map;
   the whole-map arg-min is localized when it lies within ``tolerance`` nodes of the node the
   robot is at (the map node nearest to its true position, facing the same way).

Targets (the navigation issue's): the median reading rises with ``g`` with clear gaps (g = 0
under 2, 5 within 3-7, 10 within 7-13, 20 above 15) for ``map`` goals as for ``own`` ones, and
at least 90% of probed poses localized within 2 nodes.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from xembody.config import ConfigError
from xembody.data.formats.topomap import TopologicalMap
from xembody.eval.agents import default_dataset
from xembody.eval.mobile import map_env
from xembody.sim.navigation.record import record_map
from xembody.sim.navigation.scenes import SCENES, parse_scene_name

DEFAULT_OFFSETS = (0, 5, 10, 20)
# the target band of the median reading per offset (steps): the navigation issue's bar
TARGET_BANDS = {0: (0.0, 2.0), 5: (3.0, 7.0), 10: (7.0, 13.0), 20: (15.0, float("inf"))}
RUN_SEED_START = 700_000  # the runs' looks and starts: apart from every layout and eval seed


@dataclass
class DistanceProbeConfig:
    """What to probe.

    Attributes:
        scene: a navigation scene family (``eval_hallway``, ``eval_kitchen``, or a training
            family such as ``indoor``, probed on layouts from ``layout_seed_start``).
        embodiment: the robot that drives the runs (its camera and speed).
        layouts: layouts probed, seeds ``layout_seed_start ..``. The evaluation scenes are
            never recorded for training; for a training family pick seeds its recordings did
            not use (recordings count up from 0).
        runs: runs per layout besides the map's.
        offsets: goal offsets ``g`` (steps) of the pair readings.
        stride: probe every ``stride``-th step of a run.
        tolerance: nodes between the whole-map arg-min and the robot's node that still count
            as localized.
        start_noise: (metres, radians) of the runs' start perturbation, as an evaluation run's.
        dataset: the checkpoint's dataset whose units ``predict`` is asked in (distances are
            steps whatever it is; default: the robot's own or the first navigation dataset).
    """

    scene: str = "eval_hallway"
    embodiment: str = "locobot"
    layouts: int = 2
    layout_seed_start: int = 0
    runs: int = 2
    offsets: tuple[int, ...] = DEFAULT_OFFSETS
    stride: int = 4
    tolerance: int = 2
    start_noise: tuple[float, float] = (0.15, 0.1)
    dataset: str | None = None

    def validate(self) -> None:
        if self.layouts < 1 or self.runs < 1:
            raise ConfigError(f"layouts and runs: must be >= 1, got {self.layouts} and {self.runs}")
        if self.stride < 1:
            raise ConfigError(f"stride: must be >= 1, got {self.stride}")
        if self.tolerance < 0:
            raise ConfigError(f"tolerance: must be >= 0, got {self.tolerance}")
        if not self.offsets or min(self.offsets) < 0:
            raise ConfigError(f"offsets: need one or more offsets >= 0, got {list(self.offsets)}")


def nearest_nodes(poses: np.ndarray, map_poses: np.ndarray,
                  max_heading: float = np.pi / 2) -> np.ndarray:
    """int [T]: for each robot pose (x, y, yaw) the map node nearest to its position among the
    nodes facing within ``max_heading`` of it (all nodes where none does)."""
    poses = np.asarray(poses, dtype=np.float64)
    map_poses = np.asarray(map_poses, dtype=np.float64)
    dist = np.linalg.norm(poses[:, None, :2] - map_poses[None, :, :2], axis=-1)
    turn = np.abs(np.angle(np.exp(1j * (poses[:, None, 2] - map_poses[None, :, 2]))))
    facing = turn <= max_heading
    masked = np.where(facing, dist, np.inf)
    none = ~facing.any(axis=1)
    masked[none] = dist[none]
    return masked.argmin(axis=1)


def history_window(frames: np.ndarray, t: int, context: int) -> np.ndarray:
    """uint8 [C+1, H, W, 3]: frames t-C..t, oldest first, the first frame repeated before the
    start (the training sample's window)."""
    idx = np.clip(np.arange(t - context, t + 1), 0, None)
    return frames[idx]


def drive(env, seed: int, noise: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Drive the route expert of ``env`` from ``reset(seed=seed)`` to the goal; returns the
    forward frames uint8 [T, H, W, 3] and poses float [T, 3]."""
    obs, info = env.reset(seed=seed)
    expert = env.make_route_expert(noise)
    frames, poses = [obs["image"]], [info["pose"]]
    while not expert.done and env.steps < env.max_steps:
        obs, _, terminated, truncated, info = env.step(expert.act())
        frames.append(obs["image"])
        poses.append(info["pose"])
        if terminated or truncated:
            break
    return np.stack(frames), np.asarray(poses, dtype=np.float64)


def summarize_readings(readings: dict[str, dict[int, list[float]]],
                       localized: list[bool]) -> dict:
    """Medians and quartiles per goal kind and offset, the share localized, and which of the
    targets (:data:`TARGET_BANDS`) each median meets."""
    table = {}
    for kind, by_offset in readings.items():
        table[kind] = {}
        for g, values in sorted(by_offset.items()):
            v = np.asarray(values, dtype=np.float64)
            if v.size == 0:
                continue
            lo, hi = TARGET_BANDS.get(g, (-np.inf, np.inf))
            median = float(np.median(v))
            table[kind][str(g)] = {"median": median, "q25": float(np.quantile(v, 0.25)),
                                   "q75": float(np.quantile(v, 0.75)), "pairs": int(v.size),
                                   "target": [lo, hi] if g in TARGET_BANDS else None,
                                   "meets_target": bool(lo <= median <= hi)
                                   if g in TARGET_BANDS else None}
    share = float(np.mean(localized)) if localized else float("nan")
    return {"readings": table, "localized_share": share, "poses": len(localized)}


def navigation_dataset(policy, scene: str, embodiment: str, dataset: str | None,
                       why: str) -> str:
    """The checkpoint's navigation dataset a probe asks in, after checking its inputs.

    Raises ConfigError naming ``--scene`` when ``scene`` (options allowed, e.g.
    ``eval_hallway+corner_markers``) is not a navigation scene, the checkpoint (and ``why``
    it cannot be probed) when it was trained without navigation data, or the checkpoint's
    datasets when ``dataset`` is not one of them.
    """
    try:
        parse_scene_name(scene)
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"--scene {scene!r}: not a navigation scene ({exc}); scenes: "
                          f"{list(SCENES)}") from None
    if not any(d.spec.is_navigation for d in policy.datasets.values()):
        raise ConfigError(f"{getattr(policy, 'checkpoint', 'the policy')}: trained without "
                          f"navigation data ({sorted(policy.datasets)}); {why}")
    dataset = dataset or default_dataset(policy, embodiment, navigation=True)
    policy.dataset(dataset)  # names the checkpoint's datasets when unknown
    return dataset


def probe_distance(policy, config: DistanceProbeConfig, *, progress: bool = True) -> dict:
    """Run the probe (module docstring) with ``policy`` (a :class:`~xembody.deploy.policy.Policy`).

    Returns ``{"readings": {"own" | "map": {g: {median, q25, q75, pairs, target,
    meets_target}}}, "localized_share", "poses", "layouts": [...]}`` and the config. Raises
    ConfigError for a checkpoint trained without navigation data or a scene/robot pair the
    expert cannot drive.
    """
    config.validate()
    dataset = navigation_dataset(policy, config.scene, config.embodiment, config.dataset,
                                 "its distance head never read a map")
    size = (policy.config.image_size, policy.config.image_size)
    context = policy.config.context
    readings = {"own": {g: [] for g in config.offsets}, "map": {g: [] for g in config.offsets}}
    localized: list[bool] = []
    layouts = []
    scratch = tempfile.TemporaryDirectory(prefix="xembody-probe-")
    maps_dir = Path(scratch.name)
    bar = None
    if progress:
        bar = tqdm(total=config.layouts * config.runs, desc="probe runs", unit="run")
    try:
        for k in range(config.layouts):
            layout = config.layout_seed_start + k
            folder = maps_dir / f"{config.embodiment}_{config.scene}_{layout}_{size[0]}px"
            summary = record_map(config.embodiment, config.scene, layout, folder, image_size=size)
            if not summary["success"]:
                raise ConfigError(f"{config.embodiment} in {config.scene} layout {layout}: the "
                                  f"expert could not drive the route ({summary}); no map to probe")
            topomap = TopologicalMap.load(folder)
            goals = np.stack(topomap.images)
            env = map_env(folder, start_noise=config.start_noise)
            row = {"layout_seed": layout, "nodes": len(topomap), "runs": []}
            try:
                for r in range(config.runs):
                    seed = RUN_SEED_START + layout * 100 + r
                    frames, poses = drive(env, seed)
                    node_of = nearest_nodes(poses, topomap.poses)
                    hits = 0
                    steps = range(0, len(frames), config.stride)
                    for t in steps:
                        obs = history_window(frames, t, context)
                        own = [g for g in config.offsets if t + g < len(frames)]
                        ahead = [g for g in config.offsets if node_of[t] + g < len(topomap)]
                        pair_goals = ([frames[t + g] for g in own]
                                      + [goals[node_of[t] + g] for g in ahead])
                        every = np.concatenate([np.stack(pair_goals), goals]) if pair_goals \
                            else goals
                        out = policy.predict(np.broadcast_to(obs, (len(every), *obs.shape)),
                                             every, dataset=dataset, num_samples=0)
                        d = np.asarray(out.distance, dtype=np.float64).reshape(-1)
                        for i, g in enumerate(own):
                            readings["own"][g].append(float(d[i]))
                        for i, g in enumerate(ahead):
                            readings["map"][g].append(float(d[len(own) + i]))
                        to_nodes = d[len(pair_goals):]
                        ok = abs(int(to_nodes.argmin()) - int(node_of[t])) <= config.tolerance
                        localized.append(bool(ok))
                        hits += ok
                    row["runs"].append({"seed": seed, "steps": len(frames), "probed": len(steps),
                                        "localized": hits})
                    if bar is not None:
                        bar.update(1)
            finally:
                env.close()
            layouts.append(row)
    finally:
        if bar is not None:
            bar.close()
        scratch.cleanup()
    result = summarize_readings(readings, localized)
    result.update({"checkpoint": str(policy.checkpoint), "dataset": dataset,
                   "scene": config.scene, "embodiment": config.embodiment,
                   "image_size": size[0], "tolerance": config.tolerance, "layouts": layouts})
    return result


def format_probe(result: dict) -> str:
    """The probe's table: median reading [quartiles] per offset, own run and map goals."""
    kinds = [k for k in ("own", "map") if result["readings"].get(k)]
    offsets = sorted({int(g) for k in kinds for g in result["readings"][k]})
    lines = [f"distance probe: {result['embodiment']} in {result['scene']}, "
             f"{len(result['layouts'])} layouts, {result['poses']} poses, "
             f"{result['image_size']} px"]
    header = f"{'goal':<6}" + "".join(f"{'g = ' + str(g):>20}" for g in offsets)
    lines += [header, "-" * len(header)]
    for kind in kinds:
        cells = []
        for g in offsets:
            c = result["readings"][kind].get(str(g))
            if c is None:
                cells.append(f"{'-':>20}")
                continue
            mark = "" if c["meets_target"] is None else (" ok" if c["meets_target"] else " ..")
            cells.append(f"{c['median']:>6.1f} [{c['q25']:.1f}-{c['q75']:.1f}]{mark}".rjust(20))
        lines.append(f"{kind:<6}" + "".join(cells))
    targets = ", ".join(f"g = {g}: {lo:g}-{hi:g}" for g, (lo, hi) in TARGET_BANDS.items())
    lines.append(f"(median [quartiles] in steps; ok/.. = meets the target band: {targets})")
    lines.append(f"whole-map arg-min within {result['tolerance']} nodes of the robot: "
                 f"{100 * result['localized_share']:.1f}% of {result['poses']} poses "
                 f"(target 90%)")
    return "\n".join(lines)
