"""Occupancy grids of the navigation scenes and shortest paths on them.

A scene is rasterized onto a 2-D grid of square cells (:class:`OccupancyGrid`): a cell is
blocked when a solid obstacle overlapping the robot's height band covers its centre, or when
it lies outside the scene's drivable area (a sidewalk robot must not take the road). Planning
works on the distance of every cell to the nearest blocked one (:meth:`clearance`): cells
closer than the robot's radius plus a margin are not allowed, and cells with less than a
preferred clearance cost more, so paths keep to the middle of corridors the way people drive.

:func:`shortest_paths` is Dijkstra's algorithm over the 8-connected free cells, written here
because nothing in the dependencies plans on grids (a graph library would first build a
Python object per cell, which is slower than searching the array directly).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class OccupancyGrid:
    """``blocked[i, j]`` covers x in ``[x0 + j r, x0 + (j + 1) r)``, y in ``[y0 + i r, ...)``.

    Attributes:
        blocked: bool ``[rows, cols]``, True where the robot may not be.
        origin: ``(x0, y0)`` of the corner of cell (0, 0), metres.
        resolution: cell size ``r``, metres.
    """

    blocked: np.ndarray
    origin: tuple[float, float]
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape

    def cell(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices of the cells holding points ``xy`` [..., 2] (clipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        j = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        i = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.clip(i, 0, self.shape[0] - 1), np.clip(j, 0, self.shape[1] - 1)

    def centre(self, i, j) -> np.ndarray:
        """World ``(x, y)`` [..., 2] of the centres of cells ``(i, j)``."""
        x = self.origin[0] + (np.asarray(j) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(i) + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def cell_centres(self) -> np.ndarray:
        """``(x, y)`` of every cell centre, float ``[rows, cols, 2]``."""
        rows, cols = self.shape
        return self.centre(*np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij"))

    def clearance(self, max_distance: float) -> np.ndarray:
        """Distance (m) from each cell centre to the nearest blocked cell centre, capped at
        ``max_distance``; 0 on blocked cells. Exact Euclidean up to the cap: the blocked mask is
        shifted by every offset within the cap, nearest offsets first."""
        reach = int(math.ceil(max_distance / self.resolution))
        rows, cols = self.shape
        padded = np.ones((rows + 2 * reach, cols + 2 * reach), dtype=bool)  # outside = blocked
        padded[reach:reach + rows, reach:reach + cols] = self.blocked
        offsets = [(di, dj) for di in range(-reach, reach + 1) for dj in range(-reach, reach + 1)]
        offsets.sort(key=lambda o: o[0] * o[0] + o[1] * o[1])
        dist = np.full(self.shape, max_distance)
        unknown = ~self.blocked
        dist[self.blocked] = 0.0
        for di, dj in offsets[1:]:
            d = math.hypot(di, dj) * self.resolution
            if d >= max_distance or not unknown.any():
                break
            hit = unknown & padded[reach + di:reach + di + rows, reach + dj:reach + dj + cols]
            dist[hit] = d
            unknown &= ~hit
        return dist

    def free_at(self, xy) -> np.ndarray:
        """Whether points ``xy`` [..., 2] lie in free cells (points outside the grid: False)."""
        xy = np.asarray(xy, dtype=np.float64)
        x = (xy[..., 0] - self.origin[0]) / self.resolution
        y = (xy[..., 1] - self.origin[1]) / self.resolution
        inside = (x >= 0) & (y >= 0) & (x < self.shape[1]) & (y < self.shape[0])
        i, j = self.cell(xy)
        return inside & ~self.blocked[i, j]

    def to_image(self) -> np.ndarray:
        """uint8 ``[rows, cols, 3]`` picture, north (+y) up: blocked dark, free light."""
        image = np.where(self.blocked[..., None], 40, 235).astype(np.uint8).repeat(3, axis=-1)
        return image[::-1].copy()


def rasterize(bounds, resolution: float, boxes=(), discs=(), allowed=None) -> OccupancyGrid:
    """An :class:`OccupancyGrid` over ``bounds`` ``(x0, x1, y0, y1)``.

    Footprints are rasterized conservatively: a cell is blocked when the footprint, grown by
    half a cell (half a diagonal for discs), covers its centre, so a post thinner than a cell
    still blocks the cell it stands in.

    Args:
        boxes: ``(centre_xy, half_xy, yaw)`` footprints that block.
        discs: ``(centre_xy, radius)`` footprints that block.
        allowed: optional function of the cell centres ``[rows, cols, 2]`` giving a bool
            ``[rows, cols]``; cells where it is False are blocked (outside the drivable area).
    """
    x0, x1, y0, y1 = bounds
    cols = int(math.ceil((x1 - x0) / resolution))
    rows = int(math.ceil((y1 - y0) / resolution))
    grid = OccupancyGrid(np.zeros((rows, cols), dtype=bool), (x0, y0), resolution)
    centres = grid.cell_centres()
    blocked = grid.blocked
    if allowed is not None:
        blocked |= ~np.asarray(allowed(centres), dtype=bool)

    def window(centre, reach):
        (i0, j0), (i1, j1) = (grid.cell(np.asarray(centre) + d) for d in (-reach, reach))
        return slice(int(i0), int(i1) + 1), slice(int(j0), int(j1) + 1)

    grow = resolution / 2
    for centre, half, yaw in boxes:
        half = (half[0] + grow, half[1] + grow)
        w = window(centre, float(np.hypot(*half)))
        blocked[w] |= in_box(centres[w], centre, half, yaw)
    for centre, radius in discs:
        radius = radius + grow * math.sqrt(2)
        w = window(centre, radius)
        c = centres[w]
        blocked[w] |= np.hypot(c[..., 0] - centre[0], c[..., 1] - centre[1]) <= radius
    return grid


def in_box(points: np.ndarray, centre, half, yaw: float) -> np.ndarray:
    """Whether ``points`` [..., 2] lie inside the box ``centre``, ``half`` extents, ``yaw``."""
    rel = np.asarray(points, dtype=np.float64) - np.asarray(centre, dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    u = rel[..., 0] * c + rel[..., 1] * s
    v = -rel[..., 0] * s + rel[..., 1] * c
    return (np.abs(u) <= half[0]) & (np.abs(v) <= half[1])


def near_polyline(points: np.ndarray, polyline: np.ndarray, half_width: float) -> np.ndarray:
    """Whether ``points`` [..., 2] lie within ``half_width`` of the polyline [N, 2]."""
    return polyline_distance(points, polyline) <= half_width


def polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance (m) from ``points`` [..., 2] to the polyline [N, 2]."""
    pts = np.asarray(points, dtype=np.float64)
    best = np.full(pts.shape[:-1], np.inf)
    line = np.asarray(polyline, dtype=np.float64)
    for a, b in zip(line[:-1], line[1:]):
        ab = b - a
        t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(pts - (a + t[..., None] * ab), axis=-1))
    return best


@dataclass
class CostMap:
    """Where a robot may drive and what it costs.

    Attributes:
        grid: the scene's occupancy grid.
        clearance: metres from each cell to the nearest blocked cell (capped).
        free: bool, cells at least ``min_clearance`` from anything blocked.
        cost: multiplier >= 1 of a step's length through each free cell.
    """

    grid: OccupancyGrid
    clearance: np.ndarray
    free: np.ndarray
    cost: np.ndarray
    min_clearance: float

    @classmethod
    def build(cls, grid: OccupancyGrid, min_clearance: float, preferred: float,
              weight: float = 3.0) -> CostMap:
        """Cells nearer than ``min_clearance`` are forbidden; between it and ``preferred`` the
        step cost rises linearly up to ``1 + weight`` at ``min_clearance``."""
        clearance = grid.clearance(max(preferred, min_clearance) + grid.resolution)
        free = clearance >= min_clearance
        span = max(preferred - min_clearance, 1e-6)
        cost = 1.0 + weight * np.clip((preferred - clearance) / span, 0.0, 1.0)
        return cls(grid, clearance, free, cost, min_clearance)

    def snap(self, xy) -> tuple[int, int] | None:
        """The free cell nearest to ``xy`` (within 1 m), or None."""
        i, j = (int(v) for v in self.grid.cell(xy))
        if self.free[i, j]:
            return i, j
        reach = int(math.ceil(1.0 / self.grid.resolution))
        lo_i, lo_j = max(0, i - reach), max(0, j - reach)
        window = self.free[lo_i:i + reach + 1, lo_j:j + reach + 1]
        cand = np.argwhere(window)
        if len(cand) == 0:
            return None
        d = (cand[:, 0] + lo_i - i) ** 2 + (cand[:, 1] + lo_j - j) ** 2
        k = int(np.argmin(d))
        return int(cand[k, 0] + lo_i), int(cand[k, 1] + lo_j)

    def allows(self, xy) -> np.ndarray:
        """Whether points ``xy`` [..., 2] lie in the grid's free space and in this map's."""
        return self.grid.free_at(xy) & self.free[self.grid.cell(xy)]

    def segment_free(self, a, b) -> bool:
        """Whether the straight segment from ``a`` to ``b`` (m) stays in free cells."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = max(2, int(np.linalg.norm(b - a) / (0.5 * self.grid.resolution)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        i, j = self.grid.cell(pts)
        return bool(self.free[i, j].all())


_MOVES = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
          (-1, -1, math.sqrt(2)), (-1, 1, math.sqrt(2)), (1, -1, math.sqrt(2)),
          (1, 1, math.sqrt(2))]


def shortest_paths(costmap: CostMap, start: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra from cell ``start`` over the free cells, 8-connected, no corner cutting.

    Returns ``distance`` float ``[rows, cols]`` (cost-weighted metres, inf where unreachable)
    and ``parent`` int ``[rows * cols]`` (flat index of the previous cell, -1 at the start and
    where unreachable).
    """
    rows, cols = costmap.grid.shape
    width = cols + 2  # a blocked border of one cell makes bounds checks unnecessary
    free = np.zeros((rows + 2, width), dtype=bool)
    free[1:-1, 1:-1] = costmap.free
    cost = np.ones((rows + 2, width))
    cost[1:-1, 1:-1] = costmap.cost
    free_l = free.ravel().tolist()
    cost_l = (cost.ravel() * costmap.grid.resolution).tolist()
    n = free.size
    dist = [math.inf] * n
    parent = [-1] * n
    moves = [(di * width + dj, di, dj, length) for di, dj, length in _MOVES]
    s = (start[0] + 1) * width + start[1] + 1
    if not free_l[s]:
        raise ValueError(f"start cell {start} is not free")
    dist[s] = 0.0
    heap = [(0.0, s)]
    pop, push = heapq.heappop, heapq.heappush
    while heap:
        d, u = pop(heap)
        if d > dist[u]:
            continue
        cu = cost_l[u]
        for offset, di, dj, length in moves:
            v = u + offset
            if not free_l[v]:
                continue
            if di and dj and not (free_l[u + di * width] and free_l[u + dj]):
                continue
            nd = d + length * 0.5 * (cu + cost_l[v])
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                push(heap, (nd, v))
    dist_a = np.asarray(dist).reshape(rows + 2, width)[1:-1, 1:-1]
    par = np.asarray(parent, dtype=np.int64).reshape(rows + 2, width)[1:-1, 1:-1]
    # back to unpadded flat indices
    pi, pj = np.divmod(par, width)
    flat = np.where(par >= 0, (pi - 1) * cols + (pj - 1), -1)
    return dist_a, flat.ravel()


def extract_path(costmap: CostMap, parent: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    """Cell centres ``[N, 2]`` (m) from the search's start to ``goal``."""
    cols = costmap.grid.shape[1]
    cells = []
    k = goal[0] * cols + goal[1]
    while k >= 0:
        cells.append(divmod(int(k), cols))
        k = int(parent[k])
    cells.reverse()
    idx = np.asarray(cells)
    return costmap.grid.centre(idx[:, 0], idx[:, 1])


def shortcut(costmap: CostMap, path: np.ndarray) -> np.ndarray:
    """Drop the grid's zig-zag: keep a vertex only where the straight line to a later one
    would leave the free cells (greedy, from the start)."""
    if len(path) <= 2:
        return path
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        j = len(path) - 1
        lo = i + 1
        # farthest visible vertex by bisection on the index (visibility is nearly monotone)
        while lo < j:
            mid = (lo + j + 1) // 2
            if costmap.segment_free(path[i], path[mid]):
                lo = mid
            else:
                j = mid - 1
        i = max(lo, i + 1)
        out.append(path[i])
    return np.asarray(out)


def path_length(path: np.ndarray) -> float:
    """Length (m) of a polyline ``[N, 2]`` (0 for fewer than two points)."""
    path = np.asarray(path, dtype=np.float64)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (both ends kept)."""
    path = np.asarray(path, dtype=np.float64)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-9:
        return path[:1].copy()
    n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])], axis=1)


def smooth(path: np.ndarray, costmap: CostMap, passes: int = 30, weight: float = 0.25) -> np.ndarray:
    """Laplacian smoothing of a densely resampled path, each move kept only if it stays free
    (rounds the corners the shortcut leaves, as a driver cuts a curve)."""
    out = np.array(path, dtype=np.float64)
    if len(out) < 3:
        return out
    for _ in range(passes):
        target = out.copy()
        target[1:-1] += weight * (out[:-2] + out[2:] - 2 * out[1:-1])
        ok = costmap.allows(target)
        out[ok] = target[ok]
    return out


def offset_path(path: np.ndarray, costmap: CostMap, offset: float, taper: float = 1.0,
                window: float = 1.0) -> np.ndarray:
    """``path`` [N, 2] shifted ``offset`` metres to its left (negative: right), where free.

    Each point moves along the path's left normal by the largest of ``offset`` x (1, 3/4, 1/2,
    1/4, 0) that lands in a free cell; the shift ramps from 0 over the first and last
    ``taper`` metres (a run still starts at its start and ends at its goal) and is averaged
    over ``window`` metres of path, so it narrows smoothly through a doorway instead of
    jumping. Returns a new [N, 2] float64 array (``path`` itself when ``offset`` is 0).
    """
    path = np.asarray(path, dtype=np.float64)
    if offset == 0 or len(path) < 3:
        return path.copy()
    tangent = np.gradient(path, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # left of the direction
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    ramp = np.clip(np.minimum(s, s[-1] - s) / max(taper, 1e-9), 0.0, 1.0)
    shift = np.zeros(len(path))
    for fraction in (0.25, 0.5, 0.75, 1.0):  # the largest fraction that stays free wins
        ok = costmap.allows(path + (fraction * offset * ramp)[:, None] * normal)
        shift[ok] = fraction * offset
    step = max(float(np.mean(np.diff(s))), 1e-9)
    half = max(1, int(round(0.5 * window / step)))
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    shift = np.convolve(np.pad(shift, half, mode="edge"), kernel, mode="valid") * ramp
    # the average may reach into a blocked neighbour's smaller shift: never past a free one
    shift[~costmap.allows(path + shift[:, None] * normal)] = 0.0
    return path + shift[:, None] * normal
