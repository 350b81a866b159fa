"""Does a checkpoint's action head steer back to the route? A probe in the simulator.

Map navigation fails when the robot leaves the route and the waypoints do not bring it back:
the distance head then reads views it was never trained near, and the run ends at a wall. The
probe measures that recovery directly, without the navigator:

1. For each probed layout the expert records the map (as the navigation suite does).
2. At every ``place_stride``-th node the robot is put on the route, then turned by each of
   ``yaw_offsets`` (radians, counter-clockwise) and shifted sideways by each of
   ``lateral_offsets`` (metres, to its left); it sees its camera view (the history is that
   frame repeated, as at an episode start) and the map node ``goal_ahead`` nodes on.
3. The policy's waypoint chunk (the mean of ``samples`` draws, metres in the robot frame) is
   read next to the oracle's, the route ahead from the same pose
   (:class:`~xembody.eval.oracles.OraclePolicy`, what a perfect action head would drive).
4. A least-squares fit of the last waypoint's lateral coordinate ``y`` to the offsets,
   ``y = yaw_gain * yaw + lateral_gain * lateral + bias``, for the policy and for the oracle.
   A robot turned left (yaw > 0) must steer right (y < 0), so both gains are negative for a head
   that recovers; ``recovery`` is the policy's gain over the oracle's (1 = steers back as the
   route asks, 0 = drives straight on whatever it sees). The same fit with the goal hidden
   (``goal_mask``) says how much of that steering comes from the goal image rather than the
   view alone, and the fits per node (``by_node``) where along the route it steers back.
5. From the same poses, the distance head's reading to the map node the robot was placed at
   (``here``): 0 is the truth for every offset. Its median per offset says how far off the
   route the head still recognises the place, which is what keeps a map navigator localized
   while the robot wobbles (docs/eval.md, "Does the map guide the runs?").
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from xembody.config import ConfigError
from xembody.data.formats.topomap import TopologicalMap
from xembody.eval.distance_probe import RUN_SEED_START, navigation_dataset
from xembody.eval.mobile import map_env
from xembody.eval.oracles import OraclePolicy
from xembody.sim.navigation.env import NoRouteError
from xembody.sim.navigation.record import record_map


@dataclass
class SteeringProbeConfig:
    """What to probe (module docstring).

    Attributes:
        scene: navigation scene (``eval_hallway``, ``eval_kitchen`` or a training family).
        embodiment: the robot whose camera and route are used.
        layouts: layouts probed, seeds ``layout_seed_start ..``.
        layout_seed_start: first layout seed (0: the evaluation map's layout).
        place_stride: probe every this many map nodes (from node ``place_stride``).
        goal_ahead: the goal is the map node this many nodes past the robot's (16 = 4 s at
            4 Hz, the navigator's subgoal one followed node ahead is 4).
        yaw_offsets: radians the robot is turned from the route's heading.
        lateral_offsets: metres the robot is moved to its left of the route.
        samples: waypoint chunks drawn per pose (their mean is read).
        dataset: the checkpoint's dataset to ask in (default: the robot's own or the first
            navigation dataset).
    """

    scene: str = "eval_hallway"
    embodiment: str = "locobot"
    layouts: int = 1
    layout_seed_start: int = 0
    place_stride: int = 24
    goal_ahead: int = 4
    yaw_offsets: tuple[float, ...] = (-0.4, -0.2, 0.0, 0.2, 0.4)
    lateral_offsets: tuple[float, ...] = (-0.25, 0.0, 0.25)
    samples: int = 8
    dataset: str | None = None

    def validate(self) -> None:
        checks = [("layouts", self.layouts >= 1), ("place_stride", self.place_stride >= 1),
                  ("goal_ahead", self.goal_ahead >= 1), ("samples", self.samples >= 1),
                  ("yaw_offsets", len(self.yaw_offsets) >= 2
                   and all(abs(y) < np.pi / 2 for y in self.yaw_offsets)),
                  ("lateral_offsets", len(self.lateral_offsets) >= 1
                   and all(abs(v) <= 1.0 for v in self.lateral_offsets))]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"{name}: out of range, got {getattr(self, name)!r}")


def steering_gains(yaw: np.ndarray, lateral: np.ndarray, y: np.ndarray) -> dict:
    """Least-squares ``y = yaw_gain * yaw + lateral_gain * lateral + bias`` over probed poses.

    ``yaw`` rad, ``lateral`` m, ``y`` m (float [N] each). A single lateral offset leaves its
    gain undetermined: then it is reported as None and only ``yaw`` and the bias are fitted.
    """
    yaw, lateral, y = (np.asarray(v, dtype=np.float64) for v in (yaw, lateral, y))
    varied = np.ptp(lateral) > 0
    design = np.c_[yaw, lateral, np.ones_like(yaw)] if varied else np.c_[yaw, np.ones_like(yaw)]
    coef = np.linalg.lstsq(design, y, rcond=None)[0]
    return {"yaw_gain": float(coef[0]), "lateral_gain": float(coef[1]) if varied else None,
            "bias": float(coef[-1])}


def _offset_pose(pose: np.ndarray, yaw: float, lateral: float) -> np.ndarray:
    x, y, heading = pose
    return np.array([x - np.sin(heading) * lateral, y + np.cos(heading) * lateral,
                     heading + yaw])


def probe_steering(policy, config: SteeringProbeConfig, *, progress: bool = True) -> dict:
    """Run the probe with ``policy`` (a :class:`~xembody.deploy.policy.Policy`).

    Returns ``{"policy": gains, "oracle": gains, "recovery": policy yaw gain / oracle's,
    "poses": N, "rows": [...]}`` (gains from :func:`steering_gains` on the last waypoint).
    Raises ConfigError for an unknown scene or a checkpoint trained without navigation data.
    """
    config.validate()
    dataset = navigation_dataset(policy, config.scene, config.embodiment, config.dataset,
                                 "it has no waypoints")
    size = (policy.config.image_size, policy.config.image_size)
    frames = policy.config.num_frames
    rows = []
    skipped = 0
    bar = None
    with tempfile.TemporaryDirectory(prefix="xembody-steering-") as scratch:
        for k in range(config.layouts):
            layout = config.layout_seed_start + k
            folder = Path(scratch) / f"map_{layout}"
            summary = record_map(config.embodiment, config.scene, layout, folder, image_size=size)
            if not summary["success"]:
                raise ConfigError(f"{config.embodiment} in {config.scene} layout {layout}: the "
                                  f"expert could not drive the route ({summary})")
            topomap = TopologicalMap.load(folder)
            places = range(config.place_stride, len(topomap) - config.goal_ahead,
                           config.place_stride)
            if progress and bar is None:

                bar = tqdm(total=config.layouts * len(places), desc="probe places", unit="place")
            env = map_env(folder, start_noise=(0.0, 0.0))
            oracle = OraclePolicy(env.pose, topomap)
            try:
                for node in places:
                    goal = topomap.images[node + config.goal_ahead]
                    for yaw in config.yaw_offsets:
                        for lateral in config.lateral_offsets:
                            start = _offset_pose(topomap.poses[node], yaw, lateral)
                            try:  # a look of its own, apart from the map's
                                obs, _ = env.reset(seed=RUN_SEED_START + layout * 1000 + node,
                                                   options={"start": start})
                            except NoRouteError:  # the offset put the robot in a wall
                                skipped += 1
                                continue
                            history = np.stack([obs["image"]] * frames)
                            out = policy.predict(history[None], goal[None], dataset=dataset,
                                                 num_samples=config.samples, seed=node)
                            mine = np.asarray(out.waypoints[0]).mean(axis=0)
                            blind = policy.predict(history[None], goal[None], dataset=dataset,
                                                   num_samples=config.samples, seed=node,
                                                   goal_mask=np.array([True]))
                            blind = np.asarray(blind.waypoints[0]).mean(axis=0)
                            truth = oracle.predict(history[None], goal[None], dataset="oracle",
                                                   num_samples=1).waypoints[0, 0]
                            here = policy.predict(history[None], topomap.images[node][None],
                                                  dataset=dataset, num_samples=0).distance
                            rows.append({"layout_seed": layout, "node": int(node),
                                         "yaw": float(yaw), "lateral": float(lateral),
                                         "policy_y": float(mine[-1, 1]),
                                         "policy_y_goal_hidden": float(blind[-1, 1]),
                                         "oracle_y": float(truth[-1, 1]),
                                         "here_distance": float(np.asarray(here).reshape(-1)[0])})
                    if bar is not None:
                        bar.update(1)
            finally:
                env.close()
    if bar is not None:
        bar.close()
    if not rows:
        raise ConfigError(f"{config.scene}: the route has no node to probe at place_stride "
                          f"{config.place_stride}; lower it")
    mine, blind, truth = _fits(rows)
    return {"checkpoint": str(getattr(policy, "checkpoint", "")), "dataset": dataset,
            "scene": config.scene, "embodiment": config.embodiment, "image_size": size[0],
            "goal_ahead": config.goal_ahead, "poses": len(rows),
            "skipped_in_walls": skipped, "policy": mine, "policy_goal_hidden": blind,
            "oracle": truth, "recovery": mine["yaw_gain"] / truth["yaw_gain"]
            if truth["yaw_gain"] else float("nan"),
            "here_by_offset": here_by_offset(rows), "by_node": by_node(rows), "rows": rows}


def _fits(rows: list[dict]) -> tuple[dict, dict, dict]:
    """:func:`steering_gains` of the policy, the policy with the goal hidden and the oracle."""
    column = {key: np.array([r[key] for r in rows]) for key in
              ("yaw", "lateral", "policy_y", "policy_y_goal_hidden", "oracle_y")}
    return tuple(steering_gains(column["yaw"], column["lateral"], column[key])
                 for key in ("policy_y", "policy_y_goal_hidden", "oracle_y"))


def by_node(rows: list[dict]) -> list[dict]:
    """The fits of :func:`_fits` per (layout, node), in route order: ``[{"layout_seed",
    "node", "poses", "policy", "policy_goal_hidden", "oracle"}]``."""
    groups: dict[tuple[int, int], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["layout_seed"], r["node"]), []).append(r)
    out = []
    for (layout, node), group in sorted(groups.items()):
        mine, blind, truth = _fits(group)
        out.append({"layout_seed": layout, "node": node, "poses": len(group), "policy": mine,
                    "policy_goal_hidden": blind, "oracle": truth})
    return out


def here_by_offset(rows: list[dict]) -> list[dict]:
    """Median ``here_distance`` (steps; 0 is the truth) per (yaw, lateral) offset of ``rows``,
    sorted by offset: ``[{"yaw", "lateral", "median", "poses"}]``."""
    groups: dict[tuple[float, float], list[float]] = {}
    for r in rows:
        groups.setdefault((r["yaw"], r["lateral"]), []).append(r["here_distance"])
    return [{"yaw": yaw, "lateral": lateral, "median": float(np.median(v)), "poses": len(v)}
            for (yaw, lateral), v in sorted(groups.items())]


def format_steering(result: dict, nodes: bool = False) -> str:
    """The probe's table: the fitted gains of the policy (goal shown and hidden) next to the
    oracle's; with ``nodes`` also those gains per probed node."""
    def gain(g):
        return "-" if g is None else f"{g:+.3f}"

    lines = [f"steering probe: {result['embodiment']} in {result['scene']}, {result['poses']} "
             f"poses, goal {result['goal_ahead']} nodes ahead, {result['image_size']} px",
             f"{'':<12}{'y per rad of yaw':>14}{'y per m aside':>16}{'bias (m)':>10}"]
    for who, label in (("policy", "policy"), ("policy_goal_hidden", "goal hidden"),
                       ("oracle", "oracle")):
        g = result[who]
        lines.append(f"{label:<12}{gain(g['yaw_gain']):>14}{gain(g['lateral_gain']):>16}"
                     f"{g['bias']:>+10.3f}")
    lines.append(f"recovery (policy's yaw gain / oracle's): {result['recovery']:.2f} "
                 "(1 = steers back as the route asks, 0 = straight on)")
    cells = {(c["yaw"], c["lateral"]): c["median"] for c in result.get("here_by_offset", [])}
    if cells:
        yaws = sorted({y for y, _ in cells})
        laterals = sorted({v for _, v in cells})
        lines.append("distance head's reading of the node the robot is at (steps, 0 = right), "
                     "median per offset:")
        corner = "aside / yaw"
        lines.append(f"{corner:<14}" + "".join(f"{np.degrees(y):>+8.0f}°" for y in yaws))
        for lateral in laterals:
            lines.append(f"{lateral:>+10.2f} m   " + "".join(
                f"{cells[(y, lateral)]:>9.1f}" if (y, lateral) in cells else f"{'-':>9}"
                for y in yaws))
    if nodes:
        lines.append("per node: yaw gain / lateral gain of the policy, with the goal hidden, "
                     "of the oracle")
        lines.append(f"{'layout':>6}{'node':>6}{'poses':>6}{'policy':>16}{'goal hidden':>16}"
                     f"{'oracle':>16}")
        for n in result["by_node"]:
            lines.append(f"{n['layout_seed']:>6}{n['node']:>6}{n['poses']:>6}" + "".join(
                f"{gain(n[w]['yaw_gain']) + ' / ' + gain(n[w]['lateral_gain']):>16}"
                for w in ("policy", "policy_goal_hidden", "oracle")))
    return "\n".join(lines)
