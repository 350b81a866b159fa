"""Raw dataset actions -> the unified 7-D action ``[dx, dy, dz, droll, dpitch, dyaw, gripper]``.

Unified frame (docs/architecture.md): x forward (away from the base), y left, z up; gripper -1 open, +1
closed. Manipulation datasets are mapped per step by their spec's signed axis permutations and
gripper convention. Navigation and driving datasets have no per-step action: a chunk at time t
is the sequence of waypoint deltas ``R(yaw_t)^T (p[t+i+1] - p[t+i])`` expressed in the robot
frame AT TIME t, divided by the metric waypoint spacing and placed as ``(0, y, -x, 0, 0, 0, 0)``
("forward" is "down into the image", "left" is "left").

Everything here is in raw units (before per-dataset scaling, see ``normalization``); chunks
that run past the episode end are padded here, in raw space, with zero motion and the last
gripper value, and carry a pad mask. A navigation chunk is padded likewise from the first step
the data marks as drift (the spec's ``drift_key``): from there on the poses that follow are a
perturbation's, not the driver's answer to the view and the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xembody.data.episode import DataError, Episode
from xembody.data.registry.spec import (
    DatasetSpec,
    GripperSpec,
    NavigationActionSpec,
    VectorSpec,
    parse_signed_axes,
)

ACTION_DIM = 7  # the width of the unified action, defined here only
GRIPPER = 6
SIDEWAYS = 1  # where a navigation waypoint's leftward motion sits (see the module docstring)


# Physically impossible input is refused with the episode and step, never clipped or averaged in:
GRIPPER_RANGE_MARGIN = 0.1  # of the open..closed span: sensor overshoot beyond is no gripper
MAX_JUMP_SPACINGS = 50  # a step longer than this many waypoint spacings ...
MAX_JUMP_M = 25.0  # ... and than this many metres is a localization glitch


def _finite(values: np.ndarray, episode: Episode, key: str) -> np.ndarray:
    bad = ~np.isfinite(values)
    if bad.any():
        step = int(np.argwhere(bad)[0][0])
        raise DataError(
            f"{episode.where(key)}: non-finite value {values[bad][0]} at step {step} "
            "(NaN/inf actions cannot be aligned)"
        )
    return values


def _numeric_field(episode: Episode, key: str) -> np.ndarray:
    values = episode.step_field(key)
    if values.dtype == object or values.dtype.kind in "SU":
        raise DataError(f"{episode.where(key)}: expected a numeric field, got dtype {values.dtype}")
    return values.astype(np.float64)


def _vector(episode: Episode, part: VectorSpec, rotation: bool) -> np.ndarray:
    """The 3 components named by ``part``, mapped onto the unified axes, per step [T, 3]."""
    values = _numeric_field(episode, part.key)
    if values.ndim != 2 or values.shape[1] < part.start + 3:
        raise DataError(
            f"{episode.where(part.key)}: expected a vector field with at least {part.start + 3} "
            f"components (start={part.start}), got shape {list(values.shape)}"
        )
    raw = _finite(values[:, part.start : part.start + 3], episode, part.key)
    if part.mode == "absolute":
        delta = np.zeros_like(raw)
        delta[:-1] = raw[1:] - raw[:-1]
        if rotation:  # Euler angles wrap: the change from 3.1 to -3.1 rad is +0.08, not -6.2
            delta = (delta + np.pi) % (2 * np.pi) - np.pi
        raw = delta
    index, sign = parse_signed_axes(part.axes, f"{part.key} axes")
    return raw[:, index] * np.asarray(sign)


def _gripper(episode: Episode, spec: GripperSpec) -> np.ndarray:
    """Unified gripper state per step [T] in [-1 (open), +1 (closed)]."""
    values = _numeric_field(episode, spec.key)
    if values.ndim == 2:
        if spec.index is None:
            if values.shape[1] != 1:
                raise DataError(
                    f"{episode.where(spec.key)}: gripper field has {values.shape[1]} components; "
                    "the spec must give `index`"
                )
            values = values[:, 0]
        elif spec.index >= values.shape[1]:
            raise DataError(
                f"{episode.where(spec.key)}: gripper index {spec.index} out of range for shape "
                f"{list(values.shape)}"
            )
        else:
            values = values[:, spec.index]
    elif values.ndim != 1:
        raise DataError(f"{episode.where(spec.key)}: gripper field has shape {list(values.shape)}")
    values = _finite(values, episode, spec.key)
    span = spec.closed_value - spec.open_value
    if spec.mode == "absolute":
        lo, hi = sorted((spec.open_value, spec.closed_value))
        margin = GRIPPER_RANGE_MARGIN * abs(span)
        outside = (values < lo - margin) | (values > hi + margin)
        if outside.any():  # clipping it would read a 7 on a 0..1 gripper as fully open/closed
            step = int(np.flatnonzero(outside)[0])
            raise DataError(f"{episode.where(spec.key)}: gripper value {values[step]:g} at step "
                            f"{step} is outside the spec's range {spec.open_value:g} (open) .. "
                            f"{spec.closed_value:g} (closed); {int(outside.sum())} step(s) are")
        return np.clip(-1.0 + 2.0 * (values - spec.open_value) / span, -1.0, 1.0)
    # relative: a command towards closed_value closes, towards open_value opens, the midpoint
    # (usually 0) keeps the state. Before the first command the gripper is in the state the
    # first command leaves (Octo's rel2abs convention).
    direction = (values - (spec.open_value + spec.closed_value) / 2) * np.sign(span)
    command = np.where(direction > 1e-6 * abs(span), 1.0, np.where(direction < -1e-6 * abs(span), -1.0, 0.0))
    state = np.empty_like(command)
    nonzero = np.flatnonzero(command)
    current = -command[nonzero[0]] if len(nonzero) else -1.0
    for t, c in enumerate(command):
        if c != 0:
            current = c
        state[t] = current
    return state


def manipulation_actions(episode: Episode, spec: DatasetSpec) -> np.ndarray:
    """Per-step unified actions of a manipulation episode, float32 ``[T, 7]`` (raw scale)."""
    if spec.manipulation is None:
        raise DataError(f"{episode.where()}: spec '{spec.name}' has no manipulation action mapping")
    mapping = spec.manipulation
    out = np.zeros((episode.length, ACTION_DIM), dtype=np.float64)
    if mapping.position is not None:
        out[:, 0:3] = _vector(episode, mapping.position, rotation=False)
    if mapping.rotation is not None:
        out[:, 3:6] = _vector(episode, mapping.rotation, rotation=True)
    if mapping.gripper is not None:
        out[:, GRIPPER] = _gripper(episode, mapping.gripper)
    return out.astype(np.float32)


def navigation_poses(episode: Episode, nav: NavigationActionSpec) -> tuple[np.ndarray, np.ndarray]:
    """Validated positions ``[T, 2]`` (metres) and yaw ``[T]`` (radians) of a navigation episode."""
    pos = _numeric_field(episode, nav.position_key)
    yaw = _numeric_field(episode, nav.yaw_key)
    if pos.ndim != 2 or pos.shape[1] < 2:
        raise DataError(f"{episode.where(nav.position_key)}: expected positions [T, 2], got {list(pos.shape)}")
    if yaw.ndim == 2 and yaw.shape[1] == 1:
        yaw = yaw[:, 0]
    if yaw.ndim != 1:
        raise DataError(f"{episode.where(nav.yaw_key)}: expected yaw [T], got {list(yaw.shape)}")
    pos = _finite(pos[:, :2], episode, nav.position_key)
    jumps = np.linalg.norm(np.diff(pos, axis=0), axis=-1)
    limit = max(MAX_JUMP_SPACINGS * nav.metric_waypoint_spacing, MAX_JUMP_M)
    if jumps.size and jumps.max() > limit:  # a GPS glitch, not a motion: it would set the scale
        step = int(np.argmax(jumps > limit))
        raise DataError(f"{episode.where(nav.position_key)}: the position jumps {jumps[step]:.4g} m "
                        f"between steps {step} and {step + 1}, more than any robot moves in a "
                        f"step ({limit:g} m: {MAX_JUMP_SPACINGS} x the spec's waypoint spacing "
                        f"or {MAX_JUMP_M:g} m)")
    return pos, _finite(yaw, episode, nav.yaw_key)


def navigation_drift(episode: Episode, nav: NavigationActionSpec) -> np.ndarray | None:
    """The spec's drift flags of a navigation episode, bool ``[T]`` (None without a
    ``drift_key``); DataError naming the key for a missing or non-boolean field."""
    if nav.drift_key is None:
        return None
    if nav.drift_key not in episode.steps:
        raise DataError(f"{episode.where(nav.drift_key)}: missing step field, which the spec "
                        "names as navigation.drift_key; found "
                        f"{sorted(episode.steps)} (a recording older than its drift flags: "
                        "record it again)")
    drift = episode.steps[nav.drift_key]
    if drift.ndim != 1 or not (drift.dtype == bool or np.isin(drift, (0, 1)).all()):
        raise DataError(f"{episode.where(nav.drift_key)}: expected drift flags bool [T], got "
                        f"{drift.dtype} {list(drift.shape)}")
    return drift.astype(bool)


def waypoint_deltas(positions: np.ndarray, yaw: np.ndarray, t: int, count: int) -> np.ndarray:
    """Robot-frame deltas ``R(yaw_t)^T (p[t+i+1] - p[t+i])`` for ``i < count`` that exist: [n, 2] m.

    x is forward, y left, in the frame of pose ``t``; ``n = min(count, T - 1 - t)``.
    """
    stop = min(t + count, len(positions) - 1)
    steps = positions[t + 1 : stop + 1] - positions[t:stop]
    c, s = np.cos(yaw[t]), np.sin(yaw[t])
    # R^T = [[c, s], [-s, c]]
    return np.stack([c * steps[:, 0] + s * steps[:, 1], -s * steps[:, 0] + c * steps[:, 1]], axis=-1)


def navigation_to_unified(deltas: np.ndarray, spacing: float) -> np.ndarray:
    """Robot-frame waypoint deltas [..., 2] (metres) -> unified actions [..., 7]: ``(0, y, -x, 0...)/spacing``."""
    out = np.zeros(deltas.shape[:-1] + (ACTION_DIM,), dtype=np.float32)
    out[..., SIDEWAYS] = deltas[..., 1] / spacing
    out[..., 2] = -deltas[..., 0] / spacing
    return out


def unified_to_navigation(actions: np.ndarray, spacing: float) -> np.ndarray:
    """Inverse of :func:`navigation_to_unified`: unified [..., 7] -> robot-frame deltas [..., 2] m."""
    actions = np.asarray(actions)
    return np.stack([-actions[..., 2] * spacing, actions[..., 1] * spacing], axis=-1)


@dataclass
class AlignedActions:
    """The part of an episode the sampler needs for actions, already aligned and validated.

    Exactly one of ``per_step`` (manipulation: unified actions [T, 7]) or ``positions``/``yaw``
    (navigation: poses) is set; ``drift`` (navigation, optional) bool [T] marks the steps whose
    motion is a perturbation (:func:`navigation_drift`). Kept in memory for every episode of a
    dataset, so it holds no images.
    """

    length: int
    per_step: np.ndarray | None = None
    positions: np.ndarray | None = None
    yaw: np.ndarray | None = None
    spacing: float = 1.0
    drift: np.ndarray | None = None

    @classmethod
    def from_episode(cls, episode: Episode, spec: DatasetSpec) -> AlignedActions:
        if spec.is_navigation:
            assert spec.navigation is not None
            pos, yaw = navigation_poses(episode, spec.navigation)
            return cls(episode.length, positions=pos, yaw=yaw,
                       spacing=spec.navigation.metric_waypoint_spacing,
                       drift=navigation_drift(episode, spec.navigation))
        return cls(episode.length, per_step=manipulation_actions(episode, spec))

    def chunk(self, t: int, size: int, imitate_drift: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
        """Unified raw actions ``t .. t+size-1`` [size, 7] float32 and the pad mask [size] bool.

        Steps past the episode's end are zero motion with the last gripper value (raw space);
        so are a navigation chunk's steps from its first drift step on, unless
        ``imitate_drift``: a drift turns the robot, so every later delta of the chunk is seen
        from a heading the driver did not choose.
        """
        out = np.zeros((size, ACTION_DIM), dtype=np.float32)
        pad = np.ones(size, dtype=bool)
        if self.per_step is not None:
            valid = self.per_step[t : t + size]
            out[: len(valid)] = valid
            out[len(valid) :, GRIPPER] = self.per_step[-1, GRIPPER]
            pad[: len(valid)] = False
        else:
            assert self.positions is not None and self.yaw is not None
            deltas = waypoint_deltas(self.positions, self.yaw, t, size)
            labelled = len(deltas)
            if self.drift is not None and not imitate_drift:
                drifting = np.flatnonzero(self.drift[t : t + labelled])
                labelled = int(drifting[0]) if drifting.size else labelled
            out[:labelled] = navigation_to_unified(deltas[:labelled], self.spacing)
            pad[:labelled] = False
        return out, pad

    def chunk_sideways(self, size: int, imitate_drift: bool = False) -> np.ndarray:
        """Per chunk start t in [0, T-2], the chunk's summed sideways motion (unified dim 1,
        raw units: waypoint spacings, + left), i.e. ``chunk(t, size)[0][:, SIDEWAYS].sum()``
        for every t in one pass: float64 [T-1]. Navigation only.

        The labelled deltas of a chunk telescope: their sum is the pose ``t + L`` seen from
        pose ``t``, where L is the chunk's labelled length (cut at the episode's end and, unless
        ``imitate_drift``, at the first drift step).
        """
        if self.positions is None or self.yaw is None:
            raise ValueError("chunk_sideways: only navigation actions have waypoints")
        starts = np.arange(self.length - 1)
        labelled = np.minimum(size, self.length - 1 - starts)
        if self.drift is not None and not imitate_drift:
            # next_drift[t]: the first drift step at or after t (T where there is none)
            marks = np.where(self.drift[: self.length], np.arange(self.length), self.length)
            next_drift = np.minimum.accumulate(marks[::-1])[::-1]
            labelled = np.minimum(labelled, next_drift[starts] - starts)
        offset = self.positions[starts + labelled] - self.positions[starts]
        left = -np.sin(self.yaw[starts]) * offset[:, 0] + np.cos(self.yaw[starts]) * offset[:, 1]
        return left / self.spacing

    def all_chunk_actions(self, size: int) -> np.ndarray:
        """Every non-padded action of every chunk the sampler can draw, [N, 7] (for statistics).

        For manipulation that is each step once; for navigation each delta as seen from every
        chunk start t, since the same step looks different from different robot frames (drift
        steps left out, as the sampler leaves them out by default).
        """
        if self.per_step is not None:
            return self.per_step
        rows = [self.chunk(t, size) for t in range(self.length - 1)]
        if not rows:
            return np.zeros((0, ACTION_DIM), dtype=np.float32)
        return np.concatenate([a[~p] for a, p in rows])
