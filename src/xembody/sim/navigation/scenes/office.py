"""Indoor scenes: office floors (``indoor``), the evaluation hallway and kitchen, the
calibration room, and the office parts the egg kitchen reuses."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from xembody.sim.navigation.scenes.base import Prim, Scene, hsv, sky_and_sun, vary
from xembody.sim.navigation.scenes.decor import (
    decorate_office,
    texture_furniture,
)
from xembody.sim.navigation.scenes.floorplan import Floorplan, against_wall
from xembody.sim.navigation.scenes.props import clutter_item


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
    rgba_of, ceiling = office_looks(scene, rng)  # (its draws keep the layout stream as it was)
    decor = decorate_office(scene, plan, height=height, thickness=thickness)
    scene.add(*plan.walls(height, thickness, rgba_of, decor["walls"]))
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
        items = clutter_item(rng, x, y, yaw, depth)
        texture_furniture(scene, decor["rng"], items)
        scene.add(*items)
        if rng.random() < 0.25:  # (was a flat poster or door: drawn, not added; decals do it)
            axis2, sign2 = sides[int(rng.integers(len(sides)))]
            px, py, _ = against_wall(plan, c, axis2, sign2, -offset, 0.0, thickness)
            half = [0.01, 0.01, 0.0]
            half[1 - axis2] = rng.uniform(0.25, 0.5)
            door = rng.random() < 0.5
            z, half[2] = (1.05, 1.05) if door else (1.5, rng.uniform(0.2, 0.35))
            colour = (vary(rng, (0.45, 0.3, 0.18, 1), 0.06) if door else
                      hsv(rng.random(), rng.uniform(0.5, 0.9), rng.uniform(0.6, 0.95)))
            del px, py, z, colour


def build_indoor(seed: int, rng) -> Scene:
    """An office floor: a maze of corridors on a lattice of cells, with loops, doorways and open
    rooms, cluttered along the walls (``route_length`` 6-22 m)."""
    # the lattice: nx x ny square cells; a passage is a pair of neighbours with no wall between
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
    # every neighbour pair in a fixed order, so the draws below do not hang on set order
    pairs = [frozenset((c, (c[0] + 1, c[1]))) for c in cells if (c[0] + 1, c[1]) in cells]
    pairs += [frozenset((c, (c[0], c[1] + 1))) for c in cells if (c[0], c[1] + 1) in cells]
    pairs.sort(key=lambda p: sorted(p))
    for p in pairs:  # loops: a few more openings, so a route has more than one way round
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
    # narrow a fifth of the passages to a doorway (its width, m), never inside an open room
    doors = {}
    for p in sorted(passages, key=lambda p: sorted(p)):
        if rng.random() < 0.2 and not any(set(p) <= set(b) for b in rooms):
            doors[p] = float(rng.uniform(1.5, min(1.9, cell - 0.4)))
    plan = Floorplan(cells, passages, cell, doors=doors)
    scene = Scene("indoor", seed, plan.bounds(0.3), 0.1, route_length=(6.0, 22.0),
                  description=f"office floor, {nx} x {ny} cells of {cell:.1f} m")
    sky_and_sun(scene, rng, indoor=True)
    scene.allowed = plan.contains  # the occupancy grid blocks everything outside the building
    # walls, decals, ceiling and wall-side clutter; the rooms' cells stay clear for the tables
    room_cells = {c for b in rooms for c in b}
    add_office(scene, plan, rng, clutter=0.55, skip=room_cells)
    for block in rooms:  # a meeting table in each open room
        centre = np.mean([plan.centre(c) for c in block], axis=0)
        half = (rng.uniform(0.5, 0.9), rng.uniform(0.4, 0.6))
        top = vary(rng, (0.6, 0.45, 0.3, 1), 0.08)
        scene.add(Prim("box", (*centre, 0.37), (*half, 0.37), yaw=float(rng.uniform(0, np.pi)),
                       rgba=top))
    return scene


def build_hallway(seed: int, rng) -> Scene:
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
    scene = Scene("eval_hallway", seed, plan.bounds(0.3), 0.1, split="eval",
                  description=f"office hallway, {shape}-shaped, runs {runs} x {cell:.1f} m")
    scene.allowed = plan.contains
    sky_and_sun(scene, rng, indoor=True)
    corners = {path[runs[0]], path[runs[0] + runs[1]]}
    add_office(scene, plan, rng, clutter=0.7, skip=corners | {path[0], path[-1]})
    # where the optional corner markers go (make_scene(..., corner_markers=True))
    scene.extras["plan"] = plan
    scene.extras["corners"] = [(c, axis, sign) for c in sorted(corners)
                               for axis, sign in plan.wall_sides(c)[:2]]
    scene.route = np.stack([plan.centre(c) for c in path])
    return scene


def build_kitchen(seed: int, rng) -> Scene:
    """An open room with counters along two walls, an island, a fridge and a dining table."""
    nx, ny = int(rng.integers(3, 5)), int(rng.integers(3, 5))
    cell = float(rng.uniform(2.4, 2.8))
    cells = {(i, j) for i in range(nx) for j in range(ny)}
    passages = {frozenset((a, b)) for a in cells for b in cells
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1}
    plan = Floorplan(cells, passages, cell)
    scene = Scene("eval_kitchen", seed, plan.bounds(0.3), 0.1, split="eval",
                  description=f"open kitchen, {nx * cell:.1f} x {ny * cell:.1f} m")
    scene.allowed = plan.contains
    sky_and_sun(scene, rng, indoor=True)
    add_office(scene, plan, rng, clutter=0.0)
    add_kitchen_fixtures(scene, plan, rng)
    scene.extras["plan"] = plan  # the optional corner markers: both walls of every corner
    scene.extras["corners"] = [(c, axis, sign) for c in sorted(plan.cells)
                               for axis, sign in plan.wall_sides(c) if len(plan.wall_sides(c)) == 2]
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


def build_calibration(seed: int, rng) -> Scene:
    cells = {(i, j) for i in range(4) for j in range(4)}
    passages = {frozenset((a, b)) for a in cells for b in cells
                if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1}
    plan = Floorplan(cells, passages, 2.5, origin=(-5.0, -5.0))
    scene = Scene("calibration", seed, plan.bounds(0.3), 0.1, split="fixed",
                  description="plain 10 x 10 m room for camera checks (the same for every seed)")
    scene.allowed = plan.contains
    # kept plain on purpose: the camera checks find the floor-wall edge by colour (the lens's
    # barrel distortion, the quadruped's gait bob), and a skirting board or a floor pattern
    # moves that edge
    scene.floor = scene.look("floor", "flat", (0.78, 0.72, 0.6), (0.78, 0.72, 0.6))
    scene.sky = ((0.3, 0.3, 0.32), (0.3, 0.3, 0.32))
    scene.lights = [{"pos": (0, 0, 10), "dir": (0.1, 0.2, -1), "diffuse": (0.6, 0.6, 0.6)}]
    scene.ambient = 0.35
    scene.add(*plan.walls(3.0, 0.12, lambda c, axis, sign: (0.25, 0.35, 0.55, 1)))
    scene.route = np.array([[-3.5, 0.0], [3.5, 0.0]])
    return scene

