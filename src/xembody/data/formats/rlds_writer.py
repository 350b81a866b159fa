"""Write RLDS datasets in the TensorFlow Datasets on-disk layout (readable by TFDS itself).

:func:`write_rlds_dataset` writes ``<out_dir>/<name>/<version>/`` with ``features.json`` and
``dataset_info.json`` in the JSON structure TFDS 4.9 writes, and shards
``<name>-<split>.tfrecord-NNNNN-of-NNNNN`` holding one ``tf.train.Example`` per episode,
serialized the way TFDS serializes a ``FeaturesDict`` with a ``steps`` ``Dataset``.

Feature description (the ``features`` argument): a nested dict whose leaves are dicts with a
``"type"`` string; ``"steps"`` (required) is the per-step sequence, every other top-level key is
episode-level::

    {
        "steps": {
            "observation": {
                "image": {"type": "image", "shape": [256, 256, 3], "encoding": "jpeg"},
                "state": {"type": "tensor", "shape": [7], "dtype": "float32"},
            },
            "action": {"type": "tensor", "shape": [7], "dtype": "float32",
                       "doc": "[dx, dy, dz, droll, dpitch, dyaw, gripper]"},
            "reward": {"type": "scalar", "dtype": "float32"},
            "is_first": {"type": "tensor", "shape": [], "dtype": "bool"},
            "language_instruction": {"type": "text"},
        },
        "episode_metadata": {
            "file_path": {"type": "text"},
            "seed": {"type": "scalar", "dtype": "int64"},
        },
    }

Leaf types (TFDS class in brackets):

- ``tensor`` [Tensor]: ``shape`` (list, ``[]`` for a scalar) and ``dtype``: ``bool``, ``int8`` ..
  ``int64``, ``uint8`` .. ``uint32``, ``float16`` / ``float32`` / ``float64`` or ``string``
  (floats are stored as float32 whatever their declared width, as TFDS does);
- ``scalar`` [Scalar]: ``dtype`` as above, shape ``[]``;
- ``text`` [Tensor of dtype string, shape ``[]``, as the Open X-Embodiment datasets declare
  their instructions];
- ``image`` [Image]: ``shape`` ``[H, W, C]`` with C = 1 or 3, uint8, ``encoding`` ``"jpeg"``
  (default, PIL quality 95) or ``"png"``.

Every leaf may carry ``"doc"``: the feature description TFDS shows; a dict gets one from a
``"doc"`` key with a string value (never a feature: features are dicts).

An episode is ``{"steps": {...}, "episode_metadata": {...}}`` (nested dicts or ``"a/b"`` keys):
step values are ``[T, *shape]`` arrays (or lists), strings are ``str`` / ``bytes``; images are
uint8 ``[T, H, W, C]`` arrays, lists of ``[H, W, C]`` arrays, or lists of already-encoded bytes.

Output bytes are a pure function of the inputs (keys serialized in sorted order, PIL's JPEG and
PNG encoders are deterministic), so the same episodes give byte-identical shards.

Crash safety: everything is written into ``<out_dir>/<name>/.<version>.incomplete-<random>``,
renamed to ``<version>`` only when every split is complete. An interrupted write leaves no
``<version>`` folder, and the reader refuses the temporary folder.
"""

from __future__ import annotations

import io
import json
import logging
import os
import re
import secrets
import shutil
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from xembody.atomic import remove_abandoned
from xembody.config import ConfigError
from xembody.data.episode import DataError
from xembody.data.formats.tf_example import (
    BYTES_LIST,
    FLOAT_LIST,
    INT64_LIST,
    Feature,
    serialize_example,
)
from xembody.data.formats.tfds_features import (
    DEFAULT_FILEPATH_TEMPLATE,
    FEATURES_FILE,
    INFO_FILE,
    TENSOR_DTYPES,
    FeatureLeaf,
    parse_features_json,
    shard_file_names,
)
from xembody.data.formats.tfrecord import TFRecordWriter

log = logging.getLogger(__name__)

_TFDS = "tensorflow_datasets.core.features."
_CLASS = {
    "FeaturesDict": _TFDS + "features_dict.FeaturesDict",
    "Dataset": _TFDS + "dataset_feature.Dataset",
    "Tensor": _TFDS + "tensor_feature.Tensor",
    "Scalar": _TFDS + "scalar.Scalar",
    "Image": _TFDS + "image_feature.Image",
}
_NAME_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_SPLIT_RE = re.compile(r"^[A-Za-z0-9_]+$")
_VERSION_RE = re.compile(r"^\d+\.\d+\.\d+$")
JPEG_QUALITY = 95


def _shape_json(shape) -> dict:
    return {"dimensions": [str(int(d)) for d in shape]} if len(shape) else {}


def _leaf_json(spec: Mapping, where: str) -> dict:
    kind = spec["type"]
    known = {"type", "shape", "dtype", "encoding", "doc"}
    if set(spec) - known:
        raise ConfigError(
            f"{where}: unknown keys {sorted(set(spec) - known)}; allowed: {sorted(known)}"
        )
    if kind == "image":
        shape = [int(d) for d in spec.get("shape", ())]
        if len(shape) != 3 or shape[2] not in (1, 3) or min(shape) < 1:
            raise ConfigError(
                f"{where}: image shape must be [H, W, 1 or 3], got {spec.get('shape')}"
            )
        encoding = spec.get("encoding", "jpeg")
        if encoding not in ("jpeg", "png"):
            raise ConfigError(f"{where}: image encoding must be 'jpeg' or 'png', got {encoding!r}")
        if spec.get("dtype", "uint8") != "uint8":
            raise ConfigError(f"{where}: images are uint8, got dtype {spec['dtype']!r}")
        node = {
            "image": {"dtype": "uint8", "encodingFormat": encoding, "shape": _shape_json(shape)},
            "pythonClassName": _CLASS["Image"],
        }
    elif kind in ("tensor", "scalar", "text"):
        dtype = "string" if kind == "text" else spec.get("dtype")
        if dtype not in TENSOR_DTYPES:
            raise ConfigError(f"{where}: dtype must be one of {list(TENSOR_DTYPES)}, got {dtype!r}")
        shape = [int(d) for d in spec.get("shape", ())] if kind == "tensor" else []
        if kind == "tensor" and "shape" not in spec:
            raise ConfigError(f"{where}: a tensor needs 'shape' ([] for a scalar)")
        if any(d < 0 for d in shape):
            raise ConfigError(f"{where}: dimensions must be >= 0, got {shape}")
        node = {
            "pythonClassName": _CLASS["Scalar" if kind == "scalar" else "Tensor"],
            "tensor": {"dtype": dtype, "encoding": "none", "shape": _shape_json(shape)},
        }
    else:
        raise ConfigError(f"{where}: unknown type {kind!r}; expected image, tensor, scalar or text")
    if spec.get("doc"):
        node["description"] = str(spec["doc"])
    return node


def _is_leaf(spec: Any) -> bool:
    return isinstance(spec, Mapping) and isinstance(spec.get("type"), str)


def _dict_json(spec: Mapping, path: str) -> dict:
    children, doc = {}, None
    for name, child in spec.items():
        where = f"features '{path}/{name}'" if path else f"features '{name}'"
        if name == "doc" and isinstance(child, str):  # features are dicts, so this is a doc
            doc = child
        elif not isinstance(name, str) or not name or "/" in name:
            raise ConfigError(f"{where}: feature names must be non-empty strings without '/'")
        elif _is_leaf(child):
            children[name] = _leaf_json(child, where)
        elif isinstance(child, Mapping) and child:
            children[name] = _dict_json(child, f"{path}/{name}" if path else name)
        else:
            raise ConfigError(f"{where}: expected a leaf {{'type': ...}} or a non-empty dict")
    node = {"featuresDict": {"features": children}, "pythonClassName": _CLASS["FeaturesDict"]}
    if doc:
        node["description"] = doc
    return node


def tfds_features_json(features: Mapping) -> dict:
    """The TFDS ``features.json`` tree for a simple feature description (see module doc)."""
    if not isinstance(features, Mapping) or not isinstance(features.get("steps"), Mapping):
        raise ConfigError("features: expected a dict with a 'steps' dict (the step sequence)")
    steps = dict(features["steps"])
    doc = steps.pop("doc", None) if isinstance(steps.get("doc"), str) else None
    if _is_leaf(steps) or not steps:
        raise ConfigError("features 'steps': expected a non-empty dict of step features")
    root = _dict_json({k: v for k, v in features.items() if k != "steps"}, "")
    root["featuresDict"]["features"]["steps"] = {
        "pythonClassName": _CLASS["Dataset"],
        "sequence": {"feature": _dict_json(steps, "steps"), "length": "-1"},
    }
    if doc:
        root["featuresDict"]["features"]["steps"]["description"] = doc
    return root


def _flatten(tree: Mapping, prefix: str = "") -> dict[str, Any]:
    flat = {}
    for key, value in tree.items():
        path = f"{prefix}/{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            flat.update(_flatten(value, path))
        else:
            flat[path] = value
    return flat


def _encode_image(frame, leaf: FeatureLeaf, where: str) -> bytes:

    if isinstance(frame, (bytes, bytearray, memoryview)):
        return bytes(frame)
    array = np.asarray(frame)
    height, width, channels = leaf.shape
    if array.dtype != np.uint8 or array.shape != (height, width, channels):
        raise DataError(
            f"{where}: expected uint8 [{height}, {width}, {channels}] or encoded bytes, "
            f"got {array.dtype} {list(array.shape)}"
        )
    image = Image.fromarray(array[:, :, 0] if channels == 1 else array)
    buffer = io.BytesIO()
    fmt = dict(leaf.extra)["encoding_format"]
    if fmt == "jpeg":
        image.save(buffer, format="JPEG", quality=JPEG_QUALITY)
    else:
        image.save(buffer, format="PNG")
    return buffer.getvalue()


def _leaf_feature(value, leaf: FeatureLeaf, steps: int, where: str) -> Feature:
    """One leaf's value -> the tf.train.Feature TFDS writes for it.

    As in TFDS, floats of any width are stored as a float32 list.
    """
    shape = ((steps,) if leaf.step else ()) + leaf.shape
    if leaf.kind == "image":
        frames = value if leaf.step else [value]  # step counts were checked by the caller
        return Feature(
            BYTES_LIST, [_encode_image(f, leaf, f"{where} frame {t}") for t, f in enumerate(frames)]
        )
    if leaf.list_kind == BYTES_LIST:
        array = np.asarray(value, dtype=object)
        if array.shape != shape:
            raise DataError(
                f"{where}: expected strings of shape {list(shape)}, got {list(array.shape)}"
            )
        items = []
        for item in array.reshape(-1):
            if isinstance(item, str):
                item = item.encode("utf-8")
            if not isinstance(item, bytes):
                raise DataError(f"{where}: expected str or bytes, got {type(item).__name__}")
            items.append(item)
        return Feature(BYTES_LIST, items)
    array = np.asarray(value)
    dtype = np.dtype(leaf.dtype)
    if array.shape != shape:
        raise DataError(f"{where}: expected shape {list(shape)}, got {list(array.shape)}")
    if array.dtype.kind not in "biuf" or not np.can_cast(array.dtype, dtype, "same_kind"):
        raise DataError(f"{where}: cannot store {array.dtype} values as {leaf.dtype}")
    typed = array.astype(dtype)
    if leaf.list_kind == FLOAT_LIST:
        return Feature(FLOAT_LIST, typed.reshape(-1).astype(np.float32))
    if dtype.kind in "iu" and not np.array_equal(typed, array):
        raise DataError(f"{where}: values outside the {leaf.dtype} range")
    return Feature(INT64_LIST, typed.reshape(-1).astype(np.int64))


def _num_steps(value, where: str) -> int:
    try:
        return len(value)
    except TypeError:
        raise DataError(
            f"{where}: expected one value per step, got {type(value).__name__}"
        ) from None


def serialize_episode(episode: Mapping, leaves: list[FeatureLeaf], where: str) -> bytes:
    """One episode dict -> its serialized tf.train.Example, as TFDS writes it.

    ``leaves`` come from :func:`~xembody.data.formats.rlds.parse_features_json`; ``where``
    prefixes error messages (split and episode).
    """
    if not isinstance(episode, Mapping) or not isinstance(episode.get("steps"), Mapping):
        raise DataError(f"{where}: expected a dict with a 'steps' dict")
    flat = _flatten({k: v for k, v in episode.items() if k != "steps"})
    flat.update({f"steps/{k}": v for k, v in _flatten(episode["steps"]).items()})
    declared = {leaf.path for leaf in leaves}
    if unknown := sorted(set(flat) - declared):
        raise DataError(f"{where}: keys not in the features: {unknown}")
    if missing := sorted(declared - set(flat)):
        raise DataError(f"{where}: missing keys {missing}")
    lengths = {
        leaf.path: _num_steps(flat[leaf.path], f"{where}: key '{leaf.path}'")
        for leaf in leaves
        if leaf.step
    }
    steps = next(iter(lengths.values()))
    if wrong := {k: n for k, n in lengths.items() if n != steps}:
        raise DataError(
            f"{where}: step fields disagree on the number of steps: "
            f"{steps} in '{next(iter(lengths))}' but {wrong}"
        )
    if steps == 0:
        raise DataError(f"{where}: episode has no steps")
    features = {
        leaf.path: _leaf_feature(flat[leaf.path], leaf, steps, f"{where}: key '{leaf.path}'")
        for leaf in leaves
    }
    return serialize_example(features)


def _dataset_info(name, version, description, citation, homepage, release_notes, splits) -> dict:
    return {
        "citation": citation,
        "description": description,
        "fileFormat": "tfrecord",
        "location": {"urls": [homepage] if homepage else []},
        "moduleName": __name__,
        "name": name,
        "releaseNotes": {version: release_notes},
        "splits": [
            {
                "filepathTemplate": DEFAULT_FILEPATH_TEMPLATE,
                "name": split,
                "numBytes": str(num_bytes),
                "shardLengths": [str(n) for n in lengths],
            }
            for split, (lengths, num_bytes) in splits.items()
        ],
        "version": version,
    }


def _write_json(path: Path, data: dict, indent: int) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(
        json.dumps(data, indent=indent, sort_keys=True, ensure_ascii=False), encoding="utf-8"
    )
    os.replace(tmp, path)


def _write_split(
    folder: Path,
    name: str,
    split: str,
    episodes: Iterable[Mapping],
    leaves: list[FeatureLeaf],
    per_shard: int,
) -> tuple[list[int], int]:
    """Write one split's shards; return (episodes per shard, payload bytes)."""
    parts: list[Path] = []
    lengths: list[int] = []
    num_bytes = 0
    writer = None
    try:
        for index, episode in enumerate(episodes):
            if writer is None or writer.num_records == per_shard:
                if writer is not None:
                    writer.close()
                    lengths.append(writer.num_records)
                parts.append(folder / f".{name}-{split}.part-{len(parts):05d}")
                writer = TFRecordWriter(parts[-1])
            payload = serialize_episode(episode, leaves, f"split '{split}' episode {index}")
            writer.write(payload)
            num_bytes += len(payload)
        if writer is None:
            raise DataError(f"split '{split}': no episodes")
        writer.close()
        lengths.append(writer.num_records)
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    for part, final in zip(parts, shard_file_names(name, split, len(parts))):
        os.replace(part, folder / final)
    return lengths, num_bytes


def write_rlds_dataset(
    out_dir: str | Path,
    name: str,
    version: str,
    features: Mapping,
    episodes_by_split: Mapping[str, Iterable[Mapping]],
    *,
    description: str = "",
    episodes_per_shard: int = 100,
    citation: str = "",
    homepage: str = "",
    release_notes: str = "Initial release.",
    overwrite: bool = False,
) -> Path:
    """Write an RLDS dataset that ``tfds.builder_from_directory`` and :class:`RldsReader` read.

    Args:
        out_dir: data dir; the dataset goes to ``out_dir/name/version``.
        name: dataset name, snake_case (``sim_widowx_cluttered_grasp``).
        version: ``"X.Y.Z"``.
        features: the feature description (module doc).
        episodes_by_split: ``split -> iterable of episode dicts``; iterables are consumed
            lazily, one episode in memory at a time. Episodes keep their order.
        description, citation, homepage, release_notes: written to ``dataset_info.json``.
        episodes_per_shard: episodes per ``.tfrecord`` shard.
        overwrite: replace an existing ``out_dir/name/version``; otherwise refuse.

    Returns:
        The finished ``out_dir/name/version`` folder.

    Raises:
        ConfigError: bad name, version, split name or feature description.
        DataError: an episode that does not match the features (names split, episode and key).
        FileExistsError: the version folder exists and ``overwrite`` is False.
    """
    if not _NAME_RE.match(name):
        raise ConfigError(f"name: expected snake_case ([a-z][a-z0-9_]*), got {name!r}")
    if not _VERSION_RE.match(version):
        raise ConfigError(f"version: expected 'X.Y.Z', got {version!r}")
    if episodes_per_shard < 1:
        raise ConfigError(f"episodes_per_shard: expected >= 1, got {episodes_per_shard}")
    if not episodes_by_split:
        raise ConfigError("episodes_by_split: no splits")
    for split in episodes_by_split:
        if not _SPLIT_RE.match(split):
            raise ConfigError(f"episodes_by_split: split names are [A-Za-z0-9_]+, got {split!r}")
    tree = tfds_features_json(features)
    leaves = parse_features_json(tree, "features")
    final = Path(out_dir) / name / version
    if final.exists() and not overwrite:
        raise FileExistsError(f"{final}: already exists (pass overwrite=True to replace it)")
    final.parent.mkdir(parents=True, exist_ok=True)
    # not tempfile.mkdtemp: its 0700 mode would survive the rename; mkdir honours the umask
    for left in remove_abandoned(final.parent, f".{version}.incomplete-*"):
        log.info("removed %s, left by a killed write", left)
    work = final.parent / f".{version}.incomplete-{os.getpid()}-{secrets.token_hex(6)}"
    work.mkdir()
    try:
        splits = {
            split: _write_split(work, name, split, episodes, leaves, episodes_per_shard)
            for split, episodes in episodes_by_split.items()
        }
        # the two JSON files last: a folder without them is never mistaken for a dataset
        _write_json(work / FEATURES_FILE, tree, indent=4)
        _write_json(
            work / INFO_FILE,
            _dataset_info(name, version, description, citation, homepage, release_notes, splits),
            indent=2,
        )
        if final.exists():
            if not overwrite:
                raise FileExistsError(f"{final}: appeared while writing; not replaced")
            old = final.parent / f".{version}.replaced-{secrets.token_hex(6)}"
            os.replace(final, old)
            os.replace(work, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(work, final)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return final
