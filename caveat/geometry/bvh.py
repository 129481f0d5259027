"""A bounding-volume hierarchy over triangles, for exact distance and ray queries on meshes.

Building meshes run to hundreds of thousands of small triangles, so queries must not depend on
triangle size. The tree is a binary BVH, split at the median centroid along the widest axis
(quickselect, O(T log T)), with at most ``leaf_size`` triangles per leaf, stored flat in
depth-first order: the left child of node ``i`` is ``i + 1``, the right child ``right[i]``;
leaves have ``count > 0`` and hold ``order[start:start + count]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

_INF = np.inf


@nb.njit(cache=True)
def quickselect(keys, order, s, e, kth):
    """Quickselect ``order[s:e]`` by ``keys[order]`` so that position ``kth`` holds its rank (Hoare
    partition, middle pivot; the BVH and the FPS k-d split share it)."""
    lo, hi = s, e - 1
    while lo < hi:
        pivot = keys[order[(lo + hi) // 2]]
        i, j = lo, hi
        while i <= j:
            while keys[order[i]] < pivot:
                i += 1
            while keys[order[j]] > pivot:
                j -= 1
            if i <= j:
                order[i], order[j] = order[j], order[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            break


@nb.njit(cache=True)
def _build(tris, leaf_size):
    n = tris.shape[0]
    cent = np.empty((n, 3))
    for t in range(n):
        for a in range(3):
            cent[t, a] = (tris[t, 0, a] + tris[t, 1, a] + tris[t, 2, a]) / 3.0
    order = np.arange(n)
    cap = 2 * (n // max(leaf_size // 2, 1)) + 3
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    right = np.full(cap, -1, np.int64)
    start = np.zeros(cap, np.int64)
    count = np.zeros(cap, np.int64)
    keys = np.empty(n)
    nn = 0
    stack = [(0, n, -1)]  # (start, end, parent whose right child this is; -1: a left child / root)
    while len(stack) > 0:
        s, e, parent = stack.pop()
        node = nn
        nn += 1
        if parent >= 0:
            right[parent] = node
        for a in range(3):
            lo[node, a] = _INF
            hi[node, a] = -_INF
        for i in range(s, e):
            t = order[i]
            for v in range(3):
                for a in range(3):
                    lo[node, a] = min(lo[node, a], tris[t, v, a])
                    hi[node, a] = max(hi[node, a], tris[t, v, a])
        if e - s <= leaf_size:
            start[node], count[node] = s, e - s
            continue
        cmin = np.full(3, _INF)
        cmax = np.full(3, -_INF)
        for i in range(s, e):
            for a in range(3):
                cmin[a] = min(cmin[a], cent[order[i], a])
                cmax[a] = max(cmax[a], cent[order[i], a])
        axis = int(np.argmax(cmax - cmin))
        for i in range(s, e):
            keys[order[i]] = cent[order[i], axis]
        mid = (s + e) // 2
        quickselect(keys, order, s, e, mid)
        stack.append((mid, e, node))  # right, patched into right[node] when created
        stack.append((s, mid, -1))  # left: popped next, so it is node + 1
    return lo[:nn].copy(), hi[:nn].copy(), right[:nn].copy(), start[:nn].copy(), count[:nn].copy(), order


@nb.njit(cache=True)
def point_triangle_d2(px, py, pz, a, b, c):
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
def ray_triangle(ox, oy, oz, dx, dy, dz, a, b, c):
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


@nb.njit(cache=True, inline="always")
def box_d2(lo, hi, k, px, py, pz):
    """Squared distance from p to box ``k`` of the boxes ``lo``/``hi`` (0 inside)."""
    dx = max(lo[k, 0] - px, 0.0, px - hi[k, 0])
    dy = max(lo[k, 1] - py, 0.0, py - hi[k, 1])
    dz = max(lo[k, 2] - pz, 0.0, pz - hi[k, 2])
    return dx * dx + dy * dy + dz * dz


@nb.njit(cache=True)
def bvh_nearest_d2(px, py, pz, best2, tris, lo, hi, right, start, count, order):
    """Smallest squared distance from p to a triangle, if below ``best2`` (else ``best2``)."""
    if lo.shape[0] == 0:
        return best2
    stack = np.empty(64, np.int64)
    sp = 0
    stack[sp] = 0
    sp += 1
    while sp > 0:
        sp -= 1
        k = stack[sp]
        if box_d2(lo, hi, k, px, py, pz) >= best2:
            continue
        if count[k] > 0:
            for i in range(start[k], start[k] + count[k]):
                t = order[i]
                d2 = point_triangle_d2(px, py, pz, tris[t, 0], tris[t, 1], tris[t, 2])
                if d2 < best2:
                    best2 = d2
            continue
        a, b = k + 1, right[k]
        da, db = box_d2(lo, hi, a, px, py, pz), box_d2(lo, hi, b, px, py, pz)
        if da < db:  # visit the nearer child first: push it last
            a, b, da, db = b, a, db, da
        if da < best2:
            stack[sp] = a
            sp += 1
        if db < best2:
            stack[sp] = b
            sp += 1
    return best2


@nb.njit(cache=True, inline="always")
def _box_entry(lo, hi, k, ox, oy, oz, ix, iy, iz, t_max):
    """Entry parameter of the ray into node k's box, inf if it misses within [0, t_max]."""
    t0, t1 = 0.0, t_max
    ta, tb = (lo[k, 0] - ox) * ix, (hi[k, 0] - ox) * ix
    t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    ta, tb = (lo[k, 1] - oy) * iy, (hi[k, 1] - oy) * iy
    t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    ta, tb = (lo[k, 2] - oz) * iz, (hi[k, 2] - oz) * iz
    t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return t0 if t0 <= t1 else _INF


@nb.njit(cache=True)
def bvh_ray(ox, oy, oz, dx, dy, dz, t_max, tris, lo, hi, right, start, count, order):
    """Nearest triangle hit along the ray within ``t_max`` (inf if none)."""
    if lo.shape[0] == 0:
        return _INF
    big = 1e300
    ix = 1.0 / dx if dx != 0.0 else math.copysign(big, dx)
    iy = 1.0 / dy if dy != 0.0 else math.copysign(big, dy)
    iz = 1.0 / dz if dz != 0.0 else math.copysign(big, dz)
    best = t_max
    hit = False
    stack = np.empty(64, np.int64)
    sp = 0
    stack[sp] = 0
    sp += 1
    while sp > 0:
        sp -= 1
        k = stack[sp]
        if _box_entry(lo, hi, k, ox, oy, oz, ix, iy, iz, best) == _INF:
            continue
        if count[k] > 0:
            for i in range(start[k], start[k] + count[k]):
                t = order[i]
                th = ray_triangle(ox, oy, oz, dx, dy, dz, tris[t, 0], tris[t, 1], tris[t, 2])
                if th <= best:
                    best = th
                    hit = True
            continue
        a, b = k + 1, right[k]
        ta = _box_entry(lo, hi, a, ox, oy, oz, ix, iy, iz, best)
        tb = _box_entry(lo, hi, b, ox, oy, oz, ix, iy, iz, best)
        if ta < tb:  # nearer child popped first
            a, b, ta, tb = b, a, tb, ta
        if ta < _INF:
            stack[sp] = a
            sp += 1
        if tb < _INF:
            stack[sp] = b
            sp += 1
    return best if hit else _INF


@dataclass(frozen=True)
class TriangleBVH:
    """Triangles (T, 3, 3) in world coordinates with their BVH (see the module docstring)."""

    triangles: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    right: np.ndarray
    start: np.ndarray
    count: np.ndarray
    order: np.ndarray

    @classmethod
    def build(cls, triangles: np.ndarray, leaf_size: int = 4) -> TriangleBVH:
        tris = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
        tris = np.ascontiguousarray(tris[~degenerate(tris)])  # zero-area triangles carry no surface
        if len(tris) == 0:
            return cls.empty()
        return cls(tris, *_build(tris, int(leaf_size)))

    @classmethod
    def empty(cls) -> TriangleBVH:
        z3, zi = np.zeros((0, 3)), np.zeros(0, np.int64)
        return cls(np.zeros((0, 3, 3)), z3, z3.copy(), zi, zi.copy(), zi.copy(), zi.copy())

    def arrays(self) -> tuple:
        return self.triangles, self.lo, self.hi, self.right, self.start, self.count, self.order

    @property
    def depth(self) -> int:
        """Depth of the tree (the query stacks hold 64 entries: ample for a median-split tree)."""
        depth, stack = 0, [(0, 1)] if len(self.lo) else []
        while stack:
            k, d = stack.pop()
            depth = max(depth, d)
            if self.count[k] == 0:
                stack += [(k + 1, d + 1), (int(self.right[k]), d + 1)]
        return depth


def degenerate(tris: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Mask (T,) of triangles with (near) zero area."""
    cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    return np.linalg.norm(cross, axis=1) <= eps
