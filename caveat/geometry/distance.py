"""Exact Euclidean distance from points to scene geometry.

The simulator's collision check and the coverage reference set both need "how far is this point
from the nearest surface", and MuJoCo cannot answer it for the geometry we care about: it collides
meshes as convex hulls, and mocap bodies get no contacts at all (``docs/simulator.md``). This
module answers it exactly for three kinds of primitives:

* oriented boxes (walls, floors, ducts, crates): signed distance, negative inside;
* finite cylinders (columns, pipes): signed distance, negative inside;
* triangle soups (arbitrary, non-convex, open meshes): unsigned distance to the nearest triangle,
  found through a bounding-volume hierarchy (:class:`caveat.geometry.bvh.TriangleBVH`).

Every query takes a ``cap`` (metres): distances beyond it are reported as ``cap``. Collision and
clearance tests only need to know whether something is within a few decimetres, and the cap
prunes the triangle search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from caveat.geometry.bvh import TriangleBVH, bvh_nearest_d2, degenerate  # noqa: F401 (re-export)

# ---------------------------------------------------------------------------------------------
# numba kernels

# PrimitiveSet.distance bins the boxes and cylinders in xy cells of BIN_CELL metres for queries of
# at least BIN_MIN_POINTS points against at least BIN_MIN_SOLIDS of them (docs/benchmarks.md, "Scene
# building"); the result equals the unbinned kernel's exactly
BIN_CELL = 1.0
BIN_MIN_POINTS = 2048
BIN_MIN_SOLIDS = 16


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


@nb.njit(cache=True)
def _point_distance(px, py, pz, cap, bc, br, bh, cc, cr, crad, chalf, tris, n_lo, n_hi, n_right, n_start,
                    n_count, n_order):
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
    return math.sqrt(bvh_nearest_d2(px, py, pz, best * best, tris, n_lo, n_hi, n_right, n_start, n_count, n_order))


@nb.njit(cache=True)
def _distance_kernel(points, cap, bc, br, bh, cc, cr, crad, chalf, tris, n_lo, n_hi, n_right, n_start, n_count,
                     n_order, out):
    for i in range(points.shape[0]):
        out[i] = _point_distance(points[i, 0], points[i, 1], points[i, 2], cap, bc, br, bh, cc, cr, crad, chalf,
                                 tris, n_lo, n_hi, n_right, n_start, n_count, n_order)


@nb.njit(cache=True)
def _binned_distance_kernel(points, cap, x0, y0, cell, nx, ny, starts, ids, bc, br, bh, cc, cr, crad, chalf, tris,
                            n_lo, n_hi, n_right, n_start, n_count, n_order, out):
    """``_distance_kernel`` for many points: each point visits only the boxes and cylinders listed in
    its xy cell (``starts``/``ids``, CSR), those whose AABB grown by ``cap`` reaches that cell. The
    others are farther than ``cap`` and could never lower ``best``, so the result is the same, bit for
    bit."""
    nb_ = bc.shape[0]
    for i in range(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        # clamped as floats, so that NaN or huge coordinates never reach an integer conversion (such
        # points are farther than the cap from every solid in any cell)
        fx, fy = (px - x0) / cell, (py - y0) / cell
        ix = int(fx) if 0.0 <= fx < nx else (nx - 1 if fx >= nx else 0)
        iy = int(fy) if 0.0 <= fy < ny else (ny - 1 if fy >= ny else 0)
        c = ix * ny + iy
        best = cap
        for j in range(starts[c], starts[c + 1]):
            k = ids[j]
            if k < nb_:
                d = _box_sdf(px, py, pz, bc[k], br[k], bh[k])
            else:
                q = k - nb_
                d = _cyl_sdf(px, py, pz, cc[q], cr[q], crad[q], chalf[q])
            if d < best:
                best = d
        if tris.shape[0] == 0 or best <= 0.0:
            out[i] = best
        else:
            out[i] = math.sqrt(bvh_nearest_d2(px, py, pz, best * best, tris, n_lo, n_hi, n_right, n_start, n_count,
                                              n_order))


@nb.njit(cache=True)
def _sweep_kernel(path, radius, tol, cap, bc, br, bh, cc, cr, crad, chalf, tris, n_lo, n_hi, n_right, n_start,
                  n_count, n_order):
    """Move a sphere along the polyline ``path`` until it touches the geometry.

    Certified subdivision: the distance field d is 1-Lipschitz, so on a straight piece of length
    l between points with clearances d0 and d1 the clearance never drops below (d0 + d1 - l) / 2.
    Pieces that fail that bound against ``radius`` are halved; a failing piece shorter than
    ``tol / 2`` is a contact. Returns (k, t, ks, ts): the contact at segment k, fraction t (k = -1
    if the path is free), and the last certified point whose clearance is >= radius + tol (where
    the UAV stops, so that it can always move on from there).
    """
    args = (bc, br, bh, cc, cr, crad, chalf, tris, n_lo, n_hi, n_right, n_start, n_count, n_order)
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


# ---------------------------------------------------------------------------------------------
# public containers


def _arr(x, shape) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(shape))


@dataclass(frozen=True)
class PrimitiveSet:
    """The solid geometry of a scene, in arrays for the distance kernel.

    Boxes: ``box_center`` (B, 3), ``box_rot`` (B, 3, 3) whose columns are the box axes in the world
    frame, ``box_half`` (B, 3) half extents. Cylinders: ``cyl_center`` (C, 3), ``cyl_rot`` (C, 3, 3)
    with the cylinder axis along the third column, ``cyl_radius`` (C,), ``cyl_half`` (C,) half
    length. Meshes: a :class:`TriangleBVH`. All in metres, world frame.
    """

    box_center: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    box_rot: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    box_half: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cyl_center: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cyl_rot: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    cyl_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cyl_half: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mesh: TriangleBVH = field(default_factory=TriangleBVH.empty)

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
        n_solids = len(self.box_center) + len(self.cyl_center)
        bins = self._bins(float(cap), len(pts)) if len(pts) >= BIN_MIN_POINTS and n_solids >= BIN_MIN_SOLIDS \
            else None  # few points (the flight's collision checks): bins would cost more than they save
        if bins is not None:  # free-space grids, coverage sets
            _binned_distance_kernel(pts, float(cap), *bins, *self._args(), out)
        else:
            _distance_kernel(pts, float(cap), *self._args(), out)
        return out.reshape(np.shape(points)[:-1])

    def aabbs(self) -> tuple[np.ndarray, np.ndarray]:
        """World AABBs (lo, hi), each (B + C, 3): the boxes, then the cylinders (the ray caster's
        candidate bounds, and the distance kernel's bins)."""
        ext_b = np.abs(self.box_rot) @ self.box_half[:, :, None] if len(self.box_center) else np.zeros((0, 3, 1))
        lo_b = self.box_center - ext_b[:, :, 0]
        hi_b = self.box_center + ext_b[:, :, 0]
        if len(self.cyl_center):
            axis = self.cyl_rot[:, :, 2]
            ext_c = np.abs(axis) * self.cyl_half[:, None] + self.cyl_radius[:, None] * np.sqrt(
                np.clip(1.0 - axis**2, 0.0, 1.0))
        else:
            ext_c = np.zeros((0, 3))
        lo = np.concatenate([lo_b, self.cyl_center - ext_c])
        hi = np.concatenate([hi_b, self.cyl_center + ext_c])
        return np.ascontiguousarray(lo), np.ascontiguousarray(hi)

    def _bins(self, cap: float, n_points: int, cell: float = BIN_CELL) -> tuple | None:
        """xy cells of ``cell`` metres, each listing the boxes, then cylinders (index + B), whose
        world AABB grown by ``cap`` (and a margin against rounding) overlaps it; None where binning
        does not apply (a non-finite cap or solid, or more cells than query points)."""
        lo, hi = self.aabbs()
        grow = cap + 1e-6 * (1.0 + abs(cap))
        lo, hi = lo[:, :2] - grow, hi[:, :2] + grow
        if not (math.isfinite(grow) and np.isfinite(lo).all() and np.isfinite(hi).all()):
            return None
        x0, y0 = lo[:, 0].min(), lo[:, 1].min()
        nx = max(1, int(math.ceil((hi[:, 0].max() - x0) / cell)))
        ny = max(1, int(math.ceil((hi[:, 1].max() - y0) / cell)))
        if nx * ny > n_points:  # a huge cap: the cells would outnumber the points
            return None
        i0 = np.clip(np.floor((lo - [x0, y0]) / cell).astype(np.int64), 0, [nx - 1, ny - 1])
        i1 = np.clip(np.floor((hi - [x0, y0]) / cell).astype(np.int64), 0, [nx - 1, ny - 1])
        lists: list[list[int]] = [[] for _ in range(nx * ny)]
        for k in range(len(lo)):
            for ix in range(i0[k, 0], i1[k, 0] + 1):
                for iy in range(i0[k, 1], i1[k, 1] + 1):
                    lists[ix * ny + iy].append(k)
        starts = np.zeros(nx * ny + 1, np.int64)
        starts[1:] = np.cumsum([len(x) for x in lists])
        ids = np.fromiter((k for x in lists for k in x), np.int64, count=int(starts[-1]))
        return float(x0), float(y0), float(cell), nx, ny, starts, ids

    def _args(self) -> tuple:
        return (self.box_center, self.box_rot, self.box_half, self.cyl_center, self.cyl_rot,
                self.cyl_radius, self.cyl_half, *self.mesh.arrays())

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
