"""LeRobotDataset v3.0 (the layout of the ``lerobot/*`` datasets since lerobot 0.4).

Layout::

    meta/info.json                         codebase_version, fps, features, path templates
    meta/episodes/chunk-XXX/file-YYY.parquet   one row per episode: length, global row range,
                                           data file, per-camera video file and time range, tasks
    meta/tasks.parquet                     task string (pandas index) -> task_index
    meta/stats.json                        dataset-wide statistics per feature
    data/chunk-XXX/file-YYY.parquet        one row per frame, many episodes per file
    videos/<key>/chunk-XXX/file-YYY.mp4    one video per camera holding many episodes

:meth:`LeRobotReader.splits` reads only the episodes metadata; :meth:`LeRobotReader.read`
reads the row groups of one episode's row range (opened parquet files are cached per process).
Cameras with dtype ``image`` are PNG bytes in the parquet (``struct<bytes, path>``); cameras
with dtype ``video`` map row ``t`` of episode ``e`` to time ``from_timestamp(e) + timestamp[t]``
in that camera's mp4.

:func:`xembody.data.formats.lerobot_writer.write_lerobot_dataset` writes the same layout.
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from xembody.data.episode import DataError, EncodedFrames, Episode, EpisodeRef, FeatureInfo
from xembody.data.formats.base import DatasetReader
from xembody.data.formats.parquet import (
    column_to_numpy,
    open_parquet,
    read_index_range,
    step_shape,
)
from xembody.data.formats.video import VideoFrames

log = logging.getLogger(__name__)

SUPPORTED_VERSIONS = ("v3.0",)
"""codebase_version values this reader knows (any ``v3.x`` is accepted)."""
DEFAULT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
CAMERA_DTYPES = ("image", "video")
VIDEO_TOLERANCE_PERIODS = 0.25
"""A video frame must lie within this fraction of a frame period of the row's time."""


# ---------------------------------------------------------------- reader


class VideoSpan(NamedTuple):
    """Where one camera's frames of an episode are: ``videos/<key>/chunk-<chunk>/file-<file>.mp4``
    from ``from_timestamp`` seconds on."""

    key: str
    chunk: int
    file: int
    from_timestamp: float


class EpisodeLocator(NamedTuple):
    """A LeRobot :attr:`EpisodeRef.locator <xembody.data.episode.EpisodeRef.locator>`: the
    episode's data file ``data/chunk-<chunk>/file-<file>.parquet``, its global row range
    ``[start, stop)`` (the ``index`` column), its tasks and one :class:`VideoSpan` per video
    camera. A plain tuple in this field order (as the index cache stores it) converts back
    with :meth:`of`."""

    episode_index: int
    chunk: int
    file: int
    start: int
    stop: int
    tasks: tuple[str, ...]
    videos: tuple[VideoSpan, ...]

    @classmethod
    def of(cls, locator: tuple | list) -> EpisodeLocator:
        """``locator`` as an EpisodeLocator (nested lists, as JSON gives them back, accepted)."""
        if isinstance(locator, cls):
            return locator
        ep, chunk, file, start, stop, tasks, videos = locator
        return cls(ep, chunk, file, start, stop, tuple(tasks),
                   tuple(VideoSpan(*v) for v in videos))


def parse_split_ranges(splits: Mapping[str, Any], where: str) -> dict[str, range]:
    """``{"train": "0:40", "test": "40:50"}`` -> ``{"train": range(0, 40), ...}``; checks overlap."""
    out: dict[str, range] = {}
    for name, spec in splits.items():
        match = re.fullmatch(r"\s*(\d+)\s*:\s*(\d+)\s*", str(spec))
        if not match:
            raise DataError(f"{where}: key 'splits.{name}': expected 'start:stop', got {spec!r}")
        rng = range(int(match[1]), int(match[2]))
        for other, orng in out.items():
            if rng.start < orng.stop and orng.start < rng.stop:
                raise DataError(f"{where}: splits '{other}' ({orng.start}:{orng.stop}) and "
                                f"'{name}' ({rng.start}:{rng.stop}) overlap")
        out[name] = rng
    return out


class LeRobotReader(DatasetReader):
    """Reader of a LeRobotDataset v3.x root folder (``meta/``, ``data/``, ``videos/``).

    Episodes: ``steps`` = every non-camera feature as numpy ``[T, *shape]`` of its declared
    dtype (scalar columns such as ``timestamp``, ``frame_index``, ``index``, ``task_index`` as
    ``[T]``); ``images`` = :class:`~xembody.data.episode.EncodedFrames` (PNG) for ``image``
    features, :class:`~xembody.data.formats.video.VideoFrames` for ``video`` features;
    ``language`` = the episode's first task; ``metadata["tasks"]`` = all its tasks.
    ``episode_id`` is ``episode_{index:06d}``; splits follow ``info.json``'s ``splits`` ranges.
    """

    format = "lerobot"

    def __init__(self, path: str | Path, *, skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        self.info_path = self.path / "meta" / "info.json"
        if not self.info_path.is_file():
            raise DataError(f"{self.path}: no meta/info.json (not a LeRobot dataset)")
        try:
            self.info = json.loads(self.info_path.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"{self.info_path}: cannot read: {exc}") from exc
        version = str(self.info.get("codebase_version", ""))
        if not version.startswith("v3."):
            raise DataError(
                f"{self.info_path}: key 'codebase_version' is {version or 'missing'!r}; this "
                f"reader supports LeRobotDataset {', '.join(SUPPORTED_VERSIONS)} (v3.x). Convert "
                "older datasets with lerobot's convert_dataset_v21_to_v30 script."
            )
        for key in ("fps", "features", "data_path"):
            if key not in self.info:
                raise DataError(f"{self.info_path}: missing key '{key}'")
        try:
            self.fps = float(self.info["fps"])
        except (TypeError, ValueError):
            self.fps = float("nan")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise DataError(f"{self.info_path}: key 'fps': expected a rate > 0 frames per second, "
                            f"got {self.info['fps']!r}")
        self.feature_specs: dict[str, dict] = dict(self.info["features"])
        for key, spec in self.feature_specs.items():
            if not isinstance(spec, Mapping) or "dtype" not in spec:
                raise DataError(f"{self.info_path}: key 'features.{key}': missing 'dtype'")
        if self.camera_keys("video") and not self.info.get("video_path"):
            raise DataError(f"{self.info_path}: video features but no 'video_path' template")
        self._splits: dict[str, list[EpisodeRef]] | None = None

    @classmethod
    def can_read(cls, path: Path) -> bool:
        return (Path(path) / "meta" / "info.json").is_file()

    def camera_keys(self, kind: str | None = None) -> list[str]:
        """Feature keys of dtype ``image``/``video`` (both when ``kind`` is None)."""
        kinds = CAMERA_DTYPES if kind is None else (kind,)
        return [k for k, s in self.feature_specs.items() if s["dtype"] in kinds]

    def _episode_files(self) -> list[Path]:
        files = sorted((self.path / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise DataError(f"{self.path}: no meta/episodes/chunk-*/file-*.parquet files")
        return files

    def _episode_rows(self) -> list[dict]:
        """The episodes metadata rows (without the per-episode stats columns)."""
        rows = []
        for file in self._episode_files():
            pf = open_parquet(file)
            columns = [c for c in pf.schema_arrow.names if not c.startswith("stats/")]
            for need in ("episode_index", "length", "dataset_from_index", "dataset_to_index"):
                if need not in columns:
                    raise DataError(f"{file}: missing column '{need}'")
            rows.extend(dict(r, _file=str(file)) for r in pf.read(columns=columns).to_pylist())
        rows.sort(key=lambda r: r["episode_index"])
        return rows

    def _locator(self, row: dict) -> EpisodeLocator:
        where = f"{row['_file']}: episode {row['episode_index']}"
        videos = []
        for key in self.camera_keys("video"):
            try:
                videos.append(VideoSpan(key, int(row[f"videos/{key}/chunk_index"]),
                                        int(row[f"videos/{key}/file_index"]),
                                        float(row[f"videos/{key}/from_timestamp"])))
            except (KeyError, TypeError) as exc:
                raise DataError(f"{where}: missing video column for '{key}': {exc}") from None
        length = int(row["length"])
        start, stop = int(row["dataset_from_index"]), int(row["dataset_to_index"])
        if stop - start != length:
            raise DataError(f"{where}: dataset_to_index - dataset_from_index = {stop - start} "
                            f"but length = {length}")
        return EpisodeLocator(int(row["episode_index"]), chunk=int(row.get("data/chunk_index") or 0),
                              file=int(row.get("data/file_index") or 0), start=start, stop=stop,
                              tasks=tuple(row.get("tasks") or ()), videos=tuple(videos))

    def splits(self) -> dict[str, list[EpisodeRef]]:
        """Every split's episodes, from the episodes metadata only (no frame data is read)."""
        if self._splits is not None:
            return self._splits
        ranges = parse_split_ranges(self.info.get("splits") or {}, str(self.info_path))
        out: dict[str, list[EpisodeRef]] = {name: [] for name in ranges} if ranges else {"train": []}
        outside = []
        for row in self._episode_rows():
            try:
                locator = self._locator(row)
            except DataError as exc:
                if not self.skip_bad:
                    raise
                self.skips.skip(str(exc))
                continue
            ep = locator.episode_index
            split = next((n for n, r in ranges.items() if ep in r), None) if ranges else "train"
            if split is None:
                outside.append(ep)
                continue
            refs = out[split]
            refs.append(EpisodeRef(split, len(refs), f"episode_{ep:06d}",
                                   locator.stop - locator.start, locator))
        if outside:
            log.warning("%s: episodes %s are in none of the splits %s; left out",
                        self.info_path, outside[:20], dict(self.info.get("splits") or {}))
        self._splits = out
        return out

    def data_path(self, chunk: int, file: int) -> Path:
        """The data parquet file of ``chunk`` / ``file`` (from info.json's ``data_path``)."""
        return self.path / self.info["data_path"].format(chunk_index=chunk, file_index=file)

    def video_path(self, key: str, chunk: int, file: int) -> Path:
        """The mp4 of camera ``key`` in ``chunk`` / ``file`` (info.json's ``video_path``)."""
        return self.path / self.info["video_path"].format(video_key=key, chunk_index=chunk,
                                                          file_index=file)

    def read(self, ref: EpisodeRef) -> Episode:
        loc = EpisodeLocator.of(ref.locator)
        ep, start, stop = loc.episode_index, loc.start, loc.stop
        path = self.data_path(loc.chunk, loc.file)
        episode_id = f"episode_{ep:06d}"
        where = f"{path}: episode {episode_id}"
        columns = [k for k, s in self.feature_specs.items() if s["dtype"] != "video"]
        table = read_index_range(path, start, stop, columns, where)
        index = table.column("index").to_numpy()
        if len(index) != stop - start or not np.array_equal(index, np.arange(start, stop)):
            raise DataError(f"{where}: expected rows with index {start}..{stop - 1} "
                            f"({stop - start} rows), found {len(index)}")
        if "episode_index" in columns:
            found = np.unique(table.column("episode_index").to_numpy())
            if found.tolist() != [ep]:
                raise DataError(f"{where}: key 'episode_index': rows belong to episodes "
                                f"{found.tolist()}")
        steps, images = {}, {}
        for key in columns:
            spec = self.feature_specs[key]
            if spec["dtype"] == "image":
                images[key] = self._image_frames(table.column(key), f"{where} key '{key}'")
            else:
                steps[key] = column_to_numpy(table.column(key), spec, f"{where} key '{key}'")
        if loc.videos:
            if "timestamp" not in steps:
                raise DataError(f"{where}: key 'timestamp': needed to locate video frames")
            ts = steps["timestamp"].astype(np.float64).reshape(-1)
            self._check_timestamps(ts, steps.get("frame_index"), where)
            for video in loc.videos:
                key = video.key
                vfps = float(self.feature_specs[key].get("info", {}).get("video.fps", self.fps))
                vpath = self.video_path(key, video.chunk, video.file)
                images[key] = VideoFrames(vpath, video.from_timestamp + ts,
                                          tolerance_s=VIDEO_TOLERANCE_PERIODS / vfps,
                                          where=f"{vpath} ({episode_id}) key '{key}'")
        language = loc.tasks[0] if loc.tasks else None
        return Episode(
            episode_id=episode_id,
            split=ref.split,
            length=stop - start,
            steps=steps,
            images=images,
            metadata={"episode_index": ep, "tasks": list(loc.tasks),
                      "robot_type": self.info.get("robot_type"), "fps": self.fps},
            source=str(path),
            language=language,
        )

    def _check_timestamps(self, ts: np.ndarray, frame_index: np.ndarray | None,
                          where: str) -> None:
        """Refuse timestamps that would fetch other frames than the rows': row ``t`` is at
        ``frame_index[t] / fps`` (``t / fps`` without the column), as lerobot writes it and
        checks it (``check_timestamps_sync``), within 1e-4 s or the float32 rounding of the
        time. Shifted, reversed or irregular timestamps raise DataError naming the row."""
        index = (np.arange(len(ts)) if frame_index is None
                 else frame_index.astype(np.float64).reshape(-1))
        expected = index / self.fps
        tolerance = np.maximum(1e-4, 4 * np.finfo(np.float32).eps * np.abs(expected))
        off = np.flatnonzero(~(np.abs(ts - expected) <= tolerance))
        if off.size:
            t = int(off[0])
            raise DataError(f"{where}: key 'timestamp': row {t} is at {ts[t]:.6f} s, expected "
                            f"{expected[t]:.6f} s (frame {int(index[t])} at {self.fps:g} fps); "
                            f"{off.size} of {len(ts)} rows are off, so their video frames would "
                            "be other frames than the row's")

    @staticmethod
    def _image_frames(column, where: str) -> EncodedFrames:
        arr = column.combine_chunks()
        try:
            encoded = arr.field("bytes").to_pylist()
        except (KeyError, AttributeError) as exc:
            raise DataError(f"{where}: expected struct<bytes, path>, got {arr.type}") from exc
        missing = [i for i, b in enumerate(encoded) if b is None]
        if missing:
            raise DataError(f"{where}: rows {missing[:10]} hold no image bytes")
        return EncodedFrames(encoded, where)

    def features(self) -> dict[str, FeatureInfo]:
        """From info.json; the data file's schema tells scalar (``()``) from vector columns."""
        schema = None
        refs = [r for rs in self.splits().values() for r in rs]
        if refs:
            first = EpisodeLocator.of(refs[0].locator)
            schema = open_parquet(self.data_path(first.chunk, first.file)).schema_arrow
        out = {}
        for key, spec in self.feature_specs.items():
            extra = {"names": spec.get("names")}
            if spec["dtype"] in CAMERA_DTYPES:
                if spec.get("info"):
                    extra["info"] = spec["info"]
                out[key] = FeatureInfo(tuple(spec["shape"]), "uint8", kind=spec["dtype"],
                                       extra=extra)
                continue
            if schema is not None and key in schema.names:
                shape = step_shape(schema.field(key).type, spec)
            else:
                shape = tuple(spec.get("shape", ()))
            kind = "text" if spec["dtype"] == "string" else "tensor"
            out[key] = FeatureInfo(shape, spec["dtype"], kind=kind, extra=extra)
        return out

    def tasks(self) -> dict[int, str]:
        """``task_index -> task string`` from ``meta/tasks.parquet``."""
        path = self.path / "meta" / "tasks.parquet"
        table = open_parquet(path).read()
        text = next((c for c in ("task", "__index_level_0__") if c in table.column_names), None)
        if text is None or "task_index" not in table.column_names:
            raise DataError(f"{path}: expected columns 'task_index' and the task string "
                            f"('task' or the pandas index), found {table.column_names}")
        return dict(zip(table.column("task_index").to_pylist(), table.column(text).to_pylist()))

    def stats(self) -> dict[str, dict[str, np.ndarray]]:
        """``meta/stats.json`` as ``feature -> stat -> array``."""
        path = self.path / "meta" / "stats.json"
        try:
            raw = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"{path}: cannot read: {exc}") from exc
        return {k: {s: np.asarray(v) for s, v in d.items()} for k, d in raw.items()}

    def data_files(self) -> list[Path]:
        files = [self.info_path, *self._episode_files()]
        for extra in ("tasks.parquet", "stats.json"):
            if (self.path / "meta" / extra).is_file():
                files.append(self.path / "meta" / extra)
        locators = [EpisodeLocator.of(r.locator) for rs in self.splits().values() for r in rs]
        files.extend(sorted({self.data_path(loc.chunk, loc.file) for loc in locators}))
        files.extend(sorted({self.video_path(v.key, v.chunk, v.file) for loc in locators
                             for v in loc.videos}))
        return files
