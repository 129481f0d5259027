"""Ray casting against the exact scene geometry (boxes, cylinders, triangle meshes).

All beams of a LiDAR frame share one origin, which this caster exploits: per frame it computes,
for every box and cylinder, the distance from the origin to its bounding box and the azimuth
interval it spans seen from the origin. A beam then tests only primitives whose azimuth interval
contains its azimuth, nearest first, and stops as soon as the next candidate cannot be closer than
the hit it has. Beams of one LiDAR column share an azimuth, so they share the candidate list.
Triangles are found through the mesh's bounding-volume hierarchy
(:class:`caveat.geometry.bvh.TriangleBVH`), nearest node first.

Misses, and returns beyond ``max_range``, are ``inf``. A beam starting inside a solid reports the
exit of that solid (as MuJoCo's ``mj_ray`` does).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from caveat.geometry.bvh import bvh_ray
from caveat.geometry.distance import PrimitiveSet

_INF = np.inf


@nb.njit(cache=True, inline="always")
def _slab(lo, ld, h, t0, t1):
    if abs(ld) < 1e-15:
        if abs(lo) > h:
            return 1.0, 0.0  # empty interval
        return t0, t1
    inv = 1.0 / ld
    ta, tb = (-h - lo) * inv, (h - lo) * inv
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@nb.njit(cache=True)
def _ray_box(ox, oy, oz, dx, dy, dz, c, r, h):
    # local frame: r's columns are the box axes
    px, py, pz = ox - c[0], oy - c[1], oz - c[2]
    t0, t1 = -_INF, _INF
    t0, t1 = _slab(px * r[0, 0] + py * r[1, 0] + pz * r[2, 0], dx * r[0, 0] + dy * r[1, 0] + dz * r[2, 0],
                   h[0], t0, t1)
    if t0 > t1:
        return _INF
    t0, t1 = _slab(px * r[0, 1] + py * r[1, 1] + pz * r[2, 1], dx * r[0, 1] + dy * r[1, 1] + dz * r[2, 1],
                   h[1], t0, t1)
    if t0 > t1:
        return _INF
    t0, t1 = _slab(px * r[0, 2] + py * r[1, 2] + pz * r[2, 2], dx * r[0, 2] + dy * r[1, 2] + dz * r[2, 2],
                   h[2], t0, t1)
    if t0 > t1:
        return _INF
    if t0 >= 0.0:
        return t0
    if t1 >= 0.0:
        return t1
    return _INF


@nb.njit(cache=True)
def _ray_cylinder(ox, oy, oz, dx, dy, dz, c, r, rad, half):
    px, py, pz = ox - c[0], oy - c[1], oz - c[2]
    lx = px * r[0, 0] + py * r[1, 0] + pz * r[2, 0]
    ly = px * r[0, 1] + py * r[1, 1] + pz * r[2, 1]
    lz = px * r[0, 2] + py * r[1, 2] + pz * r[2, 2]
    ux = dx * r[0, 0] + dy * r[1, 0] + dz * r[2, 0]
    uy = dx * r[0, 1] + dy * r[1, 1] + dz * r[2, 1]
    uz = dx * r[0, 2] + dy * r[1, 2] + dz * r[2, 2]
    best = _INF
    a = ux * ux + uy * uy
    if a > 1e-15:  # lateral surface
        b = lx * ux + ly * uy
        cc = lx * lx + ly * ly - rad * rad
        disc = b * b - a * cc
        if disc >= 0.0:
            s = math.sqrt(disc)
            for t in ((-b - s) / a, (-b + s) / a):
                if t >= 0.0 and abs(lz + t * uz) <= half and t < best:
                    best = t
    if abs(uz) > 1e-15:  # caps
        for zc in (-half, half):
            t = (zc - lz) / uz
            if 0.0 <= t < best:
                qx, qy = lx + t * ux, ly + t * uy
                if qx * qx + qy * qy <= rad * rad:
                    best = t
    return best


@nb.njit(cache=True)
def _cast_kernel(origin, dirs, groups, max_range, bc, br, bh, cc, cr, crad, chalf, plo, phi,
                 tris, n_lo, n_hi, n_right, n_start, n_count, n_order, out):
    nb_ = bc.shape[0]
    npr = plo.shape[0]
    ox, oy, oz = origin[0], origin[1], origin[2]
    # per frame: distance to each primitive's AABB and its azimuth interval from the origin
    mind = np.empty(npr)
    az_c = np.zeros(npr)
    az_h = np.zeros(npr)
    full = np.zeros(npr, np.bool_)
    for p in range(npr):
        ex = max(plo[p, 0] - ox, 0.0, ox - phi[p, 0])
        ey = max(plo[p, 1] - oy, 0.0, oy - phi[p, 1])
        ez = max(plo[p, 2] - oz, 0.0, oz - phi[p, 2])
        mind[p] = math.sqrt(ex * ex + ey * ey + ez * ez)
        if plo[p, 0] <= ox <= phi[p, 0] and plo[p, 1] <= oy <= phi[p, 1]:
            full[p] = True
            continue
        cxp, cyp = 0.5 * (plo[p, 0] + phi[p, 0]) - ox, 0.5 * (plo[p, 1] + phi[p, 1]) - oy
        ac = math.atan2(cyp, cxp)
        h = 0.0
        for xi in (plo[p, 0], phi[p, 0]):
            for yi in (plo[p, 1], phi[p, 1]):
                a = math.atan2(yi - oy, xi - ox) - ac
                a = (a + math.pi) % (2.0 * math.pi) - math.pi
                h = max(h, abs(a))
        az_c[p] = ac
        az_h[p] = h + 1e-9
    order = np.argsort(mind)
    cand = np.empty(npr, np.int64)
    for g in range(groups.shape[0] - 1):
        k0, k1 = groups[g], groups[g + 1]
        hx, hy = dirs[k0, 0], dirs[k0, 1]
        vertical = hx * hx + hy * hy < 1e-18
        az = math.atan2(hy, hx)
        nc = 0
        for q in range(npr):
            p = order[q]
            if not full[p] and not vertical:
                a = (az - az_c[p] + math.pi) % (2.0 * math.pi) - math.pi
                if abs(a) > az_h[p]:
                    continue
            cand[nc] = p
            nc += 1
        for k in range(k0, k1):
            dx, dy, dz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
            best = _INF
            for q in range(nc):
                p = cand[q]
                if mind[p] >= best:
                    break  # candidates are sorted by distance: none further can be closer
                if p < nb_:
                    t = _ray_box(ox, oy, oz, dx, dy, dz, bc[p], br[p], bh[p])
                else:
                    j = p - nb_
                    t = _ray_cylinder(ox, oy, oz, dx, dy, dz, cc[j], cr[j], crad[j], chalf[j])
                if t < best:
                    best = t
            if tris.shape[0] > 0:
                t = bvh_ray(ox, oy, oz, dx, dy, dz, min(best, max_range), tris, n_lo, n_hi, n_right, n_start,
                            n_count, n_order)
                if t < best:
                    best = t
            out[k] = best if best <= max_range else _INF


class RayCaster:
    """Casts ray bundles that share an origin against a :class:`PrimitiveSet`."""

    def __init__(self, primitives: PrimitiveSet) -> None:
        self.primitives = primitives
        self._lo, self._hi = primitives.aabbs()

    def cast(self, origin: np.ndarray, dirs: np.ndarray, max_range: float,
             groups: np.ndarray | None = None) -> np.ndarray:
        """Ranges (K,) along unit ``dirs`` (K, 3) from ``origin`` (3,); ``inf`` for no hit within
        ``max_range``.

        ``groups`` (G + 1,) optionally marks runs of rays with the same azimuth (a LiDAR column:
        rays ``groups[g]:groups[g + 1]``), which then share one candidate list. Without it every
        ray is its own group; the result is the same either way.
        """
        d = np.ascontiguousarray(np.asarray(dirs, dtype=np.float64).reshape(-1, 3))
        if groups is None:
            groups = np.arange(len(d) + 1)
        groups = np.ascontiguousarray(groups, dtype=np.int64)
        if groups[0] != 0 or groups[-1] != len(d):
            raise ValueError("groups must start at 0 and end at the number of rays")
        out = np.empty(len(d))
        ps, m = self.primitives, self.primitives.mesh
        _cast_kernel(np.asarray(origin, dtype=np.float64), d, groups, float(max_range),
                     ps.box_center, ps.box_rot, ps.box_half, ps.cyl_center, ps.cyl_rot, ps.cyl_radius,
                     ps.cyl_half, self._lo, self._hi, *m.arrays(), out)
        return out
