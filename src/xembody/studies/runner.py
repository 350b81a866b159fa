"""``run_study``: record once, train each arm, evaluate each checkpoint, report; resumable.

The run folder's layout and bookkeeping are in :mod:`xembody.studies.run_folder`, the
recordings cache in :mod:`xembody.studies.recordings`; this module decides what each arm
needs and runs it.

Per arm, in the study's order: skipped when ``done.json`` holds its fingerprint (and the
evaluation's); evaluated again when only the evaluation changed; trained on (``--resume``
machinery of :func:`~xembody.train.loop.train`) from the last checkpoint when a run with its
fingerprint stopped part way; refused, before anything runs, when it was trained under another
config, unless ``retrain_changed`` (the old arm goes to ``retired/``). An arm to train that
another study beside this one (the same parent folder, e.g. ``runs/studies``) has trained to
the same fingerprint is not trained again: that run is linked in and evaluated here.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch
import yaml

from xembody import __version__
from xembody.atomic import atomic_dir, atomic_path, write_json_atomic
from xembody.config import ConfigError, to_dict
from xembody.data.mixture import Mixture, MixtureConfig
from xembody.eval.embedding import embedding_analysis, probe_sampling
from xembody.eval.run import evaluate
from xembody.studies.config import STUDY_FORMAT, StudyConfig
from xembody.studies.parts import Arm
from xembody.studies.recordings import record
from xembody.studies.report import write_report
from xembody.studies.run_folder import (
    ARM_FILE,
    DONE_FILE,
    StudyLog,
    clock,
    default_data_dir,
    fingerprint,
    finite,
    locked,
    now,
    open_run_folder,
    read_json,
    retire,
)
from xembody.train import checkpoint as ckpt
from xembody.train.config import TrainConfig
from xembody.train.resume import config_changes


class Terminated(KeyboardInterrupt):
    """SIGTERM (a background study stopped by ``kill``), raised where the runner is."""


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM raises :class:`Terminated` in the main thread, so that a killed study logs
    where it stopped and releases its folder, as Ctrl-C does."""

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    pid = os.getpid()

    def handler(signum, frame):
        if os.getpid() != pid:  # a forked child: die as it would have
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        raise Terminated(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# ---------------------------------------------------------------------------- arm states
@dataclass
class ArmState:
    """Where one arm stands: ``done``, ``evaluate`` (trained, its evaluation changed or not
    run yet), ``train`` (new, or a run with its fingerprint to continue) or ``changed``
    (trained under another config: refused unless --retrain-changed)."""

    index: int
    arm: Arm
    folder: Path
    material: dict
    fingerprint: str
    eval_material: dict
    eval_fingerprint: str
    status: str = "train"
    changes: list[str] = field(default_factory=list)
    done: dict | None = None
    trained_in: Path | None = None  # to train, but trained beside: that arm's folder


def _changes(old: dict, new: dict) -> list[str]:
    return config_changes(old, new, tuple(sorted(set(old) | set(new))))


def _last_step(run: Path) -> int | None:
    """The step of ``run/checkpoints/last``, None when the run has no checkpoint."""
    last = run / "checkpoints" / "last"
    if not last.exists():
        return None
    return int(ckpt.read_config(ckpt.resolve(last)).get("step", 0))


def trained_elsewhere(out: Path, fingerprint: str, steps: int) -> Path | None:
    """The arm folder of another study beside ``out`` (a sibling run folder) whose arm was
    trained to ``steps`` under ``fingerprint`` (the same recordings' specs, mixture, training
    and model config, budget and code version: the same weights), None when there is none."""
    for arm_file in sorted(out.parent.glob(f"*/arms/*/{ARM_FILE}")):
        folder = arm_file.parent
        if folder.parent.parent.resolve() == out.resolve():
            continue
        try:
            saved = read_json(arm_file)
            if saved and saved.get("fingerprint") == fingerprint and \
                    _last_step(folder / "run") == steps:
                return folder
        except (ConfigError, ckpt.CheckpointError):
            continue  # an unreadable arm elsewhere is that study's to report
    return None


def _link_tree(source: Path, target: Path) -> None:
    """``target``: a copy of the folder ``source`` whose files are hard links where the disk
    allows (a run's files are only ever written whole and deleted, never changed), written
    atomically."""
    def link_or_copy(src: str, dst: str) -> None:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    with atomic_dir(target) as tmp:
        shutil.copytree(source, tmp, symlinks=True, copy_function=link_or_copy,
                        dirs_exist_ok=True)


def plan(study: StudyConfig, out: Path) -> list[ArmState]:
    """Every arm's state (see :class:`ArmState`)."""
    states = []
    for i, arm in enumerate(study.arms):
        material, eval_material = study.arm_material(arm), study.eval_material(arm)
        s = ArmState(i, arm, out / "arms" / arm.slug, material, fingerprint(material),
                     eval_material, fingerprint(eval_material))
        done, saved = read_json(s.folder / DONE_FILE), read_json(s.folder / ARM_FILE)
        same = saved is not None and saved.get("fingerprint") == s.fingerprint
        if done is not None and done.get("fingerprint") == s.fingerprint and same:
            s.done = done
            s.status = "done" if done.get("eval_fingerprint") == s.eval_fingerprint else "evaluate"
        elif saved is not None and not same and (
                done is not None or _last_step(s.folder / "run") is not None):
            s.status = "changed"
            s.changes = _changes(saved.get("material", {}), material) or [
                "the code's fingerprint of it (the same settings)"]
        elif same and _last_step(s.folder / "run") == material["train"]["steps"]:
            s.status = "evaluate"
        if s.status == "train" and not (s.folder / "run").exists():
            s.trained_in = trained_elsewhere(out, s.fingerprint, material["train"]["steps"])
        states.append(s)
    return states


def finished_arms(study: StudyConfig, out: Path) -> tuple[list[str], list[str]]:
    """The arms finished in ``out`` under this config, and those finished under another
    (from the done.json files; nothing is opened beyond them)."""
    done, changed = [], []
    for arm in study.arms:
        record = read_json(out / "arms" / arm.slug / DONE_FILE)
        if record is not None:
            same = record.get("fingerprint") == fingerprint(study.arm_material(arm))
            (done if same else changed).append(arm.name)
    return done, changed


def _refusal(study: StudyConfig, out: Path, changed: list[ArmState]) -> str:
    lines = [f"study {study.name}: {len(changed)} arm(s) in {out} were trained under another "
             "config, and a finished arm is not trained again silently:"]
    for s in changed:
        state = "finished" if (s.folder / DONE_FILE).exists() else "part-trained"
        shown = s.changes[:8] + ([f"... {len(s.changes) - 8} more"] if len(s.changes) > 8 else [])
        lines.append(f"  arm {s.arm.name!r} ({state}): " + "; ".join(shown))
    lines.append("Put the config back, pass --retrain-changed to train them again (the old "
                 f"arms are kept in {out / 'retired'}), or pass another --out")
    return "\n".join(lines)


# --------------------------------------------------------------------------------- run
def run_study(study: StudyConfig, out: Path, *, data_dir: Path | None = None,
              retrain_changed: bool = False, workers: int | None = None,
              threads: int | None = None, progress: bool = False, echo: bool = True) -> dict:
    """Run (or continue) ``study`` in ``out``; returns the results (also ``results.json``).

    ``workers`` overrides the study's recording and evaluation processes, ``threads`` the
    training's torch threads (neither is in a fingerprint); ``progress`` shows
    the recorders', the training's and the evaluation's progress bars; ``echo`` prints the
    progress lines (they always go to ``study.log``). ConfigError, before anything runs, for
    a run folder of another format or study, or for arms trained under another config
    (unless ``retrain_changed``)."""
    out = Path(out)
    data_dir = Path(data_dir) if data_dir is not None else default_data_dir(out)
    workers = workers or study.workers
    open_run_folder(study, out)
    with locked(out), _terminate_as_interrupt():
        log = StudyLog(out / "study.log", echo)
        states = plan(study, out)
        changed = [s for s in states if s.status == "changed"]
        if changed and not retrain_changed:
            raise ConfigError(_refusal(study, out, changed))
        with atomic_path(out / "study.yaml") as tmp:
            tmp.write_text(yaml.safe_dump({"budget": study.budget, **to_dict(study)},
                                          sort_keys=False))
        todo = [s for s in states if s.status != "done"]
        log(f"study {study.name} (budget {study.budget:g}, xembody {__version__}): "
            f"{len(states)} arms, {len(states) - len(todo)} done, {len(todo)} to run; "
            f"output {out}")
        for s in changed:
            where = retire(s.folder, out, s.arm.slug)
            log(f"arm {s.arm.name!r}: trained under another config ({'; '.join(s.changes[:4])}"
                f"); moved to {where}, training it again")
            s.status, s.done = "train", None
        t_study = time.perf_counter()
        try:
            paths = _record_needed(study, todo, data_dir, workers, log, progress)
        except BaseException as exc:
            log(f"recording stopped ({type(exc).__name__}: {exc}); rerun the study to continue")
            raise
        for s in states:
            if s.status == "done":
                log(f"arm {s.index + 1}/{len(states)} {s.arm.name!r}: done "
                    f"({s.done['finished']}), skipped")
                continue
            try:
                s.done = _run_arm(study, s, len(states), out, paths, workers, threads, log,
                                  progress)
            except BaseException as exc:
                log(f"arm {s.index + 1}/{len(states)} {s.arm.name!r}: stopped "
                    f"({type(exc).__name__}: {exc}); rerun the study to continue it")
                raise
            s.status = "done"
            write_results(study, out, states)
        results = write_results(study, out, states)
        log(f"study {study.name}: {len(states)} arms done, this run took "
            f"{clock(time.perf_counter() - t_study)}; {out / 'results.md'}")
        return results


def _record_needed(study: StudyConfig, todo: list[ArmState], data_dir: Path, workers: int,
                   log: StudyLog, progress: bool) -> dict[str, Path]:
    """Record (or find in the cache) what the arms still to run need: the recordings of those
    to train, the probe's for any to evaluate."""
    names = [n for s in todo if s.status == "train" and s.trained_in is None
             for n in s.arm.datasets]
    if study.embedding is not None and todo:
        names += study.embedding.datasets
    recordings = study.recordings
    return {n: record(recordings[n], data_dir, workers, log, progress)
            for n in dict.fromkeys(names)}


def _run_arm(study: StudyConfig, s: ArmState, total: int, out: Path, paths: dict[str, Path],
             workers: int, threads: int | None, log: StudyLog, progress: bool) -> dict:
    t_arm = time.perf_counter()
    head = f"arm {s.index + 1}/{total} {s.arm.name!r}"

    def stage(text: str) -> None:
        log(f"{head}: {text} [elapsed {clock(time.perf_counter() - t_arm)}]")

    folder, run = s.folder, s.folder / "run"
    folder.mkdir(parents=True, exist_ok=True)
    saved = read_json(folder / ARM_FILE) or {}
    if saved.get("fingerprint") != s.fingerprint:
        saved = {"arm": s.arm.name, "fingerprint": s.fingerprint, "material": s.material,
                 "created": now(), "sessions": []}
        write_json_atomic(folder / ARM_FILE, saved)
    steps = s.material["train"]["steps"]
    if s.status == "train" and s.trained_in is not None:
        _reuse_run(s, saved, steps, stage)
    elif s.status == "train":
        config_path = _write_configs(study, s.arm, folder, paths, threads)
        config = TrainConfig.from_file(config_path)
        reached = _last_step(run)
        if reached is None or reached < steps:
            from xembody.train.loop import train

            stage(f"training {steps} steps" + (f" from step {reached} (resumed)" if reached
                                               else "") + f", {config.preset}, batch "
                  f"{config.batch_size}")
            t0 = time.perf_counter()
            trained = train(config, resume=reached is not None, progress=progress)
            seconds = time.perf_counter() - t0
            saved["sessions"].append({"from_step": reached or 0, "to_step": trained["step"],
                                      "seconds": round(seconds, 1), "finished": now(),
                                      "metrics": finite(trained["metrics"])})
            write_json_atomic(folder / ARM_FILE, saved)
            stage(f"trained to step {trained['step']} in {clock(seconds)}")
    checkpoint = ckpt.resolve(run / "checkpoints" / "last")
    if s.done is not None:  # trained; its evaluation changed
        kept = _retire_evaluation(folder, out, s.arm.slug)
        stage(f"the evaluation changed; the old one moved to {kept}")
    t0 = time.perf_counter()
    tasks = study.eval.task_list()
    episodes = study.eval.episodes
    stage(f"evaluating {checkpoint.name} on {len(tasks)} task(s) x {episodes} episodes, "
          f"seeds {study.eval.seed_start}-{study.eval.seed_start + episodes - 1}")
    before = torch.get_num_threads()  # one worker evaluates in this process, on one thread
    try:
        result = evaluate(tasks, study.eval.agent_spec(str(checkpoint)), episodes,
                          workers=workers, seed_start=study.eval.seed_start,
                          image_size=s.eval_material["image_size"], videos=study.eval.videos,
                          out=folder / "eval", maps_dir=out / "maps", progress=progress)
        embedding = None
        if study.embedding is not None:
            stage(f"embedding analysis on {', '.join(study.embedding.datasets)}")
            embedding = _embedding(study, checkpoint, out, paths)
    finally:
        torch.set_num_threads(before)  # the next arm trains as the first did
    eval_seconds = time.perf_counter() - t0
    sessions = saved.get("sessions", [])
    done = {"arm": s.arm.name, "fingerprint": s.fingerprint,
            "eval_fingerprint": s.eval_fingerprint, "finished": now(),
            "checkpoint": str(checkpoint.relative_to(out.resolve()))
            if checkpoint.is_relative_to(out.resolve()) else str(checkpoint),
            "steps": steps, "train_minutes": round(sum(x["seconds"] for x in sessions) / 60, 2),
            "trained_in": next((x["reused_from"] for x in sessions if "reused_from" in x), None),
            "eval_minutes": round(eval_seconds / 60, 2),
            "train_metrics": sessions[-1]["metrics"] if sessions else {},
            "tasks": finite(_relative_files(result["tasks"], out)),
            "embedding": finite(embedding)}
    write_json_atomic(folder / DONE_FILE, done)
    rates = ", ".join(f"{k} {100 * t['success_rate']:.0f}%" for k, t in done["tasks"].items())
    stage(f"done: {rates}")
    return done


def _reuse_run(s: ArmState, saved: dict, steps: int, stage) -> None:
    """Link the run (and its configs) of the arm trained beside under ``s``'s fingerprint into
    ``s.folder``; its training session goes into ``saved`` (arm.json) as ``reused_from``."""
    source = s.trained_in
    assert source is not None
    _link_tree(source / "run", s.folder / "run")
    if (source / "configs").is_dir():
        _link_tree(source / "configs", s.folder / "configs")
    sessions = (read_json(source / ARM_FILE) or {}).get("sessions", [])
    where = f"{source.parent.parent.name}/{source.name}"
    saved["sessions"].append({
        "from_step": 0, "to_step": steps, "reused_from": where,
        "seconds": round(sum(x["seconds"] for x in sessions), 1), "finished": now(),
        "metrics": sessions[-1]["metrics"] if sessions else {}})
    write_json_atomic(s.folder / ARM_FILE, saved)
    stage(f"trained to step {steps} under the same fingerprint in study {where}: its run "
          "linked in, not trained again")


def _write_configs(study: StudyConfig, arm: Arm, folder: Path, paths: dict[str, Path],
                   threads: int | None = None) -> Path:
    """``configs/mixture.yaml`` and ``configs/train.yaml`` of the arm (``xembody train
    --config`` reads them as they are); ``threads`` overrides the training's."""
    configs = folder / "configs"
    configs.mkdir(parents=True, exist_ok=True)
    mixture = arm.mixture(study.recordings, {n: str(paths[n].resolve()) for n in arm.datasets})
    with atomic_path(configs / "mixture.yaml") as tmp:
        tmp.write_text(yaml.safe_dump(mixture, sort_keys=False))
    train = to_dict(study.arm_train(arm, out_dir=str((folder / "run").resolve())))
    train.pop("base_dir")
    if threads is not None:
        train["threads"] = threads
    path = configs / "train.yaml"
    with atomic_path(path) as tmp:
        tmp.write_text(yaml.safe_dump(train, sort_keys=False))
    return path


def _retire_evaluation(folder: Path, out: Path, slug: str) -> Path:
    """Move an arm's evaluation (eval/, done.json) aside before it is evaluated again."""
    staging = folder / f".eval-retired-{os.getpid()}"
    staging.mkdir()
    for name in ("eval", DONE_FILE):
        if (folder / name).exists():
            os.rename(folder / name, staging / name)
    return retire(staging, out, f"{slug}-eval")


def _relative_files(tasks: dict, out: Path) -> dict:
    """Videos and traces named relative to the study folder."""
    root = out.resolve()

    def rel(p: str) -> str:
        path = Path(p).resolve()
        return str(path.relative_to(root)) if path.is_relative_to(root) else p

    return {k: {**t, "videos": [rel(v) for v in t.get("videos", [])]} for k, t in tasks.items()}


def _embedding(study: StudyConfig, checkpoint: Path, out: Path, paths: dict[str, Path]) -> list:
    from xembody.deploy.policy import Policy

    probe = study.embedding
    recordings = study.recordings
    mixture_file = out / "probe_mixture.yaml"
    entries = [{"spec": recordings[n].spec, "name": n, "path": str(paths[n].resolve()),
                "weight": 1.0} for n in probe.datasets]
    with atomic_path(mixture_file) as tmp:
        tmp.write_text(yaml.safe_dump({"datasets": entries}, sort_keys=False))
    policy = Policy.from_pretrained(str(checkpoint))
    mixture = Mixture(MixtureConfig.from_file(mixture_file), probe_sampling(policy))
    return embedding_analysis(policy, mixture, split=probe.split, episodes=probe.episodes,
                              per_episode=probe.per_episode, seed=probe.seed,
                              datasets=probe.datasets)


def write_results(study: StudyConfig, out: Path, states: list[ArmState]) -> dict:
    """``results.json``, ``results.md`` and the plots from the finished arms (the others
    listed as pending)."""
    arms = []
    for s in states:
        if s.status != "done" or s.done is None:
            continue
        d = s.done
        arms.append({"arm": s.arm.name, "note": s.arm.note, "datasets": dict(s.arm.datasets),
                     "balance": s.arm.balance, "preset": s.material["train"]["preset"],
                     "batch_size": s.material["train"]["batch_size"],
                     **{k: d[k] for k in ("steps", "train_minutes", "eval_minutes", "finished",
                                          "checkpoint", "fingerprint", "train_metrics", "tasks",
                                          "embedding")},
                     "trained_in": d.get("trained_in")})
    first = study.eval.seed_start
    results = {"study_format": STUDY_FORMAT, "study": study.name, "title": study.title,
               "reproduces": study.reproduces, "budget": study.budget, "xembody": __version__,
               "written": now(),
               "eval": {"tasks": [t.key for t in study.eval.task_list()],
                        "episodes": study.eval.episodes,
                        "seeds": [first, first + study.eval.episodes - 1],
                        "interval": "95% Wilson"},
               "arms": arms,
               "pending": [s.arm.name for s in states if s.status != "done"],
               "limitations": study.limitations}
    write_json_atomic(out / "results.json", results)
    write_report(results, out)
    return results


def main_detached(argv: list[str], out: Path) -> int:
    """Start ``xembody`` with ``argv`` in a new session, its output appended to
    ``<out>/study.out``; returns its process id."""

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "study.out", "ab") as sink:
        proc = subprocess.Popen([sys.executable, "-m", "xembody.cli.main", *argv],
                                stdout=sink, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
    return proc.pid
