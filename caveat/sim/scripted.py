"""A scripted flier for demos, viewers and tests: a map-aware tour of the free space.

It is *not* an exploration planner (it reads the ground-truth free space); it gives watch/demo
commands and tests a plausible path through every room. Targets are grid points of the
reachable free space at flight height, visited greedily by geodesic distance (Dijkstra on the
8-connected grid); the path is cut into waypoints one decision step apart, with yaw along the
motion and optional 360-degree turns at each target.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from caveat.sim.freespace import FreeSpace


def _grid_graph(mask: np.ndarray, voxel: float):
    idx = -np.ones(mask.shape, np.int64)
    cells = np.argwhere(mask)
    idx[mask] = np.arange(len(cells))
    rows, cols, w = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = cells
        b = cells + np.array([di, dj])
        ok = (b[:, 0] >= 0) & (b[:, 0] < mask.shape[0]) & (b[:, 1] >= 0) & (b[:, 1] < mask.shape[1])
        a, b = a[ok], b[ok]
        ok = mask[b[:, 0], b[:, 1]]
        if di and dj:  # no corner cutting
            ok &= mask[a[:, 0] + di, a[:, 1]] & mask[a[:, 0], a[:, 1] + dj]
        a, b = a[ok], b[ok]
        rows.append(idx[a[:, 0], a[:, 1]])
        cols.append(idx[b[:, 0], b[:, 1]])
        w.append(np.full(len(a), voxel * math.hypot(di, dj)))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    n = len(cells)
    g = coo_matrix((np.r_[ww, ww], (np.r_[r, c], np.r_[c, r])), shape=(n, n)).tocsr()
    return g, idx, cells


def tour(free: FreeSpace, start: np.ndarray, z: float, spacing: float = 1.5, step: float = 0.5,
         margin: float = 0.15, spin: bool = False, max_targets: int | None = None) -> np.ndarray:
    """World waypoints (M, 4) ``[x, y, z, yaw]`` touring the free space reachable from ``start``.

    ``spacing``: distance between tour targets (m); ``step``: distance between waypoints (m);
    ``margin``: extra clearance kept from surfaces (m); ``spin``: turn 360 degrees at each target.
    """
    grid = free.grid
    k = int(np.clip(np.floor((z - grid.origin[2]) / grid.voxel), 0, grid.shape[2] - 1))
    reach = free.component_at(np.array([start[0], start[1], grid.origin[2] + (k + 0.5) * grid.voxel]))
    mask = reach[:, :, k] & (free.clearance[:, :, k] >= free.radius + margin)
    if not mask.any():
        raise ValueError("no free space with the requested margin at the tour height")
    g, idx, cells = _grid_graph(mask, grid.voxel)
    xy = grid.origin[:2] + (cells + 0.5) * grid.voxel
    cur = int(np.argmin(np.linalg.norm(xy - np.asarray(start[:2]), axis=1)))
    stride = max(1, int(round(spacing / grid.voxel)))
    is_target = (cells[:, 0] % stride == stride // 2) & (cells[:, 1] % stride == stride // 2)
    targets = set(np.flatnonzero(is_target).tolist())
    out: list[list[float]] = []
    yaw = float(start[3]) if len(start) > 3 else 0.0
    visited = 0
    while targets and (max_targets is None or visited < max_targets):
        dist, pred = dijkstra(g, indices=cur, return_predecessors=True)
        reachable = [t for t in targets if np.isfinite(dist[t])]
        if not reachable:
            break
        nxt = min(reachable, key=lambda t: dist[t])
        path = [nxt]
        while path[-1] != cur:
            path.append(int(pred[path[-1]]))
        pts = xy[path[::-1]]
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        for d in np.arange(step, s[-1] + 1e-9, step).tolist() + ([s[-1]] if s[-1] % step > 1e-6 else []):
            p = np.array([np.interp(d, s, pts[:, 0]), np.interp(d, s, pts[:, 1])])
            prev = np.array(out[-1][:2]) if out else np.asarray(start[:2])
            if np.linalg.norm(p - prev) > 1e-6:
                yaw = math.atan2(p[1] - prev[1], p[0] - prev[0])
            out.append([p[0], p[1], z, yaw])
        if spin:
            for q in range(1, 5):
                out.append([xy[nxt, 0], xy[nxt, 1], z, math.remainder(yaw + q * math.pi / 2, 2 * math.pi)])
        targets.discard(nxt)
        cur = nxt
        visited += 1
    return np.asarray(out, dtype=float).reshape(-1, 4)
