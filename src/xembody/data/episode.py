"""The one episode structure every on-disk format is read into.

Readers (``xembody.data.formats``) know file layouts, never dataset names. They produce
:class:`Episode` objects whose numeric step fields are plain numpy arrays and whose camera
streams are :class:`Frames`: sequences that keep images encoded (JPEG/PNG bytes, file paths
or a video file) until a sample asks for a frame, so that an index over a large dataset costs
little memory.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import simplejpeg
from PIL import Image, UnidentifiedImageError


class DataError(ValueError):
    """Bad or unreadable input data. The message names the file, episode and key."""


# Robot camera frames are at most a few megapixels; a larger one is refused from its header,
# before decoding costs seconds and gigabytes (docs/reliability.md, "Dataset files"; PIL only
# warns up to twice its own 89-megapixel limit).
MAX_FRAME_PIXELS = 50_000_000


_JPEG_MAGIC = b"\xff\xd8"
# JPEG colour spaces libjpeg-turbo converts to RGB itself, as PIL's convert("RGB") does
# (grey replicated to three channels); CMYK/YCCK JPEGs go through PIL.
_TURBO_COLORSPACES = ("Gray", "YCbCr", "RGB")


def _refuse_size(width: int, height: int, where: str) -> None:
    if width * height > MAX_FRAME_PIXELS:
        raise DataError(f"{where}: image of {width} x {height} pixels is over the limit "
                        f"of {MAX_FRAME_PIXELS:,} pixels for a camera frame; refusing "
                        "to decode it")


def decode_image_bytes(data: bytes, where: str) -> np.ndarray:
    """Decode JPEG/PNG bytes to uint8 RGB ``[H, W, 3]``.

    ``where`` names the file, episode and key for the error message. Raises DataError for
    undecodable bytes and for images over :data:`MAX_FRAME_PIXELS` (checked from the header,
    before decoding).

    JPEGs are decoded by libjpeg-turbo through simplejpeg: the same library and settings as
    PIL's decoder (the same pixels, tested on TFDS- and GNM-written files), without PIL's
    per-image Python header parsing and its two copies, which took two thirds of a 128 px
    frame's decode. Anything simplejpeg does not take (PNG, CMYK JPEGs, damaged files) goes
    through PIL, whose error is the one reported.
    """
    if data[:2] == _JPEG_MAGIC:
        try:
            height, width, colorspace, _ = simplejpeg.decode_jpeg_header(data)
        except ValueError:
            colorspace = None
        if colorspace in _TURBO_COLORSPACES:
            _refuse_size(width, height, where)
            try:
                return simplejpeg.decode_jpeg(data, colorspace="RGB")
            except ValueError:
                pass  # a damaged scan: PIL names the error (or decodes what it can, as before)
    try:
        with Image.open(io.BytesIO(data)) as img:
            _refuse_size(*img.size, where)
            return np.asarray(img.convert("RGB"))
    except DataError:
        raise
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as exc:
        raise DataError(f"{where}: cannot decode image ({len(data)} bytes): {exc}") from exc


class Frames(Sequence):
    """A camera stream of one episode: ``len(frames) == T`` and ``frames[t]`` is uint8 ``[H, W, 3]``.

    Subclasses keep the data encoded and decode on access. ``where`` is a human-readable
    location ("file#record 3 key steps/observation/image_0") used in every error message.
    """

    where: str = "<frames>"

    def __getitem__(self, t):  # type: ignore[override]
        if isinstance(t, slice):
            return self.decode_many(range(*t.indices(len(self))))
        n = len(self)
        if t < 0:
            t += n
        if not 0 <= t < n:
            raise IndexError(f"{self.where}: frame {t} out of range for {n} frames")
        return self.decode(t)

    def decode(self, t: int) -> np.ndarray:
        raise NotImplementedError

    def decode_many(self, indices: Sequence[int]) -> list[np.ndarray]:
        """Decode several frames; video-backed streams override this to decode in one pass."""
        return [self[int(i)] for i in indices]


class EncodedFrames(Frames):
    """Frames held as encoded image bytes (JPEG in TFRecords, PNG in LeRobot parquet)."""

    def __init__(self, encoded: Sequence[bytes], where: str):
        self._encoded = encoded
        self.where = where

    def __len__(self) -> int:
        return len(self._encoded)

    def encoded(self, t: int) -> bytes:
        return self._encoded[t]

    def decode(self, t: int) -> np.ndarray:
        return decode_image_bytes(self._encoded[t], f"{self.where} frame {t}")


class FileFrames(Frames):
    """Frames stored as one image file per step: ``directory / name.format(t)`` for t < T.

    GNM's ``0.jpg .. T-1.jpg`` is ``name="{}.jpg"``. Paths are built on access: a reader that
    re-reads an episode per sample should not pay for T path objects it does not use.
    """

    def __init__(self, directory: Path, length: int, where: str, name: str = "{}.jpg"):
        self._directory = directory
        self._length = length
        self._name = name
        self.where = where

    def __len__(self) -> int:
        return self._length

    def decode(self, t: int) -> np.ndarray:
        path = self._directory / self._name.format(t)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise DataError(f"{path}: cannot read frame {t} of {self.where}: {exc}") from exc
        return decode_image_bytes(data, f"{path} (frame {t} of {self.where})")


class ArrayFrames(Frames):
    """Frames already decoded in memory (tests, simulators, converted data)."""

    def __init__(self, array: np.ndarray, where: str = "<array>"):
        array = np.asarray(array)
        if array.ndim != 4 or array.shape[-1] != 3 or array.dtype != np.uint8:
            raise DataError(
                f"{where}: expected uint8 frames [T, H, W, 3], got {array.dtype} {list(array.shape)}"
            )
        self._array = array
        self.where = where

    def __len__(self) -> int:
        return self._array.shape[0]

    def decode(self, t: int) -> np.ndarray:
        return self._array[t]


@dataclass
class Episode:
    """One trajectory, whatever file it came from.

    Attributes:
        episode_id: stable id, unique within its dataset (e.g. ``"train/00002"`` or a GNM
            trajectory folder name). Used for held-out splits and error messages.
        split: the split the file layout puts it in (``"train"``, ``"test"``, ...).
        length: number of steps ``T``.
        steps: per-step fields, ``key -> array [T, ...]`` (numeric arrays keep the stored dtype;
            strings are ``object`` arrays of ``str``). Keys are feature paths relative to the
            step (RLDS ``"action/world_vector"``, LeRobot ``"observation.state"``, GNM
            ``"position"`` [T, 2] metres and ``"yaw"`` [T] radians).
        images: camera streams, ``key -> Frames`` of length ``T``.
        metadata: episode-level fields (RLDS ``"episode_metadata/file_path"``, ...).
        source: where it was read from (file and record), for error messages.
        language: the instruction, if the format carries one.
    """

    episode_id: str
    split: str
    length: int
    steps: dict[str, np.ndarray] = field(default_factory=dict)
    images: dict[str, Frames] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"
    language: str | None = None

    def __post_init__(self):
        for key, value in self.steps.items():
            if len(value) != self.length:
                raise DataError(
                    f"{self.source}: episode {self.episode_id}: step field '{key}' has "
                    f"{len(value)} entries, expected {self.length}"
                )
        for key, frames in self.images.items():
            if len(frames) != self.length:
                raise DataError(
                    f"{self.source}: episode {self.episode_id}: camera '{key}' has "
                    f"{len(frames)} frames, expected {self.length}"
                )

    def where(self, key: str | None = None) -> str:
        """Location string for error messages: file, episode and (optionally) key."""
        out = f"{self.source}: episode {self.episode_id}"
        return f"{out}: key '{key}'" if key else out

    def step_field(self, key: str) -> np.ndarray:
        """Return ``steps[key]`` or raise a DataError that lists the keys that exist."""
        try:
            return self.steps[key]
        except KeyError:
            raise DataError(
                f"{self.where(key)}: missing step field; available: {sorted(self.steps)}"
            ) from None

    def camera(self, key: str) -> Frames:
        """Return ``images[key]`` or raise a DataError that lists the cameras that exist."""
        try:
            return self.images[key]
        except KeyError:
            raise DataError(
                f"{self.where(key)}: missing camera; available: {sorted(self.images)}"
            ) from None


@dataclass(frozen=True)
class FeatureInfo:
    """Shape (per step, for step fields) and dtype of one flat feature, as ``data inspect`` prints."""

    shape: tuple[int, ...]
    dtype: str
    kind: str = "tensor"  # tensor | image | video | text
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"shape": list(self.shape), "dtype": self.dtype, "kind": self.kind}
        out.update(self.extra)
        return out


@dataclass(frozen=True)
class EpisodeRef:
    """A cheap handle to one episode of a dataset: enough to read it again later.

    ``locator`` is reader-specific (a shard file and record offset, a folder, a row range);
    readers must accept the refs they produced, including in another process.
    """

    split: str
    index: int
    episode_id: str
    length: int
    locator: tuple = ()
