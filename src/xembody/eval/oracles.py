"""Privileged "policies" for checking the deploy runtime in the simulator: they answer
:meth:`~xembody.deploy.policy.Policy.predict` with a :class:`~xembody.policy_output.PolicyOutput`
from the simulator's true state, so that whatever fails with them is not a model's fault. The
evaluation's ``expert`` agent is them (:mod:`xembody.eval.mobile`).

- :class:`OraclePolicy`: distances and waypoints for the navigator, from the robot's pose.
- :class:`ArmOraclePolicy`: the mobile manipulator's arm, the tabletop expert.
- :class:`HalfOraclePolicy`: a trained policy with one of its two navigation outputs (the
  distances that localize it, or the waypoints that drive it) taken from :class:`OraclePolicy`,
  to tell which of them fails in closed loop.

:class:`OraclePolicy` answers the way a perfect model would, from the true state instead of
the images: the temporal distance from the robot to a map node is the number of map steps from the node nearest to the
robot's pose (position, and heading at 0.5 m per radian, so that the nodes of a turn on the
spot stay apart; of nodes within 3 cm of the nearest, the latest, as a distance head cannot
tell such views apart) to that node; nodes behind the robot look far, as goals in the past
never occur in training. The waypoints follow the route ahead of the robot at one node spacing per step
(the speed of the data the map was driven at), stopping at the final node: like a trained
policy, it drives on towards a subgoal one node ahead instead of creeping up to it. At the end
of the route it turns the robot to the final node's heading (a waypoint 2 cm away in that
direction), as the map's last images ask for. Run :func:`~xembody.deploy.navigator.run_navigation` with it
to check the navigator, the controller, a robot adapter and a recorded map together; whatever
fails then is not the model's fault.

It recognizes a goal image by its bytes (the navigator passes the map's own images), so the
map must be the one it was built with; an image that several nodes share (the robot stood
still while recording) is taken as the one of them nearest to the robot along the route.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np

from xembody.data.alignment import navigation_to_unified
from xembody.eval.agents import ORACLE_PARTS
from xembody.policy_output import PolicyOutput
from xembody.sim.manipulation.expert import ScriptedExpert
from xembody.sim.mobile_manipulation.env import ArmFrameView

BEHIND = 10.0  # steps added to the distance of a node the robot has passed
TURN_STEP = 0.02  # m: the waypoint that turns the robot on the spot at the end of the route
SAME_VIEW = 0.03  # m (pose cost): nodes this close to the nearest one show the same view


@dataclass(frozen=True)
class OracleConfig:
    """The model attributes the runtime reads: frames per history and actions per chunk."""

    num_frames: int = 1
    chunk: int = 8


class OraclePolicy:
    """Distances and waypoints from the true pose (module docstring).

    Args:
        pose: callable returning the robot's true ``(x, y, yaw)``.
        topomap: the :class:`~xembody.data.formats.topomap.TopologicalMap` (with poses).
        config: history length and chunk size.
    """

    def __init__(self, pose, topomap, config: OracleConfig = OracleConfig()):
        if topomap.poses is None:
            raise ValueError("OraclePolicy: the map has no poses")
        self.pose = pose
        self.config = config
        self.poses = np.asarray(topomap.poses, dtype=np.float64)
        self.route = self.poses[:, :2]
        seg = np.linalg.norm(np.diff(self.route, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.spacing = float(max(self.s[-1] / max(len(self.route) - 1, 1), 1e-3))
        self._nodes: dict[bytes, list[int]] = {}
        for i, image in enumerate(topomap.images):
            self._nodes.setdefault(image.tobytes(), []).append(i)
        self.calls = 0

    def node_of(self, image: np.ndarray, near: int) -> int:
        """The map node showing ``image`` (the one nearest to node ``near`` if several)."""
        try:
            nodes = self._nodes[np.ascontiguousarray(image).tobytes()]
        except KeyError:
            raise ValueError("OraclePolicy: a goal image that is not a node of its map") from None
        return min(nodes, key=lambda i: abs(i - near))

    def nearest_node(self, pose: np.ndarray) -> int:
        """The node whose pose is nearest to ``pose`` (metres, plus 0.5 m per radian); the
        latest of those within :data:`SAME_VIEW` of the nearest."""
        turn = np.abs(np.angle(np.exp(1j * (self.poses[:, 2] - pose[2]))))
        cost = np.linalg.norm(self.route - pose[:2], axis=1) + 0.5 * turn
        best = int(np.argmin(cost))
        # the same view: only the nodes of one stretch around the nearest, not a later pass
        same = best
        while same + 1 < len(cost) and cost[same + 1] <= cost[best] + SAME_VIEW:
            same += 1
        return same

    def progress(self) -> tuple[float, np.ndarray]:
        """Arc length (m) of the route point nearest to the robot, and the robot's pose."""
        pose = np.asarray(self.pose(), dtype=np.float64)
        a, b = self.route[:-1], self.route[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", pose[:2] - a, ab)
                    / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
        d = np.linalg.norm(a + t[:, None] * ab - pose[:2], axis=1)
        k = int(np.argmin(d))
        return float(self.s[k] + t[k] * np.linalg.norm(ab[k])), pose

    def predict(self, obs_history, goal=None, *, dataset: str, num_samples: int = 1,
                goal_mask=None, seed=None) -> PolicyOutput:
        """``obs_history`` [B, C+1, H, W, 3] is ignored; ``goal`` [B, H, W, 3] must be map
        images. Returns distances [B] in steps and, for ``num_samples`` S, waypoint chunks
        [B, S, K, 2] (metres, robot frame) with the matching unified actions [B, S, K, 7]."""
        del dataset, goal_mask, seed
        self.calls += 1
        goal = np.asarray(goal)
        batch = len(goal)
        here, pose = self.progress()
        current = self.nearest_node(pose)
        nodes = np.array([self.node_of(g, current) for g in goal])
        ahead = (nodes - current).astype(np.float64)
        distance = np.where(ahead >= 0, ahead, BEHIND - ahead).astype(np.float32)
        k = self.config.chunk
        raw = np.zeros((batch, num_samples, k, 7), dtype=np.float32)
        waypoints = np.zeros((batch, num_samples, k, 2))
        if num_samples:
            local = self._plan(here, pose, k)
            deltas = np.diff(np.vstack([np.zeros(2), local]), axis=0)
            raw[:, :] = navigation_to_unified(deltas, self.spacing)
            waypoints[:, :] = local
        return PolicyOutput(actions=np.clip(raw, -1, 1), raw_actions=raw, distance=distance,
                            embedding=np.zeros((batch, 1), dtype=np.float32),
                            waypoints=waypoints if num_samples else None)

    def _plan(self, here: float, pose: np.ndarray, k: int) -> np.ndarray:
        """``k`` waypoints [k, 2] in the robot frame (module docstring)."""
        if self.s[-1] - here < 0.5 * self.spacing:
            turn = float(np.angle(np.exp(1j * (self.poses[-1, 2] - pose[2]))))
            return np.tile(TURN_STEP * np.array([np.cos(turn), np.sin(turn)]), (k, 1))
        along = np.minimum(here + self.spacing * np.arange(1, k + 1), self.s[-1])
        points = np.stack([np.interp(along, self.s, self.route[:, 0]),
                           np.interp(along, self.s, self.route[:, 1])], axis=1)
        rel = points - pose[:2]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]], axis=1)


class HalfOraclePolicy:
    """A trained policy navigating with one output replaced by the oracle's.

    ``oracle="waypoints"``: the policy's distance head localizes the robot on the map and
    decides when the goal is reached, the oracle's waypoints drive it along the true route (what
    the navigation would score with a perfect action head). ``oracle="distances"``: the oracle's
    distances localize, the policy's waypoints towards the subgoal it picks drive (a perfect
    distance head). Everything else (``config``, ``preprocess``, ``datasets``) is the policy's,
    so the navigator runs exactly as with the policy alone.

    Args:
        policy: a :class:`~xembody.deploy.policy.Policy`.
        oracle: an :class:`OraclePolicy` on the same map and robot.
        part: which output the oracle gives, one of :data:`ORACLE_PARTS`.
    Raises:
        ValueError: ``part`` is not one of :data:`ORACLE_PARTS`.
    """

    def __init__(self, policy, oracle: OraclePolicy, part: str):
        if part not in ORACLE_PARTS:
            raise ValueError(f"oracle part: expected one of {ORACLE_PARTS}, got {part!r}")
        self.policy, self.oracle, self.part = policy, oracle, part
        self.config = policy.config
        self.datasets = policy.datasets
        self.preprocess = policy.preprocess

    def trained_goal_range(self, navigation: bool):
        return self.policy.trained_goal_range(navigation)

    def predict(self, obs_history, goal=None, *, dataset: str, num_samples: int = 1,
                goal_mask=None, seed=None) -> PolicyOutput:
        """As :meth:`~xembody.deploy.policy.Policy.predict`, with the oracle's part."""
        if self.part == "distances":
            truth = self.oracle.predict(obs_history, goal, dataset=dataset, num_samples=0)
            if num_samples == 0:
                return truth
            out = self.policy.predict(obs_history, goal, dataset=dataset, num_samples=num_samples,
                                      goal_mask=goal_mask, seed=seed)
            return replace(out, distance=truth.distance)
        out = self.policy.predict(obs_history, goal, dataset=dataset, num_samples=0,
                                  goal_mask=goal_mask)
        if num_samples == 0:
            return out
        truth = self.oracle.predict(obs_history, goal, dataset=dataset, num_samples=num_samples)
        return replace(truth, distance=out.distance, embedding=out.embedding)


class ArmOraclePolicy:
    """A privileged arm "policy" for the mobile manipulator: the tabletop expert, planned in the
    arm's frame when the arm takes over, answering ``predict`` calls (the first action of each
    chunk is the expert's next action). For checking the hand-over runtime; not a model."""

    def __init__(self, env, chunk: int = 4):
        self.env = env
        self.config = SimpleNamespace(num_frames=1, chunk=chunk)
        self.expert = None

    def predict(self, obs, goal=None, *, dataset, num_samples=1, seed=None, goal_mask=None):
        if self.expert is None:  # planned from the state at the hand-over
            self.expert = ScriptedExpert(ArmFrameView(self.env), np.random.default_rng(0))
        raw = np.zeros((1, max(1, num_samples), self.config.chunk, 7), np.float32)
        raw[0, :, 0] = self.expert.unified()
        return PolicyOutput(raw, raw, np.zeros(1, np.float32), np.zeros((1, 1), np.float32))
