"""``StudyConfig``: what ``configs/studies/NAME.yaml`` holds, validated on load.

A study is a comparison of arms on the same evaluation: the datasets it records in the
simulator (``datasets``, shared by every arm), the arms (``arms``: which of those datasets with
which weights, and model or training overrides), the training every arm shares (``train``: a
partial :class:`~xembody.train.config.TrainConfig`, steps and batch included), the evaluation
(``eval``: suite, tasks, episodes, seeds, the same for every arm) and optionally the paper's
embedding analysis (``embedding``). Every error names the field (``arms[1] 'GNM + Manip'.
datasets: ...``) and is raised at load time, before anything is recorded or trained.

:meth:`StudyConfig.at_budget` scales it (``--budget F``: training steps, recorded and
evaluated episodes, with minimums); :meth:`StudyConfig.arm_train` is the resolved training
config of one arm, :meth:`StudyConfig.arm_material` everything that determines a trained arm
(hashed into its fingerprint by the runner).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from xembody.config import ConfigError, from_dict, load_file, to_dict
from xembody.eval.suites import EVAL_SEED_START, suite_tasks
from xembody.train.config import TrainConfig

STUDY_FORMAT = 1
"""Version of the run folder's layout and of the fingerprints; a folder of another is refused."""

SEED_MARGIN = 10  # a recording of n episodes may use up to this many x n seeds (failures skipped)

# What the runner sets in every arm's training config (a study may not)
RUNNER_FIELDS = ("out_dir", "base_dir", "data.mixture")
# Training fields that say how a run is executed, not what it learns: left out of the
# fingerprint, so that changing them (more threads, fewer checkpoints) retrains nothing
EXECUTION_FIELDS = ("threads", "log_every", "ckpt_every", "keep_checkpoints", "wandb_project",
                    "data.num_workers", "data.prefetch_factor", "data.frame_cache",
                    "data.frame_cache_max_gb")
# The AgentSpec fields the runner sets itself
AGENT_RUNNER_FIELDS = ("kind", "checkpoint", "device")

MIN_STEPS, MIN_EPISODES, MIN_EVAL_EPISODES = 10, 4, 2
NAME = re.compile(r"^[a-z0-9][a-z0-9_-]*$")

ARM_KIND, ROBOT_KIND, CAR = "arm", "robot", "car"
# the recording options each kind of embodiment takes (the others must keep their defaults)
OPTIONS = {ARM_KIND: (), CAR: ("gps_rate_hz",),
           ROBOT_KIND: ("excursion_rate", "redraw_rate", "runs_per_route")}


def scaled(value: int, budget: float, floor: int) -> int:
    """``value x budget`` rounded, never below ``floor`` (nor above ``value`` for the floor)."""
    return max(min(value, floor), round(value * budget))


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
            if _get(self.train, key) is not None:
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
            ``lost_distance``, ``search_ahead``, ``oracle``).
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
        from xembody.eval.agents import AgentSpec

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


@dataclass
class StudyConfig:
    """A study (module docstring; an annotated example in docs/studies.md).

    Attributes:
        title: the question it asks (``Does navigation help manipulation?``).
        reproduces: the paper's table or figure it reproduces.
        datasets: the recordings, shared by every arm.
        arms: the arms, in the table's row order.
        train: the training config every arm shares (a partial TrainConfig: ``preset``,
            ``steps``, ``batch_size``, ``model``, ``optim``, ``data.sampling`` ...); the runner
            sets ``out_dir`` and ``data.mixture``.
        eval: the evaluation.
        embedding: the embedding analysis, if the study reports it.
        workers: processes that record and evaluate (results do not depend on it).
        limitations: what of the paper's study this project cannot run yet (shown by
            ``xembody study list`` and in results.md).
        name: the study's name: the file name without ``.yaml`` (set on load).
    """

    title: str
    reproduces: str
    datasets: list[Recording]
    arms: list[Arm]
    train: dict[str, Any]
    eval: Evaluation = field(default_factory=Evaluation)
    embedding: EmbeddingProbe | None = None
    workers: int = 1
    limitations: list[str] = field(default_factory=list)
    name: str = ""
    budget: float = field(default=1.0, init=False)

    # ------------------------------------------------------------------------- validation
    def validate(self):
        if self.name and not NAME.match(self.name):
            raise ConfigError(f"name: {self.name!r} must be lowercase letters, digits, _ and -")
        if self.workers < 1:
            raise ConfigError(f"workers: must be >= 1, got {self.workers}")
        names = [d.name for d in self.datasets]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise ConfigError(f"datasets: two recordings are named {dup!r}; give one a `name:`")
        if not self.arms:
            raise ConfigError("arms: a study compares at least one arm")
        slugs = [a.slug for a in self.arms]
        if len(set(slugs)) != len(slugs):
            dup = next(a.name for a in self.arms if slugs.count(a.slug) > 1)
            raise ConfigError(f"arms: two arms share the folder name of {dup!r}; rename one")
        for key in RUNNER_FIELDS:
            if _get(self.train, key) is not None:
                raise ConfigError(f"train.{key}: set by the runner (per arm)")
        self.arm_train(Arm("study", {"-": 1.0}))  # the shared section loads without overrides
        recordings = self.recordings
        tasks = self.eval.task_list()
        for i, arm in enumerate(self.arms):
            where = f"arms[{i}] {arm.name!r}"
            try:
                self._check_arm(arm, recordings, tasks)
            except ConfigError as exc:
                raise ConfigError(f"{where}.{exc}") from None
        self._check_seeds()
        if self.embedding is not None:
            for name in self.embedding.datasets:
                if name not in recordings:
                    raise ConfigError(f"embedding.datasets: {name!r} is not recorded by this "
                                      f"study; recordings: {names}")
                trainers = [a.name for a in self.arms if name in a.datasets]
                if self.embedding.split == "train" and trainers:
                    raise ConfigError(f"embedding.split: 'train' probes episodes that arm "
                                      f"{trainers[0]!r} trains on ({name}); probe 'val' or a "
                                      "recording no arm trains on")

    def _check_arm(self, arm, recordings: dict[str, Recording], tasks) -> None:
        unknown = [n for n in arm.datasets if n not in recordings]
        if unknown:
            raise ConfigError(f"datasets: {unknown[0]!r} is not a recording of this study; "
                              f"recordings: {sorted(recordings)}")
        domains = {DOMAIN_GROUP[recordings[n].domain] for n in arm.datasets}
        for group in arm.balance or {}:
            if group not in ("manipulation", "navigation"):
                raise ConfigError(f"balance.{group}: unknown domain group; use manipulation and "
                                  "navigation (navigation includes driving)")
            if group not in domains:
                raise ConfigError(f"balance.{group}: the arm has no {group} recording")
        if arm.balance is not None and domains - set(arm.balance):
            raise ConfigError(f"balance: no share for its {sorted(domains - set(arm.balance))[0]} "
                              "recordings")
        config = self.arm_train(arm)  # the training config must load
        mobile = [t.key for t in tasks if t.suite != "manipulation"]
        if mobile and "navigation" not in domains:
            raise ConfigError(f"datasets: no navigation recording, and the evaluation's {mobile[0]} "
                              "navigates by a map with the distance head, which it never trained")
        if mobile and not config.model_config().goal_conditioned:
            raise ConfigError(f"train.model.goal_conditioned: false, and the evaluation's "
                              f"{mobile[0]} navigates towards goal images")
        embodiments = {recordings[n].embodiment for n in arm.datasets}
        for t in tasks:
            # an arm drives in the action units of its own recording; the mobile manipulator's
            # arm in the WidowX's (zero-shot from tabletop data, as in the paper)
            needs = {"manipulation": t.embodiment, "mobile_manipulation": "widowx"}.get(t.suite)
            if needs and needs not in embodiments and (
                    t.suite != "manipulation" or "dataset" not in self.eval.agent):
                raise ConfigError(f"datasets: no {needs} recording, whose action units the "
                                  f"evaluation's {t.key} needs"
                                  + (" (or set eval.agent.dataset)" if t.suite == "manipulation" else ""))
        evaluated = {(t.embodiment, t.task) for t in tasks if t.suite == "manipulation"}
        for n in arm.datasets:
            r = recordings[n]
            if r.task == "novel_cluttered_grasp" and (r.embodiment, r.task) in evaluated:
                raise ConfigError(f"datasets: {n!r} records the held-out objects that "
                                  f"{r.embodiment}/{r.task} evaluates; no arm may train on them")

    def _check_seeds(self) -> None:
        first = self.eval.seed_start
        last = first + self.eval.episodes
        for r in self.datasets:
            lo, hi = r.seeds()
            if lo < last and first < hi:
                raise ConfigError(
                    f"datasets: {r.name!r} may record seeds {lo}-{hi - 1} ({SEED_MARGIN} x its "
                    f"episodes, failures are skipped), which meet the evaluation's seeds "
                    f"{first}-{last - 1}; evaluation seeds must never be training scenes")

    # --------------------------------------------------------------------------- resolved
    @property
    def recordings(self) -> dict[str, Recording]:
        return {d.name: d for d in self.datasets}

    def arm(self, name: str) -> Arm:
        return next(a for a in self.arms if a.name == name)

    def arm_train(self, arm: Arm, *, mixture: str = "mixture.yaml", out_dir: str = "run",
                  base_dir: str = ".") -> TrainConfig:
        """The arm's training config: the study's ``train`` with the arm's overrides, steps,
        warmup and validation samples scaled by the budget (at least 10 steps and 16 samples),
        and the runner's schedule defaults: validation at the end, a checkpoint every tenth of
        the run (every 50 steps at least), so that a killed arm loses at most that."""
        data = _merge(self.train, arm.train)
        for key in ("steps", "batch_size"):
            if key not in data:
                raise ConfigError(f"train.{key}: required (the training budget every arm shares)")
        steps = data["steps"]
        if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
            raise ConfigError(f"train.steps: must be an integer >= 1, got {steps!r}")
        steps = scaled(steps, self.budget, MIN_STEPS)
        data["steps"] = steps
        optim = data.setdefault("optim", {})
        if isinstance(optim, dict) and isinstance(optim.get("warmup_steps"), int):
            optim["warmup_steps"] = round(optim["warmup_steps"] * self.budget)
        for key, default in (("log_every", max(1, min(50, steps // 10))), ("val_every", steps),
                             ("ckpt_every", max(steps // 10, min(steps, 50)))):
            value = data.get(key)
            data[key] = default if value is None else (
                max(1, round(value * self.budget)) if isinstance(value, int) and value else value)
        samples = data.get("val_samples", TrainConfig.val_samples)
        if isinstance(samples, int) and not isinstance(samples, bool):
            data["val_samples"] = scaled(samples, self.budget, 16)
        data.setdefault("keep_checkpoints", 2)
        section = data.setdefault("data", {})
        if not isinstance(section, dict):
            raise ConfigError(f"train.data: expected a mapping, got {section!r}")
        section["mixture"] = mixture
        data["out_dir"], data["base_dir"] = out_dir, base_dir
        try:
            return from_dict(TrainConfig, data)
        except ConfigError as exc:
            raise ConfigError(f"train.{exc}") from None

    def arm_material(self, arm: Arm) -> dict[str, Any]:
        """Everything that determines the trained arm (the runner hashes it): its recordings'
        specs, its mixture, its whole training config (paths and :data:`EXECUTION_FIELDS`
        aside) with the model config it resolves to, the budget and the code version."""
        from xembody import __version__
        from xembody.sim.navigation.scenes import WORLD_VERSION

        config = self.arm_train(arm)
        train = to_dict(config)
        for key in RUNNER_FIELDS + EXECUTION_FIELDS:
            _pop(train, key)
        recordings = self.recordings
        return {"study_format": STUDY_FORMAT, "code": f"xembody {__version__}, world {WORLD_VERSION}",
                "budget": self.budget,
                "datasets": {n: to_dict(recordings[n]) for n in arm.datasets},
                "mixture": arm.mixture(recordings), "train": train,
                "model": to_dict(config.model_config())}

    def eval_material(self, arm: Arm) -> dict[str, Any]:
        """Everything that determines an arm's evaluation of its checkpoint (workers and
        videos aside: they change no number)."""
        agent = to_dict(self.eval.agent_spec(""))
        for key in AGENT_RUNNER_FIELDS:
            agent.pop(key, None)
        image = self.eval.image_size or self.arm_train(arm).model_config().image_size
        probe = to_dict(self.embedding) if self.embedding else None
        if probe:
            probe["datasets"] = {n: to_dict(self.recordings[n]) for n in self.embedding.datasets}
        return {"tasks": [t.key for t in self.eval.task_list()], "episodes": self.eval.episodes,
                "seed_start": self.eval.seed_start, "image_size": image, "agent": agent,
                "embedding": probe}

    def at_budget(self, budget: float) -> StudyConfig:
        """This study with training steps, recorded and evaluated episodes scaled by
        ``budget`` (minimums: 10 steps, 4 recorded and 2 evaluated episodes, never more than
        the config's own), the budget recorded."""
        if not budget > 0:
            raise ConfigError(f"--budget: must be > 0, got {budget}")
        out = copy.deepcopy(self)
        out.budget = budget
        for r in out.datasets:
            r.episodes = scaled(r.episodes, budget, MIN_EPISODES)
        out.eval.episodes = scaled(out.eval.episodes, budget, MIN_EVAL_EPISODES)
        if out.embedding is not None:
            out.embedding.episodes = scaled(out.embedding.episodes, budget, 2)
        out.validate()
        return out


DOMAIN_GROUP = {"manipulation": "manipulation", "navigation": "navigation", "driving": "navigation"}


def _merge(base: dict, over: dict) -> dict:
    """``over`` deep-merged onto a copy of ``base`` (mappings merge, anything else replaces)."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _get(tree: dict, dotted: str):
    for part in dotted.split("."):
        tree = tree.get(part) if isinstance(tree, dict) else None
    return tree


def _pop(tree: dict, dotted: str) -> None:
    *parents, last = dotted.split(".")
    for part in parents:
        tree = tree.get(part, {})
    tree.pop(last, None)


# ------------------------------------------------------------------------------ loading
def default_studies_dir() -> Path:
    """``configs/studies`` of the working directory when there is one, else the
    repository's (beside the package in a source checkout)."""
    here = Path("configs/studies")
    if here.is_dir():
        return here
    return Path(__file__).resolve().parents[3] / "configs" / "studies"


def study_names(studies_dir: Path) -> list[str]:
    return sorted(p.stem for p in Path(studies_dir).glob("*.yaml"))


def load_study(ref: str | Path, studies_dir: Path | None = None) -> StudyConfig:
    """Study ``ref``: a name under ``studies_dir`` (default :func:`default_studies_dir`) or
    the path of a YAML file. ConfigError naming the known studies for an unknown name, and
    naming the file and the field for a bad config."""
    studies_dir = Path(studies_dir) if studies_dir is not None else default_studies_dir()
    path = Path(ref)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ConfigError(f"{path}: no such study file")
    else:
        path = studies_dir / f"{ref}.yaml"
        if not path.exists():
            raise ConfigError(f"unknown study {str(ref)!r}; the studies in {studies_dir}: "
                              f"{study_names(studies_dir) or 'none'}")
    data = load_file(path)
    if data.get("name", path.stem) != path.stem:
        raise ConfigError(f"{path}: name: {data['name']!r} differs from the file's name "
                          f"{path.stem!r} (the study is called by its file name)")
    data["name"] = path.stem
    try:
        return from_dict(StudyConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
