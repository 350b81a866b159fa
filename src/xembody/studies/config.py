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
(hashed into its fingerprint by the runner). The parts it holds (Recording, Arm, Evaluation,
EmbeddingProbe) and their own checks are in :mod:`xembody.studies.parts`; :func:`load_study`
and :func:`study_names` find and load the study files.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from xembody import __version__
from xembody.config import ConfigError, from_dict, load_file, to_dict
from xembody.data.mixture import DOMAIN_GROUP
from xembody.studies.parts import (
    AGENT_RUNNER_FIELDS,
    NAME,
    RUNNER_FIELDS,
    SEED_MARGIN,
    Arm,
    EmbeddingProbe,
    Evaluation,
    Recording,
)
from xembody.studies.trees import get_dotted, merged, pop_dotted
from xembody.train.config import TrainConfig

STUDY_FORMAT = 1
"""Version of the run folder's layout and of the fingerprints; a folder of another is refused."""

# Training fields that say how a run is executed, not what it learns: left out of the
# fingerprint, so that changing them (more threads, fewer checkpoints) retrains nothing
EXECUTION_FIELDS = ("threads", "log_every", "ckpt_every", "keep_checkpoints", "wandb_project",
                    "keep_freed_memory", "data.num_workers", "data.prefetch_factor",
                    "data.frame_cache", "data.frame_cache_max_gb")

MIN_STEPS, MIN_EPISODES, MIN_EVAL_EPISODES = 10, 4, 2


def scaled(value: int, budget: float, floor: int) -> int:
    """``value x budget`` rounded, never below ``floor`` (nor above ``value`` for the floor)."""
    return max(min(value, floor), round(value * budget))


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
            if get_dotted(self.train, key) is not None:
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
        data = merged(self.train, arm.train)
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
        from xembody.sim.navigation.scenes import WORLD_VERSION

        config = self.arm_train(arm)
        train = to_dict(config)
        for key in RUNNER_FIELDS + EXECUTION_FIELDS:
            pop_dotted(train, key)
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
