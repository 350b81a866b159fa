"""GNM / ViNT / NoMaD processed navigation datasets.

Layout (as the ``visualnav-transformer`` training code reads it)::

    <root>/<dataset>/<traj_name>/traj_data.pkl     {"position": float [T, 2], "yaw": float [T], ...}
    <root>/<dataset>/<traj_name>/0.jpg .. T-1.jpg  forward camera, one frame per pose
    <root>/data_splits/<dataset>/<split>/traj_names.txt   one trajectory name per line

``position`` is in metres in the odometry frame, ``yaw`` in radians counter-clockwise from +x.
GNM's own pickles hold those two keys; any other key whose value is an array of T entries is
read as one more per-step field (the simulator's ``drift`` flags, ``xembody.sim``), and any
other value as episode metadata, so nothing in the file is dropped.
Frame files are not zero padded, so they are ordered numerically. The pickles are loaded with
:func:`~xembody.data.formats.safe_pickle.safe_load`, never with the full unpickler.
"""

from __future__ import annotations

import io
import os
import pickle
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from xembody.atomic import atomic_dir, write_bytes_atomic
from xembody.data.episode import DataError, Episode, EpisodeRef, FeatureInfo, FileFrames
from xembody.data.formats.base import DatasetReader
from xembody.data.formats.safe_pickle import safe_load

PICKLE_NAME = "traj_data.pkl"
SPLIT_FILE = "traj_names.txt"
_SPLIT_ORDER = ("train", "val", "test")


# ---------------------------------------------------------------- reading


def _frame_number(name: str) -> int | None:
    stem, dot, ext = name.rpartition(".")
    if dot and ext.lower() == "jpg" and stem.isdigit():
        return int(stem)
    return None


def jpeg_size(path: Path) -> tuple[int, int]:
    """``(height, width)`` of a JPEG, read from its header only (no decoding)."""
    try:
        with Image.open(path) as img:  # lazy: parses the header, decodes nothing
            width, height = img.size
    except (OSError, SyntaxError, ValueError) as exc:
        raise DataError(f"{path}: cannot read JPEG header: {exc}") from exc
    return height, width


def load_traj_data(traj_dir: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray],
                                            dict[str, object]]:
    """Load and check ``traj_dir/traj_data.pkl``.

    Returns ``position`` float64 ``[T, 2]`` (metres), ``yaw`` float64 ``[T]`` (radians), the
    other per-step fields (key -> array ``[T, ...]``, the stored dtype) and the other keys'
    values (episode metadata). ``yaw`` stored as ``[T, 1]`` (as some GNM datasets do) is
    squeezed, as GNM's loader does. Raises DataError naming the file and key for a missing key,
    a wrong shape or a non-finite value.
    """
    path = traj_dir / PICKLE_NAME
    if not path.is_file():
        raise DataError(f"{path}: missing trajectory file (trajectory {traj_dir.name})")
    data = safe_load(path)
    if not isinstance(data, Mapping):
        raise DataError(f"{path}: expected a dict with keys 'position', 'yaw', got {type(data).__name__}")
    missing = [k for k in ("position", "yaw") if k not in data]
    if missing:
        raise DataError(f"{path}: missing key(s) {missing}; found {sorted(map(str, data))}")
    try:
        position = np.asarray(data["position"], dtype=np.float64)
        yaw = np.asarray(data["yaw"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{path}: 'position'/'yaw' are not numeric arrays: {exc}") from exc
    if yaw.ndim == 2 and yaw.shape[1] == 1:
        yaw = yaw[:, 0]
    if position.ndim != 2 or position.shape[1] != 2:
        raise DataError(f"{path}: key 'position': expected shape [T, 2], got {list(position.shape)}")
    if yaw.shape != (position.shape[0],):
        raise DataError(
            f"{path}: key 'yaw': expected shape [{position.shape[0]}] (T from 'position'), "
            f"got {list(yaw.shape)}"
        )
    if position.shape[0] == 0:
        raise DataError(f"{path}: key 'position': empty trajectory (T = 0)")
    for key, arr in (("position", position), ("yaw", yaw)):
        bad = np.flatnonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).all(axis=1))
        if bad.size:
            raise DataError(
                f"{path}: key '{key}': non-finite values at steps {bad[:10].tolist()}"
            )
    steps, metadata = {}, {}
    for key, value in data.items():
        if key in ("position", "yaw"):
            continue
        if isinstance(value, np.ndarray) and value.ndim >= 1 and len(value) == len(position):
            steps[str(key)] = value
        else:
            metadata[str(key)] = value
    return position, yaw, steps, metadata


def check_frames(traj_dir: Path, length: int) -> None:
    """Check that ``traj_dir`` holds exactly ``0.jpg .. T-1.jpg``; DataError naming the gaps."""
    numbers = set()
    for entry in os.scandir(traj_dir):
        number = _frame_number(entry.name)
        if number is not None:
            numbers.add(number)
    missing = sorted(set(range(length)) - numbers)
    extra = sorted(n for n in numbers if n >= length)
    if missing or extra:
        detail = []
        if missing:
            detail.append(f"missing frame indices {missing[:20]}")
        if extra:
            detail.append(f"frames beyond T-1: {extra[:20]}")
        raise DataError(
            f"{traj_dir}: expected {length} JPEGs 0.jpg..{length - 1}.jpg (T from {PICKLE_NAME}), "
            f"found {len(numbers)}: {'; '.join(detail)}"
        )


class GnmReader(DatasetReader):
    """Reader of one GNM-layout dataset folder (``<root>/<dataset>``).

    Args:
        path: the dataset folder holding one sub-folder per trajectory.
        split_dir: folder with ``<split>/traj_names.txt``; defaults to
            ``<path>.parent / "data_splits" / <path>.name`` when that exists. Without split
            files every trajectory folder forms the split ``"train"``, sorted by name.
        skip_bad: skip (and count in ``self.skips``) bad trajectories instead of raising.

    Episodes: ``steps = {"position": float64 [T, 2] m, "yaw": float64 [T] rad}`` plus the
    pickle's other per-step arrays, ``metadata`` its other keys, ``images = {"image":
    FileFrames}`` (uint8 ``[H, W, 3]`` per step).
    """

    format = "gnm"

    def __init__(self, path: str | Path, split_dir: str | Path | None = None, *,
                 skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if not self.path.is_dir():
            raise DataError(f"{self.path}: GNM dataset folder does not exist")
        if split_dir is None:
            default = self.path.parent / "data_splits" / self.path.name
            self.split_dir = default if default.is_dir() else None
        else:
            self.split_dir = Path(split_dir)
            if not self.split_dir.is_dir():
                raise DataError(f"{self.split_dir}: split folder does not exist")
        self._splits: dict[str, list[EpisodeRef]] | None = None

    @classmethod
    def can_read(cls, path: Path) -> bool:
        path = Path(path)
        if not path.is_dir():
            return False
        with os.scandir(path) as entries:
            for i, entry in enumerate(entries):
                if entry.is_dir() and (Path(entry.path) / PICKLE_NAME).is_file():
                    return True
                if i >= 50:
                    break
        return False

    def _split_lists(self) -> dict[str, list[tuple[str, str]]]:
        """split -> [(trajectory name, "file:line" where it was listed)]."""
        if self.split_dir is None:
            names = sorted(
                e.name for e in os.scandir(self.path)
                if e.is_dir() and not e.name.startswith(".")
            )
            return {"train": [(n, f"{self.path}/{n}") for n in names]}
        found = sorted(
            (d.name for d in self.split_dir.iterdir() if (d / SPLIT_FILE).is_file()),
            key=lambda s: (_SPLIT_ORDER.index(s) if s in _SPLIT_ORDER else len(_SPLIT_ORDER), s),
        )
        if not found:
            raise DataError(f"{self.split_dir}: no <split>/{SPLIT_FILE} files")
        out = {}
        for split in found:
            file = self.split_dir / split / SPLIT_FILE
            entries = []
            for lineno, line in enumerate(file.read_text().splitlines(), start=1):
                name = line.strip()
                if name:
                    entries.append((name, f"{file}:{lineno}"))
            out[split] = entries
        return out

    def _check(self, name: str, listed_at: str) -> int:
        traj_dir = self.path / name
        # a split file is input too: '../../elsewhere/x' must not read outside the dataset
        if not traj_dir.resolve().is_relative_to(self.path.resolve()):
            raise DataError(f"{listed_at}: trajectory '{name}' resolves to {traj_dir.resolve()}, "
                            f"outside the dataset folder {self.path.resolve()}; refusing it")
        if not traj_dir.is_dir():
            raise DataError(
                f"{listed_at}: trajectory '{name}' is listed but {traj_dir} does not exist"
            )
        position, *_ = load_traj_data(traj_dir)
        check_frames(traj_dir, len(position))
        return len(position)

    def splits(self) -> dict[str, list[EpisodeRef]]:
        """Every split's trajectories, validated (pickle keys, shapes, values, JPEG count)."""
        if self._splits is None:
            out: dict[str, list[EpisodeRef]] = {}
            for split, entries in self._split_lists().items():
                refs = []
                for name, listed_at in entries:
                    try:
                        length = self._check(name, listed_at)
                    except DataError as exc:
                        if not self.skip_bad:
                            raise
                        self.skips.skip(str(exc))
                        continue
                    refs.append(EpisodeRef(split, len(refs), name, length, (name,)))
                out[split] = refs
            self._splits = out
        return self._splits

    def read(self, ref: EpisodeRef) -> Episode:
        (name,) = ref.locator
        traj_dir = self.path / name
        # splits() checked the frame files once; a file gone since then fails on decode, by name
        position, yaw, steps, metadata = load_traj_data(traj_dir)
        return Episode(
            episode_id=name,
            split=ref.split,
            length=len(position),
            steps={"position": position, "yaw": yaw, **steps},
            images={"image": FileFrames(traj_dir, len(position), f"{traj_dir} key 'image'")},
            metadata=metadata,
            source=str(traj_dir),
        )

    def read_camera(self, ref: EpisodeRef, camera: str):
        """The trajectory's JPEG files as frames; the pickle is not read (``splits()`` checked
        it and the frame files when indexing; a file gone since fails on decode, by name)."""
        (name,) = ref.locator
        traj_dir = self.path / name
        if camera != "image":
            raise DataError(f"{traj_dir}: episode {name}: key '{camera}': missing camera; "
                            "available: ['image']")
        return FileFrames(traj_dir, ref.length, f"{traj_dir} key 'image'")

    def features(self) -> dict[str, FeatureInfo]:
        refs = [r for refs in self.splits().values() for r in refs]
        if not refs:
            raise DataError(f"{self.path}: no trajectories to take the image size from")
        height, width = jpeg_size(self.path / refs[0].locator[0] / "0.jpg")
        return {
            "position": FeatureInfo((2,), "float64", extra={"unit": "m"}),
            "yaw": FeatureInfo((), "float64", extra={"unit": "rad"}),
            "image": FeatureInfo((height, width, 3), "uint8", kind="image"),
        }

    def data_files(self) -> list[Path]:
        files = []
        for refs in self.splits().values():
            for ref in refs:
                traj_dir = self.path / ref.locator[0]
                files.append(traj_dir / PICKLE_NAME)
                files.extend(traj_dir / f"{t}.jpg" for t in range(ref.length))
        if self.split_dir is not None:
            files.extend(sorted(self.split_dir.glob(f"*/{SPLIT_FILE}")))
        return files


# ---------------------------------------------------------------- writing


def _encode_jpeg(frame: np.ndarray, where: str) -> bytes:
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise DataError(f"{where}: expected uint8 [H, W, 3], got {frame.dtype} {list(frame.shape)}")
    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="JPEG")  # PIL's default quality, as GNM's scripts
    return out.getvalue()


def write_gnm_trajectory(
    folder: str | Path, position: np.ndarray, yaw: np.ndarray, images: Sequence[np.ndarray],
    extra_steps: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write one trajectory folder atomically (built in a temp folder, then renamed).

    Args:
        folder: ``<root>/<dataset>/<traj_name>``; replaced if it exists.
        position: ``[T, 2]`` metres; stored as float64.
        yaw: ``[T]`` radians, counter-clockwise from +x; stored as float64.
        images: ``T`` uint8 ``[H, W, 3]`` frames (an array ``[T, H, W, 3]`` or any sequence,
            e.g. :class:`~xembody.data.episode.Frames`), written as ``0.jpg .. T-1.jpg``.
        extra_steps: more per-step fields for the pickle, key -> array ``[T, ...]`` (GNM's
            own loader ignores them; :class:`GnmReader` reads them as step fields).
    """
    folder = Path(folder)
    position = np.asarray(position, dtype=np.float64)
    yaw = np.asarray(yaw, dtype=np.float64)
    if position.ndim != 2 or position.shape[1] != 2 or yaw.shape != (position.shape[0],):
        raise DataError(
            f"{folder}: expected position [T, 2] and yaw [T], got {list(position.shape)} and "
            f"{list(yaw.shape)}"
        )
    if len(images) != len(position):
        raise DataError(f"{folder}: {len(images)} images for T = {len(position)} poses")
    extra = {key: np.asarray(value) for key, value in (extra_steps or {}).items()}
    for key, value in extra.items():
        if key in ("position", "yaw") or value.ndim == 0 or len(value) != len(position):
            raise DataError(f"{folder}: extra step field '{key}': expected an array of T = "
                            f"{len(position)} entries under a new key, got {list(value.shape)}")
    with atomic_dir(folder) as tmp:
        for t in range(len(position)):
            (tmp / f"{t}.jpg").write_bytes(_encode_jpeg(images[t], f"{folder} frame {t}"))
        with open(tmp / PICKLE_NAME, "wb") as handle:
            pickle.dump({"position": position, "yaw": yaw, **extra}, handle, protocol=4)
    return folder


def write_gnm_splits(root: str | Path, dataset: str, splits: Mapping[str, Sequence[str]]) -> Path:
    """Write ``<root>/data_splits/<dataset>/<split>/traj_names.txt`` (one name per line)."""
    split_dir = Path(root) / "data_splits" / dataset
    for split, names in splits.items():
        write_bytes_atomic(split_dir / split / SPLIT_FILE, "".join(f"{n}\n" for n in names).encode())
    return split_dir


def write_gnm_dataset(
    root: str | Path,
    dataset: str,
    trajectories: Mapping[str, tuple[np.ndarray, np.ndarray, Sequence[np.ndarray]]],
    splits: Mapping[str, Sequence[str]] | None = None,
) -> Path:
    """Write a GNM-layout dataset: ``<root>/<dataset>/<name>/`` per trajectory, plus split files.

    Args:
        trajectories: ``name -> (position [T, 2], yaw [T], images)`` (see
            :func:`write_gnm_trajectory`).
        splits: ``split -> trajectory names``; every name must be in ``trajectories``.
    Returns the dataset folder.
    """
    root = Path(root)
    if splits is not None:
        unknown = sorted({n for names in splits.values() for n in names} - set(trajectories))
        if unknown:
            raise DataError(f"{root}/data_splits/{dataset}: split names without trajectory: {unknown}")
    for name, (position, yaw, images) in trajectories.items():
        write_gnm_trajectory(root / dataset / name, position, yaw, images)
    if splits is not None:
        write_gnm_splits(root, dataset, splits)
    return root / dataset
