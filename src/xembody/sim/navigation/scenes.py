"""Procedural navigation scenes: the stand-ins for the GNM sub-datasets, BDD100K's roads, and
the two held-out evaluation scenes.

| scene | stands in for | what |
|---|---|---|
| ``indoor`` | SACSoN, GO Stanford, Cory Hall | office floors: corridors with corners, doorways, open rooms, clutter along the walls |
| ``sidewalk`` | SCAND | a sidewalk along a city block (sometimes around its corner): buildings, trees, lamp posts, benches, people |
| ``offroad`` | RECON | an open field with trees, bushes, rocks and logs |
| ``trail`` | Seattle, TartanDrive | a winding dirt trail through a forest |
| ``road`` | BDD100K | a grid of streets with intersections, lane markings, parked cars, buildings (the car) |
| ``eval_hallway`` | the paper's office hallway | a cluttered hallway with two corners (evaluation only) |
| ``eval_kitchen`` | the paper's office kitchen | an open kitchen: counters, an island, a table (evaluation only) |
| ``calibration`` | | a plain room for checking cameras (lens, gait bob) |

A scene is built from its seed alone (:func:`make_scene`): layout, clutter, colours, textures
and lighting all vary with it. It is made of primitives (boxes, cylinders, spheres,
ellipsoids, capsules) and a few procedural textures, so one scene compiles in milliseconds and
renders at hundreds of frames per second. Every scene has an occupancy grid
(:meth:`Scene.occupancy`) for a given robot height band: the solid primitives that overlap the
band, plus everything outside the drivable area (the road for a sidewalk robot, the forest for
a trail robot).
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from xembody.sim.engine.mjcf import Mjcf, sub
from xembody.sim.navigation import grid as occ
from xembody.sim.navigation.robots import (
    FLOOR_CONAFFINITY,
    FLOOR_CONTYPE,
    SOLID_CONAFFINITY,
    SOLID_CONTYPE,
    VISUAL,
)

TRAINING_SCENES = ("indoor", "sidewalk", "offroad", "trail", "road")
EVALUATION_SCENES = ("eval_hallway", "eval_kitchen")
OTHER_SCENES = ("calibration",)
SCENES = TRAINING_SCENES + EVALUATION_SCENES + OTHER_SCENES
STANDS_IN_FOR = {
    "indoor": "SACSoN, GO Stanford, Cory Hall (indoor offices and corridors)",
    "sidewalk": "SCAND (sidewalks)",
    "offroad": "RECON (off-road)",
    "trail": "Seattle, TartanDrive (trails)",
    "road": "BDD100K (city driving)",
    "eval_hallway": "the paper's office hallway (evaluation only)",
    "eval_kitchen": "the paper's office kitchen (evaluation only)",
    "calibration": "camera checks (not a dataset)",
}


@dataclass
class Prim:
    """One geom of a scene. ``pos`` is the centre; ``size`` is MJCF's (box half extents,
    cylinder radius and half height, sphere radius, ellipsoid semi-axes, capsule radius and
    half length); ``fromto`` (a capsule's end points) replaces ``pos`` and ``size[1:]``.
    ``solid`` geoms collide and block; the others are looks only."""

    type: str
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    yaw: float = 0.0
    rgba: tuple[float, float, float, float] | None = None
    material: str | None = None
    solid: bool = True
    fromto: tuple[float, ...] | None = None
    name: str | None = None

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
    """A material with a procedural texture (``builtin``: checker, gradient or flat; ``mark``:
    edge, cross or random dots). ``repeat`` is per metre (texture-uniform mapping)."""

    name: str
    builtin: str
    rgb1: tuple[float, float, float]
    rgb2: tuple[float, float, float]
    repeat: tuple[float, float] = (1.0, 1.0)
    mark: str | None = None
    markrgb: tuple[float, float, float] | None = None
    random: float | None = None
    emission: float = 0.0
    size: int = 128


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

    @property
    def evaluation(self) -> bool:
        return self.family in EVALUATION_SCENES

    def look(self, name: str, builtin: str, rgb1, rgb2, **kwargs) -> str:
        """Register a textured material; returns its name."""
        self.looks.append(Look(name, builtin, tuple(rgb1), tuple(rgb2), **kwargs))
        return name

    def add(self, *prims: Prim) -> None:
        self.prims.extend(prims)

    # --- MJCF -----------------------------------------------------------------------
    def build(self, mjcf: Mjcf) -> None:
        """Add sky, floor, lights and every primitive to ``mjcf``."""
        sub(mjcf.asset, "texture", name="sky", type="skybox", builtin="gradient",
            rgb1=self.sky[0], rgb2=self.sky[1], width=64, height=64)
        for look in self.looks:
            sub(mjcf.asset, "texture", name=f"{look.name}_tex", type="2d", builtin=look.builtin,
                rgb1=look.rgb1, rgb2=look.rgb2, mark=look.mark, markrgb=look.markrgb,
                random=look.random, width=look.size, height=look.size)
            sub(mjcf.asset, "material", name=look.name, texture=f"{look.name}_tex",
                texrepeat=look.repeat, texuniform=True, specular=0.05, shininess=0.1,
                emission=look.emission or None)
        # coarse tessellation: round shapes and the floor's render grid (the plane's third size)
        # dominate the CPU renderer's time otherwise (about 4x slower at the defaults)
        quality = mjcf.root.find("visual/quality")
        quality.set("numslices", "10")
        quality.set("numstacks", "6")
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
            solid = (dict(contype=SOLID_CONTYPE, conaffinity=SOLID_CONAFFINITY) if p.solid
                     else VISUAL)
            sub(mjcf.worldbody, "geom", name=p.name or f"{'solid' if p.solid else 'deco'}_{k}",
                type=p.type, size=p.size if p.fromto is None else p.size[:1],
                pos=None if p.fromto is not None else p.pos, fromto=p.fromto,
                euler=(0, 0, p.yaw) if p.yaw and p.fromto is None else None,
                rgba=None if p.material else (p.rgba or (0.6, 0.6, 0.6, 1)),
                material=p.material, **solid)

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


def tree(rng, x: float, y: float, *, scale: float = 1.0, leaf=None) -> list[Prim]:
    """A trunk (solid) and a canopy (solid above 1.6 m: only a flyer's problem)."""
    trunk_r = rng.uniform(0.1, 0.22) * scale
    height = rng.uniform(2.2, 3.6) * scale
    leaf = leaf or hsv(rng.uniform(0.22, 0.36), rng.uniform(0.45, 0.75), rng.uniform(0.25, 0.5))
    bark = hsv(rng.uniform(0.05, 0.1), rng.uniform(0.3, 0.6), rng.uniform(0.18, 0.35))
    canopy = rng.uniform(0.9, 1.6) * scale
    return [Prim("cylinder", (x, y, height / 2), (trunk_r, height / 2), rgba=bark),
            Prim("ellipsoid", (x, y, height + canopy * 0.5),
                 (canopy, canopy * rng.uniform(0.8, 1.1), canopy * rng.uniform(0.8, 1.3)),
                 yaw=rng.uniform(0, np.pi), rgba=leaf)]


def bush(rng, x: float, y: float) -> Prim:
    r = rng.uniform(0.3, 0.7)
    return Prim("ellipsoid", (x, y, r * 0.6), (r, r * rng.uniform(0.7, 1.0), r * 0.65),
                yaw=rng.uniform(0, np.pi),
                rgba=hsv(rng.uniform(0.2, 0.33), rng.uniform(0.5, 0.8), rng.uniform(0.25, 0.45)))


def rock(rng, x: float, y: float, size: float | None = None) -> Prim:
    r = size or rng.uniform(0.25, 0.6)
    grey = rng.uniform(0.35, 0.6)
    return Prim("ellipsoid", (x, y, r * 0.35), (r, r * rng.uniform(0.6, 1.0), r * 0.5),
                yaw=rng.uniform(0, np.pi), rgba=vary(rng, (grey, grey * 0.97, grey * 0.92), 0.04))


def person(rng, x: float, y: float) -> list[Prim]:
    shirt = hsv(rng.random(), rng.uniform(0.3, 0.8), rng.uniform(0.3, 0.9))
    legs = hsv(rng.uniform(0.55, 0.7), rng.uniform(0.2, 0.6), rng.uniform(0.15, 0.4))
    skin = hsv(rng.uniform(0.04, 0.09), rng.uniform(0.3, 0.6), rng.uniform(0.35, 0.9))
    return [Prim("capsule", (x, y, 0.45), (0.14, 0.3), rgba=legs),
            Prim("capsule", (x, y, 1.2), (0.19, 0.25), rgba=shirt),
            Prim("sphere", (x, y, 1.68), (0.12,), rgba=skin)]


def bench(rng, x: float, y: float, yaw: float) -> list[Prim]:
    wood = hsv(rng.uniform(0.06, 0.1), 0.55, rng.uniform(0.3, 0.5))
    return [Prim("box", (x, y, 0.43), (0.75, 0.22, 0.03), yaw=yaw, rgba=wood),
            Prim("box", (x, y, 0.21), (0.7, 0.18, 0.2), yaw=yaw, rgba=(0.15, 0.15, 0.15, 1))]


def cabinet(rng, x, y, yaw, depth, width, height) -> Prim:
    colour = rng.choice([(0.55, 0.4, 0.25), (0.7, 0.7, 0.72), (0.25, 0.3, 0.4), (0.85, 0.8, 0.7),
                         (0.4, 0.45, 0.35)])
    return Prim("box", (x, y, height / 2), (depth / 2, width / 2, height / 2), yaw=yaw,
                rgba=vary(rng, (*colour, 1), 0.05))


# --- floor plans on a lattice of square cells --------------------------------------------
@dataclass
class Floorplan:
    """Rooms and corridors as square cells of side ``cell`` (cell (i, j) spans x in
    ``[x0 + i c, x0 + (i+1) c]``, y likewise) with open ``passages`` between neighbours;
    ``doors`` are passages narrowed to a doorway of the given width."""

    cells: set
    passages: set
    cell: float
    origin: tuple[float, float] = (0.0, 0.0)
    doors: dict = field(default_factory=dict)

    def centre(self, c) -> np.ndarray:
        return np.array([self.origin[0] + (c[0] + 0.5) * self.cell,
                         self.origin[1] + (c[1] + 0.5) * self.cell])

    def bounds(self, margin: float = 0.5) -> tuple[float, float, float, float]:
        xs = [c[0] for c in self.cells]
        ys = [c[1] for c in self.cells]
        return (self.origin[0] + min(xs) * self.cell - margin,
                self.origin[0] + (max(xs) + 1) * self.cell + margin,
                self.origin[1] + min(ys) * self.cell - margin,
                self.origin[1] + (max(ys) + 1) * self.cell + margin)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether ``points`` [..., 2] lie inside one of the cells."""
        i = np.floor((points[..., 0] - self.origin[0]) / self.cell).astype(np.int64)
        j = np.floor((points[..., 1] - self.origin[1]) / self.cell).astype(np.int64)
        out = np.zeros(points.shape[:-1], dtype=bool)
        for c in self.cells:
            out |= (i == c[0]) & (j == c[1])
        return out

    def open(self, a, b) -> bool:
        return frozenset((a, b)) in self.passages

    def sides(self, c):
        """``(neighbour, axis, sign)`` for the 4 sides of cell ``c``."""
        for axis in (0, 1):
            for sign in (-1, 1):
                n = (c[0] + sign, c[1]) if axis == 0 else (c[0], c[1] + sign)
                yield n, axis, sign

    def walls(self, height: float, thickness: float, rgba_of) -> list[Prim]:
        """Wall boxes on every closed side and beside every doorway (``rgba_of(cell, axis,
        sign)`` colours them). A side shared by two cells is built once."""
        prims = []
        for c in sorted(self.cells):
            for n, axis, sign in self.sides(c):
                inside = n in self.cells
                if inside and n < c:
                    continue
                pair = frozenset((c, n))
                if inside and self.open(c, n) and pair not in self.doors:
                    continue
                mid = self.centre(c)
                mid[axis] += sign * self.cell / 2
                along = 1 - axis
                pieces = [(mid, self.cell / 2 + thickness / 2)]
                if inside and pair in self.doors:  # two pieces either side of the doorway
                    part = (self.cell - self.doors[pair]) / 4
                    pieces = []
                    for s in (-1, 1):
                        p = mid.copy()
                        p[along] += s * (self.cell / 2 - part)
                        pieces.append((p, part + thickness / 2))
                for p, half_len in pieces:
                    half = [0.0, 0.0, height / 2]
                    half[axis] = thickness / 2
                    half[along] = half_len
                    prims.append(Prim("box", (p[0], p[1], height / 2), tuple(half),
                                      rgba=rgba_of(c, axis, sign)))
        return prims

    def wall_sides(self, c):
        """Sides of cell ``c`` that carry a full wall: ``(axis, sign)``."""
        return [(axis, sign) for n, axis, sign in self.sides(c)
                if n not in self.cells or not self.open(c, n)]


def against_wall(plan: Floorplan, c, axis: int, sign: int, offset: float, depth: float,
                 thickness: float) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of an item ``depth`` deep standing against the wall on side
    ``(axis, sign)`` of cell ``c``, shifted ``offset`` along the wall; yaw faces the room."""
    p = plan.centre(c)
    p[axis] += sign * (plan.cell / 2 - thickness / 2 - depth / 2 - 0.02)
    p[1 - axis] += offset
    yaw = 0.0 if axis == 0 else np.pi / 2
    return float(p[0]), float(p[1]), yaw


def clutter_item(rng, x, y, yaw, depth) -> list[Prim]:
    """Something that stands in an office: a cabinet, a bin, a plant, a chair or boxes."""
    kind = rng.choice(["cabinet", "bin", "plant", "chair", "boxes"], p=[0.3, 0.2, 0.2, 0.15, 0.15])
    if kind == "cabinet":
        return [cabinet(rng, x, y, yaw, depth, rng.uniform(0.6, 1.2), rng.uniform(0.8, 1.9))]
    if kind == "bin":
        r = min(depth / 2, 0.25)
        return [Prim("cylinder", (x, y, 0.35), (r, 0.35),
                     rgba=hsv(rng.random(), rng.uniform(0.2, 0.8), rng.uniform(0.3, 0.8)))]
    if kind == "plant":
        r = min(depth / 2, 0.22)
        return [Prim("cylinder", (x, y, 0.22), (r, 0.22), rgba=vary(rng, (0.6, 0.35, 0.25, 1))),
                Prim("ellipsoid", (x, y, 0.75), (r * 1.5, r * 1.5, 0.45),
                     rgba=hsv(rng.uniform(0.25, 0.35), 0.6, rng.uniform(0.3, 0.5)))]
    if kind == "chair":
        colour = hsv(rng.random(), rng.uniform(0.2, 0.7), rng.uniform(0.2, 0.6))
        c, s = math.cos(yaw), math.sin(yaw)
        back = (x - c * depth * 0.4, y - s * depth * 0.4)
        return [Prim("box", (x, y, 0.24), (depth / 2, 0.24, 0.24), yaw=yaw, rgba=colour),
                Prim("box", (*back, 0.7), (0.04, 0.24, 0.25), yaw=yaw, rgba=colour)]
    card = vary(rng, (0.7, 0.55, 0.35, 1), 0.05)
    h1, h2 = rng.uniform(0.2, 0.35), rng.uniform(0.15, 0.3)
    return [Prim("box", (x, y, h1), (depth / 2, depth / 2 * 1.2, h1), yaw=yaw, rgba=card),
            Prim("box", (x, y, 2 * h1 + h2), (depth / 2.5, depth / 2.5, h2),
                 yaw=yaw + rng.uniform(-0.3, 0.3), rgba=vary(rng, card, 0.05))]


def office_looks(scene: Scene, rng) -> tuple[Callable, tuple]:
    """Floor look, wall colours and a ceiling for an office-like scene; returns the wall
    colour function and the ceiling colour."""
    kind = rng.choice(["tiles", "carpet", "wood", "linoleum"])
    if kind == "tiles":
        a = rng.uniform(0.65, 0.9)
        scene.floor = scene.look("floor", "flat", (a, a * 0.98, a * 0.95), (a, a, a), mark="edge",
                                 markrgb=(a * 0.7,) * 3, repeat=(2.0, 2.0))
    elif kind == "carpet":
        base = hsv(rng.uniform(0.5, 0.7), rng.uniform(0.1, 0.4), rng.uniform(0.3, 0.55))
        scene.floor = scene.look("floor", "flat", base[:3], base[:3], mark="random",
                                 markrgb=tuple(np.clip(np.array(base[:3]) * 0.75, 0, 1)),
                                 random=0.15, repeat=(0.5, 0.5))
    elif kind == "wood":
        wood = hsv(rng.uniform(0.06, 0.1), rng.uniform(0.4, 0.6), rng.uniform(0.45, 0.7))
        scene.floor = scene.look("floor", "gradient", wood[:3],
                                 tuple(np.array(wood[:3]) * 0.8), repeat=(0.4, 3.0))
    else:
        lino = hsv(rng.random(), rng.uniform(0.05, 0.25), rng.uniform(0.55, 0.8))
        scene.floor = scene.look("floor", "checker", lino[:3],
                                 tuple(np.array(lino[:3]) * 0.92), repeat=(1.5, 1.5))
    palette = [(0.92, 0.9, 0.86), (0.85, 0.85, 0.82), (0.78, 0.82, 0.86), (0.83, 0.86, 0.78),
               (0.9, 0.84, 0.74), (0.7, 0.72, 0.75), (0.95, 0.95, 0.95), (0.86, 0.78, 0.72)]
    main = vary(rng, (*palette[int(rng.integers(len(palette)))], 1), 0.03)
    accent = hsv(rng.random(), rng.uniform(0.25, 0.6), rng.uniform(0.5, 0.85))
    accents = {}

    def rgba_of(c, axis, sign):
        key = (c, axis, sign)
        if key not in accents:
            accents[key] = accent if rng.random() < 0.15 else vary(rng, main, 0.02)
        return accents[key]

    return rgba_of, vary(rng, (0.92, 0.92, 0.9, 1), 0.03)


def add_ceiling(scene: Scene, height: float, rgba, rng, lamps: int = 6) -> None:
    x0, x1, y0, y1 = scene.bounds
    scene.add(Prim("box", ((x0 + x1) / 2, (y0 + y1) / 2, height + 0.03),
                   ((x1 - x0) / 2 + 1, (y1 - y0) / 2 + 1, 0.03), rgba=rgba, solid=False))
    for _ in range(lamps):
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        scene.add(Prim("box", (x, y, height - 0.005), (0.6, 0.15, 0.01),
                       rgba=(1.0, 1.0, 0.97, 1), solid=False))


def add_office(scene: Scene, plan: Floorplan, rng, *, clutter: float, height: float = 2.6,
               thickness: float = 0.12, skip=()) -> None:
    """Walls, ceiling and wall-side clutter of an office floor plan (``skip``: cells kept
    clear)."""
    rgba_of, ceiling = office_looks(scene, rng)
    scene.add(*plan.walls(height, thickness, rgba_of))
    add_ceiling(scene, height, ceiling, rng, lamps=max(3, len(plan.cells) // 3))
    max_depth = plan.cell - thickness - 1.35  # keep 1.35 m of floor across the cell
    for c in sorted(plan.cells):
        if c in skip or rng.random() > clutter:
            continue
        sides = plan.wall_sides(c)
        if not sides or max_depth < 0.3:
            continue
        axis, sign = sides[int(rng.integers(len(sides)))]
        depth = rng.uniform(0.3, min(0.6, max_depth))
        offset = rng.uniform(-1, 1) * max(0.0, plan.cell / 2 - 0.7)
        x, y, yaw = against_wall(plan, c, axis, sign, offset, depth, thickness)
        scene.add(*clutter_item(rng, x, y, yaw, depth))
        if rng.random() < 0.25:  # a poster or a door on another wall, for looks
            axis2, sign2 = sides[int(rng.integers(len(sides)))]
            px, py, _ = against_wall(plan, c, axis2, sign2, -offset, 0.0, thickness)
            half = [0.01, 0.01, 0.0]
            half[1 - axis2] = rng.uniform(0.25, 0.5)
            door = rng.random() < 0.5
            z, half[2] = (1.05, 1.05) if door else (1.5, rng.uniform(0.2, 0.35))
            colour = (vary(rng, (0.45, 0.3, 0.18, 1), 0.06) if door else
                      hsv(rng.random(), rng.uniform(0.5, 0.9), rng.uniform(0.6, 0.95)))
            scene.add(Prim("box", (px, py, z), tuple(half), rgba=colour, solid=False))


# --- scene families ----------------------------------------------------------------------
def _indoor(seed: int, rng) -> Scene:
    nx, ny = int(rng.integers(4, 7)), int(rng.integers(3, 6))
    cell = float(rng.uniform(2.3, 3.1))
    cells = {(i, j) for i in range(nx) for j in range(ny)}
    passages = set()
    # a random spanning tree (depth-first maze) gives corridors with corners and dead ends
    stack, seen = [(0, 0)], {(0, 0)}
    while stack:
        c = stack[-1]
        options = [n for n in ((c[0] + 1, c[1]), (c[0] - 1, c[1]), (c[0], c[1] + 1),
                               (c[0], c[1] - 1)) if n in cells and n not in seen]
        if not options:
            stack.pop()
            continue
        n = options[int(rng.integers(len(options)))]
        passages.add(frozenset((c, n)))
        seen.add(n)
        stack.append(n)
    pairs = [frozenset((c, (c[0] + 1, c[1]))) for c in cells if (c[0] + 1, c[1]) in cells]
    pairs += [frozenset((c, (c[0], c[1] + 1))) for c in cells if (c[0], c[1] + 1) in cells]
    pairs.sort(key=lambda p: sorted(p))
    for p in pairs:  # loops
        if p not in passages and rng.random() < 0.15:
            passages.add(p)
    rooms = []
    for _ in range(int(rng.integers(0, 3))):  # open rooms: 2 x 2 blocks without inner walls
        i, j = int(rng.integers(0, nx - 1)), int(rng.integers(0, ny - 1))
        block = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
        rooms.append(block)
        for a in block:
            for b in block:
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1:
                    passages.add(frozenset((a, b)))
    doors = {}
    for p in sorted(passages, key=lambda p: sorted(p)):
        if rng.random() < 0.2 and not any(set(p) <= set(b) for b in rooms):
            doors[p] = float(rng.uniform(1.5, min(1.9, cell - 0.4)))
    plan = Floorplan(cells, passages, cell, doors=doors)
    scene = Scene("indoor", seed, plan.bounds(0.3), 0.1, route_length=(6.0, 22.0),
                  description=f"office floor, {nx} x {ny} cells of {cell:.1f} m")
    sky_and_sun(scene, rng, indoor=True)
    scene.allowed = plan.contains
    room_cells = {c for b in rooms for c in b}
    add_office(scene, plan, rng, clutter=0.55, skip=room_cells)
    for block in rooms:  # a meeting table in each open room
        centre = np.mean([plan.centre(c) for c in block], axis=0)
        half = (rng.uniform(0.5, 0.9), rng.uniform(0.4, 0.6))
        top = vary(rng, (0.6, 0.45, 0.3, 1), 0.08)
        scene.add(Prim("box", (*centre, 0.37), (*half, 0.37), yaw=float(rng.uniform(0, np.pi)),
                       rgba=top))
    return scene


def _hallway(seed: int, rng) -> Scene:
    """Three straight runs joined by two corners (a Z or a U), cluttered along the walls."""
    cell = float(rng.uniform(1.9, 2.3))
    runs = [int(rng.integers(4, 6)), int(rng.integers(2, 4)), int(rng.integers(4, 6))]
    turn = 1 if rng.random() < 0.5 else -1
    shape = "U" if rng.random() < 0.35 else "Z"
    headings = [(1, 0), (0, turn), (-1, 0) if shape == "U" else (1, 0)]
    path = [(0, 0)]
    for run, (dx, dy) in zip(runs, headings):
        for _ in range(run):
            path.append((path[-1][0] + dx, path[-1][1] + dy))
    cells = set(path)
    passages = {frozenset((a, b)) for a, b in zip(path[:-1], path[1:])}
    plan = Floorplan(cells, passages, cell)
    scene = Scene("eval_hallway", seed, plan.bounds(0.3), 0.1,
                  description=f"office hallway, {shape}-shaped, runs {runs} x {cell:.1f} m")
    scene.allowed = plan.contains
    sky_and_sun(scene, rng, indoor=True)
    corners = {path[runs[0]], path[runs[0] + runs[1]]}
    add_office(scene, plan, rng, clutter=0.7, skip=corners | {path[0], path[-1]})
    for c in sorted(corners):  # bright markers at the corners (the paper did this for the drone)
        for axis, sign in plan.wall_sides(c)[:2]:
            x, y, _ = against_wall(plan, c, axis, sign, 0.0, 0.0, 0.12)
            half = [0.01, 0.01, 0.3]
            half[1 - axis] = 0.35
            scene.add(Prim("box", (x, y, 1.1), tuple(half), solid=False,
                           rgba=hsv(rng.choice([0.0, 0.08, 0.15, 0.55, 0.8]), 0.85, 0.95)))
    scene.route = np.stack([plan.centre(c) for c in path])
    return scene


def _kitchen(seed: int, rng) -> Scene:
    """An open room with counters along two walls, an island, a fridge and a dining table."""
    nx, ny = int(rng.integers(3, 5)), int(rng.integers(3, 5))
    cell = float(rng.uniform(2.4, 2.8))
    cells = {(i, j) for i in range(nx) for j in range(ny)}
    passages = {frozenset((a, b)) for a in cells for b in cells
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1}
    plan = Floorplan(cells, passages, cell)
    scene = Scene("eval_kitchen", seed, plan.bounds(0.3), 0.1,
                  description=f"open kitchen, {nx * cell:.1f} x {ny * cell:.1f} m")
    scene.allowed = plan.contains
    sky_and_sun(scene, rng, indoor=True)
    add_office(scene, plan, rng, clutter=0.0)
    add_kitchen_fixtures(scene, plan, rng)
    w, d = nx * cell, ny * cell
    scene.route = np.array([[0.9, 0.9], [w - 1.0, d - 1.2]])
    return scene


def add_kitchen_fixtures(scene: Scene, plan: Floorplan, rng, *, table: bool = True) -> dict:
    """Counters on the north and west walls, a fridge in their corner, an island in the
    middle and (optionally) a dining table with chairs; returns where the table is."""
    w = (max(c[0] for c in plan.cells) + 1) * plan.cell
    d = (max(c[1] for c in plan.cells) + 1) * plan.cell
    t = 0.12 / 2
    depth = 0.62
    body = vary(rng, (*rng.choice([(0.9, 0.9, 0.88), (0.35, 0.42, 0.5), (0.6, 0.45, 0.3),
                                   (0.75, 0.8, 0.72)]), 1), 0.04)
    top = vary(rng, (*rng.choice([(0.2, 0.2, 0.22), (0.85, 0.84, 0.8), (0.5, 0.4, 0.35)]), 1),
               0.04)
    north = (w * 0.55, d - t - depth / 2)
    scene.add(Prim("box", (*north, 0.44), (w * 0.3, depth / 2, 0.44), rgba=body),
              Prim("box", (*north, 0.9), (w * 0.3 + 0.02, depth / 2 + 0.02, 0.02), rgba=top),
              Prim("box", (north[0], d - t - 0.18, 1.9), (w * 0.3, 0.18, 0.35), rgba=body,
                   solid=False))
    west = (t + depth / 2, d * 0.45)
    scene.add(Prim("box", (*west, 0.44), (depth / 2, d * 0.22, 0.44), rgba=body),
              Prim("box", (*west, 0.9), (depth / 2 + 0.02, d * 0.22 + 0.02, 0.02), rgba=top))
    scene.add(Prim("box", (t + 0.45, d - t - 0.42, 0.9), (0.42, 0.38, 0.9),
                   rgba=vary(rng, (0.85, 0.86, 0.88, 1), 0.05)))
    island = (w * rng.uniform(0.42, 0.55), d * rng.uniform(0.45, 0.55))
    half = (rng.uniform(0.8, 1.1), rng.uniform(0.42, 0.55))
    scene.add(Prim("box", (*island, 0.45), (*half, 0.45), rgba=body),
              Prim("box", (*island, 0.92), (half[0] + 0.03, half[1] + 0.03, 0.02), rgba=top))
    where = {"island": (island, half), "size": (w, d)}
    if table:
        centre = (w * rng.uniform(0.72, 0.8), d * rng.uniform(0.2, 0.3))
        where["table"] = add_table(scene, rng, centre, (0.7, 0.45), chairs=True)
    return where


def add_table(scene: Scene, rng, centre, half, *, chairs: bool, height: float = 0.74,
              chair_sides=("n", "s")) -> dict:
    """A table (top and four legs, all solid) with optional chairs; returns its geometry."""
    wood = vary(rng, (0.62, 0.46, 0.3, 1), 0.07)
    x, y = centre
    scene.add(Prim("box", (x, y, height - 0.02), (half[0], half[1], 0.02), rgba=wood,
                   name="table_top"))
    for sx in (-1, 1):
        for sy in (-1, 1):
            scene.add(Prim("cylinder", (x + sx * (half[0] - 0.05), y + sy * (half[1] - 0.05),
                                        (height - 0.04) / 2), (0.025, (height - 0.04) / 2),
                           rgba=wood))
    if chairs:
        colour = hsv(rng.random(), rng.uniform(0.2, 0.6), rng.uniform(0.25, 0.6))
        for side in chair_sides:
            for k in (-0.5, 0.5):
                sy = 1 if side == "n" else -1
                cx, cy = x + k * half[0], y + sy * (half[1] + 0.3)
                scene.add(Prim("box", (cx, cy, 0.23), (0.22, 0.22, 0.23), rgba=colour),
                          Prim("box", (cx, cy + sy * 0.2, 0.68), (0.22, 0.03, 0.24),
                               rgba=colour))
    return {"centre": (x, y), "half": half, "height": height}


def _calibration(seed: int, rng) -> Scene:
    cells = {(i, j) for i in range(4) for j in range(4)}
    passages = {frozenset((a, b)) for a in cells for b in cells
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1}
    plan = Floorplan(cells, passages, 2.5, origin=(-5.0, -5.0))
    scene = Scene("calibration", seed, plan.bounds(0.3), 0.1,
                  description="plain 10 x 10 m room for camera checks (the same for every seed)")
    scene.allowed = plan.contains
    scene.floor = scene.look("floor", "flat", (0.78, 0.72, 0.6), (0.78, 0.72, 0.6))
    scene.sky = ((0.3, 0.3, 0.32), (0.3, 0.3, 0.32))
    scene.lights = [{"pos": (0, 0, 10), "dir": (0.1, 0.2, -1), "diffuse": (0.6, 0.6, 0.6)}]
    scene.ambient = 0.35
    scene.add(*plan.walls(3.0, 0.12, lambda c, axis, sign: (0.25, 0.35, 0.55, 1)))
    scene.route = np.array([[-3.5, 0.0], [3.5, 0.0]])
    return scene


def _offroad(seed: int, rng) -> Scene:
    size = float(rng.uniform(28.0, 38.0))
    scene = Scene("offroad", seed, (0.0, size, 0.0, size), 0.2, route_length=(9.0, 24.0),
                  description=f"open field {size:.0f} m square")
    sky_and_sun(scene, rng, indoor=False)
    dry = rng.random() < 0.4
    ground = (hsv(rng.uniform(0.12, 0.16), 0.45, rng.uniform(0.45, 0.6)) if dry else
              hsv(rng.uniform(0.2, 0.3), rng.uniform(0.45, 0.7), rng.uniform(0.3, 0.5)))
    scene.floor = scene.look("floor", "flat", ground[:3], ground[:3], mark="random",
                             markrgb=tuple(np.clip(np.array(ground[:3]) * 0.7, 0, 1)),
                             random=0.25, repeat=(0.6, 0.6), size=256)
    patch = scene.look("patch", "flat", (0.45, 0.38, 0.28), (0.45, 0.38, 0.28), mark="random",
                       markrgb=(0.35, 0.3, 0.22), random=0.3, repeat=(1.0, 1.0), size=64)
    for _ in range(int(rng.integers(4, 9))):  # bare patches and dirt tracks (looks only)
        r = rng.uniform(1.0, 3.0)
        scene.add(Prim("cylinder", (*rng.uniform(0, size, 2), 0.002), (r, 0.002),
                       material=patch, solid=False))
    placed = []
    for _ in range(int(rng.integers(25, 45))):
        for _ in range(30):
            xy = rng.uniform(1.0, size - 1.0, 2)
            if all(np.linalg.norm(xy - p) > 2.6 for p in placed):
                break
        else:
            continue
        placed.append(xy)
        kind = rng.choice(["tree", "bush", "rock", "log"], p=[0.35, 0.3, 0.25, 0.1])
        if kind == "tree":
            scene.add(*tree(rng, *xy))
        elif kind == "bush":
            scene.add(bush(rng, *xy))
        elif kind == "rock":
            scene.add(rock(rng, *xy))
        else:
            yaw, half, r = rng.uniform(0, np.pi), rng.uniform(0.6, 1.2), rng.uniform(0.12, 0.2)
            d = np.array([np.cos(yaw), np.sin(yaw)]) * half
            scene.add(Prim("capsule", (0, 0, 0), (r,), fromto=(*(xy - d), r, *(xy + d), r),
                           rgba=hsv(0.08, 0.5, rng.uniform(0.25, 0.4))))
    for k in range(48):  # a tree line around the field for the horizon
        angle = 2 * np.pi * k / 48 + rng.uniform(-0.05, 0.05)
        r = size * 0.5 + rng.uniform(4, 9)
        scene.add(*tree(rng, size / 2 + r * np.cos(angle), size / 2 + r * np.sin(angle),
                        scale=rng.uniform(1.2, 1.8)))
    margin = 1.0
    scene.allowed = lambda p: ((p[..., 0] > margin) & (p[..., 0] < size - margin)
                               & (p[..., 1] > margin) & (p[..., 1] < size - margin))
    return scene


def _wander(rng, start, heading, length: float, step=(3.0, 5.0), turn: float = 0.4) -> np.ndarray:
    points = [np.asarray(start, dtype=float)]
    total = 0.0
    while total < length:
        heading += float(np.clip(rng.normal(0.0, turn), -2 * turn, 2 * turn))
        d = rng.uniform(*step)
        points.append(points[-1] + d * np.array([np.cos(heading), np.sin(heading)]))
        total += d
    return np.stack(points)


def _strip(scene: Scene, line: np.ndarray, half_width: float, material: str, z: float) -> None:
    """A flat band along a polyline (boxes on the segments, discs at the joints)."""
    for a, b in zip(line[:-1], line[1:]):
        d = b - a
        scene.add(Prim("box", (*((a + b) / 2), z), (np.linalg.norm(d) / 2, half_width, z),
                       yaw=math.atan2(d[1], d[0]), material=material, solid=False))
    for p in line:
        scene.add(Prim("cylinder", (*p, z), (half_width, z), material=material, solid=False))


def _trail(seed: int, rng) -> Scene:
    length = float(rng.uniform(32.0, 48.0))
    line = _wander(rng, (0.0, 0.0), 0.0, length)
    width = float(rng.uniform(1.6, 2.6))
    lo, hi = line.min(axis=0) - 12.0, line.max(axis=0) + 12.0  # the forest
    near_lo, near_hi = line.min(axis=0) - width - 1.0, line.max(axis=0) + width + 1.0
    scene = Scene("trail", seed, (near_lo[0], near_hi[0], near_lo[1], near_hi[1]), 0.15,
                  route_length=(0.7 * length, 1.3 * length),
                  description=f"{length:.0f} m forest trail, {width:.1f} m wide")
    sky_and_sun(scene, rng, indoor=False)
    forest = hsv(rng.uniform(0.18, 0.3), rng.uniform(0.4, 0.7), rng.uniform(0.25, 0.4))
    scene.floor = scene.look("floor", "flat", forest[:3], forest[:3], mark="random",
                             markrgb=tuple(np.clip(np.array(forest[:3]) * 0.6, 0, 1)),
                             random=0.3, repeat=(0.5, 0.5), size=256)
    dirt = hsv(rng.uniform(0.07, 0.11), rng.uniform(0.35, 0.55), rng.uniform(0.4, 0.6))
    scene.look("dirt", "flat", dirt[:3], dirt[:3], mark="random",
               markrgb=tuple(np.clip(np.array(dirt[:3]) * 0.75, 0, 1)), random=0.2,
               repeat=(1.0, 1.0), size=64)
    _strip(scene, line, width / 2, "dirt", 0.003)
    leaf = hsv(rng.uniform(0.22, 0.34), rng.uniform(0.5, 0.75), rng.uniform(0.22, 0.4))
    placed = np.zeros((0, 2))
    candidates = rng.uniform(lo, hi, (900, 2))
    dist = occ.polyline_distance(candidates, line)
    for xy, dd in zip(candidates, dist):
        if dd < width / 2 + 0.7 or dd > 11.0:
            continue
        if len(placed) and np.min(np.linalg.norm(placed - xy, axis=1)) < 1.9:
            continue
        placed = np.vstack([placed, xy])
        if rng.random() < 0.75:
            scene.add(*tree(rng, *xy, leaf=vary(rng, leaf, 0.05)))
        else:
            scene.add(bush(rng, *xy))
    # rocks and bushes at the edge that reach into the trail
    for _ in range(int(rng.integers(3, 8))):
        k = int(rng.integers(1, len(line) - 1))
        t = rng.uniform(0, 1)
        p = line[k - 1] + t * (line[k] - line[k - 1])
        d = line[k] - line[k - 1]
        normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        r = rng.uniform(0.25, 0.45)
        edge = p + normal * rng.choice([-1, 1]) * (width / 2 + r - rng.uniform(0.1, 0.3))
        scene.add(rock(rng, *edge, size=r))
    scene.allowed = lambda p: occ.near_polyline(p, line, width / 2)
    scene.start_near = line[0]
    return scene


def _sidewalk(seed: int, rng) -> Scene:
    block = np.array([rng.uniform(30, 45), rng.uniform(25, 40)])
    walk = float(rng.uniform(2.6, 3.8))
    grass = float(rng.uniform(0.8, 1.6))
    road = 10.0
    corner = rng.random() < 0.5
    a = rng.uniform(2.0, 8.0)
    y_line = -walk / 2
    line = [np.array([a, y_line])]
    if corner:
        line += [np.array([block[0] + walk / 2, y_line]),
                 np.array([block[0] + walk / 2, rng.uniform(8.0, block[1] - 4.0)])]
    else:
        line.append(np.array([block[0] - rng.uniform(2.0, 6.0), y_line]))
    line = np.stack(line)
    near_lo, near_hi = line.min(axis=0) - walk - 1.0, line.max(axis=0) + walk + 1.0
    scene = Scene("sidewalk", seed, (near_lo[0], near_hi[0], near_lo[1], near_hi[1]), 0.1,
                  route_length=(0.8 * occ.path_length(line), 1.3 * occ.path_length(line)),
                  description=f"{'corner of a' if corner else 'along a'} city block, sidewalk "
                              f"{walk:.1f} m")
    sky_and_sun(scene, rng, indoor=False)
    scene.floor = scene.look("floor", "flat", (0.22, 0.22, 0.23), (0.22, 0.22, 0.23),
                             mark="random", markrgb=(0.3, 0.3, 0.3), random=0.1,
                             repeat=(0.5, 0.5), size=256)
    concrete = rng.uniform(0.62, 0.8)
    scene.look("walk", "flat", (concrete,) * 3, (concrete,) * 3, mark="edge",
               markrgb=(concrete * 0.75,) * 3, repeat=(1.0 / walk, 1.0 / walk))
    green = hsv(rng.uniform(0.22, 0.3), 0.6, rng.uniform(0.3, 0.45))
    scene.look("grass", "flat", green[:3], green[:3], mark="random",
               markrgb=tuple(np.array(green[:3]) * 0.7), random=0.3, repeat=(1.0, 1.0), size=64)
    # the sidewalk band around the block's south (and east) side, grass and trees by the road
    outer = walk + grass
    for lo_, hi_, mat, z in (((-walk - 10, -walk), (block[0] + walk, 0.0), "walk", 0.004),
                             ((-outer - 10, -outer), (block[0] + outer, -walk), "grass", 0.003)):
        scene.add(Prim("box", ((lo_[0] + hi_[0]) / 2, (lo_[1] + hi_[1]) / 2, z),
                       ((hi_[0] - lo_[0]) / 2, (hi_[1] - lo_[1]) / 2, z), material=mat,
                       solid=False))
    scene.add(Prim("box", (block[0] + walk / 2, block[1] / 2, 0.004), (walk / 2, block[1] / 2 + walk,
                                                                      0.004), material="walk",
                   solid=False),
              Prim("box", (block[0] + walk + grass / 2, block[1] / 2, 0.003),
                   (grass / 2, block[1] / 2 + outer, 0.003), material="grass", solid=False))
    # dashed centre line of the streets
    for x in np.arange(-10, block[0] + outer + road, 6.0):
        scene.add(Prim("box", (x, -outer - road / 2, 0.005), (1.5, 0.08, 0.005),
                       rgba=(0.95, 0.85, 0.2, 1), solid=False))
    for y in np.arange(-outer - road, block[1], 6.0):
        scene.add(Prim("box", (block[0] + outer + road / 2, y, 0.005), (0.08, 1.5, 0.005),
                       rgba=(0.95, 0.85, 0.2, 1), solid=False))
    _buildings(scene, rng, (0.0, block[0]), (0.0, block[1]), facing="south_east")
    _buildings(scene, rng, (-10.0, block[0] + outer + road), (-outer - road - 12, -outer - road),
               facing="north")
    _buildings(scene, rng, (block[0] + outer + road, block[0] + outer + road + 12),
               (-outer - road, block[1]), facing="west")
    # trees and lamp posts in the grass strip, benches, bins and people on the walk
    for x in np.arange(rng.uniform(0, 6), block[0], rng.uniform(7, 11)):
        scene.add(*tree(rng, x, -walk - grass / 2))
    for y in np.arange(rng.uniform(0, 6), block[1], rng.uniform(7, 11)):
        scene.add(*tree(rng, block[0] + walk + grass / 2, y))
    lamp = (0.2, 0.22, 0.24, 1)
    for x in np.arange(rng.uniform(2, 8), block[0], 15.0):
        scene.add(Prim("cylinder", (x, -walk + 0.25, 2.0), (0.07, 2.0), rgba=lamp),
                  Prim("box", (x, -walk + 0.6, 4.0), (0.08, 0.4, 0.06), rgba=lamp, solid=False))
    length = occ.path_length(line)
    for _ in range(int(rng.integers(4, 9))):
        s = rng.uniform(3.0, length - 2.0)
        p, direction = _point_at(line, s)
        normal = np.array([-direction[1], direction[0]])
        side = rng.uniform(-1, 1) * (walk / 2 - 0.5)
        xy = p + normal * side
        kind = rng.choice(["person", "bench", "bin", "sign"], p=[0.45, 0.2, 0.2, 0.15])
        if kind == "person":
            scene.add(*person(rng, *xy))
        elif kind == "bench":
            xy = p + normal * (walk / 2 - 0.3)  # against the building side
            scene.add(*bench(rng, *xy, math.atan2(direction[1], direction[0])))
        elif kind == "bin":
            scene.add(Prim("cylinder", (*xy, 0.45), (0.25, 0.45), rgba=(0.2, 0.35, 0.25, 1)))
        else:
            scene.add(Prim("cylinder", (*xy, 1.2), (0.04, 1.2), rgba=lamp),
                      Prim("box", (*xy, 2.2), (0.02, 0.3, 0.3), yaw=math.atan2(*direction[::-1]),
                           rgba=hsv(rng.choice([0.0, 0.6, 0.33]), 0.8, 0.8), solid=False))
    scene.allowed = lambda p: occ.near_polyline(p, line, walk / 2 - 0.05)
    scene.start_near = line[0]
    return scene


def _point_at(line: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and unit direction ``s`` metres along a polyline."""
    for a, b in zip(line[:-1], line[1:]):
        seg = float(np.linalg.norm(b - a))
        if s <= seg:
            d = (b - a) / seg
            return a + d * s, d
        s -= seg
    d = (line[-1] - line[-2]) / np.linalg.norm(line[-1] - line[-2])
    return line[-1].copy(), d


def _buildings(scene: Scene, rng, xr, yr, *, facing: str) -> None:
    """Buildings filling the rectangle ``xr`` x ``yr`` along its street side(s)."""
    x0, x1 = xr
    y0, y1 = yr
    k = len([lk for lk in scene.looks if lk.name.startswith("facade")])
    facades = []
    for i in range(3):
        wall = hsv(rng.uniform(0.0, 0.15), rng.uniform(0.1, 0.5), rng.uniform(0.45, 0.85))
        glass = hsv(rng.uniform(0.55, 0.62), rng.uniform(0.2, 0.5), rng.uniform(0.2, 0.4))
        facades.append(scene.look(f"facade{k + i}", "checker", wall[:3], glass[:3],
                                  repeat=(0.33, 0.33)))

    def row(lo: float, hi: float, box) -> None:
        # Buildings side by side from lo to hi; box(s, w, depth, h) -> (centre, half sizes).
        s = lo
        while s < hi:
            w, depth, h = rng.uniform(6.0, 14.0), rng.uniform(8.0, 14.0), rng.uniform(4.0, 16.0)
            centre, half = box(s, w, depth, h)
            scene.add(Prim("box", centre, half, material=facades[int(rng.integers(3))]))
            s += w

    if facing in ("north", "south_east"):
        y_face, back = (y1, -1.0) if facing == "north" else (y0, 1.0)
        row(x0, x1, lambda x, w, d, h: ((x + w / 2, y_face + back * d / 2, h / 2),
                                        (w / 2 - 0.1, d / 2, h / 2)))
    if facing in ("west", "south_east"):
        x_face, back = (x0, 1.0) if facing == "west" else (x1, -1.0)
        row(y0, y1, lambda y, w, d, h: ((x_face + back * d / 2, y + w / 2, h / 2),
                                        (d / 2, w / 2 - 0.1, h / 2)))


# --- roads ----------------------------------------------------------------------------------
@dataclass
class RoadGrid:
    """Streets on a grid: intersections at ``xs[i], ys[j]``, a street between every pair of
    neighbouring intersections, two lanes (right-hand traffic) ``lane`` metres either side of
    the centre line."""

    xs: np.ndarray
    ys: np.ndarray
    half_width: float
    lane: float = 1.75

    def node(self, n) -> np.ndarray:
        return np.array([self.xs[n[0]], self.ys[n[1]]])

    def neighbours(self, n) -> list[tuple[int, int]]:
        out = []
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            m = (n[0] + di, n[1] + dj)
            if 0 <= m[0] < len(self.xs) and 0 <= m[1] < len(self.ys):
                out.append(m)
        return out

    def drive(self, rng, length: float, *, spacing: float = 0.5) -> tuple[np.ndarray, list]:
        """A lane-centre path ``[N, 2]`` of at least ``length`` metres: start mid-street, then
        at every intersection go straight, left or right at random (never back).
        Returns the path and the turns taken (``straight``/``left``/``right``)."""
        nodes = [(int(rng.integers(len(self.xs))), int(rng.integers(len(self.ys))))]
        nodes.append(self.neighbours(nodes[0])[int(rng.integers(len(self.neighbours(nodes[0]))))])
        turns = []
        total = np.linalg.norm(self.node(nodes[1]) - self.node(nodes[0])) / 2
        while total < length + 30:
            prev, cur = nodes[-2], nodes[-1]
            options = [m for m in self.neighbours(cur) if m != prev]
            nxt = options[int(rng.integers(len(options)))]
            nodes.append(nxt)
            total += float(np.linalg.norm(self.node(nxt) - self.node(cur)))
        points = [self._lane_point(nodes[0], nodes[1], 0.5)]
        for prev, cur, nxt in zip(nodes[:-2], nodes[1:-1], nodes[2:]):
            d1 = _unit(self.node(cur) - self.node(prev))
            d2 = _unit(self.node(nxt) - self.node(cur))
            cross = d1[0] * d2[1] - d1[1] * d2[0]
            turns.append("straight" if abs(cross) < 0.5 else ("left" if cross > 0 else "right"))
            points += self._corner(self.node(cur), d1, d2)
        points.append(self._lane_point(nodes[-2], nodes[-1], 0.5))
        path = occ.resample(np.stack(points), spacing)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        return path[s <= length + 1e-9], turns

    def _lane_point(self, a, b, t: float) -> np.ndarray:
        pa, pb = self.node(a), self.node(b)
        d = _unit(pb - pa)
        return pa + t * (pb - pa) + self.lane * np.array([d[1], -d[0]])

    def _corner(self, centre, d1, d2) -> list[np.ndarray]:
        """Lane-centre points through an intersection, from heading ``d1`` to ``d2``."""
        right1 = np.array([d1[1], -d1[0]])
        right2 = np.array([d2[1], -d2[0]])
        cross = d1[0] * d2[1] - d1[1] * d2[0]
        entry = centre + right1 * self.lane - d1 * self.half_width
        exit_ = centre + right2 * self.lane + d2 * self.half_width
        if abs(cross) < 0.5:
            return [entry, exit_]
        # quarter circle tangent to both lanes: its corner is where the two lane lines meet
        corner = centre + right1 * self.lane + right2 * self.lane
        radius = float(np.dot(corner - entry, d1))
        turn_side = np.array([-d1[1], d1[0]]) * np.sign(cross)
        middle = entry + turn_side * radius
        angles = np.linspace(0.0, np.pi / 2, 9)
        start = -turn_side
        pts = [middle + radius * (np.cos(a) * start + np.sin(a) * d1) for a in angles]
        return [entry] + pts[1:-1] + [exit_]


def _unit(v) -> np.ndarray:
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


def _road(seed: int, rng) -> Scene:
    pitch = rng.uniform(45.0, 65.0, 2)
    n = 4
    xs = np.cumsum(np.concatenate([[0.0], rng.uniform(0.85, 1.15, n - 1) * pitch[0]]))
    ys = np.cumsum(np.concatenate([[0.0], rng.uniform(0.85, 1.15, n - 1) * pitch[1]]))
    half = 6.0  # 2 lanes of 3.5 m and 2 parking strips
    lanes = RoadGrid(xs, ys, half)
    margin = 30.0
    scene = Scene("road", seed, (xs[0] - 10, xs[-1] + 10, ys[0] - 10, ys[-1] + 10), 0.5,
                  lanes=lanes,
                  description=f"{n} x {n} street grid, blocks {pitch[0]:.0f} x {pitch[1]:.0f} m")
    sky_and_sun(scene, rng, indoor=False)
    tar = rng.uniform(0.18, 0.3)
    scene.floor = scene.look("floor", "flat", (tar, tar, tar * 1.03), (tar,) * 3, mark="random",
                             markrgb=(tar * 1.4,) * 3, random=0.08, repeat=(0.5, 0.5), size=256)
    kerb = rng.uniform(0.6, 0.75)
    scene.look("walk", "flat", (kerb,) * 3, (kerb,) * 3, mark="edge", markrgb=(kerb * 0.8,) * 3,
               repeat=(0.4, 0.4))
    white, yellow = (0.92, 0.92, 0.9, 1), (0.95, 0.8, 0.2, 1)
    # blocks: a raised sidewalk slab (solid: driving onto it is a collision) with buildings
    edges_x = np.concatenate([[xs[0] - margin - 40], xs, [xs[-1] + margin + 40]])
    edges_y = np.concatenate([[ys[0] - margin - 40], ys, [ys[-1] + margin + 40]])
    for i in range(len(edges_x) - 1):
        for j in range(len(edges_y) - 1):
            bx = (edges_x[i] + half, edges_x[i + 1] - half)
            by = (edges_y[j] + half, edges_y[j + 1] - half)
            scene.add(Prim("box", ((bx[0] + bx[1]) / 2, (by[0] + by[1]) / 2, 0.075),
                           ((bx[1] - bx[0]) / 2, (by[1] - by[0]) / 2, 0.075), material="walk"))
            inner = ((bx[0] + 3.0, bx[1] - 3.0), (by[0] + 3.0, by[1] - 3.0))
            _block_buildings(scene, rng, *inner)
            for x in np.arange(bx[0] + rng.uniform(4, 9), bx[1] - 3, rng.uniform(12, 18)):
                for y in (by[0] + 1.2, by[1] - 1.2):
                    if rng.random() < 0.5:
                        scene.add(*tree(rng, x, y, scale=1.4))
    # markings: a yellow centre line between intersections, stop lines; parked cars in the
    # parking strips
    for x, y in [(x, None) for x in xs] + [(None, y) for y in ys]:
        vertical = x is not None
        span = (ys if vertical else xs)
        lo_, hi_ = span[0] - margin, span[-1] + margin
        ends = [lo_] + [v for c in span for v in (c - half - 1.5, c + half + 1.5)] + [hi_]
        for a, b in zip(ends[::2], ends[1::2]):
            mid, length = (a + b) / 2, (b - a) / 2
            pos = (x, mid, 0.006) if vertical else (mid, y, 0.006)
            size = (0.08, length, 0.006) if vertical else (length, 0.08, 0.006)
            scene.add(Prim("box", pos, size, rgba=yellow, solid=False))
        for s in np.arange(lo_, hi_, rng.uniform(9, 16)):
            if np.min(np.abs(span - s)) < half + 6 or rng.random() < 0.5:
                continue
            side = rng.choice([-1, 1]) * (half - 1.2)
            pos = (x + side, s, 0.75) if vertical else (s, y + side, 0.75)
            size = (0.85, 2.1, 0.7) if vertical else (2.1, 0.85, 0.7)
            scene.add(Prim("box", pos, size, rgba=hsv(rng.random(), rng.uniform(0, 0.8),
                                                      rng.uniform(0.2, 0.9)), solid=False))
    for x in xs:
        for y in ys:
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):  # stop lines on the right lanes
                p = np.array([x, y]) + np.array([dx, dy]) * (half + 0.4)
                off = np.array([dy, -dx]) * -2.0
                size = (0.2, 1.8, 0.006) if dx else (1.8, 0.2, 0.006)
                scene.add(Prim("box", (*(p + off * 0.9), 0.006), size, rgba=white, solid=False))
    scene.allowed = lambda p: ((np.min(np.abs(p[..., 0, None] - xs), axis=-1) < half)
                               | (np.min(np.abs(p[..., 1, None] - ys), axis=-1) < half))
    return scene


def _block_buildings(scene: Scene, rng, xr, yr) -> None:
    if xr[1] - xr[0] < 4 or yr[1] - yr[0] < 4:
        return
    k = len([lk for lk in scene.looks if lk.name.startswith("facade")])
    if k < 5:
        wall = hsv(rng.uniform(0.0, 0.15), rng.uniform(0.1, 0.5), rng.uniform(0.45, 0.85))
        glass = hsv(rng.uniform(0.55, 0.62), rng.uniform(0.2, 0.5), rng.uniform(0.2, 0.4))
        scene.look(f"facade{k}", "checker", wall[:3], glass[:3], repeat=(0.33, 0.33))
        k += 1
    names = [lk.name for lk in scene.looks if lk.name.startswith("facade")]
    nx = max(1, int((xr[1] - xr[0]) // rng.uniform(12, 20)))
    ny = max(1, int((yr[1] - yr[0]) // rng.uniform(12, 20)))
    wx, wy = (xr[1] - xr[0]) / nx, (yr[1] - yr[0]) / ny
    for i in range(nx):
        for j in range(ny):
            if 0 < i < nx - 1 and 0 < j < ny - 1:
                continue  # only the street-facing ring of buildings is ever seen
            h = rng.uniform(5.0, 25.0)
            scene.add(Prim("box", (xr[0] + (i + 0.5) * wx, yr[0] + (j + 0.5) * wy, h / 2),
                           (wx / 2 - 0.3, wy / 2 - 0.3, h / 2),
                           material=names[int(rng.integers(len(names)))]))


BUILDERS = {"indoor": _indoor, "sidewalk": _sidewalk, "offroad": _offroad, "trail": _trail,
            "road": _road, "eval_hallway": _hallway, "eval_kitchen": _kitchen,
            "calibration": _calibration}


def make_scene(family: str, seed: int) -> Scene:
    """The scene of ``family`` built from ``seed`` (the same seed gives the same scene)."""
    try:
        builder = BUILDERS[family]
    except KeyError:
        raise KeyError(f"unknown scene '{family}'; known: {list(SCENES)}") from None
    return builder(int(seed), np.random.default_rng([int(seed), 0, _family_key(family)]))


def _family_key(family: str) -> int:
    return sum((i + 1) * ord(ch) for i, ch in enumerate(family))
