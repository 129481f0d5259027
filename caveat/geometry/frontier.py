"""Frontier cells and their 26-connected clusters (numba kernels).

A frontier cell is a FREE voxel inside the exploration box with at least one UNKNOWN 6-neighbour
that is also inside the box (FUEL's definition).
"""

from __future__ import annotations

import numba as nb
import numpy as np

_N6 = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], np.int64)
_N4 = _N6[:4].copy()  # horizontal neighbours only: planar (Yamauchi-style) frontiers
_N26 = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)],
                np.int64)


@nb.njit(cache=True)
def update_frontier_flags(state, hits, flags, lo, hi, zlo, zhi, n6):
    """Recompute ``flags`` (bool) inside the index box [lo, hi] (inclusive); the exploration box is
    the whole grid in x, y and layers [zlo, zhi] in z; ``n6`` are the neighbour offsets tested for
    UNKNOWN (the 6 face neighbours, or the 4 horizontal ones). A voxel that holds a LiDAR return
    (``hits`` > 0) is surface, not free space, whatever its log-odds: grazing beams would otherwise
    turn the faces of walls into endless frontiers. Returns the frontier cells in the box."""
    nx, ny, nz = state.shape
    count = 0
    for i in range(max(lo[0], 0), min(hi[0], nx - 1) + 1):
        for j in range(max(lo[1], 0), min(hi[1], ny - 1) + 1):
            for k in range(max(lo[2], zlo), min(hi[2], zhi) + 1):
                f = False
                if state[i, j, k] == 1 and hits[i, j, k] == 0:
                    for m in range(n6.shape[0]):
                        a, b, c = i + n6[m, 0], j + n6[m, 1], k + n6[m, 2]
                        if 0 <= a < nx and 0 <= b < ny and zlo <= c <= zhi and state[a, b, c] == 0:
                            f = True
                            break
                flags[i, j, k] = f
                count += f
    return count


@nb.njit(cache=True)
def grow_clusters(flags, labels, lo, hi, n26, next_label):
    """Region-grow unlabelled frontier cells that have a seed inside [lo, hi] into 26-connected
    clusters, labelling them ``next_label, next_label + 1, ...`` in ``labels`` (-1: unlabelled).

    Returns (cells (M, 3) grouped by cluster, offsets (C + 1,)). Growth may leave the box.
    """
    nx, ny, nz = flags.shape
    cells = np.empty((1024, 3), np.int64)
    offsets = [0]
    n = 0
    lab = next_label
    stack = np.empty((1024, 3), np.int64)
    for i in range(max(lo[0], 0), min(hi[0], nx - 1) + 1):
        for j in range(max(lo[1], 0), min(hi[1], ny - 1) + 1):
            for k in range(max(lo[2], 0), min(hi[2], nz - 1) + 1):
                if not flags[i, j, k] or labels[i, j, k] != -1:
                    continue
                sp = 0
                stack[0, 0], stack[0, 1], stack[0, 2] = i, j, k
                sp = 1
                labels[i, j, k] = lab
                while sp > 0:
                    sp -= 1
                    a, b, c = stack[sp, 0], stack[sp, 1], stack[sp, 2]
                    if n >= cells.shape[0]:
                        bigger = np.empty((2 * cells.shape[0], 3), np.int64)
                        bigger[:n] = cells[:n]
                        cells = bigger
                    cells[n, 0], cells[n, 1], cells[n, 2] = a, b, c
                    n += 1
                    for m in range(26):
                        x, y, z = a + n26[m, 0], b + n26[m, 1], c + n26[m, 2]
                        if 0 <= x < nx and 0 <= y < ny and 0 <= z < nz and flags[x, y, z] and labels[x, y, z] == -1:
                            labels[x, y, z] = lab
                            if sp >= stack.shape[0]:
                                bigger = np.empty((2 * stack.shape[0], 3), np.int64)
                                bigger[:sp] = stack[:sp]
                                stack = bigger
                            stack[sp, 0], stack[sp, 1], stack[sp, 2] = x, y, z
                            sp += 1
                offsets.append(n)
                lab += 1
    return cells[:n].copy(), np.array(offsets, np.int64)


@nb.njit(cache=True)
def _visible(state, a, b):
    """True if every voxel strictly between grid points a and b (voxel units) is FREE."""
    nx, ny, nz = state.shape
    dx, dy, dz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    length = np.sqrt(dx * dx + dy * dy + dz * dz)
    n = max(int(np.ceil(length / 0.5)), 1)
    ia, ja, ka = int(np.floor(a[0])), int(np.floor(a[1])), int(np.floor(a[2]))
    ib, jb, kb = int(np.floor(b[0])), int(np.floor(b[1])), int(np.floor(b[2]))
    for s in range(1, n):
        t = s / n
        i = int(np.floor(a[0] + t * dx))
        j = int(np.floor(a[1] + t * dy))
        k = int(np.floor(a[2] + t * dz))
        if (i == ia and j == ja and k == ka) or (i == ib and j == jb and k == kb):
            continue
        if i < 0 or i >= nx or j < 0 or j >= ny or k < 0 or k >= nz or state[i, j, k] != 1:
            return False
    return True


@nb.njit(cache=True)
def cells_in_view(state, pose, cells, hfov_half, vfov_half, max_range):
    """Which ``cells`` (M, 3) (grid units) a sensor at ``pose`` ``[x, y, z, yaw]`` (grid units, yaw in
    rad) has in plain view: in its field of view, within ``max_range`` (voxels), with a free line of
    sight."""
    out = np.zeros(cells.shape[0], np.bool_)
    px, py, pz, yaw = pose[0], pose[1], pose[2], pose[3]
    for d in range(cells.shape[0]):
        vx, vy, vz = cells[d, 0] - px, cells[d, 1] - py, cells[d, 2] - pz
        h = np.sqrt(vx * vx + vy * vy)
        if h * h + vz * vz > max_range * max_range:
            continue
        da = (np.arctan2(vy, vx) - yaw + np.pi) % (2 * np.pi) - np.pi
        if abs(da) > hfov_half or abs(np.arctan2(vz, h)) > vfov_half:
            continue
        out[d] = _visible(state, cells[d], pose[:3])
    return out


@nb.njit(cache=True)
def viewpoint_coverage(state, cands, cells, hfov_half, vfov_half, max_range):
    """Per candidate (C, 4) ``[x, y, z, yaw]`` (grid units, yaw in rad), how many ``cells`` (D, 3)
    (grid units) it has in plain view (:func:`cells_in_view`)."""
    out = np.zeros(cands.shape[0], np.int64)
    for c in range(cands.shape[0]):
        out[c] = cells_in_view(state, cands[c], cells, hfov_half, vfov_half, max_range).sum()
    return out


@nb.njit(cache=True)
def clear_of_unknown(state, blocked, cells, rxy, rz):
    """Per cell (C, 3) ints: not blocked and no UNKNOWN voxel within +-rxy (x, y) and +-rz (z)."""
    nx, ny, nz = state.shape
    out = np.zeros(cells.shape[0], np.bool_)
    for c in range(cells.shape[0]):
        i, j, k = cells[c, 0], cells[c, 1], cells[c, 2]
        if i < 0 or i >= nx or j < 0 or j >= ny or k < 0 or k >= nz or blocked[i, j, k]:
            continue
        ok = True
        for a in range(max(i - rxy, 0), min(i + rxy, nx - 1) + 1):
            for b in range(max(j - rxy, 0), min(j + rxy, ny - 1) + 1):
                for z in range(max(k - rz, 0), min(k + rz, nz - 1) + 1):
                    if state[a, b, z] == 0:
                        ok = False
                        break
                if not ok:
                    break
            if not ok:
                break
        out[c] = ok
    return out
