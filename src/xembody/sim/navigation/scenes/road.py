"""The car's ``road`` scene: a street grid with lanes, markings, parked cars and buildings."""

from __future__ import annotations

import numpy as np

from xembody.sim.navigation.scenes.base import Prim, Scene, hsv, sky_and_sun
from xembody.sim.navigation.scenes.decor import texture_outdoor
from xembody.sim.navigation.scenes.props import tree
from xembody.sim.navigation.scenes.streets import RoadGrid


def build_road(seed: int, rng) -> Scene:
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
    texture_outdoor(scene, {"floor": "asphalt", "walk": "concrete"})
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

