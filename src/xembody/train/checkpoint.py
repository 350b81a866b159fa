"""Checkpoints: a directory anyone can deploy and any run can resume from.

```
<run>/checkpoints/step_000100/
    config.json            format version, the training config, the model config
    model.safetensors      weights
    ema.safetensors        EMA weights (what evaluation and deployment use by default)
    normalization.json     every training dataset: id, spec (alignment) and action stats
    train_state.pt         optimizer, scheduler, step, sampler position, RNG states
<run>/checkpoints/last  -> step_000100   (symlink, replaced atomically)
```

Weights are safetensors; ``train_state.pt`` holds only tensors and plain containers and is
read with ``torch.load(weights_only=True)`` (PyTorch's restricted unpickler), so loading a
checkpoint never runs code from it. A checkpoint is written into a temporary folder and renamed
when complete: a killed run leaves the previous checkpoint intact.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from pathlib import Path
from typing import Any

import torch

from xembody.atomic import atomic_dir, replace_symlink
from xembody.config import ConfigError, from_dict
from xembody.data.episode import DataError
from xembody.models.config import ModelConfig

FORMAT_VERSION = 1
CONFIG_FILE = "config.json"
MODEL_FILE = "model.safetensors"
EMA_FILE = "ema.safetensors"
NORMALIZATION_FILE = "normalization.json"
STATE_FILE = "train_state.pt"
CHECKSUM_KEY = "weights_sha256"  # safetensors metadata: digest of every tensor (see below)


class CheckpointError(DataError):
    """A checkpoint is missing, corrupted, from a newer format or for another model."""


def step_dir(root: Path, step: int) -> Path:
    return root / f"step_{step:07d}"


def _contiguous(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    # safetensors refuses shared or non-contiguous storage (tied or channels_last weights)
    return {k: v.detach().to("cpu").contiguous().clone() for k, v in state.items()}


def weights_digest(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 over every tensor's name, dtype, shape and bytes, in name order: stored with
    the weights, it tells flipped bytes in a file from the weights that were saved."""
    digest = hashlib.sha256()
    for name in sorted(state):
        tensor = state[name].detach().to("cpu").contiguous()
        digest.update(f"{name}|{tensor.dtype}|{list(tensor.shape)}|".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()


def save_checkpoint(
    root: Path,
    step: int,
    *,
    config: dict[str, Any],
    model_state: dict[str, torch.Tensor],
    ema_state: dict[str, torch.Tensor],
    normalization: dict[str, Any],
    train_state: dict[str, Any],
    keep: int = 3,
) -> Path:
    """Write checkpoint ``step`` atomically under ``root``, point ``last`` at it, prune old ones."""
    from safetensors.torch import save_file

    final = step_dir(root, step)
    _check_free_space(root, (model_state, ema_state, train_state))
    with atomic_dir(final) as tmp:
        meta = {"format_version": str(FORMAT_VERSION), "step": str(step)}
        for file, state in ((MODEL_FILE, model_state), (EMA_FILE, ema_state)):
            state = _contiguous(state)
            save_file(state, tmp / file, metadata={**meta, CHECKSUM_KEY: weights_digest(state)})
        (tmp / CONFIG_FILE).write_text(json.dumps({"format_version": FORMAT_VERSION, "step": step,
                                                   **config}, indent=1))
        (tmp / NORMALIZATION_FILE).write_text(json.dumps(normalization, indent=1))
        torch.save(train_state, tmp / STATE_FILE)
    replace_symlink(root / "last", final.name)
    steps = sorted(p for p in root.glob("step_*") if p.is_dir())
    for old in steps[: max(0, len(steps) - keep)]:
        if old != final:
            shutil.rmtree(old, ignore_errors=True)
    return final


# beyond the tensors: JSON files, safetensors headers, pickle framing
FREE_SPACE_MARGIN = 16 * 2**20


def _tensor_bytes(value: Any) -> int:
    """Bytes of every tensor in a nest of dicts, lists and tuples."""
    if isinstance(value, torch.Tensor):
        return value.nelement() * value.element_size()
    if isinstance(value, dict):
        return sum(_tensor_bytes(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(_tensor_bytes(v) for v in value)
    return 0


def _check_free_space(root: Path, states: tuple) -> None:
    """CheckpointError naming ``root`` when its disk cannot hold one more checkpoint of
    ``states`` (the old ones are pruned only after the new one is complete). Without it a
    full disk surfaces as torch.save's "unexpected pos" from deep in its zip writer."""
    root.mkdir(parents=True, exist_ok=True)
    needed = _tensor_bytes(states) + FREE_SPACE_MARGIN
    free = shutil.disk_usage(root).free
    if free < needed:
        raise CheckpointError(f"{root}: {free / 2**20:.0f} MiB free on its disk, a checkpoint "
                              f"needs about {needed / 2**20:.0f} MiB; free space there or set "
                              "out_dir to another disk (the last complete checkpoint is kept)")


def resolve(path: str | Path) -> Path:
    """A checkpoint directory from a checkpoint dir, a ``last`` link, or a run/checkpoints dir."""
    path = Path(path)
    for candidate in (path, path / "last", path / "checkpoints" / "last"):
        if (candidate / CONFIG_FILE).exists():
            return candidate.resolve()
    raise CheckpointError(f"{path}: not a checkpoint (no {CONFIG_FILE} in it, in {path}/last "
                          f"or in {path}/checkpoints/last)")


def read_config(ckpt: Path) -> dict[str, Any]:
    """The checkpoint's config.json, refusing formats newer than this xembody reads."""
    file = ckpt / CONFIG_FILE
    try:
        config = json.loads(file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{file}: unreadable checkpoint config: {exc}") from None
    version = config.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise CheckpointError(f"{file}: checkpoint format {version!r}; this xembody reads format "
                              f"<= {FORMAT_VERSION} (upgrade xembody to load it)")
    return config


def read_model_config(ckpt: Path, config: dict[str, Any]) -> ModelConfig:
    """The model config of checkpoint ``ckpt`` from its config.json dict ``config`` (a field
    added to ModelConfig since the checkpoint was written reads as its default);
    CheckpointError when it is missing or invalid."""
    try:
        return from_dict(ModelConfig, config["model"])
    except (KeyError, TypeError, ConfigError) as exc:
        raise CheckpointError(f"{ckpt / CONFIG_FILE}: bad model config: {exc}") from None


def read_normalization(ckpt: Path) -> dict[str, Any]:
    """The checkpoint's normalization.json; CheckpointError for an unreadable file, a listed
    dataset without an entry, or a non-finite statistic (a NaN scale would turn every action
    into NaN commands)."""
    file = ckpt / NORMALIZATION_FILE
    try:
        norm = json.loads(file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{file}: unreadable normalization file: {exc}") from None
    if not isinstance(norm, dict) or not isinstance(norm.get("datasets", []), list):
        raise CheckpointError(f"{file}: expected an object with a 'datasets' list")
    for name in norm.get("datasets", []):
        entry = norm.get(name)
        if not isinstance(entry, dict) or not isinstance(entry.get("stats"), dict):
            raise CheckpointError(f"{file}: dataset {name!r} is listed in 'datasets' but has no "
                                  "entry with 'stats'")
        for key, value in entry["stats"].items():
            bad = _first_non_finite(value)
            if bad is not None:
                raise CheckpointError(f"{file}: {name}.stats.{key}{bad}: not a finite number; "
                                      "refusing statistics that would make actions non-finite")
    return norm


def _first_non_finite(value, where: str = "") -> str | None:
    """Where in a JSON value a NaN or infinite number sits (``[3]``...), or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else where
    if isinstance(value, list):
        for i, item in enumerate(value):
            found = _first_non_finite(item, f"{where}[{i}]")
            if found is not None:
                return found
    return None


def load_weights(file: Path) -> dict[str, torch.Tensor]:
    """A safetensors state dict. CheckpointError for a missing, truncated or corrupted file,
    for weights whose digest differs from the one saved with them (flipped bytes), and for a
    non-finite value in any tensor (NaN weights serve NaN actions)."""
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    if not file.exists():
        raise CheckpointError(f"{file}: missing weights file")
    try:
        state = load_file(file)
        with safe_open(file, framework="pt") as handle:
            saved = (handle.metadata() or {}).get(CHECKSUM_KEY)
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{file}: corrupted or truncated safetensors file ({exc})") from None
    for name in sorted(state):
        tensor = state[name]
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            count = int((~torch.isfinite(tensor)).sum())
            raise CheckpointError(f"{file}: tensor {name!r} holds {count} non-finite values "
                                  "(NaN or inf); refusing to serve a model that outputs NaN")
    # checkpoints written before the digest existed have none: loaded as before
    if saved is not None and saved != weights_digest(state):
        raise CheckpointError(f"{file}: the weights differ from the ones saved ({CHECKSUM_KEY} "
                              "mismatch: the file was changed or damaged after it was written)")
    return state


def load_into(module: torch.nn.Module, state: dict[str, torch.Tensor], file: Path) -> None:
    """Strict load with a message that says which keys and shapes disagree."""
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (e.g. {unexpected[0]})")
        if wrong:
            k = wrong[0]
            parts.append(f"{len(wrong)} with other shapes (e.g. {k}: file {list(state[k].shape)} vs "
                         f"model {list(own[k].shape)})")
        raise CheckpointError(f"{file}: weights do not fit this model: " + "; ".join(parts)
                              + " (a checkpoint of another preset or model config?)")
    module.load_state_dict(state, strict=True)


def load_train_state(ckpt: Path) -> dict[str, Any]:
    file = ckpt / STATE_FILE
    try:
        return torch.load(file, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise CheckpointError(f"{file}: missing training state (cannot resume)") from None
    except Exception as exc:  # torch raises many types for bad pickles
        raise CheckpointError(f"{file}: unreadable training state ({exc})") from None
