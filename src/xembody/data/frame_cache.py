"""Decoded frames at training resolution, in memory-mapped files: a sample becomes a few copies.

Without it every sample reads its episode's record, decodes C+2 JPEGs and resizes them; on a
2-core machine that takes as long as the model's step. The cache holds, per dataset, camera and
image size, every frame of the indexed episodes after :func:`~xembody.data.transforms.preprocess_image`
(the very function the uncached path calls, so the bytes are identical), as one uint8 array
``[N, H, W, 3]`` in a ``.npy`` file that every process maps read-only.

Layout, under the dataset's cache folder (``cache_dir_for``: ``<data>/.xembody`` or
``$XEMBODY_CACHE_DIR/<tag>``)::

    frames/<dataset>-<camera>-<H>x<W>-<key>/
        frames.npy     uint8 [N, H, W, 3] (numpy's .npy format; np.load(..., mmap_mode="r"))
        index.json     {"format": "xembody-frame-cache", "key", "shape", "file_bytes", "crc32",
                        "episodes": {"<split>/<index>": [offset, length]}, "bad_frames", ...}

``key`` hashes what the frames depend on: the identity of every data file of the dataset (name,
size, mtime_ns, inode), the spec, the camera, the image size and the preprocessing (its version
and Pillow's). A changed file, spec or size gives another key, so a stale folder is never read
(and is deleted when the new one is built). A folder must also hold every episode the index
samples from (same length): one built for fewer episodes (``short_episodes: skip``) does not
serve a run that keeps them, and is rebuilt.

The folder is built under a hidden temporary name and renamed into place when complete
(:func:`xembody.atomic.atomic_dir`), so a killed build leaves nothing that reads as complete.
Opening checks the format, version and key of ``index.json``, the ``.npy`` header (dtype, shape)
and the file size; a folder that fails any of them raises :class:`FrameCacheError` naming the
file and what was expected (:func:`ensure_frame_stores` rebuilds it instead).

Frames that cannot be decoded are stored as zeros and listed in ``bad_frames`` with the reader's
error; a sample that needs one raises that same :class:`DataError`, as the uncached path would.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import __version__ as pillow
from tqdm import tqdm

from xembody.atomic import atomic_dir
from xembody.data.episode import DataError
from xembody.data.index import DatasetIndex, EpisodeEntry
from xembody.data.normalization import cache_dir_for
from xembody.data.sampling import usable_cameras
from xembody.data.transforms import preprocess_image

log = logging.getLogger(__name__)

FORMAT = "xembody-frame-cache"
VERSION = 1
PREPROCESS_VERSION = 1  # bump when preprocess_image changes what it computes
FRAMES_FILE = "frames.npy"
INDEX_FILE = "index.json"
DISK_HEADROOM = 256 * 2**20  # bytes left free on the disk after a build
DECODE_CHUNK = 64  # frames decoded at a time while building (bounds memory for long videos)


class FrameCacheError(DataError):
    """A frame cache folder that is incomplete, damaged or too big to build; names the file."""


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def entry_key(entry: EpisodeEntry) -> str:
    return f"{entry.ref.split}/{entry.ref.index}"


def cached_entries(index: DatasetIndex, camera: str) -> list[EpisodeEntry]:
    """The episodes (train, then val) whose frames of ``camera`` a sample may use."""
    return [e for split in ("train", "val") for e in index.entries[split] if camera in e.cameras]


def cache_key(index: DatasetIndex, camera: str, size: tuple[int, int],
              identity: list[list] | None = None) -> str:
    parts = {
        "format": FORMAT, "version": VERSION, "preprocess": PREPROCESS_VERSION, "pillow": pillow,
        "spec": index.spec.to_json(), "camera": camera, "size": [int(s) for s in size],
        "files": index.reader.file_identities() if identity is None else identity,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def cache_root(index: DatasetIndex) -> Path:
    return cache_dir_for(index.path) / "frames"


def _prefix(index: DatasetIndex, camera: str, size: tuple[int, int]) -> str:
    return f"{_slug(index.name)}-{_slug(camera)}-{size[0]}x{size[1]}"


def folder_for(index: DatasetIndex, camera: str, size: tuple[int, int], key: str) -> Path:
    return cache_root(index) / f"{_prefix(index, camera, size)}-{key}"


@dataclass
class FrameStore:
    """One opened cache folder: the frames of one camera at one size, mapped on first use.

    Picklable: a DataLoader worker gets the path and offsets and maps the file itself.
    """

    folder: Path
    camera: str
    size: tuple[int, int]
    offsets: dict[str, tuple[int, int]]
    bad_frames: dict[str, dict[int, str]] = field(default_factory=dict)
    nbytes: int = 0
    _array: np.ndarray | None = field(default=None, repr=False)

    @property
    def frames_file(self) -> Path:
        return self.folder / FRAMES_FILE

    @property
    def array(self) -> np.ndarray:
        if self._array is None:
            # a plain ndarray over the mapping: np.memmap's Python-level __getitem__ cost a
            # sample's frame read a fifth of its time (cProfile of the cached sample path)
            self._array = np.load(self.frames_file, mmap_mode="r").view(np.ndarray)
        return self._array

    def take(self, entry: EpisodeEntry, indices) -> np.ndarray:
        """uint8 ``[len(indices), H, W, 3]``: a fresh copy of frames ``indices`` of ``entry``."""
        key = entry_key(entry)
        try:
            offset, length = self.offsets[key]
        except KeyError:
            raise FrameCacheError(
                f"{self.folder / INDEX_FILE}: no frames of episode {entry.ref.episode_id} "
                f"({key}), camera '{self.camera}'"
            ) from None
        if length != entry.length:
            raise FrameCacheError(f"{self.folder / INDEX_FILE}: episode {entry.ref.episode_id} "
                                  f"has {length} frames here, the index says {entry.length}")
        bad = self.bad_frames.get(key)
        if bad:
            for i in indices:
                if int(i) in bad:
                    raise DataError(bad[int(i)])
        return self.array[offset + np.asarray(indices, dtype=np.int64)]

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_array"] = None  # each process maps the file itself
        return state


def _read_index(folder: Path, key: str) -> dict:
    path = folder / INDEX_FILE
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise FrameCacheError(f"{path}: missing; {folder} is not a complete frame cache "
                              "(delete it, or rebuild with `xembody data cache build`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FrameCacheError(f"{path}: unreadable ({exc}); expected the JSON index of a frame "
                              "cache") from None
    for name, expected in (("format", FORMAT), ("version", VERSION), ("key", key),
                           ("complete", True)):
        if meta.get(name) != expected:
            raise FrameCacheError(f"{path}: '{name}' is {meta.get(name)!r}, expected {expected!r}")
    return meta


def check_folder(folder: Path, key: str, size: tuple[int, int]) -> dict:
    """Check a cache folder without reading its frames; returns its index. Raises
    FrameCacheError naming the file and what was expected."""
    meta = _read_index(folder, key)
    frames = folder / FRAMES_FILE
    shape = tuple(meta["shape"])
    if shape[1:] != (size[0], size[1], 3):
        raise FrameCacheError(f"{folder / INDEX_FILE}: frames of shape {list(shape)}, expected "
                              f"[N, {size[0]}, {size[1]}, 3]")
    try:
        actual = frames.stat().st_size
    except FileNotFoundError:
        raise FrameCacheError(f"{frames}: missing (its {INDEX_FILE} is there)") from None
    if actual != meta["file_bytes"]:
        raise FrameCacheError(
            f"{frames}: {actual} bytes, expected {meta['file_bytes']} (uint8 {list(shape)} plus "
            "the .npy header): truncated or overwritten; delete the folder or rebuild it")
    try:
        with open(frames, "rb") as handle:
            version = np.lib.format.read_magic(handle)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            header = read_header(handle)
            data_offset = handle.tell()
    except (OSError, ValueError) as exc:
        raise FrameCacheError(f"{frames}: not a .npy file ({exc})") from None
    got_shape, fortran, dtype = header
    if tuple(got_shape) != shape or dtype != np.uint8 or fortran:
        raise FrameCacheError(f"{frames}: header says {dtype} {list(got_shape)}, expected uint8 "
                              f"{list(shape)} (C order) as {INDEX_FILE} declares")
    if data_offset + int(np.prod(shape)) != actual:
        raise FrameCacheError(f"{frames}: {actual} bytes, expected {data_offset + int(np.prod(shape))}")
    return meta


def open_store(index: DatasetIndex, camera: str, size: tuple[int, int],
               key: str | None = None) -> FrameStore | None:
    """The complete cache folder of (dataset, camera, size) for the data as it is now; None
    when there is none. Raises FrameCacheError for a folder that fails its checks."""
    size = (int(size[0]), int(size[1]))
    key = key or cache_key(index, camera, size)
    folder = folder_for(index, camera, size, key)
    if not folder.exists():
        return None
    meta = check_folder(folder, key, size)
    offsets = {k: (int(v[0]), int(v[1])) for k, v in meta["episodes"].items()}
    missing = [e.ref.episode_id for e in cached_entries(index, camera)
               if offsets.get(entry_key(e), (0, -1))[1] != e.length]
    if missing:
        log.info("%s does not hold %d episode(s) the index samples (%s...): not used", folder,
                 len(missing), missing[0])
        return None
    bad = {k: {int(i): msg for i, msg in v.items()} for k, v in meta.get("bad_frames", {}).items()}
    return FrameStore(folder, camera, size, offsets, bad, int(meta["file_bytes"]))


def verify_store(store: FrameStore) -> None:
    """Read every byte of the frames and compare the CRC-32 with the one recorded at build."""
    meta = json.loads((store.folder / INDEX_FILE).read_text())
    crc = 0
    array = store.array
    step = max(1, (64 * 2**20) // max(1, int(np.prod(array.shape[1:]))))
    for start in range(0, len(array), step):
        crc = zlib.crc32(np.ascontiguousarray(array[start:start + step]).data, crc)
    if crc != meta["crc32"]:
        raise FrameCacheError(f"{store.frames_file}: CRC-32 {crc:08x}, expected "
                              f"{meta['crc32']:08x} (recorded at build): the frames are damaged")


def estimate_bytes(index: DatasetIndex, camera: str, size: tuple[int, int]) -> int:
    frames = sum(e.length for e in cached_entries(index, camera))
    return frames * int(size[0]) * int(size[1]) * 3


def check_room(where: Path, needed: int, max_bytes: int | None, what: str) -> None:
    """Refuse (FrameCacheError) a build over ``max_bytes`` or one the disk has no room for."""
    gib = 2**30
    if max_bytes is not None and needed > max_bytes:
        raise FrameCacheError(
            f"{where}: the frame cache of {what} would take {needed / gib:.2f} GiB, over the "
            f"limit of {max_bytes / gib:.2f} GiB (data.frame_cache_max_gb / --max-gb); raise "
            "the limit, lower the image size, or train without the frame cache")
    probe = where
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if free < needed + DISK_HEADROOM:
        raise FrameCacheError(
            f"{where}: not enough disk space for the frame cache of {what}: it needs "
            f"{needed / gib:.2f} GiB (+{DISK_HEADROOM / gib:.2f} GiB headroom), {probe} has "
            f"{free / gib:.2f} GiB free; free space, point XEMBODY_CACHE_DIR at another disk, "
            "or train without the frame cache (data.frame_cache: false)")


def build_store(index: DatasetIndex, camera: str, size: tuple[int, int], *,
                key: str | None = None, max_bytes: int | None = None,
                progress: bool = False) -> FrameStore:
    """Decode and resize every frame of ``camera`` in ``index``'s episodes into a new cache
    folder (atomically); deletes the folders of the same (dataset, camera, size) with other
    keys and leftovers of killed builds. Returns the opened store."""
    size = (int(size[0]), int(size[1]))
    key = key or cache_key(index, camera, size)
    final = folder_for(index, camera, size, key)
    entries = cached_entries(index, camera)
    total = sum(e.length for e in entries)
    shape = (total, size[0], size[1], 3)
    what = f"'{index.name}' camera '{camera}' at {size[0]}x{size[1]} ({total} frames)"
    check_room(final.parent, int(np.prod(shape)), max_bytes, what)
    _remove_leftovers(final)
    bar = None
    if progress:
        bar = tqdm(total=total, desc=f"frame cache {index.name}/{camera}", unit="frame",
                   dynamic_ncols=True, leave=False)
    offsets: dict[str, list[int]] = {}
    bad: dict[str, dict[str, str]] = {}
    crc = 0
    with atomic_dir(final) as tmp:
        array = np.lib.format.open_memmap(tmp / FRAMES_FILE, mode="w+", dtype=np.uint8,
                                          shape=shape)
        offset = 0
        for entry in entries:
            frames = index.reader.read_camera(entry.ref, camera)
            if len(frames) != entry.length:
                raise DataError(f"{frames.where}: {len(frames)} frames, the index says "
                                f"{entry.length}")
            name = entry_key(entry)
            for start in range(0, entry.length, DECODE_CHUNK):
                chunk = range(start, min(entry.length, start + DECODE_CHUNK))
                for t, image in zip(chunk, _decode(frames, chunk, bad.setdefault(name, {}))):
                    if image is not None:
                        array[offset + t] = preprocess_image(image, size)
            if not bad[name]:
                del bad[name]
            crc = zlib.crc32(array[offset:offset + entry.length].data, crc)
            offsets[name] = [offset, entry.length]
            offset += entry.length
            if bar is not None:
                bar.update(entry.length)
        array.flush()
        del array
        file_bytes = (tmp / FRAMES_FILE).stat().st_size
        with open(tmp / FRAMES_FILE, "rb+") as handle:
            os.fsync(handle.fileno())
        meta = {"format": FORMAT, "version": VERSION, "key": key, "dataset": index.name,
                "spec": index.spec.name, "data": str(index.path), "camera": camera,
                "image_size": list(size), "shape": list(shape), "dtype": "uint8",
                "file_bytes": file_bytes, "crc32": crc, "episodes": offsets, "bad_frames": bad,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S"), "complete": True}
        (tmp / INDEX_FILE).write_text(json.dumps(meta))
    if bar is not None:
        bar.close()
    for name, frames_bad in bad.items():
        log.warning("frame cache %s: %d frame(s) of %s cannot be decoded (a sample that needs "
                    "one fails as without the cache): %s", final.name, len(frames_bad), name,
                    next(iter(frames_bad.values())))
    _remove_stale(final)
    store = open_store(index, camera, size, key)
    assert store is not None
    return store


def _decode(frames, chunk: range, bad: dict[str, str]) -> list[np.ndarray | None]:
    try:
        return frames.decode_many(list(chunk))
    except DataError:
        out = []
        for t in chunk:  # find which frames fail; keep the reader's own message
            try:
                out.append(frames.decode(t))
            except DataError as exc:
                bad[str(t)] = str(exc)
                out.append(None)
        return out


def _remove_stale(final: Path) -> None:
    """Delete the other keys' folders of this (dataset, camera, size): they can never be read."""
    prefix = final.name.rsplit("-", 1)[0] + "-"
    for other in final.parent.iterdir():
        if other != final and other.name.startswith(prefix) and other.is_dir() \
                and len(other.name) == len(final.name):
            log.info("removing stale frame cache %s", other)
            shutil.rmtree(other, ignore_errors=True)


def _remove_leftovers(final: Path, older_than_s: float = 3600.0) -> None:
    """Delete temporary folders of killed builds of this (dataset, camera, size) untouched
    for an hour (a build in progress keeps writing into its own)."""
    if not final.parent.is_dir():
        return
    prefix = "." + final.name.rsplit("-", 1)[0] + "-"
    now = time.time()
    for other in final.parent.iterdir():
        if other.name.startswith(prefix) and other.name.endswith(".tmp") and other.is_dir():
            stamps = [p.stat().st_mtime for p in other.iterdir()] or [other.stat().st_mtime]
            if now - max(stamps) > older_than_s:
                log.info("removing the leftover of a killed frame cache build: %s", other)
                shutil.rmtree(other, ignore_errors=True)


def needed_cameras(index: DatasetIndex, views: str) -> list[str]:
    """The cameras samples may draw under ``views``, in spec order."""
    used = {c for split in ("train", "val") for e in index.entries[split]
            for c in usable_cameras(index, e, views)}
    return [c.key for c in index.spec.cameras if c.key in used]


def plan(indexes: list[DatasetIndex], size: tuple[int, int], views: str = "all") -> list[dict]:
    """Per (dataset, camera) samples may use: its folder, size in bytes and whether a complete
    cache is there for the data as it is now (``present``; a damaged one counts as absent)."""
    size = (int(size[0]), int(size[1]))
    rows = []
    for index in indexes:
        identity = index.reader.file_identities()
        for camera in needed_cameras(index, views):
            key = cache_key(index, camera, size, identity)
            folder = folder_for(index, camera, size, key)
            try:
                present = open_store(index, camera, size, key) is not None
            except FrameCacheError:
                present = False
            rows.append({"dataset": index.name, "camera": camera, "folder": folder,
                         "bytes": estimate_bytes(index, camera, size), "present": present})
    return rows


def check_plan(indexes: list[DatasetIndex], size: tuple[int, int], views: str,
               max_bytes: int | None) -> list[dict]:
    """Refuse (FrameCacheError) caches of these datasets over ``max_bytes`` in all, or whose
    missing parts the disk has no room for, before anything is built; returns :func:`plan`."""
    rows = plan(indexes, size, views)
    total = sum(r["bytes"] for r in rows)
    what = f"{len({r['dataset'] for r in rows})} dataset(s) at {size[0]}x{size[1]}"
    if rows and max_bytes is not None and total > max_bytes:
        check_room(rows[0]["folder"].parent, total, max_bytes, what)
    by_root: dict[Path, int] = {}
    for r in rows:
        if not r["present"]:
            root = r["folder"].parent
            by_root[root] = by_root.get(root, 0) + r["bytes"]
    for root, missing in by_root.items():
        check_room(root, missing, None, what)
    return rows


@dataclass
class CacheReport:
    """What :func:`ensure_frame_stores` did for one (dataset, camera)."""

    dataset: str
    camera: str
    folder: str
    frames: int
    bytes: int
    action: str  # opened | built | rebuilt | skipped
    seconds: float = 0.0
    note: str = ""


def ensure_frame_stores(index: DatasetIndex, size: tuple[int, int], views: str = "all", *,
                        build: bool = True, max_bytes: int | None = None,
                        progress: bool = False) -> list[CacheReport]:
    """Open (building or rebuilding where ``build``) the frame caches of every camera samples
    of ``index`` may use at ``size``, and attach them to the index so samples read them.

    Without ``build`` a missing cache raises FrameCacheError (what a DDP rank that waits for
    rank 0's build wants to hear), as does a damaged one; with it a damaged one is rebuilt.
    """
    size = (int(size[0]), int(size[1]))
    reports = []
    identity = index.reader.file_identities()
    for camera in needed_cameras(index, views):
        t0 = time.perf_counter()
        key = cache_key(index, camera, size, identity)
        action = "opened"
        try:
            store = open_store(index, camera, size, key)
        except FrameCacheError as exc:
            if not build:
                raise
            log.warning("rebuilding a damaged frame cache: %s", exc)
            shutil.rmtree(folder_for(index, camera, size, key), ignore_errors=True)
            store, action = None, "rebuilt"
        if store is None:
            if not build:
                raise FrameCacheError(
                    f"{folder_for(index, camera, size, key)}: no frame cache of '{index.name}' "
                    f"camera '{camera}' at {size[0]}x{size[1]} for the data as it is now "
                    "(build it with `xembody data cache build`)")
            store = build_store(index, camera, size, key=key, max_bytes=max_bytes,
                                progress=progress)
            action = "built" if action == "opened" else action
        index.attach_frame_store(store)
        reports.append(CacheReport(index.name, camera, str(store.folder),
                                   sum(n for _, n in store.offsets.values()), store.nbytes,
                                   action, time.perf_counter() - t0))
    return reports
