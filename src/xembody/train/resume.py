"""Resuming a run: what it must share with the run it continues, loading its checkpoint, and
cleaning what a killed checkpoint write left.

:func:`resume_from` loads ``<checkpoints>/last`` into the model, EMA, optimizer and scheduler
and returns the step and sampler position to continue from; a changed model config, or a
changed training config in :data:`RESUME_FIELDS` (unless allowed), raises ConfigError.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any

from xembody.config import ConfigError, to_dict
from xembody.train import checkpoint as ckpt
from xembody.train.config import TrainConfig

log = logging.getLogger(__name__)


def train_state(optimizer, scheduler, step: int, position: int) -> dict[str, Any]:
    """What ``train_state.pt`` holds: the optimizer's and the scheduler's state, the step and
    the sampler position (samples this rank has drawn)."""
    return {"optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
            "step": step, "sampler_position": position}


# What a resumed run must share with the run it continues: the data stream, the optimization
# and its schedule (the model config is checked apart, against the weights).
RESUME_FIELDS = ("seed", "batch_size", "micro_batch_size", "steps", "optim", "data.mixture",
                 "data.sampling", "preset", "precision")


def config_changes(saved: dict[str, Any], current: dict[str, Any],
                   fields: tuple[str, ...] = RESUME_FIELDS) -> list[str]:
    """``"optim.lr: 0.0003 -> 0.001"`` for every leaf under ``fields`` (dotted paths into the
    two training-config dicts) that differs; [] when they agree."""
    def leaves(value, prefix):
        if isinstance(value, dict):
            for k in sorted(value):
                yield from leaves(value[k], f"{prefix}.{k}")
        else:
            yield prefix, value

    def at(tree, path):
        for part in path.split("."):
            tree = tree.get(part) if isinstance(tree, dict) else None
        return tree

    out = []
    for name in fields:
        old, new = dict(leaves(at(saved, name), name)), dict(leaves(at(current, name), name))
        for key in sorted(set(old) | set(new)):
            if old.get(key) != new.get(key):
                out.append(f"{key}: {old.get(key)!r} -> {new.get(key)!r}")
    return out


def clean_stale_temp_dirs(ckpt_root: Path) -> int:
    """Remove the ``.step_*.tmp`` folders that checkpoint writes killed mid-way left behind
    (a new run owns its folder: nothing else writes there); returns how many."""
    stale = [p for p in ckpt_root.glob(".step_*.tmp") if p.is_dir()] if ckpt_root.is_dir() else []
    for path in stale:
        shutil.rmtree(path, ignore_errors=True)
    return len(stale)


def resume_from(root: Path, model, ema, optimizer, scheduler, config: TrainConfig,
            model_config, allow_config_change: bool) -> tuple[int, int, list[dict[str, Any]]]:
    """Load ``root/last`` into the model, EMA, optimizer and scheduler; returns its step, its
    sampler position and the record of config changes across resumes (the checkpoint's own,
    plus this resume's differences from the checkpoint's training config, if any).

    ConfigError for a missing checkpoint, another model config, or a changed training config
    (:data:`RESUME_FIELDS`) unless ``allow_config_change`` (then logged)."""
    path = ckpt.resolve(root / "last") if (root / "last").exists() else None
    if path is None:
        raise ConfigError(f"--resume: no checkpoint to resume from in {root}")
    saved = ckpt.read_config(path)
    if ckpt.read_model_config(path, saved) != model_config:
        raise ConfigError(f"--resume: {path} was trained with another model config "
                          f"(preset {saved.get('preset')!r}); use the run's own config")
    changes = config_changes(saved.get("train") or {}, to_dict(config))
    if changes and not allow_config_change:
        raise ConfigError(f"--resume: the config differs from the one {path} was trained with "
                          f"({'; '.join(changes)}); resume with the run's own config, or pass "
                          "--allow-config-change to continue with the new one (recorded in "
                          "the checkpoints)")
    history = list(saved.get("resumed_with_changes") or [])
    if changes:
        log.warning("resuming %s with a changed config: %s", path, "; ".join(changes))
        history.append({"step": int(saved.get("step", 0)), "changes": changes})
    ckpt.load_into(model, ckpt.load_weights(path / ckpt.MODEL_FILE), path / ckpt.MODEL_FILE)
    ckpt.load_into(ema.module, ckpt.load_weights(path / ckpt.EMA_FILE), path / ckpt.EMA_FILE)
    ema.n_averaged.fill_(int(saved.get("step", 1)))
    state = ckpt.load_train_state(path)
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    return int(state["step"]), int(state["sampler_position"]), history
