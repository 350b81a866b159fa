"""The road scene's street grid (:class:`RoadGrid`): intersections, lanes and the car's
lane-following drives. Geometry only, so that a :class:`~.base.Scene` can hold one without
knowing how the road scene is built (:mod:`.road`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xembody.sim.navigation import grid as occ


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
