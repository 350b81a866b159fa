"""Weighted, domain-balanced sampling across many datasets.

A mixture config lists datasets (a spec name or spec file, a data folder, a weight). Weights are
either given per dataset (the paper's "Data Splits" table, ``configs/mixtures/paper.yaml``) or
set by domain balancing: ``balance: {manipulation: 0.5, navigation: 0.5}`` gives each domain
group its share (navigation includes driving), manipulation datasets split their share by
their configured weights, and navigation datasets by their number of trajectories (the paper's
rule), unless ``navigation_weighting: weights``.

Sample ``i`` of a mixture with seed ``s`` is a pure function of ``(s, i)``: its own random
generator picks the dataset, the step and everything else, the diffusion noise of its loss
included (:class:`NoiseDraws`). That is what makes loading and training deterministic for any
number of workers, ranks and micro-batches, and resumable from a sample position.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from xembody.config import ConfigError, load_config
from xembody.data.alignment import ACTION_DIM
from xembody.data.augment import augment_sample
from xembody.data.episode import DataError
from xembody.data.frame_cache import check_plan, ensure_frame_stores
from xembody.data.index import DatasetIndex
from xembody.data.registry import get_spec
from xembody.data.registry.spec import DOMAINS, DatasetSpec
from xembody.data.sampling import SamplingConfig, draw_sample, usable_cameras

log = logging.getLogger(__name__)

MAX_REDRAWS = 8
# the sampling fields the turn-weighted draw tables depend on (Mixture._turn_table)
TURN_FIELDS = ("navigation_turn_weight", "chunk_size", "imitate_drift")
DOMAIN_GROUP = {"manipulation": "manipulation", "navigation": "navigation", "driving": "navigation"}


@dataclass(frozen=True)
class NoiseDraws:
    """The training loss's randomness, drawn by each training sample from its own generator.

    A sample drawn with it carries ``noise`` float32 [draws, K, 7] (standard normal, K the
    sampling's ``chunk_size``), ``timesteps`` int64 [draws] (uniform in [0, iters)) and
    ``dropout_seed`` int64 (uniform in [0, 2^32): the key of its dropout masks,
    :class:`xembody.models.sample_noise.SampleNoise`), drawn after everything else, so the
    rest of the sample is the one drawn without it.
    """

    draws: int
    iters: int

    def __post_init__(self):
        if self.draws < 1 or self.iters < 1:
            raise ConfigError(f"noise draws: need draws >= 1 and iters >= 1, got {self.draws}, "
                              f"{self.iters}")


@dataclass
class MixtureEntry:
    """One dataset of a mixture.

    Attributes:
        spec: a built-in spec name (``bridge``) or a spec file path (relative to the config file).
        path: the dataset folder; relative paths are resolved against the mixture's ``data_root``.
            Defaults to the spec's ``source.default_path``.
        weight: relative sampling weight (required unless balancing sets it).
        name: the dataset's name in this mixture and in checkpoints (default: the spec's name);
            needed when one spec appears twice (two recordings of one robot).
    """

    spec: str
    path: str | None = None
    weight: float | None = None
    name: str | None = None

    def validate(self):
        if self.weight is not None and self.weight < 0:
            raise ConfigError(f"weight: must be >= 0, got {self.weight}")


@dataclass
class MixtureConfig:
    """Which datasets to train on and how often to sample each.

    Attributes:
        datasets: the datasets.
        data_root: folder that relative dataset paths start from (relative to the config file).
        balance: optional domain-group shares, e.g. ``{manipulation: 0.5, navigation: 0.5}``
            (``navigation`` covers navigation and driving datasets).
        navigation_weighting: within the navigation group, weight by ``trajectories`` (number of
            training episodes found) or by the configured ``weights``.
    """

    datasets: list[MixtureEntry]
    data_root: str = "."
    balance: dict[str, float] | None = None
    navigation_weighting: Literal["trajectories", "weights"] = "trajectories"
    base_dir: str = field(default=".", metadata={"doc": "folder of the config file (set on load)"})

    def validate(self):
        if not self.datasets:
            raise ConfigError("datasets: at least one dataset is needed")
        if self.balance is not None:
            for group, share in self.balance.items():
                if group not in ("manipulation", "navigation"):
                    raise ConfigError(
                        f"balance.{group}: unknown domain group; use manipulation and navigation "
                        "(navigation includes driving)"
                    )
                if share < 0:
                    raise ConfigError(f"balance.{group}: share must be >= 0, got {share}")
        elif any(e.weight is None for e in self.datasets):
            missing = next(e.spec for e in self.datasets if e.weight is None)
            raise ConfigError(f"datasets: '{missing}' has no weight and no `balance` is set")

    @classmethod
    def from_file(cls, path: str | Path, overrides: list[str] | None = None) -> MixtureConfig:
        """Load from YAML/JSON with ``key=value`` overrides; relative paths are from the file."""
        return load_config(cls, path, overrides)

    def resolve(self, entry: MixtureEntry) -> tuple[DatasetSpec, Path]:
        """The spec and absolute data folder of one entry."""
        base = Path(self.base_dir)
        spec_ref = entry.spec
        if spec_ref.endswith((".yaml", ".yml", ".json")) and not Path(spec_ref).is_absolute():
            spec_ref = str(base / spec_ref)
        spec = get_spec(spec_ref)
        path = Path(entry.path or spec.source.default_path)
        if not path.is_absolute():
            path = base / self.data_root / path
        return spec, path


def mixture_weights(config: MixtureConfig, specs: list[DatasetSpec], trajectories: list[int]) -> np.ndarray:
    """Sampling probability of each dataset (sums to 1), see the module docstring."""
    raw = np.array([e.weight if e.weight is not None else 1.0 for e in config.datasets], dtype=np.float64)
    if config.balance is None:
        weights = raw
    else:
        groups = np.array([DOMAIN_GROUP[s.domain] for s in specs])
        weights = np.zeros(len(specs))
        for group, share in config.balance.items():
            members = groups == group
            if not members.any():
                raise ConfigError(
                    f"balance.{group}: no {group} dataset in the mixture; remove it from balance"
                )
            if group == "navigation" and config.navigation_weighting == "trajectories":
                inner = np.asarray(trajectories, dtype=np.float64) * members
            else:
                inner = raw * members
            if inner.sum() <= 0:
                raise ConfigError(f"balance.{group}: the {group} datasets' weights sum to 0")
            weights += share * inner / inner.sum()
        unbalanced = ~np.isin(groups, list(config.balance))
        if unbalanced.any():
            name = specs[int(np.flatnonzero(unbalanced)[0])].name
            raise ConfigError(f"balance: dataset '{name}' belongs to no balanced domain group")
    if weights.sum() <= 0:
        raise ConfigError("datasets: all weights are 0")
    return weights / weights.sum()


def sample_generator(*words: int) -> np.random.Generator:
    """``np.random.default_rng(list(words))``, the same stream, built in a third of the time:
    SeedSequence takes an array of uint32 words as it is, where a list of ints goes through a
    per-item conversion (an int under 2^32 is one word either way). ValueError for a negative
    word, as default_rng gives."""
    if all(0 <= w < 1 << 32 for w in words):
        return np.random.default_rng(np.array(words, dtype=np.uint32))
    return np.random.default_rng(list(words))


class Mixture:
    """The opened, indexed datasets of a mixture config, and the sample function over them.

    Args:
        config: the mixture.
        sampling: how samples are cut.
        skip_bad: skip (and count) bad records and episodes instead of raising.
        use_cache: reuse / write index and stats caches.
    """

    def __init__(self, config: MixtureConfig, sampling: SamplingConfig, *, skip_bad: bool = False,
                 use_cache: bool = True):
        self.config = config
        self.sampling = sampling
        self.skip_bad = skip_bad
        self.sample_skips: list[str] = []  # this process's skipped samples (bad frames)
        self.indexes: list[DatasetIndex] = []
        for entry in config.datasets:
            spec, path = config.resolve(entry)
            index = DatasetIndex(
                spec, path, chunk_size=sampling.chunk_size, val_fraction=sampling.val_fraction,
                skip_bad=skip_bad, min_length=sampling.min_episode_length(spec.is_navigation),
                short_episodes=sampling.short_episodes, use_cache=use_cache, name=entry.name,
            )
            self._check_views(index)
            self.indexes.append(index)
        names = [ix.name for ix in self.indexes]
        if len(set(names)) != len(names):
            raise ConfigError(f"datasets: a dataset name appears twice: {names}; give entries "
                              "that share a spec distinct `name:`s")
        self.weights = mixture_weights(config, [ix.spec for ix in self.indexes],
                                       [ix.num_episodes("train") for ix in self.indexes])
        self._tables = {split: self._step_table(split) for split in ("train", "val")}
        self._turn_tables = self._turn_table()
        self._split_weights: dict[str, np.ndarray] = {}  # split_weights, once per split
        self._split_cdfs: dict[str, np.ndarray] = {}  # their cumulative sums, as Generator.choice

    def with_sampling(self, **changes) -> Mixture:
        """This mixture (the same opened indexes) cutting samples with ``changes`` to its
        sampling config, e.g. ``navigation_place_goal_prob=1.0`` for a validation pass."""
        other = copy.copy(self)
        other.sampling = dataclasses.replace(self.sampling, **changes)
        other.sampling.validate()
        if any(getattr(other.sampling, f) != getattr(self.sampling, f) for f in TURN_FIELDS):
            other._turn_tables = other._turn_table()
        return other

    def use_frame_cache(self, *, build: bool = True, max_bytes: int | None = None,
                        progress: bool = False) -> list:
        """Serve every dataset's frames from frame caches at the sampling image size
        (:mod:`xembody.data.frame_cache`), building the missing ones where ``build``; returns
        one :class:`~xembody.data.frame_cache.CacheReport` per (dataset, camera). Samples stay
        the same bytes."""
        if build:  # refuse before building any part of it
            check_plan(self.indexes, self.sampling.image_size, self.sampling.views, max_bytes)
        reports = []
        for index in self.indexes:
            reports += ensure_frame_stores(index, self.sampling.image_size, self.sampling.views,
                                           build=build, max_bytes=max_bytes, progress=progress)
        return reports

    def has_place_goals(self, split: str) -> bool:
        """Whether some navigation dataset has two runs through the same place in ``split``
        (``places.json``, :mod:`xembody.data.places`)."""
        radius = self.sampling.navigation_place_radius
        return any(ix.spec.is_navigation and ix.place_table(*radius, split=split) is not None
                   for ix in self.indexes)

    def _check_views(self, index: DatasetIndex) -> None:
        if self.sampling.views == "wrist_only" and not index.spec.is_navigation:
            if "wrist" not in index.spec.roles():
                raise ConfigError(
                    f"sampling.views: wrist_only, but dataset '{index.name}' has no wrist camera; "
                    "remove it from the mixture for a wrist-only run"
                )
            for split, entries in index.entries.items():
                if entries and not any(usable_cameras(index, e, "wrist_only") for e in entries):
                    raise ConfigError(f"sampling.views: wrist_only, but no {split} episode of "
                                      f"'{index.name}' has wrist frames")

    def _step_table(self, split: str) -> list[np.ndarray]:
        """Per dataset, cumulative counts of the steps a sample can start at (t in [0, T-2])."""
        tables = []
        for index in self.indexes:
            entries = index.entries[split]
            if self.sampling.views == "wrist_only":
                counts = [e.length - 1 if usable_cameras(index, e, "wrist_only") else 0 for e in entries]
            else:
                counts = [e.length - 1 for e in entries]
            tables.append(np.cumsum(counts, dtype=np.int64))
        return tables

    def _turn_table(self) -> list[np.ndarray | None]:
        """Per dataset, cumulative draw weights over the train split's steps (in the order of
        :meth:`_step_table`) when ``sampling.navigation_turn_weight`` weights its steps, else
        None (uniform). A step's weight is ``1 + w * |turn| / mean |turn|``, the turn being its
        chunk label's summed sideways motion (:meth:`~xembody.data.alignment.AlignedActions.chunk_sideways`)."""
        weight = self.sampling.navigation_turn_weight
        tables: list[np.ndarray | None] = []
        for index in self.indexes:
            entries = index.entries["train"]
            if weight == 0 or not index.spec.is_navigation or not entries:
                tables.append(None)
                continue
            turns = np.abs(np.concatenate([
                e.actions.chunk_sideways(self.sampling.chunk_size, self.sampling.imitate_drift)
                for e in entries]))
            mean = turns.mean() if turns.size else 0.0
            tables.append(np.cumsum(1.0 + weight * turns / mean) if mean > 0 else None)
        return tables

    @property
    def names(self) -> list[str]:
        return [ix.name for ix in self.indexes]

    def split_weights(self, split: str) -> np.ndarray:
        """Dataset probabilities for ``split``; datasets without episodes there get 0.
        ConfigError when no dataset has any."""
        if split not in self._split_weights:
            present = np.array([len(t) > 0 and t[-1] > 0 for t in self._tables[split]])
            if not present.any():
                raise ConfigError(f"no dataset of the mixture has {split} episodes")
            w = self.weights * present
            self._split_weights[split] = w / w.sum()
        return self._split_weights[split]

    def sample(self, i: int, seed: int, split: str = "train",
               noise: NoiseDraws | None = None) -> dict[str, np.ndarray]:
        """Sample number ``i`` of the stream with ``seed``: a pure function of (seed, i, split).

        ``noise``: also draw the sample's diffusion noise, timesteps and dropout key
        (:class:`NoiseDraws`).
        With ``skip_bad`` a sample whose frames cannot be decoded is logged, counted in
        ``sample_skips`` and replaced by a redraw from a derived generator (still deterministic).
        """
        for attempt in range(MAX_REDRAWS + 1):
            rng = sample_generator(seed, i, 0 if split == "train" else 1, attempt)
            try:
                sample = self._draw(rng, split)
                if noise is not None:
                    shape = (noise.draws, self.sampling.chunk_size, ACTION_DIM)
                    sample["noise"] = rng.standard_normal(shape, dtype=np.float32)
                    sample["timesteps"] = rng.integers(noise.iters, size=noise.draws)
                    sample["dropout_seed"] = rng.integers(1 << 32, dtype=np.int64)
                return sample
            except DataError as exc:
                if not self.skip_bad or attempt == MAX_REDRAWS:
                    raise
                self.sample_skips.append(str(exc))
                log.warning("skipped sample %d (attempt %d): %s", i, attempt, exc)
        raise AssertionError("unreachable")

    def _draw(self, rng: np.random.Generator, split: str) -> dict[str, np.ndarray]:
        d = self._draw_dataset(rng, split)
        table = self._tables[split][d]
        turns = self._turn_tables[d] if split == "train" else None
        if turns is None:
            step = int(rng.integers(table[-1]))
        else:  # turn-weighted (sampling.navigation_turn_weight)
            step = min(int(np.searchsorted(turns, rng.random() * turns[-1], side="right")),
                       int(table[-1]) - 1)
        e = int(np.searchsorted(table, step, side="right"))
        t = step - (int(table[e - 1]) if e > 0 else 0)
        index = self.indexes[d]
        sample = draw_sample(index, index.entries[split][e], t, rng, self.sampling, split)
        augment = self.sampling.augment
        if split == "train" and augment.applies_to(index.spec.is_navigation):
            sample = augment_sample(sample, augment, rng)
        sample["dataset_id"] = np.int64(d)
        sample["domain_id"] = np.int64(DOMAINS.index(index.spec.domain))
        return sample

    def _draw_dataset(self, rng: np.random.Generator, split: str) -> int:
        """``rng.choice(len(w), p=w)`` for the split's weights w, the same draw and the same
        number: what Generator.choice does (one ``random()`` against the normalized cumulative
        sum), without its per-call checks of ``p``, a sixth of a cached sample's time."""
        if split not in self._split_cdfs:
            cdf = self.split_weights(split).cumsum()
            cdf /= cdf[-1]
            self._split_cdfs[split] = cdf
        return int(self._split_cdfs[split].searchsorted(rng.random(), side="right"))

    def summary(self) -> list[dict]:
        """One row per dataset: name, domain, episodes, steps, sampling weight, skipped."""
        rows = []
        for index, w in zip(self.indexes, self.weights):
            rows.append({
                "dataset": index.name,
                "domain": index.spec.domain,
                "train_episodes": index.num_episodes("train"),
                "val_episodes": index.num_episodes("val"),
                "train_steps": int(sum(e.length for e in index.entries["train"])),
                "weight": float(w),
                "skipped": len(index.skipped),
            })
        return rows

    def normalization(self) -> dict[str, dict]:
        """Per dataset: its spec and action stats (what a checkpoint stores)."""
        return {ix.name: {"spec": ix.spec.to_json(), "stats": ix.stats.to_json()}
                for ix in self.indexes}
