"""What makes one place of a building look unlike another: textured walls by zone, decals
(numbered doors, posters, notice boards, pictures, signs) along every wall, floors, rugs,
textured furniture and the optional corner markers.

Every choice here is drawn from the scene's *texture* random stream
(:func:`texture_rng`: seeded like the layout but in a stream of its own), so a layout's
geometry, occupancy grid and routes are exactly what they were before textures existed.
Texture designs come from finite pools per split (:data:`POOLS`), so the on-disk cache stays
bounded however many layouts are recorded; evaluation scenes draw from the ``eval`` split,
whose designs never appear in a training layout.

Decals are thin non-solid boxes 4 mm proud of the wall, turned so that their texture reads
the right way round from the room (MuJoCo maps a face-spanning texture mirrored on a box's
+y and -x faces). They carry ``facing`` (the normal towards the room), so the scene draws
only their room face, as a one-sided quad mesh: the same look, and a layout carries dozens of
decals, each far cheaper to render than a textured box (docs/sim.md, "Speed (mobile robots)").
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from xembody.sim.engine import textures as tx
from xembody.sim.navigation.scenes.base import Prim, Scene, hsv
from xembody.sim.navigation.scenes.floorplan import Floorplan

# designs per split: (kind or use) -> how many (the cache holds at most this many of each)
POOLS = {"wall_style": 64, "floor": 48, "door": 300, "poster": 400, "board": 150,
         "picture": 200, "sign": 120, "surface": 12, "ground": 24, "facade": 120}
WALL_PX_PER_M = 48  # wall textures: 2.6 m walls are 125 px tall
WALL_WIDTH_STEP = 0.5  # m: wall piece lengths are rounded to this for their texture size
DECAL_PROUD = 0.004  # m in front of the wall face


def texture_rng(scene: Scene) -> np.random.Generator:
    """The scene's texture stream (independent of its layout stream; the same for every seed
    of the fixed calibration room)."""
    seed = 0 if scene.split == "fixed" else scene.seed
    return np.random.default_rng([seed, 1, sum((i + 1) * ord(c)
                                                     for i, c in enumerate(scene.family))])


def pick(rng: np.random.Generator, pool: str) -> int:
    return int(rng.integers(POOLS[pool]))


def face_yaw(axis: int, sign: int) -> float:
    """Yaw that makes a box's face towards the room on side ``(axis, sign)`` of a cell show
    its texture unmirrored (MuJoCo's box faces -y and +x read right at yaw 0)."""
    return 0.0 if (axis == 1 and sign == 1) or (axis == 0 and sign == -1) else math.pi


def wall_material(scene: Scene, style: int, length: float, height: float) -> str:
    """A wall material of zone style ``style`` for a piece ``length`` x ``height`` m."""
    width = max(WALL_WIDTH_STEP, round(length / WALL_WIDTH_STEP) * WALL_WIDTH_STEP)
    opts = tx.wall_style(scene.split, style)
    return scene.textured("wall", style, int(round(width * WALL_PX_PER_M)),
                          int(round(height * WALL_PX_PER_M)), wall_h=height, **opts)


def floor_material(scene: Scene, rng, *, style: str | None = None) -> str:
    """A floor (carpet, tiles, wood or linoleum), one image per 4 m, from the floor pool."""
    k = pick(rng, "floor")
    r = np.random.default_rng([tx.SPLITS[scene.split], k, 5])
    style = style or ("carpet", "tiles", "wood", "linoleum")[int(r.integers(4))]
    colour = {"carpet": hsv(r.random(), r.uniform(0.15, 0.5), r.uniform(0.25, 0.55)),
              "tiles": hsv(r.random(), r.uniform(0.0, 0.15), r.uniform(0.6, 0.88)),
              "wood": hsv(r.uniform(0.05, 0.1), r.uniform(0.4, 0.65), r.uniform(0.35, 0.7)),
              "linoleum": hsv(r.random(), r.uniform(0.05, 0.3), r.uniform(0.5, 0.8))}[style]
    return scene.textured("floor", k, 192, 192, repeat=(0.25, 0.25), style=style,
                          colour=tuple(np.round(colour[:3], 3)), metres=4.0)


def decal(scene: Scene, plan: Floorplan, c, axis: int, sign: int, along: float, z: float,
          width: float, height: float, material: str, thickness: float) -> Prim:
    """A flat box on the room side of the wall ``(axis, sign)`` of cell ``c``, centred
    ``along`` metres from the cell's centre along the wall and ``z`` above the floor."""
    p = plan.centre(c)
    p[axis] += sign * (plan.cell / 2 - thickness / 2 - DECAL_PROUD)
    p[1 - axis] += along
    half = [0.0, 0.0, height / 2]
    half[axis] = 0.003
    half[1 - axis] = width / 2
    facing = [0.0, 0.0]
    facing[axis] = -float(sign)
    return Prim("box", (float(p[0]), float(p[1]), z), tuple(half), yaw=face_yaw(axis, sign),
                material=material, solid=False, facing=tuple(facing))


def wall_decals(scene: Scene, plan: Floorplan, rng, c, axis: int, sign: int, *,
                thickness: float, doors: list[int], split_room: bool = True) -> list[Prim]:
    """0-3 decals along one full wall of cell ``c``: a numbered door, posters, a notice board,
    a picture, a room sign. ``doors`` is the building's running door count (numbers rise
    along the floor, as in a real building)."""
    out = []
    x = -plan.cell / 2 + thickness + rng.uniform(0.1, 0.5)
    end = plan.cell / 2 - thickness - 0.1
    while x < end - 0.3:
        kind = rng.choice(["door", "poster", "board", "picture", "sign", "gap"],
                          p=[0.3, 0.24, 0.14, 0.12, 0.1, 0.1])
        w = {"door": 1.02, "poster": rng.uniform(0.5, 0.75), "board": rng.uniform(0.9, 1.3),
             "picture": rng.uniform(0.6, 1.0), "sign": 0.45, "gap": rng.uniform(0.3, 0.8)}[kind]
        if x + w > end:
            break
        mid = x + w / 2
        if kind == "door":
            doors.append(doors[-1] + int(rng.integers(1, 3)))
            k = pick(rng, "door")
            mat = scene.textured("door", k, 48, 104, number=doors[-1] % 1000)
            out.append(decal(scene, plan, c, axis, sign, mid, 1.1, w, 2.2, mat, thickness))
        elif kind in ("poster", "picture", "board"):
            size = {"poster": (48, 64), "picture": (64, 48), "board": (64, 40)}[kind]
            h = w * size[1] / size[0]
            gen = "poster" if kind == "picture" else kind
            mat = scene.textured(gen, pick(rng, kind), *size)
            out.append(decal(scene, plan, c, axis, sign, mid, rng.uniform(0.75, 1.35), w, h,
                             mat, thickness))
        elif kind == "sign":
            mat = scene.textured("sign", pick(rng, "sign"), 48, 24)
            out.append(decal(scene, plan, c, axis, sign, mid, rng.uniform(0.6, 1.5), w, w / 2,
                             mat, thickness))
        x += w + rng.uniform(0.15, 0.6)
    return out


def decorate_office(scene: Scene, plan: Floorplan, *, height: float, thickness: float,
                    decals: float = 0.9, rugs: float = 0.0) -> dict:
    """Texture an office floor plan: floor, a wall style per cell (a corridor changes look
    along its length), decals on ``decals`` of the full walls, a flooring of its own in
    ``rugs`` of the cells (none by default: floor patches in front of a low camera change
    shape with every step and raise the aliasing measure; docs/sim.md, "Scenes"). Returns
    ``material_of`` for :meth:`Floorplan.walls` under ``"walls"``."""
    rng = texture_rng(scene)
    scene.floor = floor_material(scene, rng)
    zones: dict = {}

    def style_of(c):
        z = c
        if z not in zones:
            zones[z] = pick(rng, "wall_style")
        return zones[z]

    doors = [int(rng.integers(1, 9)) * 100 + int(rng.integers(0, 20))]
    for c in sorted(plan.cells):
        for axis, sign in plan.wall_sides(c):
            if rng.random() < decals:
                scene.add(*wall_decals(scene, plan, rng, c, axis, sign, thickness=thickness,
                                       doors=doors))
        if rng.random() < rugs:  # this cell's own flooring (rooms and corridor stretches differ)
            centre = plan.centre(c)
            scene.add(Prim("box", (*centre, 0.002), (plan.cell / 2, plan.cell / 2, 0.002),
                           material=floor_material(scene, rng), solid=False))
    for c in sorted(plan.cells):
        style_of(c)
    return {"walls": lambda c, axis, sign, length: wall_material(scene, style_of(c), length,
                                                                 height),
            "rng": rng}


def texture_furniture(scene: Scene, rng, prims: list[Prim]) -> None:
    """Give box furniture a wood, fabric, metal or laminate surface tinted with its colour
    (textures are near-white, the material's colour tints them: a small pool serves every
    colour)."""
    for p in prims:
        if p.type != "box" or p.material is not None or p.rgba is None:
            continue
        k = pick(rng, "surface")
        style = ("wood", "fabric", "metal", "laminate")[k % 4]
        p.material = scene.textured("surface", k, 64, 64, repeat=(2.0, 2.0), style=style,
                                    colour=(0.92, 0.92, 0.92), rgba=p.rgba)


def add_corner_markers(scene: Scene) -> None:
    """Bright square markers at the corners recorded in ``scene.extras["corners"]`` as
    ``(cell, axis, sign)`` walls of ``scene.extras["plan"]`` (the drone's landmarks)."""
    plan: Floorplan = scene.extras["plan"]
    hues = (0.0, 0.08, 0.15, 0.33, 0.55, 0.8)
    for k, (c, axis, sign) in enumerate(scene.extras.get("corners", [])):
        colour = tuple(np.round(hsv(hues[k % len(hues)], 0.9, 0.97)[:3], 3))
        mat = scene.textured("marker", k % len(hues), 48, 48, colour=colour)
        scene.add(decal(scene, plan, c, axis, sign, 0.0, 1.25, 0.7, 0.7, mat, 0.12))


def texture_outdoor(scene: Scene, ground: dict[str, str]) -> None:
    """Give an outdoor scene procedural surfaces: each builtin look named in ``ground``
    (``name -> style`` of the ``ground`` generator: grass, gravel, bark, dirt, asphalt,
    concrete, leaves) becomes a near-grey texture tinted with the look's colour (so a small
    pool serves every colour), one image per 4 m; every building box gets a facade of its own
    (windows per floor and bay, a door, a shop sign) sized to it."""
    rng = texture_rng(scene)
    for k, look in enumerate(scene.looks):
        if look.texture is None and look.name in ground:
            style = ground[look.name]
            tint = tuple(float(np.clip(v / 0.75, 0, 1)) for v in look.rgb1) + (1.0,)
            extra = {"slab": 1.0 if style == "concrete" else None}
            ts = tx.spec("ground", pick(rng, "ground"), scene.split, 128, 128, style=style,
                         colour=(0.75, 0.75, 0.75), metres=4.0,
                         **{a: b for a, b in extra.items() if b is not None})
            scene.looks[k] = dataclasses.replace(look, texture=ts, repeat=(0.25, 0.25),
                                                 uniform=True, rgba=tint)
    for p in scene.prims:
        if p.type == "box" and p.material and p.material.startswith("facade"):
            w, h = 2 * max(p.size[0], p.size[1]), 2 * p.size[2]
            floors = int(np.clip(round(h / 3.2), 1, 8))
            bays = int(np.clip(round(w / 3.5), 1, 6))
            r = np.random.default_rng([tx.SPLITS[scene.split], pick(rng, "facade"), 9])
            style = ("plaster", "brick", "panel", "tile")[int(r.integers(4))]
            colour = tuple(np.round(hsv(r.uniform(0, 0.15), r.uniform(0.1, 0.5),
                                        r.uniform(0.45, 0.85))[:3], 2))
            p.material = scene.textured("facade", int(r.integers(1 << 30)) % POOLS["facade"],
                                        128, 128, floors=floors, bays=bays, style=style,
                                        colour=colour)
