"""Procedural textures for the simulated world: numpy images -> PNG files -> MuJoCo textures.

A texture is described by a :class:`TextureSpec` (generator ``kind``, ``seed``, random
``split``, size in pixels, options); :meth:`TextureSpec.generate` draws it from those alone, so
a spec is the same image on every machine. :func:`texture_file` returns a PNG of it in the
texture cache (``$XEMBODY_CACHE_DIR/textures`` when set, else ``~/.cache/xembody/textures``),
named by a hash of the spec and :data:`GENERATOR_VERSION`, written atomically; a cached file
that fails the PNG check (signature, chunk CRCs, size, pixel data) is regenerated, never
loaded. Nothing is downloaded.

Images are uint8 ``[H, W, 3]`` RGB with row 0 at the top. Wall-like textures (``wall``,
``facade``, ``poster``, ``door``...) are drawn for one box face mapped once (MuJoCo
``texuniform="false"``): ``width`` x ``height`` pixels span the face, row 0 at its top edge.
Ground-like textures (``carpet``, ``grass``...) tile (``texuniform="true"``), one image per
``Look.repeat`` metres.

Splits: ``"train"`` and ``"eval"`` seed disjoint random streams (the split is part of every
generator's seed), so an evaluation scene never shows a texture of a training layout.

The generators themselves (and the drawing helpers they share) are in
:mod:`xembody.sim.engine.texture_patterns`; this module holds the spec, the PNG writer and
checker, and the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from xembody.atomic import write_bytes_atomic
from xembody.sim.engine.texture_patterns import (  # noqa: F401 (the generators' public names)
    GENERATOR_VERSION,
    GENERATORS,
    SPLITS,
    WALL_STYLES,
    digits,
    wall_style,
)


@dataclass(frozen=True)
class TextureSpec:
    """What a texture is: ``kind`` (a key of :data:`GENERATORS`), ``seed`` (the design),
    ``split`` (a key of :data:`SPLITS`: its random stream), ``width`` x ``height`` pixels, and
    generator ``options`` as sorted ``(name, value)`` pairs of JSON-able values."""

    kind: str
    seed: int
    split: str = "train"
    width: int = 64
    height: int = 64
    options: tuple = field(default=())

    def __post_init__(self):
        if self.kind not in GENERATORS:
            raise KeyError(f"unknown texture kind '{self.kind}'; known: {sorted(GENERATORS)}")
        if self.split not in SPLITS:
            raise ValueError(f"split: one of {list(SPLITS)}, got {self.split!r}")
        if not (4 <= self.width <= 1024 and 4 <= self.height <= 1024):
            raise ValueError(f"texture size {self.width} x {self.height}: 4..1024 px each")

    @property
    def opts(self) -> dict:
        return dict(self.options)

    def key(self) -> str:
        """Hash of the spec and the generator version (the cache file's name)."""
        text = json.dumps([GENERATOR_VERSION, self.kind, int(self.seed), self.split,
                           self.width, self.height, [list(o) for o in self.options]])
        return hashlib.sha1(text.encode()).hexdigest()[:20]

    def rng(self, *salt: int) -> np.random.Generator:
        return np.random.default_rng([SPLITS[self.split], int(self.seed),
                                      zlib.crc32(self.kind.encode()), *salt])

    def generate(self) -> np.ndarray:
        """The image, uint8 ``[height, width, 3]``."""
        img = GENERATORS[self.kind](self)
        assert img.shape == (self.height, self.width, 3), (self.kind, img.shape)
        return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)


def spec(kind: str, seed: int, split: str = "train", width: int = 64, height: int = 64,
         **options) -> TextureSpec:
    """:class:`TextureSpec` with keyword options (sorted, so equal options hash equally)."""
    return TextureSpec(kind, int(seed), split, int(width), int(height),
                       tuple(sorted((k, _plain(v)) for k, v in options.items())))


def _plain(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_plain(x) for x in v)
    if isinstance(v, (np.floating, float)):
        return round(float(v), 4)
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    return v


# --- PNG (written and checked here: a truncated or corrupt cache file must be detected) -----
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))


def encode_png(img: np.ndarray) -> bytes:
    """An 8-bit RGB PNG of ``img`` (uint8 ``[H, W, 3]``)."""
    h, w, c = img.shape
    if c != 3 or img.dtype != np.uint8:
        raise ValueError(f"encode_png: uint8 [H, W, 3], got {img.dtype} {img.shape}")
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * 3)], axis=1)
    return (PNG_SIGNATURE + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)) + _chunk(b"IEND", b""))


def check_png(data: bytes, size: tuple[int, int] | None = None) -> tuple[int, int]:
    """``(height, width)`` of a PNG written by :func:`encode_png`; ValueError when the
    signature, a chunk's CRC, the header, the size (``(height, width)``, if given) or the
    amount of pixel data is wrong."""
    if not data.startswith(PNG_SIGNATURE):
        raise ValueError("not a PNG (signature)")
    pos, header, idat, ended = len(PNG_SIGNATURE), None, [], False
    while pos < len(data):
        if pos + 8 > len(data):
            raise ValueError("truncated chunk header")
        (length,), tag = struct.unpack(">I", data[pos:pos + 4]), data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        crc = data[pos + 8 + length:pos + 12 + length]
        if len(body) != length or len(crc) != 4:
            raise ValueError(f"truncated chunk {tag!r}")
        if struct.unpack(">I", crc)[0] != zlib.crc32(tag + body):
            raise ValueError(f"CRC mismatch in chunk {tag!r}")
        if tag == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif tag == b"IDAT":
            idat.append(body)
        elif tag == b"IEND":
            ended = True
            break
        pos += 12 + length
    if header is None or not ended:
        raise ValueError("missing IHDR or IEND")
    w, h, depth, colour = header[:4]
    if (depth, colour) != (8, 2):
        raise ValueError(f"expected 8-bit RGB, got depth {depth} colour type {colour}")
    if size is not None and (h, w) != tuple(size):
        raise ValueError(f"size {h} x {w}, expected {size[0]} x {size[1]}")
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as exc:
        raise ValueError(f"bad pixel data: {exc}") from None
    if len(raw) != h * (1 + 3 * w):
        raise ValueError(f"pixel data {len(raw)} bytes, expected {h * (1 + 3 * w)}")
    return h, w


def cache_dir() -> Path:
    """Where texture PNGs are cached (``$XEMBODY_CACHE_DIR/textures`` or
    ``~/.cache/xembody/textures``)."""
    root = os.environ.get("XEMBODY_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "xembody"
    return base / "textures"


def texture_file(ts: TextureSpec, directory: Path | None = None) -> Path:
    """The PNG of ``ts`` in the cache, generated (and written atomically) when missing or
    when the cached file fails :func:`check_png`."""
    directory = directory or cache_dir()
    path = directory / f"{ts.kind}-{ts.key()}.png"
    try:
        check_png(path.read_bytes(), (ts.height, ts.width))
        return path
    except (OSError, ValueError):
        pass
    return write_bytes_atomic(path, encode_png(ts.generate()))
