"""Local 2-D signed distance field from one OS-2 scan, and the guidance that uses it (paper Eq. 3).

Built fresh at every decision step from the current scan only (docs/design.md, interpretation 4):
points within +-``band`` of the flight altitude are projected onto the plane and rasterised into
``cell``-sized cells of a grid of half-size ``extent`` around the UAV; the SDF is the Euclidean
distance transform of the free cells minus that of the occupied ones (m, positive in free space).
Everything is vectorised: no Python loop over cells or waypoints; the distance transform is a numba
kernel (:func:`squared_distances`), exact like scipy's ``distance_transform_edt``, which it replaces
at about a fifth of the cost (docs/benchmarks.md, "Inference").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy import ndimage

from caveat.geometry.transforms import quat_to_yaw, rot_z
from caveat.inference.configuration import GuidanceConfig


@nb.njit(cache=True)
def squared_distances(target: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances (n, m) float64, in cells, from each cell to the nearest ``True`` cell
    of ``target`` (n, m) bool; inf where there is none. Felzenszwalb & Huttenlocher's exact transform:
    the distance along each row, then the lower envelope of parabolas along each column. Every value
    is an integer held exactly in float64, so its square root is scipy's ``distance_transform_edt``
    to the last bit (its background: the ``True`` cells)."""
    n, m = target.shape
    rows = np.empty((m, n))  # squared distances along each row, stored column by column
    for i in range(n):
        d = math.inf
        for j in range(m):
            d = 0.0 if target[i, j] else d + 1.0
            rows[j, i] = d
        d = math.inf
        for j in range(m - 1, -1, -1):
            d = 0.0 if target[i, j] else d + 1.0
            rows[j, i] = min(rows[j, i], d) ** 2
    out = np.empty((n, m))
    sites = np.empty(n, np.int64)  # the parabolas of the lower envelope, and where each one starts
    starts = np.empty(n + 1)
    for j in range(m):
        f = rows[j]
        k = -1
        for q in range(n):
            if f[q] == math.inf:
                continue
            s = -math.inf
            while k >= 0:
                p = sites[k]
                s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
                if s > starts[k]:
                    break
                k -= 1
            k += 1
            sites[k] = q
            starts[k] = s if k > 0 else -math.inf
        if k < 0:
            out[:, j] = math.inf
            continue
        starts[k + 1] = math.inf
        k = 0
        for q in range(n):
            while starts[k + 1] < q:
                k += 1
            p = sites[k]
            out[q, j] = (q - p) * (q - p) + f[p]
    return out


@dataclass
class LocalSDF:
    """SDF values (nx, ny) on a grid whose cell (0, 0) has its corner at ``origin`` (odometry frame, m)."""

    values: np.ndarray
    grad: tuple[np.ndarray, np.ndarray]
    origin: np.ndarray
    cell: float

    @classmethod
    def from_points(cls, points_xy: np.ndarray, center: np.ndarray, extent: float, cell: float) -> LocalSDF:
        n = int(np.ceil(2 * extent / cell))
        origin = np.asarray(center, float)[:2] - extent
        occ = np.zeros((n, n), bool)
        if len(points_xy):
            g = (np.asarray(points_xy, float)[:, :2] - origin) / cell
            ok = np.all(np.isfinite(g) & (g >= 0) & (g < n), axis=1)  # in float first: no overflowing casts
            idx = np.floor(g[ok]).astype(np.int64)
            occ[idx[:, 0], idx[:, 1]] = True
        if occ.any():
            outside = np.sqrt(squared_distances(occ)) * cell
            # scipy's transform of a grid without free cells (no background) is its own convention: kept
            inside = (np.sqrt(squared_distances(~occ)) if not occ.all() else ndimage.distance_transform_edt(occ)) * cell
            values = outside - inside  # positive in free space; occupied cells <= 0
            values[occ] = np.minimum(values[occ], 0.0)
        else:
            values = np.full((n, n), 2 * extent)
        gx, gy = np.gradient(values, cell)
        return cls(values, (gx, gy), origin, cell)

    def _coords(self, p: np.ndarray):
        g = (np.asarray(p, float)[..., :2] - self.origin) / self.cell - 0.5  # cell centres at integers
        n = np.array(self.values.shape)
        inside = np.all(np.isfinite(g) & (g >= 0) & (g <= n - 1), axis=-1)
        g = np.clip(np.nan_to_num(g, nan=0.0), 0, n - 1 - 1e-9)  # out-of-grid (or NaN) points read the border
        i0 = np.floor(g).astype(np.int64)
        f = g - i0
        return i0, f, inside

    def _bilinear(self, grid: np.ndarray, i0, f) -> np.ndarray:
        i, j = i0[..., 0], i0[..., 1]
        fx, fy = f[..., 0], f[..., 1]
        return ((1 - fx) * (1 - fy) * grid[i, j] + fx * (1 - fy) * grid[i + 1, j]
                + (1 - fx) * fy * grid[i, j + 1] + fx * fy * grid[i + 1, j + 1])

    def __call__(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """SDF (...,), gradient (..., 2) and inside-the-grid mask at points (..., >=2)."""
        i0, f, inside = self._coords(p)
        v = self._bilinear(self.values, i0, f)
        g = np.stack([self._bilinear(self.grad[0], i0, f), self._bilinear(self.grad[1], i0, f)], -1)
        return v, g, inside


def scan_points_odom(points: np.ndarray, pose: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """OS-2 points (N, 3) in the sensor frame -> odometry frame, with the pose (7,) [p, q(w,x,y,z)]."""
    r = rot_z(quat_to_yaw(pose[3:7]))
    return (np.asarray(points, float) + np.asarray(mount, float)) @ r.T + pose[:3]


def local_sdf(points: np.ndarray, pose: np.ndarray, mount: np.ndarray, cfg: GuidanceConfig) -> LocalSDF:
    """The SDF of one scan: points within +-``cfg.band`` of the UAV's altitude, around the UAV."""
    p = scan_points_odom(points, pose, mount)
    keep = np.abs(p[:, 2] - pose[2]) <= cfg.band
    return LocalSDF.from_points(p[keep, :2], pose[:2], cfg.extent, cfg.cell)


def blocked_segments(sdf: LocalSDF, start: np.ndarray, ends: np.ndarray, cfg: GuidanceConfig
                     ) -> tuple[np.ndarray, np.ndarray]:
    """For each waypoint (H, >=2): whether the straight segment from ``start`` is blocked, and the last
    unblocked point along it (H, 2). Blocked: it leaves the grid, meets SDF <= 0, or runs at least
    2 * robot_radius through SDF <= robot_radius. Sampled every ``segment_step`` m."""
    start = np.asarray(start, float)[:2]
    ends = np.asarray(ends, float)[:, :2]
    finite = np.all(np.isfinite(ends), axis=1)
    ends = np.where(finite[:, None], ends, start)
    # a segment longer than the grid's diagonal leaves the grid (blocked) wherever it starts inside it:
    # shorten it to that length, so that sampling it every segment_step stays bounded
    span = float(np.hypot(*sdf.values.shape)) * sdf.cell
    length = np.linalg.norm(ends - start, axis=1)
    ends = start + (ends - start) * np.minimum(1.0, span / np.maximum(length, 1e-12))[:, None]
    length = np.minimum(length, span)
    n = max(2, int(np.ceil(length.max() / cfg.segment_step)) + 1)
    t = np.linspace(0.0, 1.0, n)
    pts = start + (ends - start)[:, None, :] * t[None, :, None]  # (H, n, 2)
    v, _, inside = sdf(pts)
    step = length[:, None] / (n - 1)
    tight = v <= cfg.robot_radius
    # run length (m) of consecutive tight samples, vectorised: cumulative count reset at loose samples
    cum = np.cumsum(tight, axis=1)
    reset = np.maximum.accumulate(np.where(~tight, cum, 0), axis=1)
    run = (cum - reset) * step
    bad = (~inside) | (v <= 0.0) | (run >= 2 * cfg.robot_radius)
    blocked = bad.any(axis=1) | ~finite
    first = np.where(blocked, bad.argmax(axis=1), n - 1)
    last_ok = np.where(blocked, np.maximum(first - 1, 0), n - 1)
    safe = pts[np.arange(len(ends)), last_ok]
    return blocked, safe


def guide(x_norm: np.ndarray, sdf: LocalSDF, start: np.ndarray, scale: np.ndarray, low: np.ndarray,
          cfg: GuidanceConfig, origin: np.ndarray | None = None, yaw: float = 0.0) -> np.ndarray:
    """One guidance correction of normalized plans (B, H, 4) (paper Eq. 3).

    Waypoints with SDF < d_min move along the SDF gradient by lambda = d_min - SDF (to the d_min
    contour), blocked ones toward the last unblocked point of their segment from the UAV at ``start``;
    both corrections are converted to normalized units with the action scale and applied with
    ``factor``; z and yaw are untouched. The plans' frame sits at ``origin`` with heading ``yaw`` in
    the odometry frame (the defaults: the odometry frame itself; the current pose for local plans).
    """
    x = np.array(x_norm, dtype=float, copy=True)
    rot = rot_z(yaw)[:2, :2]  # model frame -> odometry
    origin = np.zeros(2) if origin is None else np.asarray(origin, float)[:2]
    metric = ((x[..., :2] + 1.0) * scale[:2] + low[:2]) @ rot.T + origin  # normalized -> odometry metres
    for b in range(x.shape[0]):  # plans are few (batch 1 at deployment): the waypoints are vectorised
        p = metric[b]
        v, g, _ = sdf(p)
        near = v < cfg.d_min
        move = np.zeros_like(p)
        move[near] = (cfg.d_min - v[near])[:, None] * g[near]
        blocked, safe = blocked_segments(sdf, start, p, cfg)
        move[blocked] = safe[blocked] - p[blocked]
        x[b, :, :2] += cfg.factor * (move @ rot) / scale[:2]  # odometry displacement -> model frame
    return np.clip(x, -1.0, 1.0)
