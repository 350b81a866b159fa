"""The parts every navigation scene is made of: primitives (:class:`Prim`), textured
materials (:class:`Look`), the :class:`Scene` itself (MJCF and occupancy grid), colours and
lighting."""

from __future__ import annotations

import colorsys
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from xembody.sim.engine import textures as tx
from xembody.sim.engine.mjcf import Mjcf, sub
from xembody.sim.navigation import grid as occ
from xembody.sim.navigation.robots import (
    FLOOR_CONAFFINITY,
    FLOOR_CONTYPE,
    SOLID_CONAFFINITY,
    SOLID_CONTYPE,
    VISUAL,
)
from xembody.sim.navigation.scenes.streets import RoadGrid

# scenes that a wrist camera sees close up: their boxes keep MuJoCo's 4 x 4 quads per face
CLOSE_UP_FAMILIES = frozenset({"egg_kitchen"})


@dataclass
class Prim:
    """One geom of a scene. ``pos`` is the centre; ``size`` is MJCF's (box half extents,
    cylinder radius and half height, sphere radius, ellipsoid semi-axes, capsule radius and
    half length); ``fromto`` (a capsule's end points) replaces ``pos`` and ``size[1:]``.
    ``solid`` geoms collide and block; the others are looks only. ``facing`` (the unit xy
    normal of its face towards the room) marks a non-solid thin box as a decal: only that face
    is drawn, as a one-sided quad mesh (far cheaper on the CPU renderer than a textured box,
    and scenes carry dozens of decals; docs/sim.md, "Speed (mobile robots)")."""

    type: str
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    yaw: float = 0.0
    rgba: tuple[float, float, float, float] | None = None
    material: str | None = None
    solid: bool = True
    fromto: tuple[float, ...] | None = None
    name: str | None = None
    facing: tuple[float, float] | None = None  # a decal: see below

    def z_range(self) -> tuple[float, float]:
        if self.fromto is not None:
            z = (self.fromto[2], self.fromto[5])
            return min(z) - self.size[0], max(z) + self.size[0]
        half = {"box": lambda s: s[2], "cylinder": lambda s: s[1], "sphere": lambda s: s[0],
                "ellipsoid": lambda s: s[2], "capsule": lambda s: s[0] + s[1]}[self.type]
        h = half(self.size)
        return self.pos[2] - h, self.pos[2] + h

    def footprint(self):
        """``("box", centre_xy, half_xy, yaw)`` or ``("disc", centre_xy, radius)``."""
        if self.fromto is not None:
            a, b = np.asarray(self.fromto[:2]), np.asarray(self.fromto[3:5])
            d = b - a
            return ("box", tuple((a + b) / 2), (np.linalg.norm(d) / 2 + self.size[0],
                                                self.size[0]), math.atan2(d[1], d[0]))
        if self.type == "box":
            return ("box", self.pos[:2], self.size[:2], self.yaw)
        radius = max(self.size[0], self.size[1]) if self.type == "ellipsoid" else self.size[0]
        return ("disc", self.pos[:2], radius)


@dataclass(frozen=True)
class Look:
    """A textured material: either MuJoCo's ``builtin`` texture (checker, gradient or flat;
    ``mark``: edge, cross or random dots) or, with ``texture``, a procedural PNG
    (:mod:`xembody.sim.engine.textures`). ``uniform``: the texture tiles every ``1 / repeat``
    metres (floors, ground); otherwise it spans each face of the geom once (walls, posters,
    facades: the texture is drawn for that face)."""

    name: str
    builtin: str = "flat"
    rgb1: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rgb2: tuple[float, float, float] = (1.0, 1.0, 1.0)
    repeat: tuple[float, float] = (1.0, 1.0)
    mark: str | None = None
    markrgb: tuple[float, float, float] | None = None
    random: float | None = None
    emission: float = 0.0
    size: int = 128
    texture: tx.TextureSpec | None = None
    uniform: bool = True
    rgba: tuple[float, float, float, float] | None = None  # tints the texture


@dataclass(frozen=True)
class SceneOptions:
    """Options of a scene (``make_scene``): ``corner_markers`` puts bright markers at the
    corners of an evaluation scene (the paper evaluated the drone that way)."""

    corner_markers: bool = False


@dataclass
class Scene:
    """A navigation scene (see the module docstring).

    Attributes:
        family: the scene's name in :data:`SCENES`.
        seed: the seed it was built from.
        bounds: ``(x0, x1, y0, y1)`` of the area robots may use, metres.
        resolution: occupancy-grid cell size, metres.
        prims: the geometry.
        looks: the textured materials the prims and the floor use.
        floor: the floor's look.
        allowed: cell centres ``[..., 2]`` -> bool, False outside the drivable area (None: the
            whole of ``bounds``).
        route: fixed route ``[N, 2]`` (its first point is the start, its last the goal) for the
            evaluation scenes; None where routes are drawn per episode.
        start_near: where drawn routes start (a point; None: anywhere).
        route_length: ``(min, max)`` path length of drawn routes, metres.
        lanes: the street grid of a road scene.
        extras: whatever else a task needs to know about the layout (e.g. where a table is).
        split: the texture stream its builder draws from: ``eval`` for the evaluation scenes
            (never seen in training), ``fixed`` for the calibration room, ``train`` otherwise.
    """

    family: str
    seed: int
    bounds: tuple[float, float, float, float]
    resolution: float
    prims: list[Prim] = field(default_factory=list)
    looks: list[Look] = field(default_factory=list)
    floor: str = ""
    sky: tuple = ((0.62, 0.7, 0.82), (0.85, 0.88, 0.92))
    lights: list[dict] = field(default_factory=list)
    ambient: float = 0.3
    allowed: Callable[[np.ndarray], np.ndarray] | None = None
    route: np.ndarray | None = None
    start_near: np.ndarray | None = None
    route_length: tuple[float, float] = (6.0, 20.0)
    lanes: RoadGrid | None = None
    description: str = ""
    extras: dict = field(default_factory=dict)
    options: SceneOptions = field(default_factory=SceneOptions)
    split: str = "train"

    @property
    def evaluation(self) -> bool:
        """An evaluation scene (its textures are never seen in training)."""
        return self.split == "eval"

    def look(self, name: str, builtin: str, rgb1, rgb2, **kwargs) -> str:
        """Register a material with a builtin texture; returns its name."""
        self.looks.append(Look(name, builtin, tuple(rgb1), tuple(rgb2), **kwargs))
        return name

    def textured(self, kind: str, seed: int, width: int, height: int, *, repeat=None,
                 rgba=None, **options) -> str:
        """Register a material with the procedural texture ``kind`` (drawn from this scene's
        split, ``options`` go to its generator); ``repeat`` (per metre) makes it tile, else it
        spans each face once; ``rgba`` tints it (not part of the texture, so one cached image
        serves every tint). Registering the same again returns the same material name."""
        ts = tx.spec(kind, seed, self.split, width, height, **options)
        tint = None if rgba is None else tuple(round(float(v), 3) for v in rgba)
        name = f"{kind}_{ts.key()[:12]}" + (
            "" if tint is None else "_" + "".join(f"{int(v * 999):03d}" for v in tint))
        if name not in self._textured:
            self._textured.add(name)
            self.looks.append(Look(name, texture=ts, repeat=tuple(repeat or (1.0, 1.0)),
                                   uniform=repeat is not None, rgba=tint))
        return name

    @property
    def _textured(self) -> set:
        return self.extras.setdefault("_textured", set())

    def texture_specs(self) -> list[tx.TextureSpec]:
        """The procedural textures this scene uses."""
        return [lk.texture for lk in self.looks if lk.texture is not None]

    def add(self, *prims: Prim) -> None:
        self.prims.extend(prims)

    # --- MJCF -----------------------------------------------------------------------
    def build(self, mjcf: Mjcf) -> None:
        """Add sky, floor, lights and every primitive to ``mjcf``."""
        sub(mjcf.asset, "texture", name="sky", type="skybox", builtin="gradient",
            rgb1=self.sky[0], rgb2=self.sky[1], width=64, height=64)
        for look in self.looks:
            if look.texture is not None:  # a cached PNG (generated on first use)
                sub(mjcf.asset, "texture", name=f"{look.name}_tex", type="2d",
                    file=str(tx.texture_file(look.texture)))
            else:
                sub(mjcf.asset, "texture", name=f"{look.name}_tex", type="2d",
                    builtin=look.builtin, rgb1=look.rgb1, rgb2=look.rgb2, mark=look.mark,
                    markrgb=look.markrgb, random=look.random, width=look.size,
                    height=look.size)
            sub(mjcf.asset, "material", name=look.name, texture=f"{look.name}_tex",
                texrepeat=look.repeat, texuniform=look.uniform, specular=0.05, shininess=0.1,
                emission=look.emission or None, rgba=look.rgba)
        # coarse tessellation: round shapes and the floor's render grid (the plane's third size)
        # dominate the CPU renderer's time otherwise (docs/sim.md, "Speed (mobile robots)")
        quality = mjcf.root.find("visual/quality")
        quality.set("numslices", "10")
        quality.set("numstacks", "6")
        # one quad per box face instead of 4 x 4: walls, furniture and decals are boxes, the
        # lights are directional (a flat face is lit evenly), and the CPU renderer's time per
        # box falls by about half (docs/sim.md, "Speed (mobile robots)"); not
        # where an arm's wrist camera looks at surfaces from centimetres (per-vertex specular
        # over one quad is visibly flatter there: the plate of the wrist goal image dims)
        quality.set("numquads", "4" if self.family in CLOSE_UP_FAMILIES else "1")
        x0, x1, y0, y1 = self.bounds
        margin = 60.0
        sub(mjcf.worldbody, "geom", name="floor", type="plane",
            size=((x1 - x0) / 2 + margin, (y1 - y0) / 2 + margin, 4.0),
            pos=((x0 + x1) / 2, (y0 + y1) / 2, 0), material=self.floor or None,
            contype=FLOOR_CONTYPE, conaffinity=FLOOR_CONAFFINITY)
        for i, light in enumerate(self.lights):
            sub(mjcf.worldbody, "light", name=f"light{i}", type="directional",
                pos=light["pos"], dir=light["dir"], diffuse=light["diffuse"],
                specular=(0.05, 0.05, 0.05), castshadow=False)
        mjcf.root.find("visual/headlight").set("ambient", " ".join([f"{self.ambient:.3g}"] * 3))
        for k, p in enumerate(self.prims):
            if p.facing is not None and not p.solid and p.type == "box":
                self._quad(mjcf, k, p)
                continue
            solid = (dict(contype=SOLID_CONTYPE, conaffinity=SOLID_CONAFFINITY) if p.solid
                     else VISUAL)
            sub(mjcf.worldbody, "geom", name=p.name or f"{'solid' if p.solid else 'deco'}_{k}",
                type=p.type, size=p.size if p.fromto is None else p.size[:1],
                pos=None if p.fromto is not None else p.pos, fromto=p.fromto,
                euler=(0, 0, p.yaw) if p.yaw and p.fromto is None else None,
                rgba=None if p.material else (p.rgba or (0.6, 0.6, 0.6, 1)),
                material=p.material, **solid)

    def _quad(self, mjcf: Mjcf, k: int, p: Prim) -> None:
        """Decal ``p``'s face towards the room as a quad mesh (texture upright, unmirrored)."""
        n = np.array([p.facing[0], p.facing[1], 0.0])
        right = np.array([-n[1], n[0], 0.0])
        half_w = max(p.size[0], p.size[1])
        half_h = p.size[2]
        thin = min(p.size[0], p.size[1])
        centre = np.asarray(p.pos, dtype=float) + n * thin
        corners = [-right * half_w - (0, 0, half_h), right * half_w - (0, 0, half_h),
                   right * half_w + (0, 0, half_h), -right * half_w + (0, 0, half_h)]
        name = p.name or f"deco_{k}"
        sub(mjcf.asset, "mesh", name=f"{name}_quad", inertia="shell",
            vertex=" ".join(f"{v:.5g}" for c in corners for v in c),
            face="0 1 2 0 2 3", texcoord="0 1 1 1 1 0 0 0")
        sub(mjcf.worldbody, "geom", name=name, type="mesh", mesh=f"{name}_quad",
            pos=tuple(float(v) for v in centre), material=p.material,
            rgba=None if p.material else (p.rgba or (0.6, 0.6, 0.6, 1)), **VISUAL)

    # --- occupancy ------------------------------------------------------------------
    def occupancy(self, z_band: tuple[float, float]) -> occ.OccupancyGrid:
        """The grid for a robot spanning heights ``z_band`` (m above the floor)."""
        boxes, discs = [], []
        for p in self.prims:
            lo, hi = p.z_range()
            if not p.solid or hi < z_band[0] or lo > z_band[1]:
                continue
            shape = p.footprint()
            if shape[0] == "box":
                boxes.append(shape[1:])
            else:
                discs.append(shape[1:])
        return occ.rasterize(self.bounds, self.resolution, boxes, discs, self.allowed)


# --- colours and small helpers ---------------------------------------------------------
def hsv(h: float, s: float, v: float, a: float = 1.0) -> tuple[float, float, float, float]:
    r, g, b = colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1)))
    return (r, g, b, a)


def vary(rng: np.random.Generator, rgba, amount: float = 0.06) -> tuple:
    """``rgba`` with each channel moved by up to ``amount``."""
    rgb = np.clip(np.asarray(rgba[:3]) + rng.uniform(-amount, amount, 3), 0, 1)
    return (*rgb.tolist(), rgba[3] if len(rgba) > 3 else 1.0)


def sky_and_sun(scene: Scene, rng: np.random.Generator, *, indoor: bool) -> None:
    """Sky colours, two directional lights and the ambient level, drawn per scene."""
    if indoor:
        scene.sky = ((0.7, 0.7, 0.72), (0.8, 0.8, 0.82))
        level = rng.uniform(0.45, 0.75)
        scene.ambient = float(rng.uniform(0.28, 0.42))
    else:
        overcast = rng.random() < 0.4
        top = (0.35, 0.5, 0.78) if not overcast else (0.62, 0.64, 0.68)
        scene.sky = (tuple(vary(rng, top, 0.05)[:3]), tuple(vary(rng, (0.86, 0.88, 0.9), 0.04)[:3]))
        level = rng.uniform(0.5, 0.85) if not overcast else rng.uniform(0.35, 0.55)
        scene.ambient = float(rng.uniform(0.3, 0.45))
    warm = rng.uniform(-0.06, 0.08)
    azimuth = rng.uniform(-np.pi, np.pi)
    elevation = rng.uniform(0.6, 1.3)
    direction = -np.array([np.cos(azimuth) * np.cos(elevation),
                           np.sin(azimuth) * np.cos(elevation), np.sin(elevation)])
    scene.lights = [
        {"pos": (0, 0, 30), "dir": direction,
         "diffuse": np.clip(level * np.array([1 + warm, 1.0, 1 - warm]), 0, 1)},
        {"pos": (0, 0, 30), "dir": (0.2, 0.3, -1.0), "diffuse": np.full(3, 0.25 * level)},
    ]

