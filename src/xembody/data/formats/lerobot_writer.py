"""Write LeRobotDataset v3.0 folders (the layout :mod:`xembody.data.formats.lerobot` reads).

:func:`write_lerobot_dataset` writes ``meta/info.json``, ``meta/episodes/``, ``meta/tasks.parquet``,
``meta/stats.json``, one data parquet (one row group per episode) and, per ``video`` camera, one
AV1 mp4, from :class:`~xembody.data.episode.Episode` objects. Image cameras are stored as PNG
``struct<bytes, path>`` columns. Statistics are laid out and aggregated as lerobot does.

Raises :class:`~xembody.data.episode.DataError` for a feature without a dtype or with an
unknown one, for values whose shape or dtype differ from their feature, and for no episodes.
The folder is built beside ``root`` and renamed into place, so an interrupted write leaves
``root`` as it was.
"""

from __future__ import annotations

import io
import json
import shutil
from collections.abc import Iterable, Mapping
from contextlib import ExitStack
from pathlib import Path

import numpy as np
from PIL import Image

from xembody.atomic import replace_dir, temp_dir_beside
from xembody.data.episode import DataError, Episode
from xembody.data.formats.lerobot import CAMERA_DTYPES, DEFAULT_COLUMNS
from xembody.data.formats.parquet import numpy_dtype, pyarrow_modules
from xembody.data.formats.video import VideoWriter

_STAT_QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}

_DEFAULT_SPECS = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
_AV1_OPTIONS = {"crf": "30", "g": "2", "preset": "12"}  # lerobot's default encoder settings


def _episode_stats(spec: Mapping, values: np.ndarray) -> dict[str, np.ndarray]:
    """min/max/mean/std/quantiles/count of one episode's values, as lerobot lays them out:
    per dimension for vectors, per channel in [0, 1] with shape [3, 1, 1] for cameras."""
    if spec["dtype"] in CAMERA_DTYPES:
        values, axis = values.transpose(0, 3, 1, 2) / 255.0, (0, 2, 3)
    else:
        values, axis = values.reshape(values.shape[0], -1).astype(np.float64), (0,)
    keep = spec["dtype"] in CAMERA_DTYPES
    out = {"min": values.min(axis=axis, keepdims=keep), "max": values.max(axis=axis, keepdims=keep),
           "mean": values.mean(axis=axis, keepdims=keep), "std": values.std(axis=axis, keepdims=keep)}
    for name, q in _STAT_QUANTILES.items():
        out[name] = np.quantile(values, q, axis=axis, keepdims=keep)
    out = {k: v[0] if keep else v for k, v in out.items()}
    out["count"] = np.array([values.shape[0]])
    return out


def _aggregate_stats(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Dataset statistics from per-episode ones (exact for min/max/mean/std/count; quantiles
    are count-weighted means of the episodes' quantiles, as lerobot aggregates them)."""
    counts = np.array([p["count"][0] for p in parts], dtype=np.float64)
    weights = (counts / counts.sum()).reshape(-1, *[1] * parts[0]["mean"].ndim)
    means = np.stack([p["mean"] for p in parts])
    mean = (weights * means).sum(axis=0)
    var = (weights * (np.stack([p["std"] for p in parts]) ** 2 + (means - mean) ** 2)).sum(axis=0)
    out = {"min": np.min([p["min"] for p in parts], axis=0),
           "max": np.max([p["max"] for p in parts], axis=0), "mean": mean, "std": np.sqrt(var)}
    for name in _STAT_QUANTILES:
        out[name] = (weights * np.stack([p[name] for p in parts])).sum(axis=0)
    out["count"] = np.array([int(counts.sum())])
    return out


def _arrow_type(spec: Mapping):
    pa, _ = pyarrow_modules()
    dtype = spec["dtype"]
    if dtype == "image":
        return pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    if dtype == "string":
        return pa.string()
    arrow = pa.from_numpy_dtype(np.dtype(dtype))
    shape = [int(s) for s in spec.get("shape", [1])]
    for size in ([] if shape == [1] else reversed(shape)):  # shape [1] is a scalar column
        arrow = pa.list_(arrow, size)
    return arrow


def _hf_feature(spec: Mapping) -> dict:
    # The "huggingface" schema metadata that lets `datasets` (and so lerobot) type the columns.
    if spec["dtype"] == "image":
        return {"_type": "Image"}
    feature = {"dtype": spec["dtype"], "_type": "Value"}
    shape = [int(s) for s in spec.get("shape", [1])]
    for size in ([] if shape == [1] else reversed(shape)):
        feature = {"feature": feature, "length": size, "_type": "List"}
    return feature


def _numpy_to_arrow(value: np.ndarray, arrow_type):
    """``[T, *shape]`` numpy -> arrow array of ``arrow_type`` (nested fixed-size lists)."""
    pa, _ = pyarrow_modules()
    if pa.types.is_fixed_size_list(arrow_type):
        size = arrow_type.list_size
        inner = value.reshape(value.shape[0] * size, *value.shape[2:])
        return pa.FixedSizeListArray.from_arrays(_numpy_to_arrow(inner, arrow_type.value_type), size)
    if pa.types.is_struct(arrow_type):  # image: PNG bytes and a file name, as lerobot stores them
        return pa.array([{"bytes": _encode_png(f), "path": f"frame-{t:06d}.png"}
                         for t, f in enumerate(value)], type=arrow_type)
    return pa.array(value.tolist() if value.dtype == object else value, type=arrow_type)


def _encode_png(frame: np.ndarray) -> bytes:

    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="PNG")
    return out.getvalue()


def _feature_values(episode: Episode, key: str, spec: Mapping, where: str) -> np.ndarray:
    """The episode's values of one feature, checked against the spec: ``[T, *shape]``."""
    shape = tuple(int(s) for s in spec.get("shape", [1]))
    if spec["dtype"] in CAMERA_DTYPES:
        frames = episode.camera(key)
        value = np.stack(frames.decode_many(range(len(frames))))
        if value.shape[1:] != shape or value.dtype != np.uint8:
            raise DataError(f"{where}: key '{key}': expected uint8 frames {list(shape)}, got "
                            f"{value.dtype} {list(value.shape[1:])}")
        return value
    value = np.asarray(episode.step_field(key))
    if spec["dtype"] == "string":
        return value.astype(object)
    if value.shape[1:] != shape and not (shape == (1,) and value.ndim == 1):
        raise DataError(f"{where}: key '{key}': expected [T, {', '.join(map(str, shape))}], got "
                        f"{list(value.shape)}")
    target = (episode.length,) if shape == (1,) else (episode.length, *shape)  # [1]: scalar
    return value.astype(np.dtype(spec["dtype"])).reshape(target)


def _write_episodes(tmp: Path, root: Path, fps: float, specs: dict, all_specs: dict,
                    episodes: Iterable[Episode], schema) -> tuple[list, dict, dict, int]:
    """Write the data parquet (and videos) of all episodes into ``tmp``.

    Returns the episodes-metadata rows, the tasks, per-feature per-episode stats and the
    number of frames. Sets each video spec's ``info``."""
    pa, pq = pyarrow_modules()
    video_keys = [k for k, s in specs.items() if s["dtype"] == "video"]
    columns = schema.names
    stat_keys = [k for k, s in all_specs.items() if s["dtype"] != "string"]
    with ExitStack() as stack:
        data_path = tmp / _DATA_PATH.format(chunk_index=0, file_index=0)
        data_path.parent.mkdir(parents=True)
        videos = {}
        for key in video_keys:
            path = tmp / _VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)
            path.parent.mkdir(parents=True)
            videos[key] = stack.enter_context(
                VideoWriter(path, fps, codec="libsvtav1", options=_AV1_OPTIONS))
        tasks: dict[str, int] = {}
        rows: list[dict] = []
        stats: dict[str, list] = {k: [] for k in stat_keys}
        total = 0
        with pq.ParquetWriter(data_path, schema) as writer:
            for e, episode in enumerate(episodes):
                where = f"{root}: episode {e} ({episode.episode_id})"
                length = episode.length
                task_index = tasks.setdefault(episode.language or "", len(tasks))
                values = {k: _feature_values(episode, k, s, where) for k, s in specs.items()}
                values.update(
                    timestamp=(np.arange(length) / fps).astype(np.float32),
                    frame_index=np.arange(length, dtype=np.int64),
                    episode_index=np.full(length, e, dtype=np.int64),
                    index=np.arange(total, total + length, dtype=np.int64),
                    task_index=np.full(length, task_index, dtype=np.int64),
                )
                writer.write_table(pa.Table.from_arrays(
                    [_numpy_to_arrow(values[k], schema.field(k).type) for k in columns],
                    schema=schema))
                row = {"episode_index": e, "tasks": [episode.language or ""], "length": length,
                       "data/chunk_index": 0, "data/file_index": 0,
                       "dataset_from_index": total, "dataset_to_index": total + length}
                for key, video in videos.items():
                    start = video.count / fps
                    for frame in values[key]:
                        video.add(frame)
                    row.update({f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                                f"videos/{key}/from_timestamp": start,
                                f"videos/{key}/to_timestamp": video.count / fps})
                row.update({"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
                for key in stat_keys:
                    part = _episode_stats(all_specs[key], values[key])
                    stats[key].append(part)
                    row.update({f"stats/{key}/{k}": v.tolist() for k, v in part.items()})
                rows.append(row)
                total += length
        if not rows:
            raise DataError(f"{root}: no episodes to write")
        for key, video in videos.items():
            video.close()
            height, width = (int(s) for s in specs[key]["shape"][:2])
            specs[key]["info"] = {
                "video.height": height, "video.width": width, "video.codec": "av1",
                "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": fps,
                "video.channels": 3, "has_audio": False,
            }
    return rows, tasks, stats, total


def write_lerobot_dataset(
    root: str | Path,
    fps: float,
    features: Mapping[str, Mapping],
    episodes: Iterable[Episode],
    *,
    robot_type: str = "unknown",
) -> Path:
    """Write a LeRobotDataset v3.0 folder at ``root`` (built in a temp folder, then renamed).

    Args:
        root: the dataset folder; replaced if it exists.
        fps: frames per second; row ``t`` of an episode gets ``timestamp = t / fps``.
        features: ``key -> {"dtype", "shape", "names"}`` as in info.json. ``dtype`` is a
            numpy dtype name, ``"string"``, ``"image"`` (PNG in the parquet) or ``"video"``
            (AV1 mp4, one per camera, lerobot's default encoder settings); camera shapes are
            ``[H, W, 3]``. The default columns (``timestamp``, ``frame_index``,
            ``episode_index``, ``index``, ``task_index``) are always written and computed here.
        episodes: episodes whose ``steps`` / ``images`` hold every feature key; ``language``
            is the episode's task. Consumed one at a time (frames are not all held in memory).
    Returns ``root``. One data file (one row group per episode), one episodes file and one
    video per camera are written, which the v3.0 layout allows for any size.
    """
    pa, pq = pyarrow_modules()
    root = Path(root)
    specs = {k: dict(v) for k, v in features.items() if k not in DEFAULT_COLUMNS}
    for key, spec in specs.items():
        if spec.get("dtype") is None:
            raise DataError(f"{root}: features.{key}: missing 'dtype'")
        if spec["dtype"] not in (*CAMERA_DTYPES, "string"):
            numpy_dtype(spec["dtype"], f"{root}: features.{key}")
    all_specs = {**specs, **_DEFAULT_SPECS}
    video_keys = [k for k, s in specs.items() if s["dtype"] == "video"]
    columns = [k for k, s in all_specs.items() if s["dtype"] != "video"]
    schema = pa.schema(
        [(k, _arrow_type(all_specs[k])) for k in columns],
        metadata={"huggingface": json.dumps(
            {"info": {"features": {k: _hf_feature(all_specs[k]) for k in columns}}})},
    )
    tmp = temp_dir_beside(root)
    try:
        rows, tasks, stats, total = _write_episodes(tmp, root, fps, specs, all_specs,
                                                    episodes, schema)
        meta = tmp / "meta"
        (meta / "episodes" / "chunk-000").mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(rows), meta / "episodes/chunk-000/file-000.parquet")
        _write_tasks(meta / "tasks.parquet", tasks)
        dataset_stats = {k: {s: v.tolist() for s, v in _aggregate_stats(parts).items()}
                         for k, parts in stats.items()}
        (meta / "stats.json").write_text(json.dumps(dataset_stats, indent=4))
        info = {
            "codebase_version": "v3.0",
            "robot_type": robot_type,
            "total_episodes": len(rows),
            "total_frames": total,
            "total_tasks": len(tasks),
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": fps,
            "splits": {"train": f"0:{len(rows)}"},
            "data_path": _DATA_PATH,
            "video_path": _VIDEO_PATH if video_keys else None,
            "features": {**specs, **_DEFAULT_SPECS},
        }
        (meta / "info.json").write_text(json.dumps(info, indent=4))
        return replace_dir(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _write_tasks(path: Path, tasks: Mapping[str, int]) -> None:
    """tasks.parquet as lerobot writes it: the task string is the pandas index."""
    pa, pq = pyarrow_modules()
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
    }
    table = pa.table(
        {"task_index": pa.array(list(tasks.values()), pa.int64()),
         "__index_level_0__": pa.array(list(tasks), pa.string())},
    ).replace_schema_metadata({"pandas": json.dumps(pandas_meta)})
    pq.write_table(table, path)
