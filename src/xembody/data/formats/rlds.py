"""RLDS datasets in the TensorFlow Datasets on-disk layout, read without TensorFlow.

A dataset version folder ``<name>/<version>/`` (as TFDS writes it, and as the Open X-Embodiment
datasets are published) holds::

    dataset_info.json     splits, with the episodes per shard (``shardLengths``)
    features.json         the feature tree: FeaturesDict / Dataset (the steps) / Tensor / Image
    <name>-<split>.tfrecord-00000-of-000NN   one tf.train.Example per episode

Inside a record every leaf of the feature tree is one key, its path joined with ``/``. Step fields
hold the T steps concatenated (float32 as a float list of T x prod(shape) values; bool and
integers as an int64 list; strings and encoded images as a bytes list of T x prod(shape)
entries); episode-level fields hold prod(shape) values.

Episodes are listed in TFDS's own order with ``shuffle_files=False``: shards in numeric order,
records in file order. ``episode_id`` is ``"<split>/<position:05d>"`` where the position counts
every record of the split as ``dataset_info.json`` declares them, so ids stay stable even when
``skip_bad`` drops a corrupt record.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from xembody.data.episode import (
    DataError,
    EncodedFrames,
    Episode,
    EpisodeRef,
    FeatureInfo,
)
from xembody.data.formats.base import DatasetReader
from xembody.data.formats.tf_example import (
    BYTES_LIST,
    FLOAT_LIST,
    INT64_LIST,
    RawFeature,
    parse_example_lazy,
)
from xembody.data.formats.tfds_features import (
    FEATURES_FILE,
    IMAGE_DTYPES,
    INFO_FILE,
    TENSOR_DTYPES,
    FeatureLeaf,
    TfdsImageFrames,
    is_unfinished_write,
    parse_features_json,
    shard_file_names,
)
from xembody.data.formats.tfrecord import HEADER_SIZE, iter_indexed_records, read_record_at

# episode cameras whose frame positions a reader keeps (16 bytes a frame: ~40 MB for 65,536
# episodes of 40 steps); the oldest is forgotten first
FRAME_SPANS_KEPT = 65_536
_PREFERRED_COUNT = {FLOAT_LIST: 0, INT64_LIST: 1, BYTES_LIST: 2}  # cheapest value count first

CAMERA_EXPECTED = "a uint8 Image feature [H, W, 3] (JPEG or PNG) for a camera"
STEP_EXPECTED = ("a Tensor / Scalar / Text feature with encoding 'none', a static shape and one of "
                 f"the dtypes {', '.join(TENSOR_DTYPES)}")


class _FileSlices:
    """The encoded frames of one episode camera as ``(start, stop)`` byte spans of a shard file:
    ``len`` and ``[t]`` (bytes), each read with one ``pread``."""

    def __init__(self, path: Path, spans: np.ndarray, fingerprint: tuple[int, int], where: str):
        self._path, self._spans, self._fingerprint, self._where = path, spans, fingerprint, where

    def __len__(self) -> int:
        return len(self._spans)

    def __getitem__(self, t: int) -> bytes:
        start, stop = (int(v) for v in self._spans[t])
        try:
            fd = os.open(self._path, os.O_RDONLY)
        except OSError as exc:
            raise DataError(f"{self._where} frame {t}: cannot open {self._path}: {exc}") from exc
        try:
            stat = os.fstat(fd)
            if (stat.st_size, stat.st_mtime_ns) != self._fingerprint:
                raise DataError(f"{self._path}: changed on disk after this process read it "
                                f"(size {self._fingerprint[0]} -> {stat.st_size} bytes); "
                                f"frame {t} of {self._where} is not read from the new file")
            data = os.pread(fd, stop - start, start)
        finally:
            os.close(fd)
        if len(data) != stop - start:
            raise DataError(f"{self._where} frame {t}: {len(data)} of {stop - start} bytes at "
                            f"offset {start} of {self._path}")
        return data


class _Fields(dict):
    """Episode fields (``steps`` / ``metadata``): a key of a feature the reader left out raises a
    DataError saying why (file, key, what was expected) instead of a bare "missing" KeyError."""

    def __init__(self, unused: dict[str, str]):
        super().__init__()
        self.unused = unused

    def __missing__(self, key):
        if key in self.unused:
            raise DataError(self.unused[key])
        raise KeyError(key)


class _Cameras(_Fields):
    """``Episode.images``: asking whether an unused image (float32 depth, an unreadable
    feature) is a camera raises its DataError, so a spec naming it fails with the reason."""

    def __contains__(self, key) -> bool:
        if not dict.__contains__(self, key) and key in self.unused:
            raise DataError(self.unused[key])
        return dict.__contains__(self, key)


@dataclass(frozen=True)
class _Split:
    name: str
    shards: tuple[str, ...]  # file names relative to the dataset folder
    lengths: tuple[int, ...]  # episodes per shard, as declared


class RldsReader(DatasetReader):
    """Reader of RLDS datasets in the TFDS layout (``<name>/<version>/``), without TensorFlow.

    ``splits()`` lists every episode as an :class:`EpisodeRef` whose ``locator`` is
    ``(shard file name, byte offset of the record, record index in the shard)``; indexing reads
    every record once (to check it and count its steps) but decodes no image.
    ``read(ref)`` returns an :class:`Episode`:

    - ``steps``: every step field, key without the steps prefix (``action``,
      ``observation/state``, ``is_first``...), as ``[T, *shape]`` arrays of the declared dtype
      (bool, int32, float32...; strings as ``object`` arrays of ``str``);
    - ``images``: every Image step feature as :class:`EncodedFrames` (still JPEG/PNG bytes);
    - ``metadata``: every episode-level field by full path (``episode_metadata/file_path``) as a
      Python scalar / ``str`` (numpy array for non-scalar shapes);
    - ``language``: the first step of the step text field named ``language_instruction`` (or
      ending in ``natural_language_instruction`` / ``language_instruction``); ``None`` when
      there is none or it is empty.
    """

    format: ClassVar[str] = "rlds"

    def __init__(self, path: str | Path, *, skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if is_unfinished_write(self.path):
            raise DataError(f"{self.path}: an unfinished (interrupted or ongoing) write; not read")
        features_path, info_path = self.path / FEATURES_FILE, self.path / INFO_FILE
        self._features_path = features_path
        # (shard name, record offset, feature path) -> (file spans [T, 2], (size, mtime_ns))
        self._frame_spans: OrderedDict[tuple, tuple[np.ndarray, tuple[int, int]]] = OrderedDict()
        self._all_leaves = parse_features_json(_load_json(features_path), str(features_path))
        # the leaves every record is checked and read for; unreadable ones are only reported
        self._leaves = [leaf for leaf in self._all_leaves if leaf.readable]
        countable = [leaf for leaf in self._leaves if leaf.step and leaf.size > 0]
        if not countable:
            raise DataError(f"{features_path}: no step field to count the steps of an episode by")
        # T is counted from a per-step scalar (its count is T itself, so a damaged vector field
        # is reported as that field's fault) whose values are cheapest to count
        self._count_leaf = min(
            countable, key=lambda leaf: (leaf.size != 1, _PREFERRED_COUNT[leaf.list_kind])
        )
        info = _load_json(info_path)
        self.name = str(info.get("name") or self.path.parent.name)
        self.version = str(info.get("version") or self.path.name)
        file_format = info.get("fileFormat") or "tfrecord"
        if file_format != "tfrecord":
            raise DataError(f"{info_path}: unsupported fileFormat '{file_format}' (only tfrecord)")
        self._splits_info = []
        for i, split in enumerate(info.get("splits") or []):
            where = f"{info_path}: splits[{i}]"
            try:
                name = str(split["name"])
                lengths = tuple(int(n) for n in split["shardLengths"])
            except (KeyError, TypeError, ValueError) as exc:
                raise DataError(f"{where}: expected 'name' and 'shardLengths' ({exc!r})") from None
            names = shard_file_names(self.name, name, len(lengths), split.get("filepathTemplate"))
            self._splits_info.append(_Split(name, tuple(names), lengths))
        if not self._splits_info:
            raise DataError(f"{info_path}: no splits")
        self._index: dict[str, list[EpisodeRef]] | None = None

    @classmethod
    def can_read(cls, path: Path) -> bool:
        path = Path(path)
        return (
            path.is_dir()
            and not is_unfinished_write(path)
            and (path / FEATURES_FILE).is_file()
            and (path / INFO_FILE).is_file()
        )

    def features(self) -> dict[str, FeatureInfo]:
        """Every feature of features.json; those left out of episodes carry
        ``extra["status"] == "unused"`` and ``extra["unused_reason"]``."""
        return {leaf.path: leaf.info() for leaf in self._all_leaves}

    def unused_features(self) -> dict[str, str]:
        """Record key -> why it is not in :class:`Episode` (see :attr:`FeatureLeaf.unused`)."""
        return {leaf.path: leaf.unused for leaf in self._all_leaves if leaf.unused}

    def _unused_message(self, leaf: FeatureLeaf, where: str, expected: str) -> str:
        declared = f"a {leaf.dtype} {leaf.tfds_class} {list(leaf.shape)}"
        return (f"{where}: key '{leaf.path}': the dataset declares {declared} in "
                f"{self._features_path}, which is {leaf.unused}; expected {expected}")

    def data_files(self) -> list[Path]:
        files = [self.path / FEATURES_FILE, self.path / INFO_FILE]
        for split in self._splits_info:
            files += [self.path / shard for shard in split.shards if (self.path / shard).is_file()]
        return files

    # -- indexing ------------------------------------------------------------------------------

    def splits(self) -> dict[str, list[EpisodeRef]]:
        if self._index is None:
            self._index = {split.name: self._index_split(split) for split in self._splits_info}
        return self._index

    def _index_split(self, split: _Split) -> list[EpisodeRef]:
        refs: list[EpisodeRef] = []
        first_position = 0
        for shard, declared in zip(split.shards, split.lengths):
            path = self.path / shard
            if not path.is_file():
                self._bad(f"{path}: shard file missing (dataset_info.json lists it)")
                first_position += declared
                continue
            records = 0
            skips_before = len(self.skips)
            for index, offset, payload in iter_indexed_records(
                path, skip_bad=self.skip_bad, skips=self.skips
            ):
                records = index + 1
                where = _where(path, index, offset)
                if index >= declared:
                    self._bad(
                        f"{where}: more records than the {declared} dataset_info.json "
                        "declares for this shard"
                    )
                    continue
                try:
                    counts = {leaf.path: raw.count() for leaf, raw in self._located(payload, where)}
                    length = self._check_counts(counts, where)
                except DataError as exc:
                    self._bad(str(exc))
                    continue
                position = first_position + index
                refs.append(
                    EpisodeRef(
                        split.name,
                        position,
                        f"{split.name}/{position:05d}",
                        length,
                        (shard, offset, index),
                    )
                )
            if records < declared and len(self.skips) == skips_before:
                self._bad(f"{path}: {records} records, dataset_info.json declares {declared}")
            first_position += declared
        return refs

    def _bad(self, message: str) -> None:
        if not self.skip_bad:
            raise DataError(message)
        self.skips.skip(message)

    def _located(self, payload: bytes, where: str) -> list[tuple[FeatureLeaf, RawFeature]]:
        """Every declared leaf with its raw feature; checks presence and list kind."""
        raw = parse_example_lazy(payload, where)
        out = []
        for leaf in self._leaves:
            feature = raw.get(leaf.path)
            if feature is None:
                raise DataError(f"{where}: key '{leaf.path}' missing (features.json declares it)")
            if feature.kind != leaf.list_kind:
                raise DataError(
                    f"{where}: key '{leaf.path}': stored as {feature.kind}, expected "
                    f"{leaf.list_kind} for a {leaf.dtype} {leaf.kind}"
                )
            out.append((leaf, feature))
        return out

    def _check_counts(self, counts: dict[str, int], where: str) -> int:
        """Check every leaf's value count against T x prod(shape); return T (steps)."""
        ref = self._count_leaf
        steps, rest = divmod(counts[ref.path], ref.size)
        if rest:
            raise DataError(
                f"{where}: key '{ref.path}': {counts[ref.path]} values, not a multiple of "
                f"prod(shape {list(ref.shape)}) = {ref.size}"
            )
        for leaf in self._leaves:
            expected = steps * leaf.size if leaf.step else leaf.size
            if counts[leaf.path] != expected:
                what = f"{steps} steps x {leaf.size}" if leaf.step else f"shape {list(leaf.shape)}"
                raise DataError(
                    f"{where}: key '{leaf.path}': {counts[leaf.path]} values, expected {expected} "
                    f"({what}; steps counted from '{ref.path}')"
                )
        return steps

    # -- reading -------------------------------------------------------------------------------

    def _locate(self, ref: EpisodeRef) -> tuple[Path, int, int | None]:
        """(shard path, byte offset of the record, record index or None) of ``ref``."""
        try:
            shard, offset, index = ref.locator[0], int(ref.locator[1]), ref.locator[2:3]
        except (IndexError, TypeError, ValueError):
            raise DataError(
                f"{self.path}: episode {ref.episode_id}: bad locator {ref.locator!r} "
                "(expected (shard file, byte offset[, record index]))"
            ) from None
        return self.path / shard, offset, (int(index[0]) if index else None)

    def _record(self, ref: EpisodeRef) -> tuple[bytes, str]:
        """The episode's record payload and its location string for error messages."""
        path, offset, index = self._locate(ref)
        return read_record_at(path, offset, index=index), _where(path, index, offset)

    def read_camera(self, ref: EpisodeRef, camera: str) -> EncodedFrames:
        """The JPEG/PNG bytes of one step image feature; no other feature of the record is
        decoded. ``camera`` is the step key (``observation/image_0``).

        The first call for an episode's camera reads and CRC-checks the whole record and keeps
        where each frame's bytes lie in the shard file (16 bytes a frame, up to
        :data:`FRAME_SPANS_KEPT` episode cameras a process); later calls return frames that
        read only the bytes of the frames asked for, which is what a sampler drawing one or
        two frames of a random episode per sample needs. Such a frame read checks that the
        file still has the size and modification time it had (DataError naming the file if
        not), as the record's CRC is not read again.
        """
        leaf = self._camera_leaf(ref, camera)
        path, offset, index = self._locate(ref)
        key = (path.name, offset, leaf.path)
        located = self._frame_spans.get(key)
        where = f"{_where(path, index, offset)} key '{leaf.path}'"
        if located is not None:
            self._frame_spans.move_to_end(key)
            return EncodedFrames(_FileSlices(path, *located, where), where)
        payload, record_where = self._record(ref)
        in_payload = self._step_spans(payload, leaf, ref, record_where)
        values = [payload[start:stop] for start, stop in in_payload]
        stat = path.stat()
        spans = np.asarray(in_payload, dtype=np.int64).reshape(-1, 2)
        spans += offset + HEADER_SIZE  # payload positions -> file positions
        self._frame_spans[key] = (spans, (stat.st_size, stat.st_mtime_ns))
        while len(self._frame_spans) > FRAME_SPANS_KEPT:
            self._frame_spans.popitem(last=False)
        return EncodedFrames(values, where)

    def _camera_leaf(self, ref: EpisodeRef, camera: str) -> FeatureLeaf:
        leaf = next((leaf for leaf in self._leaves if leaf.camera and leaf.key == camera), None)
        if leaf is not None:
            return leaf
        path, offset, index = self._locate(ref)
        where = _where(path, index, offset)
        unused = next((leaf for leaf in self._all_leaves
                       if leaf.step and leaf.unused and leaf.key == camera), None)
        if unused is not None:
            raise DataError(self._unused_message(unused, f"{where}: episode {ref.episode_id}",
                                                 CAMERA_EXPECTED))
        cameras = sorted(leaf.key for leaf in self._leaves if leaf.camera)
        raise DataError(f"{where}: episode {ref.episode_id}: key '{camera}': missing camera; "
                        f"available: {cameras}")

    def read_image_feature(self, ref: EpisodeRef, key: str) -> TfdsImageFrames:
        """Any Image step feature (``key`` without the steps prefix, e.g.
        ``"observation/image_with_depth"``), decoded on request as TFDS decodes it: float32
        depth maps and uint16 images included (see :func:`decode_tfds_image`)."""
        payload, where = self._record(ref)
        leaf = next((leaf for leaf in self._all_leaves
                     if leaf.step and leaf.kind == "image" and leaf.key == key), None)
        if leaf is None or not leaf.readable:
            if leaf is not None:
                raise DataError(self._unused_message(
                    leaf, f"{where}: episode {ref.episode_id}",
                    f"an Image of dtype {'/'.join(IMAGE_DTYPES)} and shape [H, W, C]"))
            images = sorted(leaf.key for leaf in self._leaves if leaf.step and leaf.kind == "image")
            raise DataError(f"{where}: episode {ref.episode_id}: key '{key}': no Image step "
                            f"feature of that name; image features: {images}")
        frames = [payload[start:stop] for start, stop in
                  self._step_spans(payload, leaf, ref, where)]
        return TfdsImageFrames(frames, leaf, f"{where} key '{leaf.path}'")

    @staticmethod
    def _step_spans(payload: bytes, leaf: FeatureLeaf, ref: EpisodeRef,
                    where: str) -> list[tuple[int, int]]:
        """``(start, stop)`` in ``payload`` of each frame of image feature ``leaf`` (parsing
        only that feature); DataError when it is missing, of another kind, or not one per step."""
        feature = parse_example_lazy(payload, where).get(leaf.path)
        if feature is None:
            raise DataError(f"{where}: key '{leaf.path}' missing (features.json declares it)")
        if feature.kind != leaf.list_kind:
            raise DataError(f"{where}: key '{leaf.path}': stored as {feature.kind}, expected "
                            f"{leaf.list_kind} for a {leaf.dtype} {leaf.kind}")
        spans = feature.byte_spans()
        if len(spans) != ref.length:
            raise DataError(f"{where}: key '{leaf.path}': {len(spans)} frames, the index says "
                            f"{ref.length} steps (was the file rewritten after indexing?)")
        return spans

    def read(self, ref: EpisodeRef) -> Episode:
        payload, where = self._record(ref)
        values = {leaf.path: raw.values() for leaf, raw in self._located(payload, where)}
        length = self._check_counts({key: len(v) for key, v in values.items()}, where)
        if length != ref.length:
            raise DataError(
                f"{where}: {length} steps, the index says {ref.length} (was the file "
                "rewritten after indexing?)"
            )
        ep_where = f"{where}: episode {ref.episode_id}"
        steps = _Fields({leaf.key: self._unused_message(leaf, ep_where, STEP_EXPECTED)
                         for leaf in self._all_leaves if leaf.step and leaf.unused})
        images = _Cameras({leaf.key: self._unused_message(leaf, ep_where, CAMERA_EXPECTED)
                           for leaf in self._all_leaves if leaf.step and leaf.unused})
        metadata = _Fields({leaf.key: self._unused_message(leaf, ep_where, STEP_EXPECTED)
                            for leaf in self._all_leaves if not leaf.step and leaf.unused})
        for leaf in self._leaves:
            value = values[leaf.path]
            if leaf.unused:  # a float32 / uint16 image: read_image_feature decodes it
                continue
            if leaf.kind == "image":
                if leaf.step:
                    images[leaf.key] = EncodedFrames(value, f"{where} key '{leaf.path}'")
                else:  # an episode-level image stays encoded
                    metadata[leaf.key] = value[0]
                continue
            array = _to_array(value, leaf, f"{where}: key '{leaf.path}'")
            if leaf.step:
                steps[leaf.key] = array.reshape((length,) + leaf.shape)
            elif leaf.shape:
                metadata[leaf.key] = array.reshape(leaf.shape)
            else:
                metadata[leaf.key] = (
                    array[0].item() if isinstance(array[0], np.generic) else array[0]
                )
        return Episode(
            episode_id=ref.episode_id,
            split=ref.split,
            length=length,
            steps=steps,
            images=images,
            metadata=metadata,
            source=where,
            language=_language(steps),
        )


def _where(path: Path, index: int | None, offset: int) -> str:
    record = f"record {index}" if index is not None else "record"
    return f"{path}#{record} (offset {offset})"


def _load_json(path: Path) -> dict:
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except FileNotFoundError:
        raise DataError(f"{path}: missing (an RLDS/TFDS dataset folder needs it)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: cannot read JSON: {exc}") from None
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected a JSON object at the top level")
    return data


def _to_array(values, leaf: FeatureLeaf, where: str) -> np.ndarray:
    """Decoded list values -> flat numpy array of the leaf's dtype (a fresh, writable copy)."""
    if leaf.list_kind == BYTES_LIST:
        out = np.empty(len(values), dtype=object)
        try:
            out[:] = [v.decode("utf-8") for v in values]
        except UnicodeDecodeError as exc:
            raise DataError(f"{where}: string is not valid UTF-8: {exc}") from None
        return out
    dtype = np.dtype(leaf.dtype)
    if leaf.list_kind == INT64_LIST and dtype != np.int64 and dtype != np.bool_ and len(values):
        info = np.iinfo(dtype)
        if values.min() < info.min or values.max() > info.max:
            raise DataError(
                f"{where}: values outside the {leaf.dtype} range [{values.min()}, {values.max()}]"
            )
    return values.astype(dtype)


def _language(steps: dict[str, np.ndarray]) -> str | None:
    def rank(key: str) -> tuple[int, str]:
        if key == "language_instruction":
            return 0, key
        return (1 if key.endswith("natural_language_instruction") else 2), key

    keys = sorted(
        (
            k
            for k, v in steps.items()
            if k.endswith("language_instruction") and v.dtype == object and v.ndim == 1
        ),
        key=rank,
    )
    if not keys or len(steps[keys[0]]) == 0:
        return None
    return steps[keys[0]][0] or None
