"""The texture generators: ``kind`` -> a function drawing a :class:`~xembody.sim.engine.textures.TextureSpec`.

Each generator takes the spec and returns a float image ``[height, width, 3]`` in 0..1 (row 0
at the top), drawn only from the spec (its ``seed``, ``split`` stream via ``ts.rng(...)``, size
and options); :meth:`TextureSpec.generate <xembody.sim.engine.textures.TextureSpec.generate>`
turns it into uint8. :data:`GENERATORS` maps each kind to its generator; an unknown option
falls back to the generator's default. The drawing helpers (:func:`fill`, :func:`noise`,
:func:`digits`...) paint float images in place.

Change a generator's output and bump :data:`GENERATOR_VERSION`, so cached PNGs of the old
drawing go unused.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable
from typing import Protocol

import numpy as np


class TextureSpec(Protocol):
    """What a generator reads of a :class:`xembody.sim.engine.textures.TextureSpec` (defined
    there, with the cache key; a protocol here so the two modules do not import each other)."""

    width: int
    height: int

    @property
    def opts(self) -> dict: ...

    def rng(self, *salt: int) -> np.random.Generator: ...


GENERATOR_VERSION = 1  # bump when any generator's output changes: old cache files go unused
SPLITS = {"train": 1, "eval": 2, "fixed": 3}  # each split's random stream: part of every seed


# --- drawing helpers (float images in 0..1, [H, W, 3]) ---------------------------------------
def hsv(h: float, s: float, v: float) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1))))


def noise(rng: np.random.Generator, h: int, w: int, cells: float) -> np.ndarray:
    """Smooth value noise ``[h, w]`` in about -1..1 with features ``cells`` pixels apart."""
    gh, gw = int(np.ceil(h / cells)) + 2, int(np.ceil(w / cells)) + 2
    grid = rng.uniform(-1, 1, (gh, gw))
    y = np.arange(h) / cells
    x = np.arange(w) / cells
    y0, x0 = y.astype(int), x.astype(int)
    fy, fx = (y - y0)[:, None], (x - x0)[None, :]
    fy, fx = fy * fy * (3 - 2 * fy), fx * fx * (3 - 2 * fx)
    a, b = grid[y0][:, x0], grid[y0][:, x0 + 1]
    c, d = grid[y0 + 1][:, x0], grid[y0 + 1][:, x0 + 1]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def fill(img: np.ndarray, x0: float, y0: float, x1: float, y1: float, colour) -> None:
    """Paint the pixel rectangle ``[y0, y1) x [x0, x1)`` (clipped)."""
    h, w = img.shape[:2]
    a, b = max(0, int(round(y0))), min(h, int(round(y1)))
    c, d = max(0, int(round(x0))), min(w, int(round(x1)))
    if a < b and c < d:
        img[a:b, c:d] = colour


def frame(img, x0, y0, x1, y1, colour, t: float = 1.0) -> None:
    for r in ((x0, y0, x1, y0 + t), (x0, y1 - t, x1, y1), (x0, y0, x0 + t, y1), (x1 - t, y0, x1, y1)):
        fill(img, *r, colour)


def ellipse(img, cx, cy, rx, ry, colour) -> None:
    h, w = img.shape[:2]
    yy, xx = np.ogrid[:h, :w]
    img[((xx - cx) / max(rx, 0.5)) ** 2 + ((yy - cy) / max(ry, 0.5)) ** 2 <= 1] = colour


# a b c d e f g: top, top right, bottom right, bottom, bottom left, top left, middle
SEGMENTS = {"0": "abcdef", "1": "bc", "2": "abged", "3": "abgcd", "4": "fgbc", "5": "afgcd",
            "6": "afgedc", "7": "abc", "8": "abcdefg", "9": "abcdfg"}


def digits(img, text: str, x0: float, y0: float, height: float, colour) -> float:
    """Seven-segment ``text`` (digits) with its top-left at ``(x0, y0)``, ``height`` pixels
    tall; returns the x after the last digit."""
    w, t = height * 0.55, max(1.0, height * 0.16)
    for ch in text:
        on = SEGMENTS[ch]
        m = y0 + height / 2
        seg = {"a": (x0, y0, x0 + w, y0 + t), "d": (x0, y0 + height - t, x0 + w, y0 + height),
               "g": (x0, m - t / 2, x0 + w, m + t / 2), "f": (x0, y0, x0 + t, m),
               "e": (x0, m, x0 + t, y0 + height), "b": (x0 + w - t, y0, x0 + w, m),
               "c": (x0 + w - t, m, x0 + w, y0 + height)}
        for s in on:
            fill(img, *seg[s], colour)
        x0 += w + t * 1.4
    return x0


def text_lines(img, rng, x0, y0, x1, y1, colour, line: float = 3.0) -> None:
    """Rows of word-like dashes filling the box (text seen from afar)."""
    y = y0
    while y + line <= y1:
        x = x0
        end = x1 - rng.uniform(0, 0.4) * (x1 - x0)
        while x < end:
            word = rng.uniform(2, 7) * line * 0.6
            fill(img, x, y, min(x + word, end), y + max(1.0, line * 0.55), colour)
            x += word + line * 0.6
        y += line * 1.6


# --- generators: each takes the spec and returns float [H, W, 3] in 0..1 --------------------
Generator = Callable[[TextureSpec], np.ndarray]
GENERATORS: dict[str, Generator] = {}


def generator(name: str):
    def register(fn: Generator) -> Generator:
        GENERATORS[name] = fn
        return fn
    return register


def _colour(o: dict, key: str, default) -> np.ndarray:
    return np.asarray(o.get(key, default), dtype=float)


def _grain(ts: TextureSpec, rng, amount: float, cells: float) -> np.ndarray:
    return amount * noise(rng, ts.height, ts.width, cells)[..., None]


@generator("plaster")
def plaster(ts: TextureSpec) -> np.ndarray:
    """Painted plaster: options ``colour`` (rgb 0..1)."""
    rng = ts.rng()
    base = _colour(ts.opts, "colour", hsv(rng.random(), rng.uniform(0.05, 0.3), 0.85))
    return base * (1 + _grain(ts, rng, 0.05, 9) + _grain(ts, rng, 0.03, 2))


def _base_wall(ts: TextureSpec, style: str, colour: np.ndarray, rng) -> np.ndarray:
    """A wall pattern over the whole image: plaster, brick, panelling, wallpaper or tiles."""
    h, w = ts.height, ts.width
    img = colour * (1 + _grain(ts, rng, 0.04, 8) + _grain(ts, rng, 0.025, 1.5))
    if style == "brick":
        bh = max(3, h // 28)
        bw = bh * 2.2
        mortar = colour * 0.55 + 0.4
        for r, y in enumerate(range(0, h, bh)):
            off = (r % 2) * bw / 2
            x = -off
            while x < w:
                tone = colour * rng.uniform(0.8, 1.15)
                fill(img, x + 1, y + 1, x + bw, y + bh, tone)
                x += bw
            fill(img, 0, y, w, y + 1, mortar)
        img *= 1 + _grain(ts, rng, 0.06, 2)
    elif style == "panel":
        pw = rng.uniform(0.08, 0.14) * w
        for x in np.arange(0, w, pw):
            fill(img, x, 0, x + pw, h, colour * rng.uniform(0.85, 1.1))
            fill(img, x, 0, x + 1, h, colour * 0.55)
        img *= 1 + 0.08 * noise(rng, h, w, 1.2)[..., None]
    elif style == "wallpaper":
        ink = colour * rng.uniform(0.6, 0.8) + hsv(rng.random(), 0.5, 0.2)
        period = rng.uniform(6, 12)
        motif = rng.integers(3)
        yy, xx = np.mgrid[:h, :w]
        if motif == 0:  # stripes
            mask = (xx % period) < period * rng.uniform(0.25, 0.5)
        elif motif == 1:  # dots
            mask = ((xx % period - period / 2) ** 2 + (yy % period - period / 2) ** 2
                    < (period * 0.22) ** 2)
        else:  # diamonds
            mask = (np.abs(xx % period - period / 2) + np.abs(yy % period - period / 2)
                    < period * 0.3)
        img[mask] = ink
    elif style == "tile":
        t = max(4, int(rng.uniform(0.035, 0.06) * h))
        grout = np.full(3, 0.85) if colour.mean() < 0.6 else colour * 0.6
        img[::t, :] = grout
        img[:, ::t] = grout
    return img


def _poster(img, rng, x0, y0, x1, y1) -> None:
    """A poster: background, blobs or stripes, a title block and text lines."""
    bg = hsv(rng.random(), rng.uniform(0.2, 0.9), rng.uniform(0.4, 1.0))
    fill(img, x0, y0, x1, y1, bg)
    w, h = x1 - x0, y1 - y0
    if rng.random() < 0.5:
        for _ in range(int(rng.integers(2, 6))):
            sub = img[int(y0):int(y1), int(x0):int(x1)]
            ellipse(sub, rng.uniform(0, w), rng.uniform(0, h * 0.7), rng.uniform(0.1, 0.35) * w,
                    rng.uniform(0.1, 0.3) * h, hsv(rng.random(), rng.uniform(0.4, 1), rng.random()))
    else:
        n = int(rng.integers(2, 6))
        for k in range(n):
            c = hsv(rng.random(), rng.uniform(0.3, 1), rng.uniform(0.2, 1))
            if rng.random() < 0.5:
                fill(img, x0, y0 + k * h * 0.7 / n, x1, y0 + (k + 0.5) * h * 0.7 / n, c)
            else:
                fill(img, x0 + k * w / n, y0, x0 + (k + 0.5) * w / n, y0 + h * 0.7, c)
    ink = np.zeros(3) if bg.mean() > 0.5 else np.ones(3)
    fill(img, x0 + w * 0.1, y0 + h * 0.72, x1 - w * 0.1, y0 + h * 0.8, ink)
    text_lines(img, rng, x0 + w * 0.1, y0 + h * 0.83, x1 - w * 0.1, y1 - h * 0.03, ink * 0.8 + 0.1,
               line=max(1.5, h * 0.04))
    frame(img, x0, y0, x1, y1, np.full(3, 0.12), max(1.0, w * 0.03))


def _notice_board(img, rng, x0, y0, x1, y1) -> None:
    cork = hsv(rng.uniform(0.07, 0.1), rng.uniform(0.4, 0.6), rng.uniform(0.5, 0.7))
    fill(img, x0, y0, x1, y1, cork)
    w, h = x1 - x0, y1 - y0
    for _ in range(int(rng.integers(3, 8))):
        pw, ph = rng.uniform(0.15, 0.3) * w, rng.uniform(0.2, 0.4) * h
        px, py = rng.uniform(x0, x1 - pw), rng.uniform(y0, y1 - ph)
        paper = hsv(rng.random(), rng.uniform(0, 0.35), rng.uniform(0.85, 1))
        fill(img, px, py, px + pw, py + ph, paper)
        text_lines(img, rng, px + 1, py + 2, px + pw - 1, py + ph - 1, np.full(3, 0.2), 2.0)
        fill(img, px + pw / 2 - 1, py, px + pw / 2 + 1, py + 2, hsv(rng.random(), 0.9, 0.9))
    frame(img, x0, y0, x1, y1, hsv(0.08, 0.5, 0.3), max(1.0, w * 0.03))


def _door(img, rng, x0, y0, x1, y1, number: int, px_per_m: float) -> None:
    """A door with its frame, handle, a number plate with ``number`` and a kick plate."""
    w, h = x1 - x0, y1 - y0
    trim = hsv(rng.random(), rng.uniform(0, 0.3), rng.uniform(0.15, 0.95))
    fill(img, x0 - 0.06 * px_per_m, y0 - 0.06 * px_per_m, x1 + 0.06 * px_per_m, y1, trim)
    wood = rng.random() < 0.5
    leaf = (hsv(rng.uniform(0.05, 0.1), rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.65)) if wood
            else hsv(rng.random(), rng.uniform(0.2, 0.7), rng.uniform(0.3, 0.8)))
    sub = img[int(y0):int(y1), int(x0):int(x1)]
    sub[:] = leaf
    if wood:
        sub *= 1 + 0.1 * noise(rng, *sub.shape[:2], 1.5)[..., None]
    if rng.random() < 0.5:  # a narrow window
        fill(img, x0 + w * 0.6, y0 + h * 0.12, x0 + w * 0.8, y0 + h * 0.45, np.array([0.55, 0.65, 0.75]))
    fill(img, x0 + w * 0.08, y0 + h * 0.5, x0 + w * 0.2, y0 + h * 0.53, np.full(3, 0.8))  # handle
    fill(img, x0, y1 - h * 0.1, x1, y1, leaf * 0.6 + 0.25)  # kick plate
    # number plate beside the door at eye height, and on the door itself
    plate = hsv(rng.random(), rng.uniform(0.1, 0.8), rng.uniform(0.1, 0.35))
    for px, py in ((x0 + w * 0.25, y0 + h * 0.18),):
        ph = 0.16 * px_per_m
        pw = ph * 2.2
        fill(img, px, py, px + pw, py + ph, plate)
        digits(img, f"{number:03d}", px + ph * 0.15, py + ph * 0.15, ph * 0.7, np.full(3, 0.95))


@generator("wall")
def wall(ts: TextureSpec) -> np.ndarray:
    """One face of a wall piece, ``height`` px for ``wall_h`` metres (row 0 at the top): a
    base pattern (``style``: plaster, brick, panel, wallpaper, tile; ``colour``), an optional
    dado (``dado``: the lower 0.9 m's colour) and a skirting board (``skirting`` colour).
    Doors, posters and boards are decals of their own (``door``, ``poster``, ``board``)."""
    o = ts.opts
    rng = ts.rng()
    px_per_m = ts.height / float(o.get("wall_h", 2.6))
    colour = _colour(o, "colour", (0.85, 0.85, 0.82))
    img = _base_wall(ts, o.get("style", "plaster"), colour, ts.rng(7))
    if o.get("dado"):
        lower = _colour(o, "dado", colour * 0.8)
        top = ts.height - 0.9 * px_per_m
        img[int(top):] = lower * (1 + _grain(ts, rng, 0.03, 3)[int(top):])
        fill(img, 0, top - 2, ts.width, top, lower * 0.7)
    skirting = max(2.0, 0.1 * px_per_m)
    fill(img, 0, ts.height - skirting, ts.width, ts.height, _colour(o, "skirting", (0.3, 0.25, 0.2)))
    return img


WALL_STYLES = ("plaster", "brick", "panel", "wallpaper", "tile")


def wall_style(split: str, index: int) -> dict:
    """The options of wall style ``index`` of ``split`` (a finite set per split, so the cache
    stays bounded): pattern, colour, dado and skirting."""
    rng = np.random.default_rng([SPLITS[split], int(index), 77])
    style = WALL_STYLES[int(rng.integers(len(WALL_STYLES)))]
    if style == "brick":
        colour = hsv(rng.uniform(0.0, 0.08), rng.uniform(0.35, 0.65), rng.uniform(0.45, 0.75))
    elif style == "panel":
        colour = hsv(rng.uniform(0.05, 0.11), rng.uniform(0.35, 0.6), rng.uniform(0.35, 0.7))
    else:
        colour = hsv(rng.random(), rng.uniform(0.05, 0.6), rng.uniform(0.45, 0.95))
    skirting = hsv(rng.random(), rng.uniform(0, 0.5), rng.uniform(0.1, 0.6))
    out = {"style": style, "colour": tuple(np.round(colour, 3)),
           "skirting": tuple(np.round(skirting, 3))}
    if style in ("plaster", "wallpaper", "tile") and rng.random() < 0.6:
        dado = hsv(rng.random(), rng.uniform(0.3, 0.8), rng.uniform(0.25, 0.8))
        out["dado"] = tuple(np.round(dado, 3))
    return out


@generator("door")
def door(ts: TextureSpec) -> np.ndarray:
    """A door in its frame (the image spans frame and leaf, 2.2 m tall): wood or painted
    leaf, maybe a window, handle, kick plate, and a plate with its 3-digit ``number``
    (default: drawn from the seed)."""
    rng = ts.rng()
    img = np.ones((ts.height, ts.width, 3)) * 0.5
    px_per_m = ts.height / 2.2
    number = int(ts.opts.get("number", rng.integers(100, 999)))
    m = 0.06 * px_per_m
    _door(img, rng, m, m, ts.width - m, ts.height, number, px_per_m)
    return img


@generator("board")
def board(ts: TextureSpec) -> np.ndarray:
    """A notice board: cork with pinned papers of text lines."""
    img = np.ones((ts.height, ts.width, 3))
    _notice_board(img, ts.rng(), 0, 0, ts.width, ts.height)
    return img


@generator("floor")
def floor(ts: TextureSpec) -> np.ndarray:
    """A floor tile image (tiles ``tiling`` per metre of ``metres`` square): ``style`` carpet,
    tiles, wood or linoleum; ``colour``."""
    o = ts.opts
    rng = ts.rng()
    h, w = ts.height, ts.width
    colour = _colour(o, "colour", (0.6, 0.6, 0.6))
    style = o.get("style", "tiles")
    px_per_m = w / float(o.get("metres", 4.0))
    img = colour * (1 + _grain(ts, rng, 0.05, 12))
    if style == "carpet":
        img *= 1 + 0.12 * rng.uniform(-1, 1, (h, w, 1)) + _grain(ts, rng, 0.08, 3)
        if rng.random() < 0.5:  # a woven pattern
            yy, xx = np.mgrid[:h, :w]
            img[((xx + yy) // 4) % 6 == 0] *= 0.85
    elif style == "tiles":
        t = max(4, int(rng.choice([0.3, 0.4, 0.5, 0.6]) * px_per_m))
        for i in range(0, h, t):
            for j in range(0, w, t):
                tone = colour * rng.uniform(0.9, 1.08)
                if rng.random() < 0.06:  # accent tiles make places differ
                    tone = hsv(rng.random(), 0.5, colour.mean())
                fill(img, j + 1, i + 1, j + t, i + t, tone)
        img *= 1 + _grain(ts, rng, 0.04, 2)
    elif style == "wood":
        ph = max(3, int(0.14 * px_per_m))
        for i in range(0, h, ph):
            x = -rng.uniform(0, 1.2) * px_per_m
            while x < w:
                length = rng.uniform(0.8, 1.6) * px_per_m
                fill(img, x + 1, i + 1, x + length, i + ph, colour * rng.uniform(0.8, 1.15))
                x += length
        img *= 1 + 0.1 * noise(rng, h, w, 1.0)[..., None]
    else:  # linoleum: mottled with speckles
        img *= 1 + _grain(ts, rng, 0.08, 5)
        img[rng.random((h, w)) < 0.02] *= 0.7
    return img


@generator("ground")
def ground(ts: TextureSpec) -> np.ndarray:
    """Outdoor ground: ``style`` grass, gravel, bark, dirt, asphalt, concrete (slabs
    ``slab`` metres, image ``metres`` square) or leaves; ``colour``."""
    o = ts.opts
    rng = ts.rng()
    h, w = ts.height, ts.width
    colour = _colour(o, "colour", (0.4, 0.5, 0.3))
    style = o.get("style", "grass")
    img = colour * (1 + _grain(ts, rng, 0.12, 16) + _grain(ts, rng, 0.08, 4))
    speck = rng.random((h, w, 1))
    if style == "grass":
        img *= 1 + 0.25 * (speck - 0.5)
        img[speck[..., 0] < 0.04] = colour * 1.35
    elif style in ("gravel", "asphalt"):
        img *= 1 + (0.5 if style == "gravel" else 0.25) * (speck - 0.5)
        if style == "gravel":
            for _ in range(int(h * w / 60)):
                ellipse(img, rng.uniform(0, w), rng.uniform(0, h), rng.uniform(0.8, 2),
                        rng.uniform(0.6, 1.6), colour * rng.uniform(0.6, 1.4))
    elif style in ("bark", "leaves", "dirt"):
        n = {"bark": 1.0, "leaves": 0.6, "dirt": 0.15}[style]
        for _ in range(int(h * w / 30 * n)):
            tone = (colour * rng.uniform(0.5, 1.3) if style != "leaves" else
                    hsv(rng.uniform(0.02, 0.14), rng.uniform(0.5, 0.9), rng.uniform(0.25, 0.6)))
            ellipse(img, rng.uniform(0, w), rng.uniform(0, h), rng.uniform(1, 3),
                    rng.uniform(0.5, 1.5), tone)
    elif style == "concrete":
        t = max(4, int(float(o.get("slab", 1.0)) * w / float(o.get("metres", 4.0))))
        img *= 1 + 0.1 * (speck - 0.5)
        img[::t, :] *= 0.7
        img[:, ::t] *= 0.7
    return img


@generator("surface")
def surface(ts: TextureSpec) -> np.ndarray:
    """Furniture and object surfaces: ``style`` wood, fabric, metal, laminate or bark;
    ``colour``."""
    o = ts.opts
    rng = ts.rng()
    h, w = ts.height, ts.width
    colour = _colour(o, "colour", (0.5, 0.4, 0.3))
    style = o.get("style", "wood")
    img = colour * (1 + _grain(ts, rng, 0.05, 8))
    if style == "wood":
        stretch = noise(rng, h, w * 8, 3.0)[:, ::8]
        img *= 1 + 0.15 * np.sin(np.linspace(0, 30, h)[:, None] + 4 * stretch)[..., None]
    elif style == "fabric":
        yy, xx = np.mgrid[:h, :w]
        img *= 1 + 0.08 * (((xx + yy) % 3 == 0) - 0.3)[..., None] + _grain(ts, rng, 0.06, 2)
    elif style == "metal":
        img *= 1 + 0.06 * noise(rng, h, w, 1.0)[..., None] * np.ones((1, w, 1))
    elif style == "bark":
        ridges = noise(rng, h * 6, w, 2.0)[::6]
        img *= 1 + 0.3 * ridges[..., None]
    return img


@generator("facade")
def facade(ts: TextureSpec) -> np.ndarray:
    """A building face: ``floors`` x ``bays`` windows (frames, sills, lit or dark panes,
    blinds) on a ``style`` wall (plaster, brick, panel), a door and a shop sign with a
    number on the ground floor; ``colour``."""
    o = ts.opts
    rng = ts.rng()
    floors, bays = int(o.get("floors", 3)), int(o.get("bays", 3))
    colour = _colour(o, "colour", (0.7, 0.6, 0.5))
    img = _base_wall(ts, o.get("style", "plaster"), colour, ts.rng(7))
    fh, bw = ts.height / floors, ts.width / bays
    glass = hsv(rng.uniform(0.52, 0.64), rng.uniform(0.1, 0.4), rng.uniform(0.15, 0.4))
    trim = hsv(rng.random(), rng.uniform(0, 0.3), rng.choice([0.15, 0.9]))
    ww, wh = rng.uniform(0.35, 0.65), rng.uniform(0.4, 0.6)
    door_bay = int(rng.integers(bays))
    for f in range(floors):
        for b in range(bays):
            x0 = b * bw + bw * (1 - ww) / 2
            y0 = ts.height - (f + 1) * fh + fh * 0.2
            if f == 0 and b == door_bay:
                fill(img, b * bw + bw * 0.3, ts.height - fh * 0.75, b * bw + bw * 0.7, ts.height, trim)
                fill(img, b * bw + bw * 0.35, ts.height - fh * 0.7, b * bw + bw * 0.65, ts.height,
                     hsv(rng.random(), 0.5, 0.35))
                continue
            pane = glass * rng.uniform(0.7, 1.3)
            if rng.random() < 0.15:
                pane = np.array([0.9, 0.8, 0.5])  # a lit window
            frame(img, x0 - 1, y0 - 1, x0 + bw * ww + 1, y0 + fh * wh + 1, trim, 1.5)
            fill(img, x0, y0, x0 + bw * ww, y0 + fh * wh, pane)
            if rng.random() < 0.3:  # blinds half down
                fill(img, x0, y0, x0 + bw * ww, y0 + fh * wh * rng.uniform(0.2, 0.7),
                     np.array([0.85, 0.83, 0.78]))
            fill(img, x0 - 2, y0 + fh * wh + 1, x0 + bw * ww + 2, y0 + fh * wh + 3, trim * 0.8 + 0.1)
    if floors > 1 and rng.random() < 0.7:  # a shop sign over the ground floor
        sign = hsv(rng.random(), rng.uniform(0.5, 1), rng.uniform(0.4, 0.9))
        y0 = ts.height - fh * 1.0
        fill(img, 0, y0, ts.width, y0 + fh * 0.18, sign)
        text_lines(img, rng, bw * 0.2, y0 + fh * 0.04, ts.width * 0.7, y0 + fh * 0.15,
                   np.ones(3) if sign.mean() < 0.5 else np.zeros(3), max(2.0, fh * 0.05))
        digits(img, str(int(o.get("number", rng.integers(1, 999)))), ts.width * 0.8,
               y0 + fh * 0.03, fh * 0.12, np.ones(3))
    return img


@generator("sign")
def sign(ts: TextureSpec) -> np.ndarray:
    """A street or notice sign: a coloured plate with a number and text lines."""
    rng = ts.rng()
    h, w = ts.height, ts.width
    img = np.ones((h, w, 3)) * hsv(rng.choice([0.0, 0.33, 0.6, 0.12, 0.75]), 0.85,
                                   rng.uniform(0.45, 0.9))
    frame(img, 0, 0, w, h, np.ones(3), max(1.0, w * 0.05))
    digits(img, str(int(ts.opts.get("number", rng.integers(1, 99)))), w * 0.12, h * 0.12,
           h * 0.4, np.ones(3))
    text_lines(img, rng, w * 0.12, h * 0.62, w * 0.88, h * 0.9, np.ones(3), max(2.0, h * 0.08))
    return img


@generator("poster")
def poster(ts: TextureSpec) -> np.ndarray:
    """A poster filling the image (blobs or stripes, title, text lines)."""
    img = np.ones((ts.height, ts.width, 3))
    _poster(img, ts.rng(), 0, 0, ts.width, ts.height)
    return img


@generator("marker")
def marker(ts: TextureSpec) -> np.ndarray:
    """A bright corner marker: saturated ``colour`` with a white border and a dark bar
    pattern (the drone's landmarks)."""
    rng = ts.rng()
    h, w = ts.height, ts.width
    img = np.ones((h, w, 3)) * _colour(ts.opts, "colour", hsv(rng.random(), 0.9, 0.95))
    frame(img, 0, 0, w, h, np.ones(3), max(2.0, w * 0.08))
    for k in range(int(rng.integers(2, 4))):
        fill(img, w * 0.2, h * (0.25 + 0.2 * k), w * 0.8, h * (0.33 + 0.2 * k), np.full(3, 0.1))
    return img
