"""Shortest paths on voxel grids (numba): Dijkstra distance fields, A*, line of sight.

Grids are boolean ``blocked`` arrays (X, Y, Z); moves go to the 26 neighbours with their Euclidean
length (1, sqrt 2, sqrt 3 voxels), never cutting a blocked edge or corner. Distances are in
voxels; multiply by the voxel size for metres.
"""

from __future__ import annotations

import heapq
import math

import numba as nb
import numpy as np

_OFFS = np.array([(di, dj, dk) for di in (-1, 0, 1) for dj in (-1, 0, 1) for dk in (-1, 0, 1)
                  if (di, dj, dk) != (0, 0, 0)], np.int64)
_COST = np.sqrt((_OFFS ** 2).sum(axis=1)).astype(np.float64)
_OFFS_XY = _OFFS[_OFFS[:, 2] == 0].copy()  # 8-connected moves in a plane
_COST_XY = np.sqrt((_OFFS_XY ** 2).sum(axis=1)).astype(np.float64)


@nb.njit(cache=True, inline="always")
def _ok(blocked, i, j, k):
    nx, ny, nz = blocked.shape
    return 0 <= i < nx and 0 <= j < ny and 0 <= k < nz and not blocked[i, j, k]


@nb.njit(cache=True)
def _free_around(blocked, i, j, k, free):
    """free[a+1, b+1, c+1] = the cell (i+a, j+b, k+c) is inside the grid and free."""
    nx, ny, nz = blocked.shape
    for a in range(3):
        ia = i + a - 1
        for b in range(3):
            jb = j + b - 1
            for c in range(3):
                kc = k + c - 1
                free[a, b, c] = 0 <= ia < nx and 0 <= jb < ny and 0 <= kc < nz and not blocked[ia, jb, kc]


@nb.njit(cache=True, inline="always")
def _move_ok(free, di, dj, dk):
    """A diagonal move needs every cell of its bounding box free (no corner cutting), read from the
    3x3x3 mask of :func:`_free_around` (the move's target included)."""
    for a in range(min(0, di), max(0, di) + 1):
        for b in range(min(0, dj), max(0, dj) + 1):
            for c in range(min(0, dk), max(0, dk) + 1):
                if (a != 0 or b != 0 or c != 0) and not free[a + 1, b + 1, c + 1]:
                    return False
    return True


@nb.njit(cache=True)
def dijkstra_field(blocked, start, max_dist, offs, cost):
    """Distance (voxels) from ``start`` (3,) to every cell, inf where unreachable or beyond max_dist.

    The start cell itself may be blocked (the UAV is where it is); the search leaves it freely.
    """
    nx, ny, nz = blocked.shape
    dist = np.full((nx, ny, nz), np.inf)
    si, sj, sk = start[0], start[1], start[2]
    dist[si, sj, sk] = 0.0
    heap = [(0.0, si, sj, sk)]
    free = np.zeros((3, 3, 3), np.bool_)
    while len(heap) > 0:
        d, i, j, k = heapq.heappop(heap)
        if d > dist[i, j, k] or d > max_dist:
            continue
        _free_around(blocked, i, j, k, free)
        for m in range(offs.shape[0]):
            di, dj, dk = offs[m, 0], offs[m, 1], offs[m, 2]
            if not free[di + 1, dj + 1, dk + 1]:
                continue
            if (di != 0) + (dj != 0) + (dk != 0) > 1 and not _move_ok(free, di, dj, dk):
                continue
            a, b, c = i + di, j + dj, k + dk
            nd = d + cost[m]
            if nd < dist[a, b, c]:
                dist[a, b, c] = nd
                heapq.heappush(heap, (nd, a, b, c))
    return dist


@nb.njit(cache=True, inline="always")
def _octile(a, b, c, gi, gj, gk):
    """Exact 26-connected distance in free space (voxels): admissible, and tight without obstacles."""
    d1, d2, d3 = abs(a - gi), abs(b - gj), abs(c - gk)
    if d1 < d2:
        d1, d2 = d2, d1
    if d2 < d3:
        d2, d3 = d3, d2
    if d1 < d2:
        d1, d2 = d2, d1
    return 1.7320508075688772 * d3 + 1.4142135623730951 * (d2 - d3) + (d1 - d2)


@nb.njit(cache=True)
def astar(blocked, start, goal, offs, cost, max_expand, g, parent, seen, stamp):
    """Cells (P, 3) of a shortest 26-connected path start -> goal, or an empty array if none.

    The start cell may be blocked. ``max_expand`` bounds the work. ``g``, ``parent`` and ``seen``
    are a workspace of the grid's shape, reused between calls: a cell's ``g`` and ``parent`` count
    only where ``seen`` equals this call's ``stamp``, so no call clears the whole grid. The open set
    is a heap of (f, -g, cell index): ties in f go to the deeper node (fewer expansions on open
    ground), then to the lower cell.
    """
    nx, ny, nz = blocked.shape
    gi, gj, gk = goal[0], goal[1], goal[2]
    if not _ok(blocked, gi, gj, gk):
        return np.zeros((0, 3), np.int64)
    si, sj, sk = start[0], start[1], start[2]
    seen[si, sj, sk] = stamp
    g[si, sj, sk] = 0.0
    parent[si, sj, sk] = -1
    heap = [(_octile(si, sj, sk, gi, gj, gk), -0.0, (si * ny + sj) * nz + sk)]
    free = np.zeros((3, 3, 3), np.bool_)
    expanded = 0
    found = False
    while len(heap) > 0:
        f, negd, v = heapq.heappop(heap)
        i, j, k = v // (ny * nz), (v // nz) % ny, v % nz
        d = -negd
        if d > g[i, j, k]:
            continue
        if i == gi and j == gj and k == gk:
            found = True
            break
        expanded += 1
        if expanded > max_expand:
            break
        _free_around(blocked, i, j, k, free)
        for m in range(offs.shape[0]):
            di, dj, dk = offs[m, 0], offs[m, 1], offs[m, 2]
            if not free[di + 1, dj + 1, dk + 1]:
                continue
            if (di != 0) + (dj != 0) + (dk != 0) > 1 and not _move_ok(free, di, dj, dk):
                continue
            a, b, c = i + di, j + dj, k + dk
            nd = d + cost[m]
            if seen[a, b, c] != stamp or nd < g[a, b, c]:
                seen[a, b, c] = stamp
                g[a, b, c] = nd
                parent[a, b, c] = v
                heapq.heappush(heap, (nd + _octile(a, b, c, gi, gj, gk), -nd, (a * ny + b) * nz + c))
    if not found:
        return np.zeros((0, 3), np.int64)
    n = 1
    v = parent[gi, gj, gk]
    while v >= 0:
        n += 1
        v = parent[v // (ny * nz), (v // nz) % ny, v % nz]
    out = np.empty((n, 3), np.int64)
    i, j, k = gi, gj, gk
    for q in range(n - 1, -1, -1):
        out[q, 0], out[q, 1], out[q, 2] = i, j, k
        v = parent[i, j, k]
        if v < 0:
            break
        i, j, k = v // (ny * nz), (v // nz) % ny, v % nz
    return out


class PathSearch:
    """A* over grids of one shape with a workspace kept between calls (:func:`astar`): a planner that
    searches its map every decision pays for the cells a search touches, not for the whole grid."""

    def __init__(self) -> None:
        self.shape: tuple[int, ...] | None = None
        self.stamp = 0

    def __deepcopy__(self, memo) -> PathSearch:
        # a copy of a planner (the expert's plan-ahead ghost) shares the workspace instead of copying
        # 20 bytes per voxel: searches run one at a time, and each call's stamp makes it its own
        return self

    def __call__(self, blocked: np.ndarray, start, goal, max_expand: int = 2_000_000) -> np.ndarray:
        """A* cells (P, 3) from ``start`` to ``goal`` (cells), empty if unreachable."""
        if blocked.shape != self.shape or self.stamp >= np.iinfo(np.int32).max:
            self.shape, self.stamp = blocked.shape, 0
            self.g = np.empty(blocked.shape, np.float64)
            self.parent = np.empty(blocked.shape, np.int64)
            self.seen = np.zeros(blocked.shape, np.int32)
        self.stamp += 1
        return astar(blocked, np.asarray(start, np.int64), np.asarray(goal, np.int64), _OFFS, _COST,
                     int(max_expand), self.g, self.parent, self.seen, np.int32(self.stamp))


@nb.njit(cache=True)
def line_of_sight(blocked, a, b, step):
    """True if the straight segment between grid points a and b (voxel units, floats) meets no
    blocked cell, sampled every ``step`` voxels (and at b)."""
    nx, ny, nz = blocked.shape
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    n = max(int(math.ceil(length / step)), 1)
    for s in range(n + 1):
        t = s / n
        i = int(math.floor(a[0] + t * dx))
        j = int(math.floor(a[1] + t * dy))
        k = int(math.floor(a[2] + t * dz))
        if i < 0 or i >= nx or j < 0 or j >= ny or k < 0 or k >= nz or blocked[i, j, k]:
            return False
    return True


def distance_field(blocked: np.ndarray, start, max_dist: float = np.inf, rise: float | None = None) -> np.ndarray:
    """Dijkstra distances (voxels) from cell ``start`` over the free cells of ``blocked``.

    A 2-D ``blocked`` (X, Y) gives an 8-connected planar field (X, Y); a 3-D one a 26-connected field,
    or, with ``rise``, a layered one: 8-connected within each layer and straight up or down to the
    next layer at the cost ``rise`` (voxels), as for a stack of storeys.
    """
    if blocked.ndim == 2:
        d = dijkstra_field(blocked[:, :, None], np.array([start[0], start[1], 0], np.int64), float(max_dist),
                           _OFFS_XY, _COST_XY)
        return d[:, :, 0]
    if rise is not None:
        offs = np.concatenate([_OFFS_XY, np.array([(0, 0, -1), (0, 0, 1)], np.int64)])
        cost = np.concatenate([_COST_XY, [float(rise), float(rise)]])
        return dijkstra_field(blocked, np.asarray(start, np.int64), float(max_dist), offs, cost)
    return dijkstra_field(blocked, np.asarray(start, np.int64), float(max_dist), _OFFS, _COST)


def shortest_path(blocked: np.ndarray, start, goal, max_expand: int = 2_000_000) -> np.ndarray:
    """A* cells (P, 3) from ``start`` to ``goal`` (cells), empty if unreachable. A one-off search;
    a planner that searches the same grid every decision keeps a :class:`PathSearch`."""
    return PathSearch()(blocked, start, goal, max_expand)
