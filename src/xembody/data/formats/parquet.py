"""Parquet access for the LeRobot reader and writer (pyarrow, an optional dependency).

- :func:`pyarrow_modules`: ``(pyarrow, pyarrow.parquet)``; DataError naming the extra to
  install when pyarrow is missing.
- :func:`open_parquet`: the opened ``ParquetFile`` of a path, cached per process (at most
  :data:`MAX_OPEN_PARQUET`, re-opened after a fork).
- :func:`read_index_range`: the rows whose ``index`` column is in ``[start, stop)``, reading
  only the row groups that hold them.
- :func:`column_to_numpy`: an arrow column of T rows -> numpy ``[T, *shape]`` of the declared
  dtype, checking nulls, list lengths and the declared shape.

Every error is a :class:`~xembody.data.episode.DataError` naming the file (or ``where``).
"""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from xembody.data.episode import DataError


def pyarrow_modules():
    """``(pyarrow, pyarrow.parquet)``; DataError when pyarrow is not installed."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # optional dependency (extra "lerobot")
        raise DataError("reading LeRobot datasets needs pyarrow: pip install 'xembody[lerobot]'") from exc
    return pa, pq


# ---------------------------------------------------------------- per-process parquet cache

_PARQUET: OrderedDict[str, Any] = OrderedDict()
_PARQUET_LOCK = threading.Lock()
_PARQUET_PID = os.getpid()
MAX_OPEN_PARQUET = 8


def open_parquet(path: Path):
    """The opened ``pyarrow.parquet.ParquetFile`` of ``path`` (cached per process)."""
    global _PARQUET_PID
    _, pq = pyarrow_modules()
    with _PARQUET_LOCK:
        if os.getpid() != _PARQUET_PID:
            _PARQUET.clear()  # forked worker: re-open rather than share the parent's handles
            _PARQUET_PID = os.getpid()
        key = str(path)
        pf = _PARQUET.get(key)
        if pf is None:
            if not path.is_file():
                raise DataError(f"{path}: parquet file does not exist")
            try:
                pf = pq.ParquetFile(path)
            except Exception as exc:  # pyarrow raises ArrowInvalid / OSError on bad files
                raise DataError(f"{path}: cannot open parquet file: {exc}") from exc
            _PARQUET[key] = pf
            while len(_PARQUET) > MAX_OPEN_PARQUET:
                _PARQUET.popitem(last=False)
        _PARQUET.move_to_end(key)
        return pf


def read_index_range(path: Path, start: int, stop: int, columns: list[str], where: str):
    """Rows of ``path`` whose ``index`` column is in ``[start, stop)``, as a pyarrow Table.

    Only the row groups whose ``index`` statistics overlap the range are read (all row groups'
    ``index`` column when the file has no statistics).
    """
    import pyarrow.compute as pc

    pf = open_parquet(path)
    names = pf.schema_arrow.names
    if "index" not in names:
        raise DataError(f"{path}: no 'index' column ({where})")
    missing = [c for c in columns if c not in names]
    if missing:
        raise DataError(f"{path}: missing column(s) {missing} ({where}); file has {names}")
    md = pf.metadata
    # Statistics are per leaf column (a struct or list column has several), so find it by path.
    col = next(j for j in range(md.num_columns) if md.schema.column(j).path == "index")
    groups = []
    for g in range(md.num_row_groups):
        stats = md.row_group(g).column(col).statistics
        if stats is None or not stats.has_min_max:
            groups = None
            break
        if stats.max >= start and stats.min < stop:
            groups.append(g)
    if groups is None:
        index = pf.read(columns=["index"]).column("index").to_numpy()
        bounds = np.cumsum([0] + [md.row_group(g).num_rows for g in range(md.num_row_groups)])
        rows = np.flatnonzero((index >= start) & (index < stop))
        groups = sorted({int(np.searchsorted(bounds, r, side="right") - 1) for r in rows})
    wanted = list(dict.fromkeys([*columns, "index"]))
    try:
        table = pf.read_row_groups(groups, columns=wanted)
    except Exception as exc:
        raise DataError(f"{path}: cannot read row groups {groups} ({where}): {exc}") from exc
    index = table.column("index")
    return table.filter(pc.and_(pc.greater_equal(index, start), pc.less(index, stop)))


# ---------------------------------------------------------------- column conversion


def numpy_dtype(name: str, where: str) -> np.dtype:
    """``np.dtype(name)``; DataError naming ``where`` for a name numpy does not know."""
    try:
        return np.dtype(name)
    except TypeError:
        raise DataError(f"{where}: unknown dtype '{name}'") from None


def column_to_numpy(column, feature: Mapping, where: str) -> np.ndarray:
    """Convert a pyarrow column of ``T`` rows to numpy ``[T, *shape]`` of the declared dtype.

    Scalar columns give ``[T]``; (nested, fixed or variable size) list columns give
    ``[T, *feature["shape"]]`` after checking that the element count matches.
    """
    pa, _ = pyarrow_modules()
    arr = column.combine_chunks() if hasattr(column, "combine_chunks") else column
    dtype = feature.get("dtype")
    if arr.null_count:
        raise DataError(f"{where}: {arr.null_count} null values")
    if dtype == "string":
        return np.array(arr.to_pylist(), dtype=object)
    n = len(arr)
    values, inner = arr, []
    while pa.types.is_list(values.type) or pa.types.is_large_list(values.type) or \
            pa.types.is_fixed_size_list(values.type):
        if pa.types.is_fixed_size_list(values.type):
            inner.append(values.type.list_size)
        else:
            import pyarrow.compute as pc

            lengths = np.unique(pc.list_value_length(values).to_numpy(zero_copy_only=False))
            if len(lengths) > 1:
                raise DataError(f"{where}: rows hold lists of different lengths {lengths.tolist()}")
            inner.append(int(lengths[0]) if len(lengths) else 0)
        values = values.flatten()
        if values.null_count:
            raise DataError(f"{where}: {values.null_count} null list elements")
    try:
        out = values.to_numpy(zero_copy_only=False).astype(numpy_dtype(dtype, where), copy=False)
    except (ValueError, TypeError) as exc:  # e.g. strings in a float32 column
        raise DataError(f"{where}: declared dtype {dtype} but the column holds {values.type} "
                        f"values that do not convert ({exc})") from None
    if not inner:
        return out
    shape = tuple(int(s) for s in feature.get("shape", inner))
    if math.prod(shape) != math.prod(inner):
        raise DataError(
            f"{where}: declared shape {list(shape)} but rows hold {math.prod(inner)} values "
            f"(nested as {inner})"
        )
    return out.reshape((n, *shape))


def step_shape(arrow_type, feature: Mapping) -> tuple[int, ...]:
    """A column's per-row shape: the feature's declared ``shape`` for list columns, ``()``
    for scalar ones."""
    pa, _ = pyarrow_modules()
    if pa.types.is_list(arrow_type) or pa.types.is_large_list(arrow_type) or \
            pa.types.is_fixed_size_list(arrow_type):
        return tuple(int(s) for s in feature.get("shape", ()))
    return ()
