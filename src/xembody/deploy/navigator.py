"""Topological-map navigation (the paper's "Navigation Details"; NoMaD's navigate loop).

A user drives the robot along a route once and records the forward camera at 4 Hz: that image
sequence is the :class:`TopologicalMap`. At run time :class:`TopologicalNavigator` localizes
the robot on the map with the policy's temporal-distance head, picks the next subgoal image and
asks the policy for waypoints towards it; :class:`~xembody.deploy.controller.WaypointController`
turns the chosen waypoint into a velocity.

The map's layout on disk is :mod:`xembody.data.formats.topomap`'s.

The navigator's logic per step (defaults in :class:`NavigatorConfig`):

0. **Which nodes.** The navigator follows one recorded node per ``node_spacing_s`` seconds
   plus the final one: every 4th node of a 4 Hz map at the default 1 s. NoMaD saves one map
   image per second (``create_topomap.py --dt 1.0``), so its radius of 4 nodes spans +-4 s of
   route; following every node of a 4 Hz map would shrink that to +-1 s, which a robot driving
   at the map's speed leaves in 5 steps whenever one localization is missed. ``0`` follows
   every node. Nodes, candidates and subgoals are always reported as indices of the recorded
   map.
1. **Distances in one call.** The candidate nodes are those within ``radius`` (NoMaD: 4)
   followed nodes of the localized node. The observation history is repeated once per
   candidate and the policy predicts the temporal distance to every candidate image in ONE
   batched ``predict`` call.

   1b. **View shifts** (ours; off by default, ``view_shift_max=0``). A distance head trained
   on pairs from one run reads its own place as far once the camera is turned a little from
   the heading the map was recorded with: ~10 degrees moves a 62-degree camera's view by
   ~10 px of 64 and reads 8-11 steps where the aligned view reads 2 (docs/eval.md, "Does the
   map guide the runs?"). With view shifts each candidate is also compared shifted sideways by
   up to ``view_shift_max`` pixels (edge pixels repeated) and its distance is the least over
   the shifts, the way visual teach-and-repeat matches a view to its map image under a
   horizontal offset. All shifts of all candidates go in the same one ``predict`` call
   (S x as many goal images). The subgoal image the waypoints aim at is never shifted.
2. **Localization with hysteresis.** NoMaD jumps to the arg-min node every step, which flickers
   between neighbours when the robot stands still and the distances are noisy. Here the
   localized node moves to the arg-min candidate only when that candidate is closer than the
   current node by at least ``switch_margin`` steps on ``switch_patience`` consecutive steps
   (each step's winner may differ; the node moves to the latest one). Moving backwards is
   allowed under the same rule, so a robot pushed back along the route relocalizes.
3. **Subgoal.** As in NoMaD, the subgoal is the localized node, or the next node once the
   predicted distance to the localized node is under ``close_threshold`` (NoMaD: 3 steps). It
   never falls back while the localized node does not move backwards (otherwise the moment
   after passing a node, whose distance then grows, would aim the robot back at it) and it is
   never more than one node ahead of the localized node. ``subgoal_lead`` (ours, 0 = NoMaD)
   shifts both by that many followed nodes: a head that reads the node it stands on as a few
   steps keeps aiming at the place it is passing, and at a corner that image says "straight
   on" (docs/deploy.md).
4. **Goal reached.** When the final node is a candidate and its predicted distance is under
   ``close_threshold`` on ``goal_patience`` consecutive steps, the navigator reports the goal
   reached and stays so until :meth:`TopologicalNavigator.reset`; no more waypoints are sampled.
5. **Lost: search ahead** (ours, off by default). When every candidate reads at least
   ``lost_distance`` steps on ``lost_patience`` consecutive steps, the robot has left the
   window (it drove on while the localization lagged, and a distance head reads nodes it was
   never trained that far from as anything). The navigator then predicts the distance to
   the ``search_ahead`` followed nodes after the localized one (None: every node up to the
   goal), in one batched call, and jumps to the nearest if it reads under ``lost_distance``.
   Only ahead: a robot that follows a map drives forward, and the window itself still lets it
   move back. Meaningful with a head trained to read far nodes as far
   (``sampling.navigation_far_goal_prob``), whose far label is the top of its goal range.
6. **Waypoints.** ``num_samples`` (NoMaD: 8) chunks towards the subgoal image; the waypoint
   ``waypoint_index`` (NoMaD: 2, i.e. 3 steps ahead) of the first sample is the one to follow
   (NoMaD takes the first of its samples, which are exchangeable draws), or of their mean
   (``waypoints="mean"``): a head whose draws still scatter widely steers by its mean rather
   than by one draw's noise, at the cost of averaging two ways around an obstacle into one.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from xembody.config import ConfigError
from xembody.data.alignment import unified_to_navigation
from xembody.data.augment import shift_frames
from xembody.data.formats.topomap import TopologicalMap
from xembody.deploy.controller import WaypointController
from xembody.deploy.robot import FrameHistory, Robot, observe, policy_transform

log = logging.getLogger(__name__)

WAYPOINT_CHOICES = ("first", "mean")  # which of the sampled chunks the robot follows

@dataclass
class NavigatorConfig:
    """Navigator settings; the NoMaD defaults unless noted (see the module docstring).

    Attributes:
        dataset: training dataset whose action units the waypoints use (e.g. ``go_stanford``).
        radius: candidate nodes are those within this many followed nodes of the localized one
            (NoMaD 4).
        node_spacing_s: seconds of route between followed nodes (NoMaD's map spacing, 1 s);
            the navigator follows every ``round(node_spacing_s * rate_hz)``-th recorded node
            and the final one. 0 follows every node.
        close_threshold: predicted steps under which the localized node counts as reached and
            the subgoal moves on; also the goal-reached threshold (NoMaD 3).
        num_samples: waypoint chunks sampled per step (NoMaD 8).
        waypoint_index: which waypoint of the chunk to follow, 0 = the first (NoMaD 2).
        waypoints: which chunk to follow, ``first`` (the first sample, NoMaD) or ``mean`` (the
            mean of the ``num_samples`` samples; point 6 of the module docstring).
        subgoal_lead: followed nodes the subgoal is ahead of NoMaD's (point 3 of the module
            docstring; 0 = NoMaD's rule).
        switch_margin: steps by which another node must beat the localized one (ours: 1.0).
        switch_patience: consecutive steps it must do so before the node moves (ours: 2).
        goal_patience: consecutive steps the final node must be within ``close_threshold``
            before the goal counts as reached (ours: 3).
        lost_distance: predicted steps at or above which every candidate must read, on
            ``lost_patience`` consecutive steps, for the navigator to search the nodes ahead
            (point 5 of the module docstring); None (the default, NoMaD's behaviour) never
            searches. Set it just below what the head reads for far nodes, about the top of
            its goal range (docs/deploy.md).
        lost_patience: consecutive lost steps before the search (ours: 2).
        search_ahead: followed nodes after the localized one that the lost search covers;
            None searches up to the goal.
        waypoint_spacing: this robot's metres per step; when set, waypoints are scaled from the
            policy's unit steps with it instead of the training dataset's spacing (NoMaD's
            ``MAX_V / RATE``), for a robot faster or slower than the dataset's.
        view_shift_max: pixels (of the policy's image size) up to which each node image is
            also compared shifted sideways, in steps of ``view_shift_step``; a node's distance
            is the least over its shifts (point 1b of the module docstring; 0, the default,
            compares the images as they are, as NoMaD does).
        view_shift_step: pixels between the compared shifts.
        seed: makes the sampled waypoints reproducible (step ``i`` uses ``seed + i``).
    """

    dataset: str
    radius: int = 4
    node_spacing_s: float = 1.0
    close_threshold: float = 3.0
    num_samples: int = 8
    waypoint_index: int = 2
    waypoints: str = "first"
    subgoal_lead: int = 0
    switch_margin: float = 1.0
    switch_patience: int = 2
    goal_patience: int = 3
    lost_distance: float | None = None
    lost_patience: int = 2
    search_ahead: int | None = None
    waypoint_spacing: float | None = None
    view_shift_max: int = 0
    view_shift_step: int = 4
    seed: int | None = None

    def validate(self) -> None:
        checks = [("radius", self.radius >= 1), ("node_spacing_s", self.node_spacing_s >= 0),
                  ("close_threshold", self.close_threshold > 0),
                  ("num_samples", self.num_samples >= 1),
                  ("waypoint_index", self.waypoint_index >= 0),
                  ("subgoal_lead", self.subgoal_lead >= 0),
                  ("switch_margin", self.switch_margin >= 0),
                  ("switch_patience", self.switch_patience >= 1),
                  ("goal_patience", self.goal_patience >= 1),
                  ("lost_distance", self.lost_distance is None or self.lost_distance > 0),
                  ("lost_patience", self.lost_patience >= 1),
                  ("search_ahead", self.search_ahead is None or self.search_ahead >= 1),
                  ("waypoint_spacing", self.waypoint_spacing is None or self.waypoint_spacing > 0),
                  ("view_shift_max", self.view_shift_max >= 0),
                  ("view_shift_step", self.view_shift_step >= 1)]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f"{name}: out of range, got {getattr(self, name)!r}")
        if self.waypoints not in WAYPOINT_CHOICES:
            raise ConfigError(f"waypoints: expected one of {list(WAYPOINT_CHOICES)}, got "
                              f"{self.waypoints!r}")

    def __post_init__(self):
        self.validate()


@dataclass
class NavigationStep:
    """What one :meth:`TopologicalNavigator.step` decided.

    Attributes:
        node: localized node after this step.
        subgoal: node whose image the waypoints lead to.
        candidates: int [n] nodes whose distance was predicted (the localized node and those
            it searched ahead of it, when it searched).
        distances: float [n] predicted steps to each candidate.
        final_distance: predicted steps to the final node when it was a candidate, else None.
        searched: the navigator was lost and searched the nodes ahead this step.
        reached: the goal counts as reached (then ``waypoint`` is zero and ``waypoints`` None).
        waypoint: float [2] metres (x forward, y left) to follow.
        waypoints: float [S, K, 2] every sampled chunk (cumulative, robot frame), or None.
    """

    node: int
    subgoal: int
    candidates: np.ndarray
    distances: np.ndarray
    final_distance: float | None
    searched: bool
    reached: bool
    waypoint: np.ndarray
    waypoints: np.ndarray | None


class TopologicalNavigator:
    """Follows a :class:`TopologicalMap` with a goal-conditioned policy.

    Args:
        policy: a :class:`~xembody.deploy.policy.Policy` or any object with the same ``predict``
            and ``config.num_frames``.
        topomap: the route.
        config: see :class:`NavigatorConfig`.
    """

    def __init__(self, policy, topomap: TopologicalMap, config: NavigatorConfig):
        if len(topomap) == 0:
            raise ValueError("topomap: the map has no nodes")
        self.policy = policy
        self.map = topomap
        self.config = config
        trained = getattr(policy, "trained_goal_range", lambda navigation: None)(True)
        if trained is not None and trained[0] >= config.close_threshold:
            log.warning("the policy's distance head was trained on goals %d-%d steps ahead, so "
                        "it will hardly predict a distance under close_threshold=%.3g and the "
                        "subgoal may never move on; train with sampling.navigation_goal_range "
                        "(e.g. [0, 20]) for map navigation", trained[0], trained[1],
                        config.close_threshold)
        transform = policy_transform(policy)
        last = len(topomap) - 1
        stride = max(1, round(config.node_spacing_s * topomap.rate_hz))
        self._nodes = np.append(np.arange(0, last, stride), last)  # map indices followed
        self._goals = np.asarray(transform(np.stack([topomap.images[i] for i in self._nodes])))
        # the node images shifted sideways, [S, N, h, w, 3]; S = 1 (unshifted) when off
        m, step = config.view_shift_max, config.view_shift_step
        self.view_shifts = sorted({0, *range(-m, m + 1, step), -m, m}) if m else [0]
        self._shifted = (np.stack([shift_frames(self._goals, 0, dx) for dx in self.view_shifts])
                         if m else self._goals[None])
        self.history = FrameHistory(policy.config.num_frames, transform)
        self.reset()

    @property
    def final_node(self) -> int:
        return len(self.map) - 1

    @property
    def node(self) -> int:
        """The localized node (an index of the recorded map)."""
        return int(self._nodes[self._at])

    @property
    def subgoal(self) -> int:
        """The node whose image the waypoints lead to (an index of the recorded map)."""
        return int(self._nodes[self._sub])

    def reset(self, start_node: int = 0) -> None:
        """Start a new run localized at ``start_node`` (or the last followed node before it)."""
        if not 0 <= start_node <= self.final_node:
            raise ValueError(f"start_node: {start_node} is not a node of a {len(self.map)}-node map")
        self.history.reset()
        # _at / _sub are positions in self._nodes, the followed nodes
        self._at = self._sub = int(np.searchsorted(self._nodes, start_node, side="right")) - 1
        self.reached = False
        self._switch_streak = 0
        self._goal_streak = 0
        self._lost_streak = 0
        self._calls = 0

    def _seed(self) -> int | None:
        if self.config.seed is None:
            return None
        self._calls += 1
        return self.config.seed + self._calls

    def step(self, image: np.ndarray, *, sample: bool = True) -> NavigationStep:
        """Take the current camera image uint8 [H, W, 3]; localize, choose a subgoal, sample.

        Raises ValueError when ``image`` is not the size of the map's node images.
        ``sample=False`` only localizes (one ``predict`` call instead of two; ``waypoint`` is
        zero), for a caller that does not move the base this step.
        """
        cfg = self.config
        mapped = self.map.images[0].shape
        if np.shape(image) != mapped:
            # the distance head compares the live view with the nodes pixel by pixel: a map
            # from another camera or image size is another view of the same place
            raise ValueError(f"image: the camera gives {list(np.shape(image))}, the map's node "
                             f"images are {list(mapped)} (camera {self.map.camera!r}); record "
                             "the map with the camera and image size the robot navigates with")
        obs = self.history.push(image)
        # distances to the window around the localized node (point 1 of the module
        # docstring; lo, hi and _at are positions in self._nodes)
        last = len(self._nodes) - 1
        lo, hi = max(0, self._at - cfg.radius), min(last, self._at + cfg.radius)
        distances = self._distances(obs, lo, hi)
        previous = self._at
        searched = self._lost(distances)
        if searched:
            # lost (point 5): read the nodes ahead instead; jump only to one that reads near
            lo = self._at
            hi = last if cfg.search_ahead is None else min(last, self._at + cfg.search_ahead)
            distances = self._distances(obs, lo, hi)
            best = int(np.argmin(distances))
            if distances[best] < cfg.lost_distance:
                self._at = lo + best
                self._switch_streak = 0
        else:
            # hysteresis (point 2): the node may move either way
            self._localize(lo, distances)
        candidates = self._nodes[lo:hi + 1]
        # subgoal (point 3): the localized node, or the next once it reads close; both
        # subgoal_lead nodes on
        node_distance = distances[self._at - lo]
        lead = self._at + cfg.subgoal_lead
        target = min(lead + int(node_distance < cfg.close_threshold), last)
        if self._at < previous:  # moved back: the subgoal follows it back
            self._sub = target
        else:  # never back, never more than one node ahead of the lead node
            self._sub = min(max(self._sub, target), lead + 1, last)
        # goal (point 4): the final node in the window and close on goal_patience steps in
        # a row; latched until reset()
        final_distance = float(distances[-1]) if hi == last else None
        if final_distance is not None and final_distance < cfg.close_threshold:
            self._goal_streak += 1
        else:
            self._goal_streak = 0
        self.reached = self.reached or self._goal_streak >= cfg.goal_patience
        # waypoints (point 6) towards the subgoal image: a second predict, skipped once
        # reached or when the caller only localizes
        waypoint, waypoints = np.zeros(2), None
        if sample and not self.reached:
            waypoints = self._waypoints(obs)
            chunk = waypoints[0] if cfg.waypoints == "first" else waypoints.mean(axis=0)
            waypoint = chunk[cfg.waypoint_index]
        return NavigationStep(node=self.node, subgoal=self.subgoal, candidates=candidates,
                              distances=distances, final_distance=final_distance,
                              searched=searched, reached=self.reached, waypoint=waypoint,
                              waypoints=waypoints)

    def _distances(self, obs: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Predicted steps from ``obs`` to the followed nodes ``lo..hi``, in one batched call;
        with view shifts, each node's least over its shifted images."""
        n, s = hi - lo + 1, len(self.view_shifts)
        goals = self._shifted[:, lo:hi + 1].reshape(s * n, *self._goals.shape[1:])
        out = self.policy.predict(np.broadcast_to(obs, (s * n, *obs.shape)), goals,
                                  dataset=self.config.dataset, num_samples=0)
        return np.asarray(out.distance, dtype=np.float64).reshape(s, n).min(axis=0)

    def _lost(self, distances: np.ndarray) -> bool:
        """Count a step on which every candidate reads far; True once the streak is long
        enough (the streak then restarts, so a failed search is retried after as long)."""
        far = self.config.lost_distance is not None and distances.min() >= self.config.lost_distance
        self._lost_streak = self._lost_streak + 1 if far else 0
        if self._lost_streak >= self.config.lost_patience:
            self._lost_streak = 0
            return True
        return False

    def _localize(self, lo: int, distances: np.ndarray) -> None:
        """Move the localized node under the hysteresis rule; ``distances`` are those of the
        followed nodes ``lo``, ``lo + 1``, ... (positions in ``self._nodes``)."""
        best = int(np.argmin(distances))
        current = self._at - lo
        wins = best != current and distances[current] - distances[best] >= self.config.switch_margin
        self._switch_streak = self._switch_streak + 1 if wins else 0
        if self._switch_streak >= self.config.switch_patience:
            self._at = lo + best
            self._switch_streak = 0

    def _waypoints(self, obs: np.ndarray) -> np.ndarray:
        cfg = self.config
        out = self.policy.predict(obs[None], self._goals[self._sub][None], dataset=cfg.dataset,
                                  num_samples=cfg.num_samples, seed=self._seed())
        if out.waypoints is None:
            raise ConfigError(f"dataset: {cfg.dataset!r} is not a navigation dataset (the policy "
                              "returned no waypoints); name one the checkpoint was trained on")
        waypoints = np.asarray(out.waypoints[0])
        if cfg.waypoint_spacing is not None:  # raw navigation actions are in unit steps
            deltas = unified_to_navigation(np.asarray(out.raw_actions[0]), cfg.waypoint_spacing)
            waypoints = np.cumsum(deltas, axis=-2)
        if waypoints.shape[-2] <= cfg.waypoint_index:
            raise ConfigError(f"waypoint_index: {cfg.waypoint_index}, but the policy predicts "
                              f"{waypoints.shape[-2]} waypoints per chunk")
        return waypoints.astype(np.float64)


def run_navigation(robot: Robot, navigator: TopologicalNavigator, controller: WaypointController,
                   *, max_steps: int, camera: str | None = None,
                   stop: Callable[[], bool] | None = None) -> list[NavigationStep]:
    """Drive ``robot`` along the navigator's map until the goal is reached or ``max_steps``.

    Uses the robot's forward camera unless ``camera`` names another; sends a stop command when
    the goal is reached. ``stop`` (e.g. "the simulator's episode is over") ends the run early.
    Returns every step's decision (the last one has ``reached`` set when the run succeeded).
    Run it at the map's rate: the policy's history frames are spaced at the training data's
    rate (4 Hz for GNM data).
    """
    camera = camera or robot.info.camera("forward").key
    if abs(robot.info.control_rate_hz - navigator.map.rate_hz) > 1e-6:
        log.warning("robot %s runs at %.3g Hz but the map was recorded at %.3g Hz; the policy's "
                    "frame history expects the map's rate", robot.info.name,
                    robot.info.control_rate_hz, navigator.map.rate_hz)
    steps = []
    for _ in range(max_steps):
        (image,) = observe(robot, camera)
        step = navigator.step(image)
        robot.apply(controller.command(step.waypoint, goal_reached=step.reached))
        steps.append(step)
        if step.reached or (stop is not None and stop()):
            break
    return steps
