"""Procedural navigation scenes: the stand-ins for the GNM sub-datasets, BDD100K's roads, and
the held-out evaluation scenes, one package module per family:

- :mod:`.base`: :class:`Prim`, :class:`Look`, :class:`Scene`, colours, lights, textures;
- :mod:`.props`: trees, bushes, rocks, people, benches, office clutter;
- :mod:`.floorplan`: rooms and corridors on a lattice of cells, their walls;
- :mod:`.office`: ``indoor``, ``eval_hallway``, ``eval_kitchen``, ``calibration``;
- :mod:`.outdoor`: ``offroad``, ``trail``, ``sidewalk``;
- :mod:`.road`: ``road`` (the car), on the street grid of :mod:`.streets`;
- ``egg_kitchen`` is built in :mod:`xembody.sim.mobile_manipulation.env` from the office parts.

:data:`REGISTRY` is the one list of scenes (name, builder, what it stands in for, use, layout,
grid); the scene table of docs/sim.md is :func:`scene_table` (a test keeps them equal).

A scene is built from its seed alone (:func:`make_scene`): layout, clutter, colours, textures
and lighting all vary with it. It is made of primitives (boxes, cylinders, spheres,
ellipsoids, capsules) with procedural textures (:mod:`xembody.sim.engine.textures`: walls with
doors, posters and notice boards, floors, facades, ground), so one scene compiles in
milliseconds and renders at hundreds of frames per second. Every scene has an occupancy grid
(:meth:`Scene.occupancy`) for a given robot height band: the solid primitives that overlap the
band, plus everything outside the drivable area (the road for a sidewalk robot, the forest for
a trail robot).

Scene options ride on the name: ``"eval_hallway+corner_markers"`` is the hallway with bright
markers at its corners (what the paper gave the drone), so the option travels through
``NavigationEnv(scene=...)``, ``record_map`` and a map's ``sim.json`` unchanged
(:func:`parse_scene_name`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from xembody.sim.navigation.scenes.base import (
    Look,
    Prim,
    Scene,
    SceneOptions,
    hsv,
    sky_and_sun,
    vary,
)
from xembody.sim.navigation.scenes.decor import add_corner_markers
from xembody.sim.navigation.scenes.floorplan import Floorplan, against_wall
from xembody.sim.navigation.scenes.office import (
    add_ceiling,
    add_kitchen_fixtures,
    add_office,
    add_table,
    build_calibration,
    build_hallway,
    build_indoor,
    build_kitchen,
    office_looks,
)
from xembody.sim.navigation.scenes.outdoor import build_offroad, build_sidewalk, build_trail
from xembody.sim.navigation.scenes.props import (
    bench,
    bush,
    cabinet,
    clutter_item,
    person,
    rock,
    tree,
)
from xembody.sim.navigation.scenes.road import build_road
from xembody.sim.navigation.scenes.streets import RoadGrid

__all__ = ["REGISTRY", "SCENES", "TRAINING_SCENES", "EVALUATION_SCENES", "OTHER_SCENES",
           "STANDS_IN_FOR", "SceneEntry", "SceneOptions", "Scene", "Prim", "Look", "Floorplan",
           "RoadGrid", "make_scene", "parse_scene_name", "scene_table", "hsv", "vary",
           "sky_and_sun", "tree", "bush", "rock", "person", "bench", "cabinet", "clutter_item",
           "against_wall", "office_looks", "add_ceiling", "add_office", "add_kitchen_fixtures",
           "add_table", "add_corner_markers"]


@dataclass(frozen=True)
class SceneEntry:
    """One scene of :data:`REGISTRY`.

    Attributes:
        name: the scene's name (``NavigationEnv(scene=name)``).
        builder: ``(seed, rng) -> Scene``; None where the scene is built elsewhere
            (``egg_kitchen``, by its environment).
        stands_in_for: the datasets or the paper's experiment it stands in for.
        use: ``training`` (recorded as training data), ``evaluation`` (held out: never
            recorded), ``mobile_manipulation`` (the Egg task) or ``other`` (camera checks).
        layout: what a layout holds (the docs table's text).
        grid: occupancy-grid cell size and area.
    """

    name: str
    builder: Callable[[int, np.random.Generator], Scene] | None
    stands_in_for: str
    use: str
    layout: str
    grid: str


REGISTRY: dict[str, SceneEntry] = {e.name: e for e in (
    SceneEntry("indoor", build_indoor, "SACSoN, GO Stanford, Cory Hall", "training",
               "office floor on a lattice of 2.3-3.1 m cells: a random spanning-tree maze of "
               "corridors with loops, corners, doorways, open rooms with tables; every wall "
               "piece its own texture (plaster, brick, panelling, wallpaper or tiles per zone, "
               "skirting, numbered doors, posters, notice boards, signs); cabinets, bins, plants, "
               "chairs, boxes along the walls; carpet, tiles, wood or linoleum; a ceiling with "
               "lamps", "0.1 m"),
    SceneEntry("sidewalk", build_sidewalk, "SCAND", "training",
               "a 2.6-3.8 m sidewalk of concrete slabs along a city block (or around its "
               "corner), buildings with their own facades (windows, doors, shop signs), a kerb, "
               "a grass strip with trees, lamp posts, benches, bins, signs and people on the "
               "walk, the street with its centre line", "0.1 m, the walk only"),
    SceneEntry("offroad", build_offroad, "RECON", "training",
               "a 28-38 m field of grass or dry ground, bare patches of gravel and dirt, 25-45 "
               "trees with bark, bushes, rocks and logs, a tree line", "0.2 m"),
    SceneEntry("trail", build_trail, "Seattle, TartanDrive", "training",
               "a 32-48 m dirt trail 1.6-2.6 m wide winding through a forest floor of leaves "
               "and bark, rocks and bushes reaching into it, trail-marker posts",
               "0.15 m, the trail only"),
    SceneEntry("road", build_road, "BDD100K", "training",
               "a 4 x 4 grid of asphalt streets (45-65 m blocks), two lanes and parking strips, "
               "yellow centre lines and stop lines, parked cars, kerbed sidewalks with trees, "
               "buildings with their own facades", "0.5 m, the streets"),
    SceneEntry("eval_hallway", build_hallway, "the paper's office hallway", "evaluation",
               "three straight runs joined by two corners (Z or U), 1.9-2.3 m wide, cluttered, "
               "walls textured as indoors from the evaluation-only texture stream; option "
               "`+corner_markers`: bright markers at the corners", "0.1 m"),
    SceneEntry("eval_kitchen", build_kitchen, "the paper's office kitchen", "evaluation",
               "an open room 7-11 m: counters on two walls, a fridge, an island, a dining table "
               "with chairs, textured walls (evaluation-only stream); option `+corner_markers`",
               "0.1 m"),
    SceneEntry("egg_kitchen", None, "Egg Nav/Pick/Place", "mobile_manipulation",
               "a kitchen with counters and an island, a table against one wall with an egg and "
               "a plate (built by `sim/mobile_manipulation/env.py`)", "0.1 m"),
    SceneEntry("calibration", build_calibration, "camera checks", "other",
               "a plain 10 x 10 m room (the same for every seed; untextured on purpose: the camera checks find its floor-wall edge by colour)", "0.1 m"),
)}

TRAINING_SCENES = tuple(n for n, e in REGISTRY.items() if e.use == "training")
EVALUATION_SCENES = tuple(n for n, e in REGISTRY.items() if e.use == "evaluation")
OTHER_SCENES = tuple(n for n, e in REGISTRY.items() if e.use == "other")
SCENES = TRAINING_SCENES + EVALUATION_SCENES + OTHER_SCENES  # those make_scene builds
STANDS_IN_FOR = {n: REGISTRY[n].stands_in_for + {"training": "", "other": " (not a dataset)",
                                                  "evaluation": " (evaluation only)"}[REGISTRY[n].use]
                 for n in SCENES}
OPTIONS = ("corner_markers",)
# The scenes' looks: bump when what a layout looks like changes, so that maps recorded before
# (their sim.json says which) are recorded again instead of compared against a changed world.
WORLD_VERSION = 2


def parse_scene_name(name: str) -> tuple[str, SceneOptions]:
    """``"family+option+..."`` -> ``(family, SceneOptions)``; KeyError for an unknown family,
    ValueError for an unknown option or one the family does not take."""
    family, *opts = name.split("+")
    if family not in SCENES:
        raise KeyError(f"unknown scene '{family}'; known: {list(SCENES)}")
    for o in opts:
        if o not in OPTIONS:
            raise ValueError(f"scene '{name}': unknown option '{o}'; options: {list(OPTIONS)}")
        if o == "corner_markers" and family not in EVALUATION_SCENES:
            raise ValueError(f"scene '{name}': corner_markers is an option of the evaluation "
                             f"scenes {list(EVALUATION_SCENES)}")
    return family, SceneOptions(corner_markers="corner_markers" in opts)


def make_scene(family: str, seed: int, *, corner_markers: bool | None = None) -> Scene:
    """The scene ``family`` (a name of :data:`SCENES`, optionally with ``+option`` suffixes)
    built from ``seed`` (the same seed gives the same scene). ``corner_markers`` overrides the
    name's option (evaluation scenes only)."""
    base, options = parse_scene_name(family)
    if corner_markers is not None:
        if corner_markers and base not in EVALUATION_SCENES:
            raise ValueError(f"corner_markers: an option of {list(EVALUATION_SCENES)} only")
        options = SceneOptions(corner_markers=bool(corner_markers))
    scene = REGISTRY[base].builder(int(seed), np.random.default_rng([int(seed), 0, _family_key(base)]))
    scene.options = options
    if options.corner_markers:
        add_corner_markers(scene)
    return scene


def _family_key(family: str) -> int:
    return sum((i + 1) * ord(ch) for i, ch in enumerate(family))


def scene_table() -> str:
    """The markdown table of :data:`REGISTRY` that docs/sim.md shows under "Scenes"."""
    rows = ["| scene | stands in for | layout (all drawn from the seed) | occupancy grid |",
            "|---|---|---|---|"]
    rows += [f"| `{e.name}` | {e.stands_in_for} | {e.layout} | {e.grid} |"
             for e in REGISTRY.values()]
    return "\n".join(rows)
