"""Goals from another run through the same place: what a topological map is to a later run.

A navigation policy is deployed with a map recorded on one run and driven on another: the
goal images come from the map's run, the history from the robot's. Trained only on pairs from
one trajectory, the distance head matches frames of one run (docs/eval.md, "Why the hallway
fails", layers 7-8). Where a dataset's trajectories share a world frame, a training goal can
instead be a frame of ANOTHER trajectory taken where this one is ``k`` steps later (within a
radius and a heading), labelled ``k`` steps, with this trajectory's actions: the place is the
same, the run is not. Of each other run's frames there, the one nearest along the heading is
taken, so the label holds to about half a step.

Which trajectories share a frame is a fact of the recording, not of any format, so it lives
in a sidecar beside the trajectories, ``places.json``::

    {"format": "xembody-places", "version": 1,
     "groups": {"<episode id>": "<group>", ...}}

Episodes of one group have their poses (the spec's position and yaw keys) in one frame; an
episode not listed shares its frame with none. The simulator's recorder writes it (the group
is the layout); a user who has aligned real trajectories (e.g. by SLAM) can write one with
:func:`write_places`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from xembody.atomic import write_json_atomic
from xembody.data.episode import DataError

PLACES_FILE = "places.json"
PLACES_FORMAT = "xembody-places"
PLACES_VERSION = 1


def write_places(folder: str | Path, groups: Mapping[str, str | int]) -> Path:
    """Write ``folder/places.json`` (atomically): episode id -> the group whose poses share
    one frame with it."""
    return write_json_atomic(Path(folder) / PLACES_FILE, {
        "format": PLACES_FORMAT, "version": PLACES_VERSION,
        "groups": {str(k): str(v) for k, v in groups.items()}})


def read_places(folder: str | Path) -> dict[str, str] | None:
    """The groups of ``folder/places.json`` (episode id -> group), None when there is none."""
    path = Path(folder) / PLACES_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not readable JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != PLACES_FORMAT:
        raise DataError(f"{path}: 'format' must be '{PLACES_FORMAT}'")
    if data.get("version") != PLACES_VERSION:
        raise DataError(f"{path}: 'version' {data.get('version')!r} is not the supported "
                        f"{PLACES_VERSION}")
    groups = data.get("groups")
    if not isinstance(groups, dict) or not all(isinstance(v, (str, int)) for v in groups.values()):
        raise DataError(f"{path}: 'groups' must map episode ids to group names")
    return {str(k): str(v) for k, v in groups.items()}


class PlaceTable:
    """Every frame's pose of a dataset's training episodes, by group, to find other runs'
    frames at a place.

    Args:
        entries: the training episodes (anything with ``ref.episode_id`` and
            ``actions.positions`` [T, 2] m / ``actions.yaw`` [T] rad).
        groups: episode id -> group (:func:`read_places`).
        radius_m, yaw_rad: a frame matches a pose within this distance and heading.
    """

    def __init__(self, entries: Sequence, groups: Mapping[str, str], radius_m: float,
                 yaw_rad: float):
        self.radius_m, self.yaw_rad = float(radius_m), float(yaw_rad)
        members: dict[str, list[int]] = {}
        for i, entry in enumerate(entries):
            group = groups.get(entry.ref.episode_id)
            if group is not None and entry.actions.positions is not None:
                members.setdefault(group, []).append(i)
        self.entries = list(entries)
        self._where: dict[str, tuple[int, int]] = {}  # episode id -> (group slot, owner id)
        # per group with two runs or more: pose x, y, yaw [N, 3] and (entry, step) [N, 2]
        self._poses: list[np.ndarray] = []
        self._frames: list[np.ndarray] = []
        for ids in members.values():
            if len(ids) < 2:
                continue
            slot = len(self._poses)
            poses, frames = [], []
            for i in ids:
                a = entries[i].actions
                poses.append(np.column_stack([a.positions[:, :2], a.yaw]))
                frames.append(np.column_stack([np.full(len(a.yaw), i), np.arange(len(a.yaw))]))
                self._where[entries[i].ref.episode_id] = (slot, i)
            self._poses.append(np.concatenate(poses))
            self._frames.append(np.concatenate(frames))

    def __len__(self) -> int:
        """Episodes that share their frame with another one."""
        return len(self._where)

    def candidates(self, entry, step: int) -> np.ndarray:
        """``(entry index, step)`` [M, 2]: per other run with frames within the radius and
        heading of ``entry``'s pose at ``step``, the one least far ahead of or behind that pose
        along its heading. A frame a few centimetres aside shows the place; one 0.2 m ahead
        would be 2-3 steps off the label (LoCoBot drives 0.08 m per step)."""
        found = self._where.get(entry.ref.episode_id)
        if found is None:
            return np.zeros((0, 2), dtype=np.int64)
        slot, owner = found
        a = entry.actions
        x, y, yaw = a.positions[step, 0], a.positions[step, 1], a.yaw[step]
        poses, frames = self._poses[slot], self._frames[slot]
        dx, dy = poses[:, 0] - x, poses[:, 1] - y
        turn = np.abs(np.remainder(poses[:, 2] - yaw + math.pi, 2 * math.pi) - math.pi)
        keep = np.flatnonzero((np.hypot(dx, dy) < self.radius_m) & (turn < self.yaw_rad)
                              & (frames[:, 0] != owner))
        if len(keep) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        along = np.abs(dx[keep] * math.cos(yaw) + dy[keep] * math.sin(yaw))
        keep = keep[np.lexsort((along, frames[keep, 0]))]  # by run, then least along-track
        first = np.r_[True, frames[keep[1:], 0] != frames[keep[:-1], 0]]
        return frames[keep[first]]

    def match(self, entry, step: int, rng: np.random.Generator):
        """One of :meth:`candidates`, uniformly: ``(entry, step)``, or None when there is none."""
        found = self.candidates(entry, step)
        if len(found) == 0:
            return None
        i, s = found[int(rng.integers(len(found)))]
        return self.entries[int(i)], int(s)
