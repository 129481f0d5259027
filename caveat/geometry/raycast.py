"""Ray casting against the exact scene geometry (boxes, cylinders, triangle meshes).

All beams of a LiDAR frame share one origin, which this caster exploits: per frame it computes,
for every box and cylinder, the distance from the origin to its bounding box and the azimuth
interval it spans seen from the origin. A beam then tests only primitives whose azimuth interval
contains its azimuth, nearest first, and stops as soon as the next candidate cannot be closer than
the hit it has. Beams of one LiDAR column share an azimuth, so they share the candidate list.
Triangles are traversed through the uniform bucket grid of :class:`TriangleGrid` with a 3-D DDA,
stopping at the first cell that contains a hit.

Misses, and returns beyond ``max_range``, are ``inf``. A beam starting inside a solid reports the
exit of that solid (as MuJoCo's ``mj_ray`` does).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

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
def _ray_triangle(ox, oy, oz, dx, dy, dz, a, b, c):
    """Moller-Trumbore, two-sided; inf on a miss."""
    e1x, e1y, e1z = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    e2x, e2y, e2z = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if abs(det) < 1e-14:
        return _INF
    inv = 1.0 / det
    tx, ty, tz = ox - a[0], oy - a[1], oz - a[2]
    u = (tx * px + ty * py + tz * pz) * inv
    if u < 0.0 or u > 1.0:
        return _INF
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return _INF
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    return t if t >= 0.0 else _INF


@nb.njit(cache=True)
def _ray_grid(ox, oy, oz, dx, dy, dz, t_max, tris, g_origin, g_cell, g_shape, g_start, g_items):
    """Nearest triangle hit along the ray through the bucket grid (3-D DDA), up to t_max."""
    nx, ny, nz = g_shape[0], g_shape[1], g_shape[2]
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    # clip to the grid box
    t0, t1 = 0.0, t_max
    for a in range(3):
        lo = g_origin[a]
        hi = g_origin[a] + g_shape[a] * g_cell
        if abs(d[a]) < 1e-15:
            if o[a] < lo or o[a] > hi:
                return _INF
        else:
            ta, tb = (lo - o[a]) / d[a], (hi - o[a]) / d[a]
            if ta > tb:
                ta, tb = tb, ta
            t0, t1 = max(t0, ta), min(t1, tb)
    if t0 > t1:
        return _INF
    sx, sy, sz = ox + t0 * dx, oy + t0 * dy, oz + t0 * dz
    ix = min(max(int((sx - g_origin[0]) / g_cell), 0), nx - 1)
    iy = min(max(int((sy - g_origin[1]) / g_cell), 0), ny - 1)
    iz = min(max(int((sz - g_origin[2]) / g_cell), 0), nz - 1)
    stx = 1 if dx > 0 else -1
    sty = 1 if dy > 0 else -1
    stz = 1 if dz > 0 else -1
    big = 1e30
    tdx = abs(g_cell / dx) if abs(dx) > 1e-15 else big
    tdy = abs(g_cell / dy) if abs(dy) > 1e-15 else big
    tdz = abs(g_cell / dz) if abs(dz) > 1e-15 else big
    tmx = (g_origin[0] + (ix + (stx > 0)) * g_cell - ox) / dx if abs(dx) > 1e-15 else big
    tmy = (g_origin[1] + (iy + (sty > 0)) * g_cell - oy) / dy if abs(dy) > 1e-15 else big
    tmz = (g_origin[2] + (iz + (stz > 0)) * g_cell - oz) / dz if abs(dz) > 1e-15 else big
    best = _INF
    while True:
        cell = (ix * ny + iy) * nz + iz
        for s in range(g_start[cell], g_start[cell + 1]):
            t = g_items[s]
            th = _ray_triangle(ox, oy, oz, dx, dy, dz, tris[t, 0], tris[t, 1], tris[t, 2])
            if th < best:
                best = th
        t_exit = min(tmx, min(tmy, tmz))
        if best <= t_exit or t_exit > t1:
            break
        if tmx <= tmy and tmx <= tmz:
            ix += stx
            tmx += tdx
            if ix < 0 or ix >= nx:
                break
        elif tmy <= tmz:
            iy += sty
            tmy += tdy
            if iy < 0 or iy >= ny:
                break
        else:
            iz += stz
            tmz += tdz
            if iz < 0 or iz >= nz:
                break
    return best if best <= t_max else _INF


@nb.njit(cache=True)
def _cast_kernel(origin, dirs, groups, max_range, bc, br, bh, cc, cr, crad, chalf, plo, phi,
                 tris, g_origin, g_cell, g_shape, g_start, g_items, out):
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
                t = _ray_grid(ox, oy, oz, dx, dy, dz, min(best, max_range), tris, g_origin, g_cell,
                              g_shape, g_start, g_items)
                if t < best:
                    best = t
            out[k] = best if best <= max_range else _INF


def _aabbs(ps: PrimitiveSet) -> tuple[np.ndarray, np.ndarray]:
    """World AABBs (P, 3) of the boxes, then the cylinders."""
    ext_b = np.abs(ps.box_rot) @ ps.box_half[:, :, None] if len(ps.box_center) else np.zeros((0, 3, 1))
    lo_b = ps.box_center - ext_b[:, :, 0]
    hi_b = ps.box_center + ext_b[:, :, 0]
    if len(ps.cyl_center):
        axis = ps.cyl_rot[:, :, 2]
        ext_c = np.abs(axis) * ps.cyl_half[:, None] + ps.cyl_radius[:, None] * np.sqrt(
            np.clip(1.0 - axis**2, 0.0, 1.0))
    else:
        ext_c = np.zeros((0, 3))
    lo = np.concatenate([lo_b, ps.cyl_center - ext_c])
    hi = np.concatenate([hi_b, ps.cyl_center + ext_c])
    return np.ascontiguousarray(lo), np.ascontiguousarray(hi)


class RayCaster:
    """Casts ray bundles that share an origin against a :class:`PrimitiveSet`."""

    def __init__(self, primitives: PrimitiveSet) -> None:
        self.primitives = primitives
        self._lo, self._hi = _aabbs(primitives)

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
                     ps.cyl_half, self._lo, self._hi, m.triangles, m.origin, m.cell, m.shape, m.start,
                     m.items, out)
        return out
