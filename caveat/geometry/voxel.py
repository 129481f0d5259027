"""Axis-aligned voxel grids and ray traversal.

:class:`VoxelGrid` maps between world coordinates and voxel indices. ``_walk`` is the Amanatides-Woo
3-D DDA shared by every ray kernel; :func:`mark_segments` uses it to mark every voxel a sensor beam
passes, the one holding the endpoint included (ground-truth coverage), and
:mod:`caveat.geometry.occupancy` to carve the expert's map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class VoxelGrid:
    """A grid of ``shape`` voxels of edge ``voxel`` (m); voxel (0, 0, 0) has its corner at ``origin``."""

    origin: np.ndarray
    voxel: float
    shape: tuple[int, int, int]

    @classmethod
    def covering(cls, lo: np.ndarray, hi: np.ndarray, voxel: float) -> VoxelGrid:
        """The smallest grid of ``voxel`` edge covering the box [lo, hi]."""
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        if voxel <= 0:
            raise ValueError(f"voxel size must be positive, got {voxel}")
        if np.any(hi <= lo):
            raise ValueError(f"empty box: lo={lo}, hi={hi}")
        shape = tuple(int(s) for s in np.maximum(np.ceil((hi - lo) / voxel - 1e-9), 1))
        return cls(lo.copy(), float(voxel), shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def centers(self) -> np.ndarray:
        """World coordinates of all voxel centres, shape (*shape, 3)."""
        axes = [self.origin[a] + (np.arange(self.shape[a]) + 0.5) * self.voxel for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def index(self, points: np.ndarray) -> np.ndarray:
        """Integer voxel indices (..., 3) of world points (may fall outside the grid)."""
        return np.floor((np.asarray(points) - self.origin) / self.voxel).astype(np.int64)

    def contains(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx)
        return np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)

    def center_of(self, idx: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(idx) + 0.5) * self.voxel


@nb.njit(cache=True)
def _clip(o, e, nx, ny, nz):
    t0, t1 = 0.0, 1.0
    hi = (nx - 1e-9, ny - 1e-9, nz - 1e-9)
    for a in range(3):
        d = e[a] - o[a]
        if abs(d) < 1e-12:
            if o[a] < 0.0 or o[a] > hi[a]:
                return 1.0, 0.0
        else:
            ta, tb = (0.0 - o[a]) / d, (hi[a] - o[a]) / d
            if ta > tb:
                ta, tb = tb, ta
            t0, t1 = max(t0, ta), min(t1, tb)
    return t0, t1


@nb.njit(cache=True)
def _walk(o, e, nx, ny, nz, out):
    """Amanatides-Woo walk: the voxels crossed by segment o -> e (grid units), in order, as flat indices
    into ``out``; returns their number. The voxel holding e is last when e lies inside the grid."""
    t0, t1 = _clip(o, e, nx, ny, nz)
    if t0 > t1:
        return 0
    sx, sy, sz = o[0] + t0 * (e[0] - o[0]), o[1] + t0 * (e[1] - o[1]), o[2] + t0 * (e[2] - o[2])
    dx, dy, dz = (e[0] - o[0]) * (t1 - t0), (e[1] - o[1]) * (t1 - t0), (e[2] - o[2]) * (t1 - t0)
    ix = min(max(int(math.floor(sx)), 0), nx - 1)
    iy = min(max(int(math.floor(sy)), 0), ny - 1)
    iz = min(max(int(math.floor(sz)), 0), nz - 1)
    stx, sty, stz = (1 if dx > 0 else -1), (1 if dy > 0 else -1), (1 if dz > 0 else -1)
    big = 1e30
    tdx = abs(1.0 / dx) if dx != 0 else big
    tdy = abs(1.0 / dy) if dy != 0 else big
    tdz = abs(1.0 / dz) if dz != 0 else big
    tmx = ((ix + (stx > 0)) - sx) / dx if dx != 0 else big
    tmy = ((iy + (sty > 0)) - sy) / dy if dy != 0 else big
    tmz = ((iz + (stz > 0)) - sz) / dz if dz != 0 else big
    n = 0
    while n < out.shape[0]:
        out[n] = (ix * ny + iy) * nz + iz
        n += 1
        if tmx <= tmy and tmx <= tmz:
            if tmx > 1.0:
                break
            ix += stx
            tmx += tdx
            if ix < 0 or ix >= nx:
                break
        elif tmy <= tmz:
            if tmy > 1.0:
                break
            iy += sty
            tmy += tdy
            if iy < 0 or iy >= ny:
                break
        else:
            if tmz > 1.0:
                break
            iz += stz
            tmz += tdz
            if iz < 0 or iz >= nz:
                break
    return n


@nb.njit(cache=True)
def _mark_segments(marks, weight, origin, voxel, o, ends):
    """Mark voxels along segments o -> ends[k] (world); return the summed weight of new marks."""
    nx, ny, nz = marks.shape
    flat_m = marks.ravel()
    flat_w = weight.ravel()
    og = (o - origin) / voxel
    e = np.empty(3)
    buf = np.empty(4 * (nx + ny + nz) + 8, np.int64)
    gained = 0
    for k in range(ends.shape[0]):
        for a in range(3):
            e[a] = (ends[k, a] - origin[a]) / voxel
        n = _walk(og, e, nx, ny, nz, buf)
        for i in range(n):
            v = buf[i]
            if flat_m[v] == 0:
                flat_m[v] = 1
                gained += flat_w[v]
    return gained


def mark_segments(marks: np.ndarray, grid: VoxelGrid, origin: np.ndarray, ends: np.ndarray,
                  weight: np.ndarray | None = None) -> int:
    """Mark (set to 1) every voxel of ``marks`` crossed by a segment ``origin`` -> ``ends[k]``.

    ``marks`` is a uint8 array of ``grid.shape``, updated in place. Returns the number of newly
    marked voxels, each counted with its ``weight`` (a uint8 array of the same shape, e.g. the
    coverage reference mask); with no weight every new voxel counts 1.
    """
    if marks.dtype != np.uint8 or marks.shape != grid.shape:
        raise ValueError(f"marks must be uint8 of shape {grid.shape}, got {marks.dtype} {marks.shape}")
    if weight is None:
        weight = np.ones(grid.shape, np.uint8)
    elif weight.dtype != np.uint8 or weight.shape != grid.shape:
        raise ValueError(f"weight must be uint8 of shape {grid.shape}, got {weight.dtype} {weight.shape}")
    ends = np.ascontiguousarray(np.asarray(ends, dtype=np.float64).reshape(-1, 3))
    return int(_mark_segments(marks, weight, grid.origin.astype(np.float64), float(grid.voxel),
                              np.asarray(origin, dtype=np.float64), ends))
