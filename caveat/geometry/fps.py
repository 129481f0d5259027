"""Farthest-point sampling (FPS) of LiDAR scans to a fixed number of points.

The policy's point encoder takes exactly N points (paper: 1024, after FPS; DP3 uses the same
sampler). Naive FPS costs O(N * M) distance updates (33 M for a 32 x 1024 scan to 1024), about
50 ms on this CPU. :func:`farthest_point_sample` returns the *same* sequence with a bucketed
variant in the spirit of QuickFPS: points are split into small k-d leaves with bounding boxes, and
a new sample only updates the leaves whose box is closer to it than their current farthest
distance. Leaves far from the new sample cannot change, so late iterations touch few leaves.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from caveat.geometry.bvh import box_d2, quickselect

_LEAF = 32
_GROUP = 32


@nb.njit(cache=True)
def _build_leaves(pts, leaf_size):
    """k-d split (median of the widest axis, by quickselect) into leaves of <= ``leaf_size`` rows.

    Returns the points reordered so that each leaf is contiguous, the original index of each
    reordered row, and the leaves' [start, end) rows in depth-first order (spatially coherent).
    """
    n = pts.shape[0]
    idx = np.arange(n)
    keys = np.empty(n)
    starts = np.empty(2 * n // leaf_size + 2, np.int64)
    ends = np.empty_like(starts)
    nleaf = 0
    stack = [(0, n)]
    while len(stack) > 0:
        s, e = stack.pop()
        if e - s <= leaf_size:
            starts[nleaf] = s
            ends[nleaf] = e
            nleaf += 1
            continue
        mn0 = mn1 = mn2 = np.inf
        mx0 = mx1 = mx2 = -np.inf
        for i in range(s, e):
            r = idx[i]
            mn0, mx0 = min(mn0, pts[r, 0]), max(mx0, pts[r, 0])
            mn1, mx1 = min(mn1, pts[r, 1]), max(mx1, pts[r, 1])
            mn2, mx2 = min(mn2, pts[r, 2]), max(mx2, pts[r, 2])
        ext0, ext1, ext2 = mx0 - mn0, mx1 - mn1, mx2 - mn2
        axis = 0 if (ext0 >= ext1 and ext0 >= ext2) else (1 if ext1 >= ext2 else 2)
        mid = (s + e) // 2
        for i in range(s, e):
            keys[idx[i]] = pts[idx[i], axis]
        quickselect(keys, idx, s, e, mid)
        stack.append((mid, e))
        stack.append((s, mid))
    w = np.empty_like(pts)
    for i in range(n):
        w[i] = pts[idx[i]]
    return w, idx, starts[:nleaf], ends[:nleaf]


@nb.njit(cache=True)
def _better(m, i, bm, bi, idx):
    # larger distance wins; ties resolve to the lowest original index, as in the naive sampler
    return m > bm or (m == bm and idx[i] < idx[bi])


@nb.njit(cache=True)
def _fps_bucketed(pts, n_samples, first, leaf_size, group_size, ordered):
    if ordered:  # caller promises spatial coherence of consecutive rows: chunk them as leaves
        p, idx = pts, np.arange(pts.shape[0])
        starts = np.arange(0, pts.shape[0], leaf_size)
        ends = np.minimum(starts + leaf_size, pts.shape[0])
    else:
        p, idx, starts, ends = _build_leaves(pts, leaf_size)
    nleaf = starts.shape[0]
    ngroup = (nleaf + group_size - 1) // group_size
    lo = np.empty((nleaf, 3))
    hi = np.empty((nleaf, 3))
    glo = np.full((ngroup, 3), np.inf)
    ghi = np.full((ngroup, 3), -np.inf)
    for lf in range(nleaf):
        g = lf // group_size
        for a in range(3):
            lo[lf, a] = p[starts[lf]:ends[lf], a].min()
            hi[lf, a] = p[starts[lf]:ends[lf], a].max()
            glo[g, a] = min(glo[g, a], lo[lf, a])
            ghi[g, a] = max(ghi[g, a], hi[lf, a])
    mind = np.full(p.shape[0], np.inf)
    leaf_max = np.full(nleaf, np.inf)
    leaf_arg = starts.copy()
    group_max = np.full(ngroup, np.inf)
    group_arg = np.empty(ngroup, np.int64)
    for g in range(ngroup):
        group_arg[g] = starts[g * group_size]
    out = np.empty(n_samples, np.int64)
    cur = 0
    for i in range(p.shape[0]):
        if idx[i] == first:
            cur = i
    for it in range(n_samples):
        out[it] = idx[cur]
        cx, cy, cz = p[cur, 0], p[cur, 1], p[cur, 2]
        for g in range(ngroup):
            if box_d2(glo, ghi, g, cx, cy, cz) >= group_max[g]:
                continue  # no point of this group can get closer to the new sample
            gm, ga = -1.0, group_arg[g]
            for lf in range(g * group_size, min((g + 1) * group_size, nleaf)):
                if box_d2(lo, hi, lf, cx, cy, cz) < leaf_max[lf]:
                    bm, ba = -1.0, starts[lf]
                    for i in range(starts[lf], ends[lf]):
                        ex, ey, ez = p[i, 0] - cx, p[i, 1] - cy, p[i, 2] - cz
                        d = ex * ex + ey * ey + ez * ez
                        if d < mind[i]:
                            mind[i] = d
                        if _better(mind[i], i, bm, ba, idx):
                            bm, ba = mind[i], i
                    leaf_max[lf] = bm
                    leaf_arg[lf] = ba
                if _better(leaf_max[lf], leaf_arg[lf], gm, ga, idx):
                    gm, ga = leaf_max[lf], leaf_arg[lf]
            group_max[g] = gm
            group_arg[g] = ga
        bm, cur = -1.0, group_arg[0]
        for g in range(ngroup):
            if _better(group_max[g], group_arg[g], bm, cur, idx):
                bm, cur = group_max[g], group_arg[g]
    return out


@nb.njit(cache=True)
def _fps_naive(pts, n_samples, first):
    n = pts.shape[0]
    mind = np.full(n, np.inf)
    out = np.empty(n_samples, np.int64)
    cur = first
    for it in range(n_samples):
        out[it] = cur
        cx, cy, cz = pts[cur, 0], pts[cur, 1], pts[cur, 2]
        bm, ba = -1.0, 0
        for i in range(n):
            ex, ey, ez = pts[i, 0] - cx, pts[i, 1] - cy, pts[i, 2] - cz
            d = ex * ex + ey * ey + ez * ez
            if d < mind[i]:
                mind[i] = d
            if mind[i] > bm:
                bm, ba = mind[i], i
        cur = ba
    return out


def _check(points: np.ndarray, n: int) -> np.ndarray:
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (M, 3), got {pts.shape}")
    if n <= 0:
        raise ValueError(f"number of samples must be positive, got {n}")
    if not np.isfinite(pts).all():
        raise ValueError("points contain NaN or inf; drop LiDAR misses before sampling")
    return pts


def farthest_point_sample(points: np.ndarray, n: int, first: int = 0, ordered: bool = False) -> np.ndarray:
    """Indices (n,) of ``n`` farthest-point samples of ``points`` (M, 3), starting at ``first``.

    If ``M < n`` every point is returned first and the rest of the indices repeat earlier samples
    in FPS order (duplicates leave a max-pooled point feature unchanged). ``M == 0`` is an error.
    Same output as :func:`farthest_point_sample_naive`, computed with bucket pruning.

    ``ordered=True`` says consecutive rows are spatially coherent (a LiDAR scan stored column by
    column), so runs of rows serve as buckets and the k-d build is skipped. It changes only speed,
    never the result.
    """
    pts = _check(points, n)
    m = len(pts)
    if m == 0:
        raise ValueError("cannot sample from an empty point set")
    k = min(n, m)
    idx = _fps_bucketed(pts, k, int(first), _LEAF, _GROUP, ordered)
    if k < n:
        idx = np.concatenate([idx, idx[np.arange(n - k) % k]])
    return idx


def farthest_point_sample_naive(points: np.ndarray, n: int, first: int = 0) -> np.ndarray:
    """Reference O(n * M) FPS: same contract as :func:`farthest_point_sample`."""
    pts = _check(points, n)
    if len(pts) == 0:
        raise ValueError("cannot sample from an empty point set")
    k = min(n, len(pts))
    idx = _fps_naive(pts, k, int(first))
    if k < n:
        idx = np.concatenate([idx, idx[np.arange(n - k) % k]])
    return idx
