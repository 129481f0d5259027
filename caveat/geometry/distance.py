"""Exact Euclidean distance from points to scene geometry.

The simulator's collision check and the coverage reference set both need "how far is this point
from the nearest surface", and MuJoCo cannot answer it for the geometry we care about: it collides
meshes as convex hulls, and mocap bodies get no contacts at all (``docs/simulator.md``). This
module answers it exactly for three kinds of primitives:

* oriented boxes (walls, floors, ducts, crates): signed distance, negative inside;
* finite cylinders (columns, pipes): signed distance, negative inside;
* triangle soups (arbitrary, non-convex, open meshes): unsigned distance to the nearest triangle,
  accelerated by a uniform grid of triangle buckets (:class:`TriangleGrid`).

Every query takes a ``cap`` (metres): distances beyond it are reported as ``cap``. Collision and
clearance tests only need to know whether something is within a few decimetres, and the cap keeps
the triangle search local.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

# ---------------------------------------------------------------------------------------------
# numba kernels


@nb.njit(cache=True, fastmath=False)
def _box_sdf(px, py, pz, c, r, h):
    # local coordinates: r's columns are the box axes in the world frame
    dx, dy, dz = px - c[0], py - c[1], pz - c[2]
    lx = abs(dx * r[0, 0] + dy * r[1, 0] + dz * r[2, 0]) - h[0]
    ly = abs(dx * r[0, 1] + dy * r[1, 1] + dz * r[2, 1]) - h[1]
    lz = abs(dx * r[0, 2] + dy * r[1, 2] + dz * r[2, 2]) - h[2]
    ox, oy, oz = max(lx, 0.0), max(ly, 0.0), max(lz, 0.0)
    outside = math.sqrt(ox * ox + oy * oy + oz * oz)
    inside = min(max(lx, max(ly, lz)), 0.0)
    return outside + inside


@nb.njit(cache=True, fastmath=False)
def _cyl_sdf(px, py, pz, c, r, radius, half):
    dx, dy, dz = px - c[0], py - c[1], pz - c[2]
    ax = dx * r[0, 0] + dy * r[1, 0] + dz * r[2, 0]
    ay = dx * r[0, 1] + dy * r[1, 1] + dz * r[2, 1]
    az = dx * r[0, 2] + dy * r[1, 2] + dz * r[2, 2]
    qr = math.sqrt(ax * ax + ay * ay) - radius
    qz = abs(az) - half
    ox, oz = max(qr, 0.0), max(qz, 0.0)
    return math.sqrt(ox * ox + oz * oz) + min(max(qr, qz), 0.0)


@nb.njit(cache=True, fastmath=False)
def _point_triangle_d2(px, py, pz, a, b, c):
    """Squared distance from p to triangle abc (closest-point regions, Ericson 5.1.5)."""
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    acx, acy, acz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    apx, apy, apz = px - a[0], py - a[1], pz - a[2]
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz = px - b[0], py - b[1], pz - b[2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bpx * bpx + bpy * bpy + bpz * bpz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        qx, qy, qz = apx - v * abx, apy - v * aby, apz - v * abz
        return qx * qx + qy * qy + qz * qz
    cpx, cpy, cpz = px - c[0], py - c[1], pz - c[2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cpx * cpx + cpy * cpy + cpz * cpz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        qx, qy, qz = apx - w * acx, apy - w * acy, apz - w * acz
        return qx * qx + qy * qy + qz * qz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qx = bpx - w * (c[0] - b[0])
        qy = bpy - w * (c[1] - b[1])
        qz = bpz - w * (c[2] - b[2])
        return qx * qx + qy * qy + qz * qz
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    qx = apx - abx * v - acx * w
    qy = apy - aby * v - acy * w
    qz = apz - abz * v - acz * w
    return qx * qx + qy * qy + qz * qz


@nb.njit(cache=True)
def _point_distance(px, py, pz, cap, bc, br, bh, cc, cr, crad, chalf,
                    tris, g_origin, g_cell, g_shape, g_start, g_items):
    best = cap
    for k in range(bc.shape[0]):
        d = _box_sdf(px, py, pz, bc[k], br[k], bh[k])
        if d < best:
            best = d
    for k in range(cc.shape[0]):
        d = _cyl_sdf(px, py, pz, cc[k], cr[k], crad[k], chalf[k])
        if d < best:
            best = d
    if tris.shape[0] == 0 or best <= 0.0:
        return best
    nx, ny, nz = g_shape[0], g_shape[1], g_shape[2]
    i0 = max(int(math.floor((px - best - g_origin[0]) / g_cell)), 0)
    j0 = max(int(math.floor((py - best - g_origin[1]) / g_cell)), 0)
    k0 = max(int(math.floor((pz - best - g_origin[2]) / g_cell)), 0)
    i1 = min(int(math.floor((px + best - g_origin[0]) / g_cell)), nx - 1)
    j1 = min(int(math.floor((py + best - g_origin[1]) / g_cell)), ny - 1)
    k1 = min(int(math.floor((pz + best - g_origin[2]) / g_cell)), nz - 1)
    best2 = best * best
    for gi in range(i0, i1 + 1):
        for gj in range(j0, j1 + 1):
            for gk in range(k0, k1 + 1):
                cell = (gi * ny + gj) * nz + gk
                for s in range(g_start[cell], g_start[cell + 1]):
                    t = g_items[s]
                    d2 = _point_triangle_d2(px, py, pz, tris[t, 0], tris[t, 1], tris[t, 2])
                    if d2 < best2:
                        best2 = d2
    return math.sqrt(best2)


@nb.njit(cache=True)
def _distance_kernel(points, cap, bc, br, bh, cc, cr, crad, chalf,
                     tris, g_origin, g_cell, g_shape, g_start, g_items, out):
    for i in range(points.shape[0]):
        out[i] = _point_distance(points[i, 0], points[i, 1], points[i, 2], cap, bc, br, bh,
                                 cc, cr, crad, chalf, tris, g_origin, g_cell, g_shape, g_start, g_items)


@nb.njit(cache=True)
def _sweep_kernel(path, radius, tol, cap, bc, br, bh, cc, cr, crad, chalf,
                  tris, g_origin, g_cell, g_shape, g_start, g_items):
    """Move a sphere along the polyline ``path`` until it touches the geometry.

    Certified subdivision: the distance field d is 1-Lipschitz, so on a straight piece of length
    l between points with clearances d0 and d1 the clearance never drops below (d0 + d1 - l) / 2.
    Pieces that fail that bound against ``radius`` are halved; a failing piece shorter than
    ``tol / 2`` is a contact. Returns (k, t, ks, ts): the contact at segment k, fraction t (k = -1
    if the path is free), and the last certified point whose clearance is >= radius + tol (where
    the UAV stops, so that it can always move on from there).
    """
    args = (bc, br, bh, cc, cr, crad, chalf, tris, g_origin, g_cell, g_shape, g_start, g_items)
    p0 = path[0]
    d_t = _point_distance(p0[0], p0[1], p0[2], cap, *args)
    stop_k, stop_t = 0, 0.0
    min_piece = 0.5 * tol
    for k in range(path.shape[0] - 1):
        a, b = path[k], path[k + 1]
        ex, ey, ez = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        length = math.sqrt(ex * ex + ey * ey + ez * ez)
        if length == 0.0:
            continue
        t = 0.0
        while t < 1.0:
            step = 1.0 - t
            while True:
                t2 = min(t + step, 1.0)
                d2 = _point_distance(a[0] + t2 * ex, a[1] + t2 * ey, a[2] + t2 * ez, cap, *args)
                if 0.5 * (d_t + d2 - (t2 - t) * length) >= radius:
                    break
                step *= 0.5
                if step * length < min_piece:
                    return k, t, stop_k, stop_t
            t, d_t = t2, d2
            if d_t >= radius + tol:
                stop_k, stop_t = k, t
    return -1, 1.0, path.shape[0] - 2, 1.0


@nb.njit(cache=True)
def _bucket_triangles(tris, origin, cell, shape, pad):
    nx, ny, nz = shape[0], shape[1], shape[2]
    ncell = nx * ny * nz
    counts = np.zeros(ncell + 1, np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(ncell):
                counts[c + 1] += counts[c]
            items = np.empty(counts[ncell], np.int64)
            fill = counts[:ncell].copy()
        for t in range(tris.shape[0]):
            lo = np.empty(3, np.int64)
            hi = np.empty(3, np.int64)
            for a in range(3):
                mn = min(tris[t, 0, a], min(tris[t, 1, a], tris[t, 2, a])) - pad
                mx = max(tris[t, 0, a], max(tris[t, 1, a], tris[t, 2, a])) + pad
                lo[a] = max(int(math.floor((mn - origin[a]) / cell)), 0)
                hi[a] = min(int(math.floor((mx - origin[a]) / cell)), shape[a] - 1)
            for gi in range(lo[0], hi[0] + 1):
                for gj in range(lo[1], hi[1] + 1):
                    for gk in range(lo[2], hi[2] + 1):
                        c = (gi * ny + gj) * nz + gk
                        if pass_ == 0:
                            counts[c + 1] += 1
                        else:
                            items[fill[c]] = t
                            fill[c] += 1
    return counts, items


# ---------------------------------------------------------------------------------------------
# public containers


def degenerate(tris: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Mask (T,) of triangles with (near) zero area."""
    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    return np.linalg.norm(cross, axis=1) <= eps


@dataclass(frozen=True)
class TriangleGrid:
    """Triangles (T, 3, 3) bucketed in a uniform grid of ``cell`` metres for local queries."""

    triangles: np.ndarray
    origin: np.ndarray
    cell: float
    shape: np.ndarray
    start: np.ndarray
    items: np.ndarray

    @classmethod
    def build(cls, triangles: np.ndarray, cell: float = 0.5) -> TriangleGrid:
        tris = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        tris = np.ascontiguousarray(tris[~degenerate(tris)])  # zero-area triangles carry no surface
        if tris.shape[0] == 0:
            return cls.empty()
        lo = tris.reshape(-1, 3).min(axis=0) - cell
        hi = tris.reshape(-1, 3).max(axis=0) + cell
        shape = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64), 1)
        start, items = _bucket_triangles(tris, lo, float(cell), shape, 1e-9)
        return cls(tris, lo, float(cell), shape, start, items)

    @classmethod
    def empty(cls) -> TriangleGrid:
        return cls(np.zeros((0, 3, 3)), np.zeros(3), 1.0, np.ones(3, np.int64),
                   np.zeros(2, np.int64), np.zeros(0, np.int64))


def _arr(x, shape) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(shape))


@dataclass(frozen=True)
class PrimitiveSet:
    """The solid geometry of a scene, in arrays for the distance kernel.

    Boxes: ``box_center`` (B, 3), ``box_rot`` (B, 3, 3) whose columns are the box axes in the world
    frame, ``box_half`` (B, 3) half extents. Cylinders: ``cyl_center`` (C, 3), ``cyl_rot`` (C, 3, 3)
    with the cylinder axis along the third column, ``cyl_radius`` (C,), ``cyl_half`` (C,) half
    length. Meshes: a :class:`TriangleGrid`. All in metres, world frame.
    """

    box_center: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    box_rot: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    box_half: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cyl_center: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cyl_rot: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    cyl_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cyl_half: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mesh: TriangleGrid = field(default_factory=TriangleGrid.empty)

    def __post_init__(self) -> None:
        for name, shape in [("box_center", (-1, 3)), ("box_rot", (-1, 3, 3)), ("box_half", (-1, 3)),
                            ("cyl_center", (-1, 3)), ("cyl_rot", (-1, 3, 3)), ("cyl_radius", (-1,)),
                            ("cyl_half", (-1,))]:
            object.__setattr__(self, name, _arr(getattr(self, name), shape))

    @property
    def size(self) -> int:
        """Number of primitives (boxes + cylinders + triangles)."""
        return len(self.box_center) + len(self.cyl_center) + len(self.mesh.triangles)

    def distance(self, points: np.ndarray, cap: float = 1.0) -> np.ndarray:
        """Distance (m) from each point (P, 3) to the nearest surface, clipped at ``cap``.

        Negative inside a box or cylinder; triangles give unsigned distances.
        """
        pts = _arr(points, (-1, 3))
        out = np.empty(len(pts))
        _distance_kernel(pts, float(cap), *self._args(), out)
        return out.reshape(np.shape(points)[:-1])

    def _args(self) -> tuple:
        m = self.mesh
        return (self.box_center, self.box_rot, self.box_half, self.cyl_center, self.cyl_rot,
                self.cyl_radius, self.cyl_half, m.triangles, m.origin, m.cell, m.shape, m.start, m.items)

    def sweep_sphere(self, path: np.ndarray, radius: float, tol: float = 1e-3) -> tuple[int, float, int, float]:
        """First contact of a sphere of ``radius`` moved along the polyline ``path`` (K, 3), K >= 2.

        Returns ``(k, t, ks, ts)``: the contact lies at ``path[k] + t * (path[k+1] - path[k])``
        (``k = -1`` when the sphere stays clear of every surface), and ``(ks, ts)`` is the last point
        before it with clearance >= ``radius + tol``. The check is exact, with no sampling: the
        clearance along the certified part of the path never drops below ``radius``, so nothing
        tunnels through a wall, however thin and however fast.
        """
        pts = _arr(path, (-1, 3))
        if len(pts) < 2:
            raise ValueError("a path needs at least two points")
        k, t, ks, ts = _sweep_kernel(pts, float(radius), float(tol), float(radius) + 1.0, *self._args())
        return int(k), float(t), int(ks), float(ts)
