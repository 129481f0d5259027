"""Axis-aligned voxel grids and ray traversal.

:class:`VoxelGrid` maps between world coordinates and voxel indices. :func:`mark_segments` walks
each sensor ray through the grid with the Amanatides-Woo 3-D DDA and marks every voxel it passes,
the one holding the endpoint included; it is the kernel behind ground-truth coverage (and the
free-space carving of the expert's map).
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
def _clip_segment(o, e, lo, hi):
    """Parametric [t0, t1] of segment o->e inside box [lo, hi]; t0 > t1 when it misses."""
    t0, t1 = 0.0, 1.0
    for a in range(3):
        d = e[a] - o[a]
        if abs(d) < 1e-12:
            if o[a] < lo[a] or o[a] > hi[a]:
                return 1.0, 0.0
        else:
            ta = (lo[a] - o[a]) / d
            tb = (hi[a] - o[a]) / d
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
    return t0, t1


@nb.njit(cache=True)
def _mark_segments(marks, weight, origin, voxel, o, ends):
    """Mark voxels along segments o -> ends[k] (grid units); return sum of weight over new marks."""
    nx, ny, nz = marks.shape
    lo = np.zeros(3)
    hi = np.array([nx, ny, nz], np.float64) - 1e-9
    og = (o - origin) / voxel
    gained = 0
    e = np.empty(3)
    for k in range(ends.shape[0]):
        for a in range(3):
            e[a] = (ends[k, a] - origin[a]) / voxel
        t0, t1 = _clip_segment(og, e, lo, hi)
        if t0 > t1:
            continue
        sx = og[0] + t0 * (e[0] - og[0])
        sy = og[1] + t0 * (e[1] - og[1])
        sz = og[2] + t0 * (e[2] - og[2])
        dx = (e[0] - og[0]) * (t1 - t0)
        dy = (e[1] - og[1]) * (t1 - t0)
        dz = (e[2] - og[2]) * (t1 - t0)
        ix = min(max(int(math.floor(sx)), 0), nx - 1)
        iy = min(max(int(math.floor(sy)), 0), ny - 1)
        iz = min(max(int(math.floor(sz)), 0), nz - 1)
        stx = 1 if dx > 0 else -1
        sty = 1 if dy > 0 else -1
        stz = 1 if dz > 0 else -1
        big = 1e30
        tdx = abs(1.0 / dx) if dx != 0 else big
        tdy = abs(1.0 / dy) if dy != 0 else big
        tdz = abs(1.0 / dz) if dz != 0 else big
        tmx = ((ix + (stx > 0)) - sx) / dx if dx != 0 else big
        tmy = ((iy + (sty > 0)) - sy) / dy if dy != 0 else big
        tmz = ((iz + (stz > 0)) - sz) / dz if dz != 0 else big
        while True:
            if marks[ix, iy, iz] == 0:
                marks[ix, iy, iz] = 1
                gained += weight[ix, iy, iz]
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
