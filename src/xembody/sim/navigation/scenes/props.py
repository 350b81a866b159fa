"""Things that stand in a scene: trees, bushes, rocks, people, benches, office clutter."""

from __future__ import annotations

import math

import numpy as np

from xembody.sim.navigation.scenes.base import Prim, hsv, vary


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

