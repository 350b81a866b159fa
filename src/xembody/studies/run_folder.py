"""A study's run folder (``runs/studies/NAME/``) and its bookkeeping.

The run folder::

    study.json          study format, name, budget, xembody version (a folder of another
                        format or study is refused)
    study.yaml          the study as run (at its budget)
    study.log           what ran, when, how long
    results.json, results.md, <suite>.png, navigation_by_robot.png
    maps/               the navigation suite's maps, recorded once for every arm
    arms/<arm>/arm.json the arm's fingerprint and everything it hashes; its training sessions
    arms/<arm>/configs/ mixture.yaml and train.yaml (``xembody train --config`` reruns it)
    arms/<arm>/run/     the training run (checkpoints, TensorBoard)
    arms/<arm>/eval/    its evaluation (videos, navigation traces)
    arms/<arm>/done.json  written atomically once the arm is evaluated: a finished arm
    retired/            arms (or evaluations) moved aside by --retrain-changed or a changed
                        evaluation, never deleted

:func:`open_run_folder` creates it or checks that it is this study's; :func:`locked` keeps a
second runner out; :func:`fingerprint` hashes what determines an arm (or its evaluation, or a
recording); :class:`StudyLog` writes ``study.log``; :func:`retire` moves an arm aside. The
runner (:mod:`xembody.studies.runner`) decides what to run from these files.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
from datetime import datetime
from pathlib import Path
from typing import Any

from xembody import __version__
from xembody.atomic import write_json_atomic
from xembody.config import ConfigError
from xembody.studies.config import STUDY_FORMAT, StudyConfig

STUDY_FILE = "study.json"
DONE_FILE = "done.json"
ARM_FILE = "arm.json"


def default_out(study: StudyConfig, root: Path = Path("runs/studies")) -> Path:
    """``runs/studies/NAME`` at budget 1, ``runs/studies/NAME-budget<F>`` at any other, so a
    smoke run never mixes with the study's results."""
    return root / (study.name if study.budget == 1 else f"{study.name}-budget{study.budget:g}")


def default_data_dir(out: Path) -> Path:
    """The recordings cache beside the study folders (``_data`` is no study's name)."""
    return out.parent / "_data"


def fingerprint(material: Any) -> str:
    return hashlib.sha256(json.dumps(material, sort_keys=True, default=str).encode()).hexdigest()[:16]


def read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: unreadable ({exc}); move it away to run that arm again") from None


def clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def now() -> str:
    return datetime.now().astimezone().isoformat(timespec="seconds")


def finite(value):
    """JSON-safe: NaN and infinities as null, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


class StudyLog:
    """``study.log`` (every line time-stamped) and the progress lines on stdout."""

    def __init__(self, path: Path, echo: bool = True):
        self.path, self.echo = path, echo

    def __call__(self, message: str) -> None:
        with open(self.path, "a") as f:
            f.write(f"{now()} {message}\n")
        if self.echo:
            print(message, flush=True)


# ------------------------------------------------------------------------ the run folder
def open_run_folder(study: StudyConfig, out: Path) -> None:
    """Create ``out`` for ``study`` or check that it is this study's, of this format.
    ConfigError for a folder of another study format, of another study, or not a study's."""
    meta = read_json(out / STUDY_FILE) if out.is_dir() else None
    if meta is None:
        if out.is_dir() and any(out.iterdir()):
            raise ConfigError(f"{out}: not a study run folder (no {STUDY_FILE}); pass another "
                              "--out or move it away")
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / STUDY_FILE, {"study_format": STUDY_FORMAT, "study": study.name,
                                             "budget": study.budget, "xembody": __version__,
                                             "created": now()})
        return
    if meta.get("study_format") != STUDY_FORMAT:
        raise ConfigError(f"{out}: a run folder of study format {meta.get('study_format')!r} "
                          f"(xembody {meta.get('xembody', '?')}); this xembody writes format "
                          f"{STUDY_FORMAT} and does not continue it. Move it away or pass "
                          "another --out; nothing in it was changed")
    if meta.get("study") != study.name:
        raise ConfigError(f"{out}: the run folder of study {meta.get('study')!r}, not "
                          f"{study.name!r}; pass another --out")


@contextlib.contextmanager
def locked(out: Path):
    """One runner per run folder (an advisory lock, released when the process ends)."""
    with open(out / ".lock", "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            raise ConfigError(f"{out}: a study runner is at work in this folder already "
                              f"(pid {f.read().strip() or '?'}); wait for it or stop it") from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        yield


def retire(path: Path, out: Path, label: str) -> Path:
    """Move ``path`` to ``out/retired/<label>-<time>`` (never over an earlier one)."""
    base = out / "retired" / f"{label}-{datetime.now():%Y%m%d-%H%M%S}"
    target, n = base, 1
    while target.exists():
        target, n = base.with_name(f"{base.name}-{n}"), n + 1
    target.parent.mkdir(parents=True, exist_ok=True)
    os.rename(path, target)
    return target
