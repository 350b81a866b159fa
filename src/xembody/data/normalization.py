"""Per-dataset, per-dimension, sign-preserving action scaling.

``normalized = clip(raw / scale, -1, 1)`` with ``scale`` a robust magnitude (the 99th percentile
of ``|a|``) of that dimension in that dataset, so 0 means "no motion" in every dataset (the
authors' min-max scaling moved "no motion" to the middle of each range; docs/design-notes.md). A dimension
that is constant in a dataset (e.g. rotations a robot never commands) stays 0. The gripper
(dim 6) is already on the unified [-1, 1] scale and passes through unchanged: scaling it would
turn a gripper that stays open into 0, which means "half closed".

Stats are computed once per (spec alignment, data, chunk size), cached as JSON beside the data
(or under ``$XEMBODY_CACHE_DIR``), and travel inside every checkpoint.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from xembody.data.alignment import ACTION_DIM, GRIPPER
from xembody.data.episode import DataError

log = logging.getLogger(__name__)

ROBUST_QUANTILE = 0.99
STATS_VERSION = 1


@dataclass
class ActionStats:
    """Statistics of one dataset's unified raw actions, and the scale derived from them.

    All lists have 7 entries (one per unified dimension). ``scale[d] == 0`` marks a constant
    dimension (normalized output 0); the gripper's scale is fixed to 1.
    """

    dataset: str
    num_episodes: int
    num_actions: int
    scale: list[float]
    constant: list[bool]
    mean: list[float]
    std: list[float]
    min: list[float]
    max: list[float]
    q01: list[float]
    q99: list[float]
    key: str = ""
    version: int = STATS_VERSION

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict, where: str = "<stats>") -> ActionStats:
        try:
            stats = cls(**data)
        except TypeError as exc:
            raise DataError(f"{where}: not an action-stats record: {exc}") from None
        if stats.version != STATS_VERSION:
            raise DataError(f"{where}: stats version {stats.version}, this xembody reads {STATS_VERSION}")
        if len(stats.scale) != ACTION_DIM:
            raise DataError(f"{where}: scale has {len(stats.scale)} entries, expected {ACTION_DIM}")
        return stats

    def normalize(self, actions: np.ndarray) -> np.ndarray:
        """Raw unified actions [..., 7] -> normalized [..., 7] in [-1, 1] (float32)."""
        scale = np.asarray(self.scale, dtype=np.float64)
        actions = np.asarray(actions)
        out = np.divide(actions, scale, out=np.zeros(actions.shape, dtype=np.float64),
                        where=scale > 0)
        out[..., GRIPPER] = actions[..., GRIPPER]
        return np.clip(out, -1.0, 1.0, out=out).astype(np.float32)

    def denormalize(self, actions: np.ndarray) -> np.ndarray:
        """Normalized [..., 7] -> raw unified units of this dataset (constant dims come back 0)."""
        scale = np.asarray(self.scale, dtype=np.float64)
        out = np.asarray(actions, dtype=np.float64) * scale
        out[..., GRIPPER] = np.asarray(actions)[..., GRIPPER]
        return out.astype(np.float32)


def compute_stats(dataset: str, actions: Iterable[np.ndarray], key: str = "") -> ActionStats:
    """Stats of the stacked unified raw actions (each item [N_i, 7])."""
    arrays = [np.asarray(a, dtype=np.float64).reshape(-1, ACTION_DIM) for a in actions]
    num_episodes = len(arrays)
    data = np.concatenate(arrays) if arrays else np.zeros((0, ACTION_DIM))
    if len(data) == 0:
        raise DataError(f"dataset '{dataset}': no actions to compute statistics from")
    span = data.max(0) - data.min(0)
    constant = span <= 1e-9 * np.maximum(1.0, np.abs(data).max(0))
    scale = np.quantile(np.abs(data), ROBUST_QUANTILE, axis=0)
    # a dimension that is almost always 0 but not constant: fall back to the largest magnitude
    # so its rare motions are not all clipped to +-1
    scale = np.where((scale <= 0) & ~constant, np.abs(data).max(0), scale)
    scale = np.where(constant, 0.0, scale)
    scale[GRIPPER] = 1.0
    constant[GRIPPER] = False
    for d in np.flatnonzero(constant):
        if abs(data[0, d]) > 1e-9:
            log.warning("dataset '%s': action dim %d is constant %.4g; it is normalized to 0",
                        dataset, d, data[0, d])
    return ActionStats(
        dataset=dataset,
        num_episodes=num_episodes,
        num_actions=len(data),
        scale=scale.tolist(),
        constant=constant.tolist(),
        mean=data.mean(0).tolist(),
        std=data.std(0).tolist(),
        min=data.min(0).tolist(),
        max=data.max(0).tolist(),
        q01=np.quantile(data, 0.01, axis=0).tolist(),
        q99=np.quantile(data, 0.99, axis=0).tolist(),
        key=key,
    )


def cache_dir_for(data_path: Path) -> Path:
    """Where caches for the dataset at ``data_path`` live.

    ``$XEMBODY_CACHE_DIR/<folder name>`` when that variable is set, else ``<data_path>/.xembody``
    when writable, else ``~/.cache/xembody/<folder name>``.
    """
    override = os.environ.get("XEMBODY_CACHE_DIR")
    tag = "_".join(data_path.resolve().parts[-2:]).replace(os.sep, "_")
    if override:
        return Path(override) / tag
    beside = data_path / ".xembody" if data_path.is_dir() else data_path.parent / ".xembody"
    if os.access(beside.parent, os.W_OK):
        return beside
    return Path.home() / ".cache" / "xembody" / tag


def read_json_cache(path: Path) -> dict | None:
    """A cached JSON file, or None when absent or unreadable (a bad cache is recomputed)."""
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError) as exc:
        log.warning("ignoring unreadable cache %s: %s", path, exc)
        return None
