"""Occupancy and TSDF integration of range scans by explicit ray carving (numba kernels).

State per voxel: ``UNKNOWN`` (never observed), ``FREE`` or ``OCCUPIED``. Per scan, every voxel a
beam passes before its return gets free-space (miss) evidence, the voxel holding the return gets
a hit; a beam with no return carves free space up to the range cut-off. A voxel touched several
times in one scan receives one update, a hit if any beam ended in it (occupied takes precedence,
as in OctoMap's discrete integration), else a miss. Log-odds follow FUEL: a voxel's first
observation sets it to logit(p_first); hits and misses add logit(p_hit), logit(p_miss); the value
is clamped; occupied above logit(p_occ).

The TSDF stores, for voxels within ``trunc`` of a return along its beam, the running average of the
projective signed distance (positive in front of the surface). It is a map product (e.g. for
distance fields or meshing); occupancy comes from the log-odds alone, because a projective
distance is near zero for voxels in front of a surface seen at a grazing angle. What keeps thin
walls intact under oblique views is the count of returns per voxel (``hits``), which the expert's
planner treats as obstacles whatever their log-odds.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from caveat.geometry.voxel import _walk

UNKNOWN, FREE, OCCUPIED = np.uint8(0), np.uint8(1), np.uint8(2)


@nb.njit(cache=True)
def _integrate(state, logodds, tsdf, tsdf_w, hits, hit_lo, hit_hi, pending, origin_w, grid_origin, res, ends_w,
               hit, l_first, l_hit, l_miss, l_min, l_max, l_occ, trunc, w_max, touched):
    nx, ny, nz = state.shape
    flat_state = state.ravel()
    flat_l = logodds.ravel()
    flat_t = tsdf.ravel()
    flat_w = tsdf_w.ravel()
    flat_p = pending.ravel()
    flat_h = hits.ravel()
    og = np.empty(3)
    eg = np.empty(3)
    for a in range(3):
        og[a] = (origin_w[a] - grid_origin[a]) / res
    buf = np.empty(4 * (nx + ny + nz) + 8, np.int64)
    nt = 0
    lo = np.array([nx, ny, nz], np.int64)
    hi = np.array([-1, -1, -1], np.int64)
    for k in range(ends_w.shape[0]):
        length = 0.0
        for a in range(3):
            eg[a] = (ends_w[k, a] - grid_origin[a]) / res
            length += (ends_w[k, a] - origin_w[a]) ** 2
        length = math.sqrt(length)
        if length < 1e-9:
            continue
        # carve (and the return voxel) along origin -> end
        n = _walk(og, eg, nx, ny, nz, buf)
        end_flat = -1
        if hit[k]:
            ix = int(math.floor(eg[0]))
            iy = int(math.floor(eg[1]))
            iz = int(math.floor(eg[2]))
            if 0 <= ix < nx and 0 <= iy < ny and 0 <= iz < nz:
                end_flat = (ix * ny + iy) * nz + iz
                if flat_h[end_flat] < 65535:
                    flat_h[end_flat] += 1
                for a in range(3):  # the returns' bounding box inside the voxel: sub-voxel surface
                    hit_lo[ix, iy, iz, a] = min(hit_lo[ix, iy, iz, a], ends_w[k, a])
                    hit_hi[ix, iy, iz, a] = max(hit_hi[ix, iy, iz, a], ends_w[k, a])
        for i in range(n):
            v = buf[i]
            code = 2 if v == end_flat else 1
            if flat_p[v] == 0:
                touched[nt] = v
                nt += 1
                if nt >= touched.shape[0]:
                    return nt, lo, hi, True
            if code > flat_p[v]:
                flat_p[v] = code
        # TSDF: voxels within trunc of the return, on both sides of it
        if hit[k] and trunc > 0.0:
            ux, uy, uz = (eg[0] - og[0]) / (length / res), (eg[1] - og[1]) / (length / res), (eg[2] - og[2]) / (
                length / res)
            s0 = max(length - trunc, 0.0) / res
            s1 = (length + trunc) / res
            a0 = np.array([og[0] + ux * s0, og[1] + uy * s0, og[2] + uz * s0])
            a1 = np.array([og[0] + ux * s1, og[1] + uy * s1, og[2] + uz * s1])
            m = _walk(a0, a1, nx, ny, nz, buf)
            for i in range(m):
                v = buf[i]
                iz_ = v % nz
                iy_ = (v // nz) % ny
                ix_ = v // (ny * nz)
                # projective distance of the voxel centre along the beam
                cx, cy, cz = (ix_ + 0.5) - og[0], (iy_ + 0.5) - og[1], (iz_ + 0.5) - og[2]
                d = (cx * ux + cy * uy + cz * uz) * res
                sdf = min(max(length - d, -trunc), trunc)
                w = flat_w[v]
                flat_t[v] = (flat_t[v] * w + sdf) / (w + 1.0)
                flat_w[v] = min(w + 1.0, w_max)
    # one update per touched voxel
    for i in range(nt):
        v = touched[i]
        if flat_state[v] == 0:
            flat_l[v] = l_first
        flat_l[v] = min(max(flat_l[v] + (l_hit if flat_p[v] == 2 else l_miss), l_min), l_max)
        flat_state[v] = 2 if flat_l[v] > l_occ else 1
        flat_p[v] = 0
        iz_ = v % nz
        iy_ = (v // nz) % ny
        ix_ = v // (ny * nz)
        lo[0], lo[1], lo[2] = min(lo[0], ix_), min(lo[1], iy_), min(lo[2], iz_)
        hi[0], hi[1], hi[2] = max(hi[0], ix_), max(hi[1], iy_), max(hi[2], iz_)
    return nt, lo, hi, False


def logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def integrate_scan(state, logodds, tsdf, tsdf_w, hits, hit_lo, hit_hi, pending, touched, grid, origin, ends, hit, *,
                   p_first=0.8,
                   p_hit=0.65, p_miss=0.35, p_min=0.12, p_max=0.9, p_occ=0.8, trunc=0.2, w_max=50.0):
    """Integrate one scan (beams ``origin`` -> ``ends`` (K, 3), world frame; ``hit`` (K,) marks beams
    whose end is a return) into the arrays in place; ``hits`` (uint16) counts the returns that
    landed in each voxel and ``hit_lo``/``hit_hi`` (X, Y, Z, 3) hold their bounding box. Returns
    the touched voxel box ``(lo, hi)`` (inclusive indices), or None if nothing inside the grid was
    touched.

    ``pending`` is a zeroed uint8 scratch array of the grid's shape and ``touched`` an int64
    scratch buffer (its size bounds the voxels one scan may touch).
    """
    ends = np.ascontiguousarray(np.asarray(ends, dtype=np.float64).reshape(-1, 3))
    hit = np.ascontiguousarray(np.asarray(hit, dtype=np.bool_).reshape(-1))
    nt, lo, hi, overflow = _integrate(
        state, logodds, tsdf, tsdf_w, hits, hit_lo, hit_hi, pending, np.asarray(origin, dtype=np.float64),
        grid.origin.astype(np.float64), float(grid.voxel), ends, hit, logit(p_first), logit(p_hit), logit(p_miss),
        logit(p_min), logit(p_max), logit(p_occ), float(trunc), float(w_max), touched)
    if overflow:
        pending[...] = 0
        raise RuntimeError(f"a scan touched more than {len(touched)} voxels; enlarge the scratch buffer")
    if nt == 0:
        return None
    return lo, hi


@nb.njit(cache=True)
def _box_dist(px, py, pz, lx, ly, lz, hx, hy, hz):
    dx = max(lx - px, 0.0, px - hx)
    dy = max(ly - py, 0.0, py - hy)
    dz = max(lz - pz, 0.0, pz - hz)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(cache=True)
def surface_clearance(points, state, hits, hit_lo, hit_hi, grid_origin, res, reach):
    """Per point (P, 3) world: (distance to the nearest known surface, distance to the nearest
    unknown voxel), both capped at ``reach`` voxels * res. A surface is the bounding box of the
    returns in a voxel (sub-voxel accurate), or the whole voxel for an occupied one without returns.
    Points outside the grid get 0 (unknown there)."""
    nx, ny, nz = state.shape
    n = points.shape[0]
    surf = np.full(n, reach * res)
    unk = np.full(n, reach * res)
    for q in range(n):
        px, py, pz = points[q, 0], points[q, 1], points[q, 2]
        ci = int(math.floor((px - grid_origin[0]) / res))
        cj = int(math.floor((py - grid_origin[1]) / res))
        ck = int(math.floor((pz - grid_origin[2]) / res))
        if ci < 0 or ci >= nx or cj < 0 or cj >= ny or ck < 0 or ck >= nz:
            surf[q] = 0.0
            unk[q] = 0.0
            continue
        for i in range(max(ci - reach, 0), min(ci + reach, nx - 1) + 1):
            x0 = grid_origin[0] + i * res
            for j in range(max(cj - reach, 0), min(cj + reach, ny - 1) + 1):
                y0 = grid_origin[1] + j * res
                for k in range(max(ck - reach, 0), min(ck + reach, nz - 1) + 1):
                    st = state[i, j, k]
                    z0 = grid_origin[2] + k * res
                    if hits[i, j, k] > 0:
                        d = _box_dist(px, py, pz, hit_lo[i, j, k, 0], hit_lo[i, j, k, 1], hit_lo[i, j, k, 2],
                                      hit_hi[i, j, k, 0], hit_hi[i, j, k, 1], hit_hi[i, j, k, 2])
                        if d < surf[q]:
                            surf[q] = d
                    elif st == 2:
                        d = _box_dist(px, py, pz, x0, y0, z0, x0 + res, y0 + res, z0 + res)
                        if d < surf[q]:
                            surf[q] = d
                    if st == 0:
                        d = _box_dist(px, py, pz, x0, y0, z0, x0 + res, y0 + res, z0 + res)
                        if d < unk[q]:
                            unk[q] = d
    return surf, unk
