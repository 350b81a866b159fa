"""Build MJCF (MuJoCo's XML scene format) from Python.

Scenes are written as XML text, not through ``mujoco.MjSpec``, because the XML format has been
stable across MuJoCo releases while the spec API still changes between minor versions; the
text can also be saved and opened in MuJoCo's own viewer. :class:`Mjcf` holds the usual
top-level sections and adds elements with attribute values formatted the MJCF way (numbers
with 6 significant digits, sequences space-separated, booleans ``true``/``false``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable

import numpy as np

from xembody.sim.engine import mujoco


def fmt(value) -> str:
    """One MJCF attribute value as text."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        text = f"{float(value):.6g}"
        return "0" if text == "-0" else text
    if isinstance(value, (Iterable, np.ndarray)):
        return " ".join(fmt(v) for v in np.asarray(value, dtype=float).ravel())
    raise TypeError(f"cannot write {value!r} as an MJCF attribute")


def sub(parent: ET.Element, tag: str, **attrs) -> ET.Element:
    """Add ``<tag attrs/>`` under ``parent``. ``class_`` writes the ``class`` attribute; None skips."""
    clean = {k.rstrip("_"): fmt(v) for k, v in attrs.items() if v is not None}
    return ET.SubElement(parent, tag, clean)


class Mjcf:
    """An MJCF document under construction.

    Args:
        name: model name.
        timestep: physics step in seconds.
        offscreen: largest off-screen render size (width, height) in pixels.
        near_clip: near clipping plane as a fraction of the model's extent.
        shadows: draw shadows (a 2048 shadow map); off by default, as a shadow map costs the
            CPU renderer most of its frame rate (docs/sim.md, "Speed").
    """

    def __init__(self, name: str, *, timestep: float = 0.002, offscreen: tuple[int, int] = (512, 512),
                 shadows: bool = False, near_clip: float = 0.0015):
        self.root = ET.Element("mujoco", {"model": name})
        sub(self.root, "compiler", angle="radian", autolimits=True)
        self.option = sub(self.root, "option", timestep=timestep, integrator="implicitfast",
                          cone="elliptic", impratio=10)
        visual = sub(self.root, "visual")
        sub(visual, "quality", shadowsize=2048 if shadows else 0, offsamples=0)
        sub(visual, "global", offwidth=offscreen[0], offheight=offscreen[1])
        # clipping planes are relative to the model's extent (metres of a whole room): keep the
        # near plane a few millimetres away so a wrist camera sees what its fingers hold
        sub(visual, "map", znear=near_clip, zfar=10)
        sub(visual, "headlight", ambient=(0.25, 0.25, 0.25), diffuse=(0.35, 0.35, 0.35),
            specular=(0.05, 0.05, 0.05))
        self.default = sub(self.root, "default")
        self.asset = sub(self.root, "asset")
        self.worldbody = sub(self.root, "worldbody")
        self.contact = sub(self.root, "contact")
        self.equality = sub(self.root, "equality")
        self.actuator = sub(self.root, "actuator")

    def material(self, name: str, rgba, *, texture: str | None = None, texrepeat=None,
                 specular: float = 0.1, shininess: float = 0.2, reflectance: float = 0.0) -> str:
        sub(self.asset, "material", name=name, rgba=rgba, texture=texture, texrepeat=texrepeat,
            specular=specular, shininess=shininess, reflectance=reflectance)
        return name

    def texture(self, name: str, builtin: str, rgb1, rgb2, *, mark: str | None = None,
                markrgb=None, random: float | None = None, size: int = 256) -> str:
        """A procedural 2-D texture (``builtin``: checker, gradient or flat)."""
        sub(self.asset, "texture", name=name, type="2d", builtin=builtin, rgb1=rgb1, rgb2=rgb2,
            mark=mark, markrgb=markrgb, random=random, width=size, height=size)
        return name

    def mesh(self, name: str, vertices: np.ndarray) -> str:
        """A convex mesh from its vertices [N, 3] in metres (MuJoCo takes the convex hull)."""
        sub(self.asset, "mesh", name=name, vertex=np.asarray(vertices, dtype=float))
        return name

    def to_xml(self) -> str:
        ET.indent(self.root)
        return ET.tostring(self.root, encoding="unicode")

    def compile(self):
        """The compiled ``mujoco.MjModel``."""
        return mujoco.MjModel.from_xml_string(self.to_xml())
