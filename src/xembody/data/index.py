"""A dataset opened for sampling: reader + spec + per-episode aligned actions, cameras, stats.

Building the index reads every episode once (images stay encoded and are dropped), aligns its
actions, checks that the spec's cameras exist, and computes the normalization stats from the
training episodes. The result is cached beside the data keyed by the spec's alignment hash,
the data fingerprint and the chunk size, so the second run starts in milliseconds.

Episodes are split into train / val by the dataset's own splits where it has a held-out one
(``val``, ``validation``, ``test``), else by a stable hash of the episode id; the two never
overlap (the authors' validation data overlapped training, docs/design-notes.md).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from xembody.atomic import write_bytes_atomic, write_json_atomic
from xembody.data.alignment import GRIPPER, AlignedActions
from xembody.data.episode import DataError, Episode, EpisodeRef, Frames
from xembody.data.formats import open_dataset
from xembody.data.formats.base import DatasetReader
from xembody.data.normalization import ActionStats, cache_dir_for, compute_stats
from xembody.data.places import PlaceTable, read_places
from xembody.data.registry.spec import DatasetSpec
from xembody.data.transforms import preprocess_image

log = logging.getLogger(__name__)

HELD_OUT_SPLITS = ("val", "validation", "test")
INDEX_VERSION = 3
OUTLIER_FACTOR = 1e4  # x a dimension's typical |a| (90th percentile): no robot moves like that


@dataclass
class EpisodeEntry:
    """One episode as the sampler sees it: how to re-read it, its actions and usable cameras."""

    ref: EpisodeRef
    actions: AlignedActions
    cameras: tuple[str, ...]

    @property
    def length(self) -> int:
        return self.ref.length


class FrameSource(Protocol):
    """What the index needs of a frame cache (:class:`~xembody.data.frame_cache.FrameStore`):
    the camera and size it holds, and ``take(entry, indices)`` -> uint8 ``[len(indices), H, W,
    3]``, the frames ``preprocess_image`` gives at that size."""

    camera: str
    size: tuple[int, int]

    def take(self, entry: EpisodeEntry, indices) -> np.ndarray: ...


def is_held_out(episode_id: str, val_fraction: float) -> bool:
    """Stable train/val assignment by episode id (independent of order and of other episodes)."""
    digest = hashlib.sha256(episode_id.encode()).digest()
    return int.from_bytes(digest[:8], "little") / 2**64 < val_fraction


class DatasetIndex:
    """An indexed dataset, ready for sampling.

    Args:
        spec: the dataset's spec.
        path: the dataset folder (the reader's root).
        chunk_size: action chunk length K (navigation stats depend on it).
        val_fraction: share of episodes held out for validation when the data has no held-out split.
        skip_bad: skip (and count) bad records/episodes instead of raising.
        min_length: episodes shorter than this are an error, or skipped when
            ``short_episodes == "skip"``.
        short_episodes: ``error`` | ``skip`` | ``keep``.
        episode_cache: how many read camera streams (one camera of one episode, still
            encoded) and whole episodes each process keeps.
        name: the dataset's name in a mixture (default: the spec's name); two recordings with
            one spec (e.g. two sim tasks of one arm) get different names.
    """

    def __init__(
        self,
        spec: DatasetSpec,
        path: str | Path,
        *,
        chunk_size: int = 8,
        val_fraction: float = 0.05,
        skip_bad: bool = False,
        min_length: int = 2,
        short_episodes: str = "error",
        episode_cache: int = 16,
        use_cache: bool = True,
        name: str | None = None,
    ):
        self.spec = spec
        self.name = name or spec.name
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.val_fraction = val_fraction
        self.min_length = max(2, min_length)
        self.short_episodes = short_episodes
        self._episode_cache_size = episode_cache
        self._episode_cache: OrderedDict[tuple, Episode] = OrderedDict()
        self._camera_cache: OrderedDict[tuple, Frames] = OrderedDict()
        self._frame_stores: dict[tuple[str, tuple[int, int]], FrameSource] = {}
        self._place_tables: dict[tuple[float, float, str], PlaceTable | None] = {}
        options = dict(spec.source.reader_options)
        self.reader: DatasetReader = open_dataset(self.path, spec.format, skip_bad=skip_bad, **options)
        self.skipped: list[str] = []
        self.entries: dict[str, list[EpisodeEntry]] = {"train": [], "val": []}
        self.stats: ActionStats
        self._build(use_cache)

    # ----------------------------------------------------------------------------- building
    def _cache_key(self) -> str:
        parts = [self.spec.alignment_hash(), self.reader.fingerprint(), str(self.chunk_size),
                 str(self.val_fraction), str(self.min_length), self.short_episodes,
                 json.dumps([(c.key, c.available_if) for c in self.spec.cameras]), str(INDEX_VERSION)]
        return hashlib.sha256("|".join(parts).encode()).hexdigest()[:16]

    def _build(self, use_cache: bool) -> None:
        key = self._cache_key()
        cache = cache_dir_for(self.path) / f"index-{self.name}-{key}.npz"
        if use_cache and self._load(cache, key):
            return
        splits = self.reader.splits()
        held_out = [s for s in splits if s in HELD_OUT_SPLITS]
        for split, refs in splits.items():
            for ref in refs:
                entry = self._index_episode(ref)
                if entry is None:
                    continue
                if held_out:
                    target = "val" if split in held_out else "train"
                else:
                    target = "val" if is_held_out(ref.episode_id, self.val_fraction) else "train"
                self.entries[target].append(entry)
        self.skipped.extend(self.reader.skips.skipped)
        if not self.spec.is_navigation:
            self._refuse_outliers()
        if not self.entries["train"]:
            raise DataError(f"{self.path}: dataset '{self.name}' has no usable training episodes"
                            + (f" ({len(self.skipped)} skipped: {self.skipped[:3]})" if self.skipped else ""))
        self.stats = compute_stats(self.name, [e.actions.all_chunk_actions(self.chunk_size)
                                               for e in self.entries["train"]], key=key)
        if use_cache:
            self._save(cache, key)

    def _refuse_outliers(self) -> None:
        """Refuse (or, with skip_bad, skip and record) episodes holding an action entry over
        :data:`OUTLIER_FACTOR` times the dataset's typical magnitude (per dimension, the 90th
        percentile of the non-zero |a| of the training episodes): one 3e38 would otherwise
        become the normalization scale and every real action ~0."""
        if not self.entries["train"]:
            return
        magnitude = np.abs(np.concatenate([e.actions.per_step[:, :GRIPPER]
                                           for e in self.entries["train"]]).astype(np.float64))
        # the 90th percentile of the non-zero |a|: a few outliers do not move it, even among
        # the 49 actions of a small dataset (where the 99th percentile is the outlier itself)
        typical = np.array([np.quantile(m[m > 0], 0.9) if (m > 0).any() else 0.0
                            for m in magnitude.T])
        with np.errstate(over="ignore"):
            limit = np.where(typical > 0, OUTLIER_FACTOR * typical, np.inf)
        for split, entries in self.entries.items():
            kept = []
            for entry in entries:
                over = np.abs(entry.actions.per_step[:, :GRIPPER]) > limit
                if not over.any():
                    kept.append(entry)
                    continue
                t, d = (int(i) for i in np.argwhere(over)[0])
                message = (f"{self.path}: episode {entry.ref.episode_id}: unified action dim {d} "
                           f"is {entry.actions.per_step[t, d]:.4g} at step {t}, over "
                           f"{OUTLIER_FACTOR:g} x the dataset's typical |a| "
                           f"({typical[d]:.4g}): not a motion; it would set the normalization "
                           "scale")
                if not self.reader.skip_bad:
                    raise DataError(message + " (pass --skip-bad to leave such episodes out)")
                self.skipped.append(message)
                log.warning("skipped: %s", message)
            self.entries[split] = kept

    def _index_episode(self, ref: EpisodeRef) -> EpisodeEntry | None:
        try:
            episode = self.reader.read(ref)
            if episode.length < self.min_length and self.short_episodes != "keep":
                raise DataError(
                    f"{episode.where()}: {episode.length} steps, shorter than the {self.min_length} "
                    "the sampler needs (history window / goal range); set "
                    "sampling.short_episodes=skip to skip such episodes or =keep to clamp"
                )
            if episode.length < 2:
                raise DataError(f"{episode.where()}: {episode.length} step(s); at least 2 are needed")
            actions = AlignedActions.from_episode(episode, self.spec)
            cameras = self._usable_cameras(episode)
        except DataError as exc:
            if self.reader.skip_bad or (self.short_episodes == "skip" and "shorter than" in str(exc)):
                self.skipped.append(str(exc))
                log.warning("skipped: %s", exc)
                return None
            raise
        return EpisodeEntry(ref=ref, actions=actions, cameras=cameras)

    def _usable_cameras(self, episode: Episode) -> tuple[str, ...]:
        usable = []
        for camera in self.spec.cameras:
            if camera.key not in episode.images:
                raise DataError(
                    f"{episode.where(camera.key)}: spec '{self.spec.name}' names camera "
                    f"'{camera.key}', which is not in the data; cameras found: {sorted(episode.images)}"
                )
            if camera.available_if is not None:
                if camera.available_if not in episode.metadata:
                    raise DataError(
                        f"{episode.where(camera.available_if)}: spec '{self.spec.name}' gates camera "
                        f"'{camera.key}' on a missing episode field; fields: {sorted(episode.metadata)}"
                    )
                if not bool(np.asarray(episode.metadata[camera.available_if]).item()):
                    continue
            usable.append(camera.key)
        if not usable:
            raise DataError(f"{episode.where()}: none of the spec's cameras holds frames in this episode")
        return tuple(usable)

    # ----------------------------------------------------------------------------- cache
    def _save(self, path: Path, key: str) -> None:
        arrays: dict[str, np.ndarray] = {}
        records = {}
        for split, entries in self.entries.items():
            records[split] = []
            for i, e in enumerate(entries):
                a = e.actions
                name = f"{split}_{i}"
                if a.per_step is not None:
                    arrays[f"{name}_per_step"] = a.per_step
                else:
                    arrays[f"{name}_positions"] = a.positions
                    arrays[f"{name}_yaw"] = a.yaw
                    if a.drift is not None:
                        arrays[f"{name}_drift"] = a.drift
                records[split].append({
                    "split": e.ref.split, "index": e.ref.index, "episode_id": e.ref.episode_id,
                    "length": e.ref.length, "locator": list(e.ref.locator), "cameras": list(e.cameras),
                    "spacing": a.spacing,
                })
        meta = {"version": INDEX_VERSION, "key": key, "records": records,
                "stats": self.stats.to_json(), "skipped": self.skipped}
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        write_bytes_atomic(path, buffer.getvalue())
        write_json_atomic(path.with_name(f"stats-{self.name}-{key}.json"), self.stats.to_json())

    def _load(self, path: Path, key: str) -> bool:
        if not path.exists():
            return False
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(bytes(data["meta"]).decode())
                if meta.get("version") != INDEX_VERSION or meta.get("key") != key:
                    return False
                for split, records in meta["records"].items():
                    for i, r in enumerate(records):
                        name = f"{split}_{i}"
                        if f"{name}_per_step" in data:
                            actions = AlignedActions(r["length"], per_step=data[f"{name}_per_step"])
                        else:
                            drift = data.get(f"{name}_drift")
                            actions = AlignedActions(r["length"], positions=data[f"{name}_positions"],
                                                     yaw=data[f"{name}_yaw"], spacing=r["spacing"],
                                                     drift=drift)
                        ref = EpisodeRef(r["split"], r["index"], r["episode_id"], r["length"],
                                         tuple(r["locator"]))
                        self.entries[split].append(EpisodeEntry(ref, actions, tuple(r["cameras"])))
                self.stats = ActionStats.from_json(meta["stats"], str(path))
                self.skipped = list(meta["skipped"])
        except (OSError, ValueError, KeyError, DataError) as exc:
            log.warning("ignoring unreadable index cache %s: %s", path, exc)
            self.entries = {"train": [], "val": []}
            return False
        log.debug("loaded index of '%s' from %s", self.name, path)
        return True

    # ----------------------------------------------------------------------------- reading
    def place_table(self, radius_m: float, yaw_rad: float,
                    split: str = "train") -> PlaceTable | None:
        """The frames of ``split``'s episodes by place (:mod:`xembody.data.places`; a split's
        episodes are matched among themselves only), built on first use; None when the dataset
        has no ``places.json`` or no two of those episodes share a frame."""
        key = (float(radius_m), float(yaw_rad), split)
        tables = self._place_tables
        if key not in tables:
            groups = read_places(self.path)
            table = None if groups is None else PlaceTable(self.entries[split], groups, *key[:2])
            if table is None or not len(table):
                log.info("%s: no %s trajectories share a frame (%s): no place goals", self.name,
                         split, "no places.json" if groups is None else "one run per group")
                table = None
            tables[key] = table
        return tables[key]

    def episode(self, entry: EpisodeEntry) -> Episode:
        """Read (or reuse from this process's small cache) the episode of ``entry``."""
        key = (entry.ref.split, entry.ref.index)
        cached = self._episode_cache.get(key)
        if cached is not None:
            self._episode_cache.move_to_end(key)
            return cached
        episode = self.reader.read(entry.ref)
        self._episode_cache[key] = episode
        while len(self._episode_cache) > self._episode_cache_size:
            self._episode_cache.popitem(last=False)
        return episode

    def camera_frames(self, entry: EpisodeEntry, camera: str) -> Frames:
        """One camera's frames of ``entry`` (still encoded), read without the rest of the
        episode (``reader.read_camera``) or reused from this process's small cache."""
        key = (entry.ref.split, entry.ref.index, camera)
        cached = self._camera_cache.get(key)
        if cached is not None:
            self._camera_cache.move_to_end(key)
            return cached
        frames = self.reader.read_camera(entry.ref, camera)
        self._camera_cache[key] = frames
        while len(self._camera_cache) > self._episode_cache_size:
            self._camera_cache.popitem(last=False)
        return frames

    def attach_frame_store(self, store: FrameSource) -> None:
        """Serve frames of ``store.camera`` at ``store.size`` from a frame cache
        (:mod:`xembody.data.frame_cache`) from now on."""
        self._frame_stores[(store.camera, tuple(store.size))] = store

    def detach_frame_stores(self) -> None:
        self._frame_stores = {}

    @property
    def frame_stores(self) -> list[FrameSource]:
        return list(self._frame_stores.values())

    def frames_at(self, entry: EpisodeEntry, camera: str, indices: list[int],
                  size: tuple[int, int]) -> np.ndarray:
        """Frames ``indices`` of one camera of ``entry`` after ``preprocess_image(., size)``,
        uint8 ``[len(indices), H, W, 3]``: copied from the frame cache when one is attached
        for (camera, size), else read, decoded and resized (the same bytes either way)."""
        store = self._frame_stores.get((camera, (int(size[0]), int(size[1]))))
        if store is not None:
            return store.take(entry, indices)
        decoded = self.camera_frames(entry, camera).decode_many(indices)
        return np.stack([preprocess_image(image, size) for image in decoded])

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_episode_cache"] = OrderedDict()  # workers start with an empty cache
        state["_camera_cache"] = OrderedDict()
        state["_place_tables"] = {}  # ... and build their place tables when they need them
        return state

    def num_episodes(self, split: str = "train") -> int:
        return len(self.entries[split])
