"""The parts of a study config: the recordings (:class:`Recording`), the arms (:class:`Arm`),
the evaluation (:class:`Evaluation`) and the embedding analysis (:class:`EmbeddingProbe`).

Each checks its own fields (``validate``, run on load); how the parts fit together (an arm's
recordings, seeds, the evaluation's needs) is checked by
:class:`~xembody.studies.config.StudyConfig`, which holds them.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass, field
from typing import Any, Literal

from xembody.config import ConfigError, from_dict
from xembody.eval.agents import AgentSpec
from xembody.eval.suites import EVAL_SEED_START, suite_tasks
from xembody.studies.trees import get_dotted

SEED_MARGIN = 10  # a recording of n episodes may use up to this many x n seeds (failures skipped)

# What the runner sets in every arm's training config (a study may not)
RUNNER_FIELDS = ("out_dir", "base_dir", "data.mixture")
# The AgentSpec fields the runner sets itself
AGENT_RUNNER_FIELDS = ("kind", "checkpoint", "device")

NAME = re.compile(r"^[a-z0-9][a-z0-9_-]*$")

ARM_KIND, ROBOT_KIND, CAR = "arm", "robot", "car"
# the recording options each kind of embodiment takes (the others must keep their defaults)
OPTIONS = {ARM_KIND: (), CAR: ("gps_rate_hz",),
           ROBOT_KIND: ("excursion_rate", "redraw_rate", "runs_per_route")}


@functools.lru_cache(maxsize=1)
def _catalogue() -> dict:
    from xembody.sim.catalogue import catalogue

    return catalogue()


@dataclass
class Recording:
    """One dataset the study records in the simulator, once, for every arm that names it.

    Attributes:
        embodiment: an arm (``widowx`` ...) or a mobile robot (``locobot``, ``jackal``, ``go1``,
            ``car``); ``xembody sim list`` shows them.
        task: the arm's tabletop task, or the robot's training scene (``indoor``, ``sidewalk``,
            ``offroad``, ``trail``; ``road`` for the car).
        episodes: expert episodes (trajectories; clips for the car) at budget 1.
        name: what arms, the mixture and the checkpoints call it (default
            ``sim_<embodiment>_<task>``).
        image_size: side of the recorded square images, px (the frame cache resizes them to
            the model's).
        seed_start: first recording seed (the expert's failures are skipped, so a recording
            uses more seeds than episodes).
        randomize: domain randomization (lights, textures, camera jitter).
        excursion_rate, redraw_rate, runs_per_route: GNM robots only (``xembody sim record
            --excursions / --redraws / --runs-per-route``, docs/sim.md).
        gps_rate_hz: the car only (default: its control rate).
    """

    embodiment: str
    task: str
    episodes: int
    name: str | None = None
    image_size: int = 64
    seed_start: int = 0
    randomize: bool = True
    excursion_rate: float = 0.0
    redraw_rate: float = 0.0
    runs_per_route: int = 1
    gps_rate_hz: float | None = None

    def __post_init__(self):
        if self.name is None:
            self.name = f"sim_{self.embodiment}_{self.task}"

    @property
    def kind(self) -> str:
        return ARM_KIND if self.embodiment in _catalogue()["embodiments"] else (
            CAR if self.embodiment == "car" else ROBOT_KIND)

    @property
    def domain(self) -> str:
        """manipulation, navigation or driving (the mixture's domain groups)."""
        return {ARM_KIND: "manipulation", ROBOT_KIND: "navigation", CAR: "driving"}[self.kind]

    @property
    def spec(self) -> str:
        """The registry spec its data is read with."""
        return f"sim_{self.embodiment}"

    def validate(self):
        cat = _catalogue()
        if self.episodes < 1:
            raise ConfigError(f"episodes: must be >= 1, got {self.episodes}")
        if self.image_size < 16:
            raise ConfigError(f"image_size: must be >= 16 px, got {self.image_size}")
        if self.seed_start < 0:
            raise ConfigError(f"seed_start: must be >= 0, got {self.seed_start}")
        if not NAME.match(self.name):
            raise ConfigError(f"name: {self.name!r} must be lowercase letters, digits, _ and -")
        if self.embodiment in cat["embodiments"]:
            if self.task not in cat["tasks"]:
                raise ConfigError(f"task: {self.task!r} is not a tabletop task; tasks: "
                                  f"{sorted(cat['tasks'])}")
        elif self.embodiment in cat["mobile_robots"]:
            scenes = cat["mobile_robots"][self.embodiment]["scenes"]
            if not scenes:
                raise ConfigError(f"embodiment: '{self.embodiment}' is a zero-shot embodiment, "
                                  "never in training data (evaluate it; do not record it)")
            if self.task not in scenes:
                raise ConfigError(f"task: '{self.embodiment}' records in the training scenes "
                                  f"{scenes}, not in {self.task!r}")
            if self.embodiment == "car" and self.image_size % 2:
                raise ConfigError(f"image_size: the car's video frames need an even size, got "
                                  f"{self.image_size}")
        else:
            raise ConfigError(f"embodiment: unknown {self.embodiment!r}; arms "
                              f"{sorted(cat['embodiments'])}, mobile robots "
                              f"{sorted(r for r, v in cat['mobile_robots'].items() if v['scenes'])}")
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for option in sorted({o for options in OPTIONS.values() for o in options}):
            if option not in OPTIONS[self.kind] and getattr(self, option) != defaults[option]:
                owner = next(k for k, v in OPTIONS.items() if option in v)
                raise ConfigError(f"{option}: an option of {'the car' if owner == CAR else 'the GNM robots'}"
                                  f" only, not of {self.embodiment}")
        if self.excursion_rate < 0 or self.redraw_rate < 0 or self.runs_per_route < 1:
            raise ConfigError("excursion_rate, redraw_rate: must be >= 0; runs_per_route >= 1")

    def seeds(self) -> tuple[int, int]:
        """The seeds this recording may use, [first, last): :data:`SEED_MARGIN` x episodes."""
        return self.seed_start, self.seed_start + SEED_MARGIN * self.episodes


@dataclass
class Arm:
    """One arm of the study: a mixture of the study's recordings and the settings it changes.

    Attributes:
        name: the arm's row in the table (``GNM + Manip``); its folder is the name in lowercase
            with other characters as ``_`` (``gnm_manip``).
        datasets: recording name -> sampling weight (``{sim_widowx_cluttered_grasp: 1.0}``).
        balance: domain-group shares (``{manipulation: 0.5, navigation: 0.5}``, the paper's
            rule); navigation datasets then split their share by trajectories unless
            ``navigation_weighting: weights`` (docs/data.md).
        navigation_weighting: ``trajectories`` or ``weights``, as the mixture's.
        train: overrides of the study's ``train`` section for this arm (deep-merged:
            ``{model: {head: discrete}}``, ``{data: {sampling: {views: all}}}``).
        note: what the arm stands for (shown by ``xembody study list``).
    """

    name: str
    datasets: dict[str, float]
    balance: dict[str, float] | None = None
    navigation_weighting: Literal["trajectories", "weights"] = "trajectories"
    train: dict[str, Any] = field(default_factory=dict)
    note: str = ""

    @property
    def slug(self) -> str:
        return re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")

    def validate(self):
        if not self.slug:
            raise ConfigError(f"name: {self.name!r} needs a letter or a digit")
        if not self.datasets:
            raise ConfigError("datasets: an arm trains on at least one recording")
        for dataset, weight in self.datasets.items():
            if weight < 0:
                raise ConfigError(f"datasets.{dataset}: weight must be >= 0, got {weight}")
        for key in RUNNER_FIELDS:
            if get_dotted(self.train, key) is not None:
                raise ConfigError(f"train.{key}: set by the runner (per arm)")

    def mixture(self, recordings: dict[str, Recording], paths: dict[str, str] | None = None
                ) -> dict[str, Any]:
        """The arm's mixture config (plain data; ``paths``: each recording's folder)."""
        entries = [{"spec": recordings[n].spec, "name": n, "weight": w,
                    **({"path": paths[n]} if paths else {})} for n, w in self.datasets.items()]
        out: dict[str, Any] = {"datasets": entries}
        if self.balance is not None:
            out["balance"] = dict(self.balance)
            out["navigation_weighting"] = self.navigation_weighting
        return out


@dataclass
class Evaluation:
    """The closed-loop evaluation, the same for every arm (docs/eval.md).

    Attributes:
        suite: ``manipulation``, ``navigation``, ``mobile_manipulation`` or ``all``.
        tasks: ``robot/task`` keys of the suite (``widowx/cluttered_grasp``); default all.
        episodes: seeded episodes per task at budget 1.
        seed_start: first evaluation seed (default 100000, above every recording seed).
        videos: episodes per task saved as mp4, per arm.
        image_size: rendered images, px (default: the model's).
        agent: options of the policy agent (:class:`~xembody.eval.agents.AgentSpec`:
            ``camera``, ``dataset``, ``n_execute``, ``node_spacing_s``, ``close_threshold``,
            ``lost_distance``, ``search_ahead``, ``subgoal_lead``, ``waypoint_spacing``,
            ``view_shift_max``, ``oracle``).
    """

    suite: str = "manipulation"
    tasks: list[str] = field(default_factory=list)
    episodes: int = 20
    seed_start: int = EVAL_SEED_START
    videos: int = 2
    image_size: int | None = None
    agent: dict[str, Any] = field(default_factory=dict)

    def validate(self):
        try:
            known = {t.key: t for t in suite_tasks(self.suite)}
        except ValueError as exc:
            raise ConfigError(f"suite: {exc}") from None
        unknown = [k for k in self.tasks if k not in known]
        if unknown:
            raise ConfigError(f"tasks: {unknown[0]!r} is not a task of the {self.suite} suite; "
                              f"tasks: {sorted(known)}")
        if self.episodes < 1 or self.videos < 0 or self.seed_start < 0:
            raise ConfigError("episodes: must be >= 1 (videos >= 0, seed_start >= 0), got "
                              f"{self.episodes}")
        for name in AGENT_RUNNER_FIELDS:
            if name in self.agent:
                raise ConfigError(f"agent.{name}: set by the runner (a policy agent of each "
                                  "arm's checkpoint)")
        self.agent_spec("checkpoint")

    def task_list(self):
        """The evaluated tasks (EvalTask), in the config's order."""
        tasks = suite_tasks(self.suite)
        if not self.tasks:
            return tasks
        by_key = {t.key: t for t in tasks}
        return tuple(by_key[k] for k in dict.fromkeys(self.tasks))

    def agent_spec(self, checkpoint: str):
        """The policy agent of ``checkpoint`` with this section's options."""
        try:
            return from_dict(AgentSpec, {"kind": "policy", "checkpoint": checkpoint,
                                         **self.agent}, "agent")
        except ValueError as exc:  # AgentSpec's own checks (oracle)
            raise ConfigError(str(exc) if str(exc).startswith("agent") else f"agent: {exc}") from None


@dataclass
class EmbeddingProbe:
    """The paper's embedding analysis per arm (``xembody model embedding``, docs/eval.md).

    Attributes:
        datasets: recordings whose episodes are probed (the same for every arm).
        split: ``val`` (the held-out episodes of a training recording) or ``train`` (every
            episode: only for a recording no arm trains on, e.g. the novel objects).
        episodes: episodes per dataset at budget 1.
        per_episode: (history, goal) pairs per episode.
        seed: the probe's seed.
    """

    datasets: list[str]
    split: Literal["val", "train"] = "val"
    episodes: int = 64
    per_episode: int = 16
    seed: int = 0

    def validate(self):
        if not self.datasets:
            raise ConfigError("datasets: name at least one recording to probe")
        if self.episodes < 2 or self.per_episode < 1:
            raise ConfigError(f"episodes: must be >= 2 and per_episode >= 1, got "
                              f"{self.episodes} and {self.per_episode}")
