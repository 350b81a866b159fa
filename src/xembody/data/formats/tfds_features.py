"""The TFDS side of an RLDS dataset folder: its feature tree, its shard names, its images.

- :func:`parse_features_json` flattens ``features.json`` (FeaturesDict / Dataset / Tensor /
  Image / Text / ClassLabel) into :class:`FeatureLeaf` records, one per tf.train.Example key;
  a feature this package cannot decode becomes a leaf with ``readable=False`` and the reason.
- :func:`shard_file_names` gives the shard files of a split (``filepathTemplate``).
- :func:`decode_tfds_image` decodes one frame of an ``Image`` feature as TFDS does (uint8,
  uint16, float32); :class:`TfdsImageFrames` holds the encoded frames of one such feature.

Errors are :class:`~xembody.data.episode.DataError` naming the file or feature. The reader
(:mod:`xembody.data.formats.rlds`) and the writer (:mod:`xembody.data.formats.rlds_writer`)
share these.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, UnidentifiedImageError

from xembody.data.episode import MAX_FRAME_PIXELS, DataError, EncodedFrames, FeatureInfo
from xembody.data.formats.tf_example import BYTES_LIST, FLOAT_LIST, INT64_LIST

FEATURES_FILE = "features.json"
INFO_FILE = "dataset_info.json"
DEFAULT_FILEPATH_TEMPLATE = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"

_INT_DTYPES = ("bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32")
_FLOAT_DTYPES = ("float16", "float32", "float64")
TENSOR_DTYPES = _INT_DTYPES + _FLOAT_DTYPES + ("string",)  # the Tensor dtypes this reader decodes


def is_unfinished_write(path: Path) -> bool:
    """True for the temporary folders a writer renames into place only when it finishes."""
    return ".incomplete" in path.name or path.name.startswith("incomplete.")


@dataclass(frozen=True)
class FeatureLeaf:
    """One leaf of a TFDS feature tree: one key of every tf.train.Example record.

    Attributes:
        path: the record key, e.g. ``"steps/observation/image_0"``.
        key: the key in :class:`Episode`: for step fields ``path`` without the steps prefix
            (``"observation/image_0"``), for episode-level fields ``path`` itself.
        step: whether the field has one value per step.
        kind: ``"tensor"``, ``"image"`` or ``"text"``.
        dtype: numpy dtype name, or ``"string"`` for text.
        shape: per-step (or per-episode) shape; images may have ``-1`` dimensions.
        tfds_class: the TFDS feature class name (``Tensor``, ``Scalar``, ``Image``, ``Text``...).
        extra: ``encoding_format`` of images, ``description`` when features.json has one.
        unused: why the reader leaves this feature out of :class:`Episode` (``""`` when it is
            read): a float32 / uint16 Image (not a camera; decoded on request with
            :meth:`RldsReader.read_image_feature`) or a feature this reader cannot decode.
        readable: False for a feature this reader cannot decode at all (``kind`` and ``dtype``
            then say what features.json declares, as far as it says).
    """

    path: str
    key: str
    step: bool
    kind: str
    dtype: str
    shape: tuple[int, ...]
    tfds_class: str
    extra: tuple[tuple[str, str], ...] = ()
    unused: str = ""
    readable: bool = True

    @property
    def size(self) -> int:
        """Values per step (per episode for episode-level fields); 1 for an image."""
        return 1 if self.kind == "image" else math.prod(self.shape)

    @property
    def list_kind(self) -> str:
        """The tf.train.Feature list kind TFDS stores this leaf as."""
        if self.kind in ("image", "text") or self.dtype == "string":
            return BYTES_LIST
        return FLOAT_LIST if self.dtype in _FLOAT_DTYPES else INT64_LIST

    def info(self) -> FeatureInfo:
        extra = {"class": self.tfds_class, "level": "step" if self.step else "episode"}
        extra.update(self.extra)
        if self.unused:
            extra["status"] = "unused"
            extra["unused_reason"] = self.unused
        return FeatureInfo(self.shape, self.dtype, self.kind, extra)

    @property
    def camera(self) -> bool:
        """A step Image this reader hands out as camera frames (uint8)."""
        return self.step and self.kind == "image" and not self.unused


def _shape(node: dict, where: str) -> tuple[int, ...]:
    try:
        return tuple(int(d) for d in node.get("shape", {}).get("dimensions", []))
    except (TypeError, ValueError, AttributeError):
        raise DataError(f"{where}: bad shape {node.get('shape')!r}") from None


IMAGE_DTYPES = ("uint8", "uint16", "float32")  # what TFDS's Image feature can store


def parse_features_json(tree: dict, source: str = FEATURES_FILE) -> list[FeatureLeaf]:
    """Flatten a TFDS ``features.json`` tree into its leaves, sorted by path.

    The tree must have exactly one top-level ``Dataset``/``Sequence`` feature (``steps`` in
    RLDS); its leaves are the step fields. A feature this reader cannot decode (a nested
    sequence, a tensor encoding other than ``none``, a dynamic tensor shape, an unknown feature
    class, an image dtype TFDS does not write) does not refuse the dataset: it becomes a leaf
    with ``readable=False`` and its reason in ``unused``, left out of every episode; a spec that
    uses it gets a DataError naming it (see :class:`~xembody.data.formats.rlds.RldsReader`). float32 and uint16 Images are
    readable but not cameras (``unused`` says so). Structural problems (no or several top-level
    sequences, a node that is not a JSON object) raise a DataError naming ``source``.
    """
    leaves: list[FeatureLeaf] = []
    sequences: list[str] = []

    def unreadable(path, key, step, kind, dtype, shape, cls, extra, why) -> None:
        leaves.append(FeatureLeaf(path, key, step, kind, dtype, shape, cls or "?", extra,
                                  f"not decoded by this reader: {why}", readable=False))

    def walk(node: Any, path: str, seq: str | None) -> None:
        where = f"{source}: feature '{path or '<root>'}'"
        if not isinstance(node, dict):
            raise DataError(f"{where}: expected a JSON object, got {type(node).__name__}")
        cls = str(node.get("pythonClassName", "")).rsplit(".", 1)[-1]
        extra = (("description", node["description"]),) if node.get("description") else ()
        step = seq is not None
        key = (path[len(seq) + 1 :] or path) if step else path
        if "featuresDict" in node:
            children = node["featuresDict"].get("features", {})
            for name in sorted(children):
                walk(children[name], f"{path}/{name}" if path else name, seq)
            return
        if "sequence" in node:
            if seq is not None or "/" in path or not path:
                unreadable(path, key, step, "tensor", "sequence", (), cls or "Sequence", extra,
                           "a sequence feature is only supported at the top level (the RLDS "
                           "steps)")
                return
            length = int(node["sequence"].get("length", -1))
            if length != -1:
                unreadable(path, key, False, "tensor", "sequence", (length,),
                           cls or "Sequence", extra, f"fixed-length sequence ({length})")
                return
            sequences.append(path)
            walk(node["sequence"].get("feature"), path, path)
            return
        if "image" in node:
            image = node["image"]
            dtype = str(image.get("dtype", "uint8"))
            shape = _shape(image, where)
            fmt = image.get("encodingFormat") or "png"  # TFDS's default when none is given
            extra = (("encoding_format", fmt),) + extra
            if dtype not in IMAGE_DTYPES or len(shape) != 3:
                unreadable(path, key, step, "image", dtype, shape, cls or "Image", extra,
                           f"Image of dtype '{dtype}' and shape {list(shape)} (TFDS writes "
                           f"{'/'.join(IMAGE_DTYPES)} images of shape [H, W, C])")
                return
            unused = ""
            if dtype == "float32":
                unused = (f"float32 Image {list(shape)}: TFDS stores each float32 pixel as the 4 "
                          "bytes of a PNG RGBA pixel; not a camera, decoded on request "
                          "(RldsReader.read_image_feature)")
            elif dtype == "uint16":
                unused = (f"uint16 Image {list(shape)} (16-bit PNG): not a camera, decoded on "
                          "request (RldsReader.read_image_feature)")
            leaves.append(FeatureLeaf(path, key, step, "image", dtype, shape, cls or "Image",
                                      extra, unused))
        elif "text" in node:
            leaves.append(FeatureLeaf(path, key, step, "text", "string", (), cls or "Text", extra))
        elif "classLabel" in node:  # TFDS ClassLabel: a scalar int64 index
            leaves.append(FeatureLeaf(path, key, step, "tensor", "int64", (), cls, extra))
        elif "tensor" in node:
            tensor = node["tensor"]
            encoding = tensor.get("encoding", "none") or "none"
            dtype = str(tensor.get("dtype", ""))
            shape = _shape(tensor, where)
            kind = "text" if dtype == "string" and shape == () else "tensor"
            if encoding != "none":
                unreadable(path, key, step, kind, dtype, shape, cls or "Tensor", extra,
                           f"feature encoding '{encoding}' (only 'none')")
            elif dtype not in TENSOR_DTYPES:
                unreadable(path, key, step, kind, dtype, shape, cls or "Tensor", extra,
                           f"tensor dtype '{dtype}'")
            elif any(d < 0 for d in shape):
                unreadable(path, key, step, kind, dtype, shape, cls or "Tensor", extra,
                           f"dynamic tensor shape {list(shape)}")
            else:
                leaves.append(FeatureLeaf(path, key, step, kind, dtype, shape, cls or "Tensor",
                                          extra))
        else:
            unreadable(path, key, step, "tensor", "?", (), cls, extra,
                       f"feature class '{node.get('pythonClassName', '?')}'")

    walk(tree, "", None)
    if len(sequences) != 1:
        raise DataError(
            f"{source}: expected exactly one top-level sequence feature (the RLDS 'steps'), "
            f"found {sequences}"
        )
    if not any(leaf.step and leaf.readable for leaf in leaves):
        raise DataError(f"{source}: the '{sequences[0]}' sequence has no readable fields")
    return sorted(leaves, key=lambda leaf: leaf.path)


def shard_file_names(
    dataset: str,
    split: str,
    num_shards: int,
    template: str | None = None,
    file_format: str = "tfrecord",
) -> list[str]:
    """The shard file names TFDS gives a split (``filepathTemplate`` of dataset_info.json)."""
    template = template or DEFAULT_FILEPATH_TEMPLATE
    return [
        template.format(
            DATASET=dataset,
            SPLIT=split,
            FILEFORMAT=file_format,
            SHARD_INDEX=f"{i:05d}",
            NUM_SHARDS=f"{num_shards:05d}",
            SHARD_X_OF_Y=f"{i:05d}-of-{num_shards:05d}",
        )
        for i in range(num_shards)
    ]


def decode_tfds_image(data: bytes, dtype: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    """Decode one encoded frame of a TFDS ``Image`` feature exactly as TFDS does.

    - ``uint8``: JPEG/PNG -> uint8 ``[H, W, C]`` (C from ``shape``: 1 grey, 3 RGB, 4 RGBA).
    - ``uint16``: a 16-bit PNG -> uint16 ``[H, W, 1]`` (TFDS writes uint16 images as 16-bit PNG).
    - ``float32``: TFDS bitcasts each float32 pixel of a ``[H, W, 1]`` image to 4 uint8 channels
      (little-endian bytes) and writes an 8-bit RGBA PNG; decoding bitcasts the RGBA bytes back
      -> float32 ``[H, W, 1]``.

    Raises a DataError naming ``where`` for undecodable bytes, a PNG whose mode does not match
    the declared dtype, or a decoded size that contradicts ``shape``.
    """

    try:
        with Image.open(io.BytesIO(data)) as img:
            width, height = img.size
            if width * height > MAX_FRAME_PIXELS:
                raise DataError(f"{where}: image of {width} x {height} pixels is over the limit "
                                f"of {MAX_FRAME_PIXELS:,} pixels; refusing to decode it")
            mode, fmt = img.mode, img.format
            if dtype == "float32":
                if fmt != "PNG" or mode != "RGBA":
                    raise DataError(f"{where}: a float32 Image must be an 8-bit RGBA PNG (TFDS's "
                                    f"bitcast float32 encoding), got {fmt} mode {mode}")
                rgba = np.ascontiguousarray(np.asarray(img, dtype=np.uint8))
                array = rgba.view("<f4").astype(np.float32)  # [H, W, 4] uint8 -> [H, W, 1]
            elif dtype == "uint16":
                if fmt != "PNG" or not mode.startswith("I;16"):
                    raise DataError(f"{where}: a uint16 Image must be a 16-bit greyscale PNG, got "
                                    f"{fmt} mode {mode} (16-bit colour PNGs are not supported)")
                array = np.asarray(img).astype(np.uint16)[..., None]
            else:
                channels = shape[-1] if shape else 3
                target = {1: "L", 3: "RGB", 4: "RGBA"}.get(channels)
                if target is None:
                    raise DataError(f"{where}: a uint8 Image with {channels} channels")
                array = np.asarray(img.convert(target))
                array = array[..., None] if array.ndim == 2 else array
    except DataError:
        raise
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as exc:
        raise DataError(f"{where}: cannot decode image ({len(data)} bytes): {exc}") from exc
    if len(shape) == 3 and any(d >= 0 and d != g for d, g in zip(shape, array.shape)):
        raise DataError(f"{where}: decoded {dtype} image of shape {list(array.shape)}, "
                        f"features.json declares {list(shape)}")
    return array


class TfdsImageFrames(EncodedFrames):
    """The frames of one Image step feature of any TFDS dtype (``uint8``, ``uint16``,
    ``float32``), decoded as TFDS decodes them: ``frames[t]`` / ``frames.decode(t)`` is an array
    of the feature's dtype and shape; ``frames.decode_all()`` stacks them ``[T, H, W, C]``."""

    def __init__(self, encoded, leaf: FeatureLeaf, where: str):
        super().__init__(encoded, where)
        self.dtype = leaf.dtype
        self.shape = leaf.shape

    def decode(self, t: int) -> np.ndarray:
        return decode_tfds_image(self._encoded[t], self.dtype, self.shape,
                                 f"{self.where} frame {t}")

    def decode_all(self) -> np.ndarray:
        return np.stack(self.decode_many(range(len(self))))
