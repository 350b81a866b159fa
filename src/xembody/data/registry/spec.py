"""DatasetSpec: everything xembody needs to know about one dataset, as data.

A spec says which reader opens the files, which camera streams exist and what they see, the
control rate, and how the dataset's raw action becomes the unified 7-D action
``[dx, dy, dz, droll, dpitch, dyaw, gripper]`` (x forward/away from the base, y left, z up;
gripper -1 open, +1 closed). Specs live as YAML files in ``registry/specs/``; a user adds a
dataset by writing one more file (see ``docs/datasets.md``), never code.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from xembody.config import ConfigError, from_dict, load_file, to_dict

log = logging.getLogger(__name__)

Domain = Literal["manipulation", "navigation", "driving"]
DOMAINS: tuple[str, ...] = ("manipulation", "navigation", "driving")
CameraRole = Literal["wrist", "third_person", "forward"]
AXES = ("x", "y", "z")
SIGNED_AXES = ("x", "-x", "y", "-y", "z", "-z")


def parse_signed_axes(axes: tuple[str, ...] | list[str], where: str) -> tuple[list[int], list[float]]:
    """Parse a signed axis permutation like ``["-y", "x", "z"]``.

    Returns ``(source_index, sign)`` per unified axis: ``unified[i] = sign[i] * source[source_index[i]]``.
    Raises ConfigError when an entry is malformed or two unified axes read the same source axis.
    """
    if len(axes) != 3:
        raise ConfigError(f"{where}: expected 3 signed axes like [x, y, z], got {list(axes)}")
    index, sign = [], []
    for i, entry in enumerate(axes):
        if entry not in SIGNED_AXES:
            raise ConfigError(f"{where}[{i}]: '{entry}' is not one of {list(SIGNED_AXES)}")
        sign.append(-1.0 if entry.startswith("-") else 1.0)
        index.append(AXES.index(entry.lstrip("-")))
    if len(set(index)) != 3:
        dup = next(AXES[i] for i in index if index.count(i) > 1)
        raise ConfigError(
            f"{where}: {list(axes)} maps two unified axes onto source axis '{dup}'; "
            "it must be a signed permutation of x, y, z"
        )
    return index, sign


def is_reflection(axes: tuple[str, ...] | list[str]) -> bool:
    """Whether a signed axis permutation mirrors the frame (determinant -1): ``[y, x, z]`` and
    ``[x, -y, z]`` do, ``[-y, x, z]`` (a quarter turn) does not. A mirrored mapping is a
    plausible mistake: every rotation of a right-handed robot frame keeps the determinant +1."""
    index, sign = parse_signed_axes(axes, "axes")
    # the permutation's parity (its inversions) times the product of the signs
    inversions = sum(1 for i in range(3) for j in range(i + 1, 3) if index[i] > index[j])
    return (-1) ** inversions * sign[0] * sign[1] * sign[2] < 0


@dataclass
class CameraSpec:
    """One camera stream of the dataset.

    Attributes:
        key: the stream's key in ``Episode.images`` (e.g. ``observation/image_0``).
        role: ``wrist`` (looks at/along the gripper), ``third_person`` (fixed external view) or
            ``forward`` (a mobile robot's egocentric camera).
        available_if: optional episode-level boolean field that says whether this stream holds
            real frames in an episode (Bridge: ``episode_metadata/has_image_3``); episodes where
            it is false never use this camera.
    """

    key: str
    role: CameraRole
    available_if: str | None = None


@dataclass
class VectorSpec:
    """Where the 3 position (or rotation) components of the raw action are, and their frame.

    Attributes:
        key: step field holding them (e.g. ``action/world_vector`` or ``action``).
        start: index of the first component within that field (components ``start..start+2``).
        axes: signed axis permutation from the dataset's frame onto the unified frame:
            ``unified[i] = sign * raw[axis]``; ``["-y", "x", "z"]`` means unified x is the
            dataset's -y, unified y is its x.
        mode: ``delta`` (the field is already a per-step change) or ``absolute`` (the field is a
            pose; the per-step change ``p[t+1] - p[t]`` is used, the last step gets 0).
    """

    key: str
    start: int = 0
    axes: tuple[str, str, str] = ("x", "y", "z")
    mode: Literal["delta", "absolute"] = "delta"

    def validate(self):
        parse_signed_axes(self.axes, "axes")
        if self.start < 0:
            raise ConfigError(f"start: must be >= 0, got {self.start}")


@dataclass
class GripperSpec:
    """How the raw gripper value maps onto the unified gripper (-1 open, +1 closed).

    Attributes:
        key: step field (e.g. ``action/gripper_closedness_action`` or ``action``).
        index: element within the field (None for a scalar field or a 1-element vector).
        mode: ``absolute``: the value is a gripper state; ``open_value`` maps to -1,
            ``closed_value`` to +1, linearly in between, clipped. ``relative``: the value is a
            command (a move towards ``closed_value`` closes, towards ``open_value`` opens, 0
            keeps the state); it is integrated into a state, the state before the first command
            being the opposite of that command.
        open_value, closed_value: raw values meaning fully open / fully closed (bools: 1/0).
    """

    key: str
    index: int | None = None
    mode: Literal["absolute", "relative"] = "absolute"
    open_value: float = 1.0
    closed_value: float = 0.0

    def validate(self):
        if self.open_value == self.closed_value:
            raise ConfigError(f"closed_value: equals open_value ({self.open_value})")


@dataclass
class ManipulationActionSpec:
    """Raw action -> unified 7-D action for an arm. A missing part is all zeros."""

    position: VectorSpec | None = None
    rotation: VectorSpec | None = None
    gripper: GripperSpec | None = None

    def validate(self):
        if self.position is None and self.rotation is None and self.gripper is None:
            raise ConfigError("position: at least one of position, rotation, gripper is needed")


@dataclass
class NavigationActionSpec:
    """Poses -> waypoint deltas for a mobile robot or a car.

    Attributes:
        position_key: step field with positions ``[T, 2]`` in metres (x, y in an odometry frame).
        yaw_key: step field with yaw ``[T]`` in radians, counter-clockwise from +x.
        metric_waypoint_spacing: metres travelled per step on average; waypoint deltas are
            divided by it (GNM's ``metric_waypoint_spacing``).
        drift_key: step field, bool ``[T]``: True where the motion from step t to t + 1 is a
            deliberate perturbation, not the driver's goal-directed steering (the simulated
            expert's excursions); a waypoint chunk is padded from such a step on unless the
            sampler imitates drift (``sampling.imitate_drift``). None: every step is a label.
    """

    metric_waypoint_spacing: float
    position_key: str = "position"
    yaw_key: str = "yaw"
    drift_key: str | None = None

    def validate(self):
        if not self.metric_waypoint_spacing > 0:
            raise ConfigError(
                f"metric_waypoint_spacing: must be > 0 metres, got {self.metric_waypoint_spacing}"
            )


@dataclass
class SourceSpec:
    """Where the data comes from and how the reader opens it.

    Attributes:
        default_path: folder relative to a data root (``bridge/0.1.0``, ``go_stanford``).
        version: dataset version (TFDS version for RLDS).
        homepage: where to get it.
        citation_key: short name of the paper to cite.
        reader_options: extra keyword arguments for the format reader.
        trajectories: number of trajectories in the full public release (mixture weighting by
            trajectory count uses the data found on disk; this documents the release).
    """

    default_path: str
    version: str = ""
    homepage: str = ""
    citation_key: str = ""
    reader_options: dict[str, str | int | float | bool] = field(default_factory=dict)
    trajectories: int | None = None


@dataclass
class FrameCheck:
    """Whether the axis mapping was checked against the data, and how to check it."""

    verified: bool = False
    note: str = ""


@dataclass
class DatasetSpec:
    """One dataset of the mixture. See the module docstring and ``docs/datasets.md``."""

    name: str
    format: Literal["rlds", "gnm", "bdd100k", "lerobot"]
    domain: Domain
    robot: str
    control_rate_hz: float
    cameras: list[CameraSpec]
    source: SourceSpec
    description: str = ""
    manipulation: ManipulationActionSpec | None = None
    navigation: NavigationActionSpec | None = None
    language_key: str | None = None
    frame_check: FrameCheck = field(default_factory=FrameCheck)

    def validate(self):
        if not self.name or not self.name.replace("_", "").replace("-", "").isalnum():
            raise ConfigError(f"name: must be a non-empty identifier, got {self.name!r}")
        if not self.control_rate_hz > 0:
            raise ConfigError(f"control_rate_hz: must be > 0, got {self.control_rate_hz}")
        if not self.cameras:
            raise ConfigError("cameras: at least one camera is needed")
        keys = [c.key for c in self.cameras]
        if len(set(keys)) != len(keys):
            raise ConfigError(f"cameras: a camera key is listed twice: {keys}")
        if self.domain == "manipulation":
            if self.manipulation is None or self.navigation is not None:
                raise ConfigError("manipulation: a manipulation dataset needs `manipulation:` "
                                  "and no `navigation:` section")
        elif self.navigation is None or self.manipulation is not None:
            raise ConfigError(f"navigation: a {self.domain} dataset needs `navigation:` "
                              "and no `manipulation:` section")
        for part in ("position", "rotation"):
            vector = getattr(self.manipulation, part, None)
            if vector is not None and is_reflection(vector.axes):
                log.warning("spec '%s': manipulation.%s.axes %s mirrors the frame (a reflection, "
                            "not a rotation of a robot frame); check it by eye with `xembody "
                            "data visualize` (docs/datasets.md)", self.name, part,
                            list(vector.axes))

    @property
    def is_navigation(self) -> bool:
        return self.domain in ("navigation", "driving")

    def roles(self) -> list[str]:
        return [c.role for c in self.cameras]

    def to_json(self) -> dict:
        return to_dict(self)

    def alignment_hash(self) -> str:
        """Hash of everything that changes the unified actions (for stats caches)."""
        relevant = {
            "format": self.format,
            "domain": self.domain,
            "manipulation": to_dict(self.manipulation),
            "navigation": to_dict(self.navigation),
        }
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]

    @classmethod
    def from_file(cls, path: str | Path) -> DatasetSpec:
        try:
            return from_dict(cls, load_file(path))
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
