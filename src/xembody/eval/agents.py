"""Who acts in a closed-loop evaluation episode: a trained policy, the scripted expert, or chance.

The expert agent is the harness's upper reference (what the tasks allow) and the random agent
its lower one; a harness whose expert does not succeed, or whose random agent does, is broken.
Agents are built inside each worker process from an :class:`AgentSpec` (picklable).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Literal

import numpy as np

from xembody.data.alignment import unified_to_navigation
from xembody.deploy.manipulation import ManipulationConfig, ManipulationRunner
from xembody.policy_output import PolicyOutput

# the navigation outputs a policy agent may take from the oracle (HalfOraclePolicy)
ORACLE_PARTS = ("waypoints", "distances")


@dataclass(frozen=True)
class AgentSpec:
    """How to build the agent in a worker.

    Attributes:
        kind: ``policy`` (a checkpoint), ``expert`` (the task's scripted expert, an oracle) or
            ``random`` (uniform random actions).
        checkpoint: the checkpoint directory, for ``policy``.
        dataset: the training dataset whose action units the policy speaks to this embodiment
            (default: ``sim_<embodiment>``, or the only manipulation dataset of the checkpoint).
        camera: the camera role the policy sees (``wrist`` for the paper's egocentric setup).
        n_execute: actions executed per predicted chunk (receding horizon).
        node_spacing_s: seconds of route between the map nodes the navigator follows (see
            :class:`~xembody.deploy.navigator.NavigatorConfig`; 0 = every node).
        lost_distance: the navigator searches the nodes ahead once all its candidates read
            at least this many steps (``NavigatorConfig.lost_distance``); None never searches.
        search_ahead: followed nodes that search covers (``NavigatorConfig.search_ahead``).
        close_threshold: predicted steps under which a node counts as reached
            (``NavigatorConfig.close_threshold``, NoMaD 3).
        waypoints: ``first`` (NoMaD) or ``mean``: which sampled chunk the robot follows
            (``NavigatorConfig.waypoints``).
        subgoal_lead: followed nodes the subgoal leads NoMaD's by
            (``NavigatorConfig.subgoal_lead``; 0 = NoMaD).
        waypoint_spacing: metres per step the policy's waypoints are scaled with
            (``NavigatorConfig.waypoint_spacing``, NoMaD's ``MAX_V / RATE``); None: the
            training dataset's ``metric_waypoint_spacing``.
        view_shift_max: pixels up to which the navigator also compares each map node's image
            shifted sideways, a node reading its least over the shifts
            (``NavigatorConfig.view_shift_max``; 0 = as they are, NoMaD).
        oracle: navigation only, for ``policy``: take this output from the oracle instead of
            the checkpoint, ``waypoints`` (the distance head localizes, the true route drives)
            or ``distances`` (the true pose localizes, the action head drives), to tell which
            of the two fails (:class:`~xembody.eval.oracles.HalfOraclePolicy`); None: neither.
        device: torch device of the policy.

    Raises:
        ValueError: ``oracle`` is not one of :data:`ORACLE_PARTS`, or given for a non-policy.
    """

    kind: Literal["policy", "expert", "random"]
    checkpoint: str | None = None
    dataset: str | None = None
    camera: str = "wrist"
    n_execute: int = 4
    node_spacing_s: float = 1.0
    lost_distance: float | None = None
    search_ahead: int | None = None
    close_threshold: float = 3.0
    waypoints: str = "first"
    subgoal_lead: int = 0
    waypoint_spacing: float | None = None
    view_shift_max: int = 0
    oracle: str | None = None
    device: str = "cpu"

    def __post_init__(self):
        if self.waypoint_spacing is not None and not self.waypoint_spacing > 0:
            raise ValueError(f"waypoint_spacing: must be > 0 metres per step, got "
                             f"{self.waypoint_spacing!r}")
        if self.view_shift_max < 0:
            raise ValueError(f"view_shift_max: must be >= 0 pixels, got {self.view_shift_max!r}")
        if self.oracle is not None and (self.kind != "policy" or self.oracle not in ORACLE_PARTS):
            raise ValueError(f"oracle: {self.oracle!r} for agent {self.kind!r}; a policy agent "
                             f"takes one of {list(ORACLE_PARTS)} from the oracle")

    @property
    def label(self) -> str:
        if self.kind == "policy":
            oracle = f" + oracle {self.oracle}" if self.oracle else ""
            mean = ", mean waypoints" if self.waypoints == "mean" else ""
            lead = f", subgoal lead {self.subgoal_lead}" if self.subgoal_lead else ""
            spacing = (f", {self.waypoint_spacing:g} m/step" if self.waypoint_spacing is not None
                       else "")
            shifts = f", view shifts {self.view_shift_max} px" if self.view_shift_max else ""
            return f"policy ({self.checkpoint}{mean}{lead}{spacing}{shifts}){oracle}"
        return self.kind

    @property
    def trace_name(self) -> str:
        """The agent's folder name under ``traces/``: its kind, ``+oracle_<part>`` if any."""
        return self.kind + (f"+oracle_{self.oracle}" if self.oracle else "")


class ExpertAgent:
    """The task's scripted expert (the same one that produced the goal image)."""

    def reset(self, env, obs, info, seed: int) -> None:
        self.expert = env.make_expert()
        self.env = env

    def act(self, obs) -> np.ndarray:
        if self.expert.done:
            return self.env.to_raw(np.zeros(7))
        return self.expert.act()


class RandomAgent:
    """Uniform random raw actions over the env's action space (seeded per episode)."""

    def __init__(self, seed: int = 0):
        self.seed = seed

    def reset(self, env, obs, info, seed: int) -> None:
        self.space = env.action_space
        self.rng = np.random.default_rng([self.seed, seed])

    def act(self, obs) -> np.ndarray:
        return self.rng.uniform(self.space.low, self.space.high).astype(np.float32)


class PolicyManipulationAgent:
    """A checkpoint driving an arm from one camera towards the env's goal image."""

    def __init__(self, policy, dataset: str, camera: str, n_execute: int):
        self.camera = camera
        self.runner = ManipulationRunner(policy, ManipulationConfig(dataset=dataset, n_execute=n_execute))

    def reset(self, env, obs, info, seed: int) -> None:
        if self.camera not in obs:
            raise ValueError(f"the policy looks through the '{self.camera}' camera, which "
                             f"{env.arm.name} does not have; cameras: {sorted(obs)}")
        self.env = env
        self.runner.config.seed = seed
        self.runner.reset(info["goal_images"][self.camera])

    def act(self, obs) -> np.ndarray:
        return self.env.to_raw(self.runner.step(obs[self.camera]))


def default_dataset(policy, embodiment: str, navigation: bool = False) -> str:
    """The training dataset whose action units the policy should use for ``embodiment``.

    ``sim_<embodiment>`` (or one of that robot's recordings) if the checkpoint knows it; for a
    navigation robot without data of its own (the drone: never in training data, as in the
    paper) the first navigation dataset of the checkpoint.
    """
    names = list(policy.datasets)
    for name in names:
        if name == f"sim_{embodiment}" or name.startswith(f"sim_{embodiment}_"):
            return name
    for name in names:
        if policy.datasets[name].spec.name == f"sim_{embodiment}":
            return name
    if navigation:
        for name in names:
            if policy.datasets[name].spec.is_navigation:
                return name
    raise ValueError(f"the checkpoint was trained on {names}, none of which is sim_{embodiment}"
                     + (" or a navigation dataset" if navigation else "")
                     + "; pass --dataset to choose whose action units to use")


class RandomNavigationPolicy:
    """Chance level for the navigator: random distances and random waypoint chunks.

    Answers :meth:`~xembody.deploy.policy.Policy.predict` like a model that learned nothing.
    """

    def __init__(self, seed: int, num_frames: int = 1, chunk: int = 8, spacing: float = 0.25):
        self.rng = np.random.default_rng(seed)
        self.config = SimpleNamespace(num_frames=num_frames, chunk=chunk, image_size=64)
        self.spacing = spacing

    def predict(self, obs_history, goal=None, *, dataset, num_samples=1, goal_mask=None, seed=None):
        b = len(np.asarray(obs_history))
        raw = np.zeros((b, num_samples, self.config.chunk, 7), np.float32)
        raw[..., 1:3] = self.rng.uniform(-1, 1, (b, num_samples, self.config.chunk, 2))
        waypoints = np.cumsum(unified_to_navigation(raw, self.spacing), axis=-2)
        distance = self.rng.uniform(0, 20, b).astype(np.float32)
        return PolicyOutput(raw, raw, distance, np.zeros((b, 1), np.float32), waypoints)


def build_agent(spec: AgentSpec, embodiment: str, seed: int = 0):
    """The manipulation agent of ``spec`` for one arm (policies load once per worker)."""
    if spec.kind == "expert":
        return ExpertAgent()
    if spec.kind == "random":
        return RandomAgent(seed)
    policy = load_policy(spec.checkpoint, spec.device)
    dataset = spec.dataset or default_dataset(policy, embodiment)
    return PolicyManipulationAgent(policy, dataset, spec.camera, spec.n_execute)


_POLICIES: dict[tuple[str, str], object] = {}


def load_policy(checkpoint: str | None, device: str = "cpu"):
    """The checkpoint's Policy, loaded once per process."""
    from xembody.deploy.policy import Policy

    if checkpoint is None:
        raise ValueError("agent kind 'policy' needs a checkpoint")
    key = (checkpoint, device)
    if key not in _POLICIES:
        _POLICIES[key] = Policy.from_pretrained(checkpoint, device=device)
    return _POLICIES[key]


class RandomArmPolicy:
    """Chance level for the arm of the mobile manipulator: random small unified actions."""

    def __init__(self, seed: int, chunk: int = 8):
        self.rng = np.random.default_rng(seed)
        self.config = SimpleNamespace(num_frames=1, chunk=chunk, image_size=64)

    def predict(self, obs_history, goal=None, *, dataset, num_samples=1, goal_mask=None, seed=None):
        b = len(np.asarray(obs_history))
        raw = self.rng.uniform(-0.02, 0.02, (b, num_samples, self.config.chunk, 7)).astype(np.float32)
        raw[..., 6] = self.rng.choice([-1.0, 1.0], raw.shape[:-1])
        return PolicyOutput(raw, raw, np.zeros(b, np.float32), np.zeros((b, 1), np.float32))
