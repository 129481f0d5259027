"""The expert's voxel map: log-odds occupancy and a TSDF from the forward LiDAR, plus the planning grid.

The map covers the exploration box (the scene bounds in x and y, the floor to ``box_z[1] + 0.5`` m
in z; in a building of several storeys, up to that above the highest floor), which the expert is
given like FUEL's user-set bounding box; it never reads the scene's geometry. The *planning* grid
``blocked`` is what paths, viewpoints and commands are checked against: a voxel is blocked when it
lies within ``inflate`` of an occupied voxel or within as many voxels of the grid's x/y faces (the
generated scenes' outer walls have their faces on the box's sides, and where a side is a voxel face
their returns fall outside the grid), within ``unknown_margin`` of an unknown one (UNKNOWN
is never free for planning), or outside the flight band ``plan_z``. Occupied, for planning, also
covers every voxel that ever held a LiDAR return: returns are samples of the true surface, while a
miss only says that a beam crossed part of the voxel, so grazing beams must not erase the edge of a
wall from the planner's view. Both grids are updated incrementally inside the box each scan touched.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from caveat.expert.configuration import ExpertConfig
from caveat.geometry.occupancy import FREE, OCCUPIED, UNKNOWN, integrate_scan
from caveat.geometry.voxel import VoxelGrid


def dilate_cube(mask: np.ndarray, k: int) -> np.ndarray:
    """Binary dilation of a 3-D mask by the (2k+1)^3 cube, outside the array counting as False.

    The cube is separable: three 1-D running maxima (scipy's ``maximum_filter1d``, amortised O(1) per
    voxel whatever k) give the same mask as ``ndimage.binary_dilation(mask, np.ones((2k+1,)*3))`` at
    a fraction of its cost (``python -m caveat.bench expert``)."""
    out = np.asarray(mask, bool).view(np.uint8)
    for axis in range(mask.ndim):
        out = ndimage.maximum_filter1d(out, 2 * k + 1, axis=axis, mode="constant", cval=0)
    return out.view(bool)


class ExplorationMap:
    """Voxel map of one episode, world frame (m)."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, floor_z: float, cfg: ExpertConfig,
                 top_floor_z: float | None = None) -> None:
        self.cfg = cfg
        self.floor_z = float(floor_z)
        # a building of several storeys: the box and the band reach from the lowest floor's to the highest's
        self.top_floor_z = self.floor_z if top_floor_z is None else float(top_floor_z)
        top = min(float(hi[2]), self.top_floor_z + cfg.box_z[1] + 0.5)
        self.grid = VoxelGrid.covering(np.array([lo[0], lo[1], self.floor_z]), np.array([hi[0], hi[1], top]),
                                       cfg.voxel)
        shape = self.grid.shape
        self.state = np.zeros(shape, np.uint8)
        self.logodds = np.zeros(shape, np.float32)
        self.tsdf = np.zeros(shape, np.float32)
        self.tsdf_weight = np.zeros(shape, np.float32)
        self.hits = np.zeros(shape, np.uint16)  # LiDAR returns per voxel
        self.hit_lo = np.full(shape + (3,), np.inf, np.float32)  # bounding box of those returns
        self.hit_hi = np.full(shape + (3,), -np.inf, np.float32)
        self.blocked = np.ones(shape, bool)
        self.occ_blocked = np.zeros(shape, bool)  # the occupied part of ``blocked`` (inflation, box sides, band)
        self._pending = np.zeros(shape, np.uint8)
        self._touched = np.zeros(max(200_000, self.grid.size // 4), np.int64)
        v = cfg.voxel
        # blocking the k voxels (Chebyshev) around an occupied one keeps *every point* of an unblocked
        # voxel at least k * v from it: paths, shortcuts and commands may lie anywhere in free voxels
        self.k_occ = max(0, math.ceil(cfg.inflate / v - 1e-9))
        self.k_unk = max(0, math.ceil(cfg.unknown_margin / v - 1e-9))
        self.plan_band = (self.floor_z + cfg.plan_z[0], self.top_floor_z + cfg.plan_z[1])  # absolute z (m)
        self.plan_layers = (self.layer(self.plan_band[0]), self.layer(self.plan_band[1]))
        self.box_layers = (self.layer(self.floor_z + cfg.box_z[0]), self.layer(self.top_floor_z + cfg.box_z[1]))
        # two storeys whose flight bands do not overlap: the tour's cost grid has a layer per band and one
        # between them (MapExplorer.coarse_free); band_gap is (top of the lower band, bottom of the upper)
        self.band_gap = (self.floor_z + cfg.plan_z[1], self.top_floor_z + cfg.plan_z[0])
        self.storey_layers = self.layer(self.band_gap[1]) > self.layer(self.band_gap[0]) + 1

    # -- coordinates -----------------------------------------------------------------------------
    def layer(self, z: float) -> int:
        return int(np.clip(np.floor((z - self.grid.origin[2]) / self.grid.voxel), 0, self.grid.shape[2] - 1))

    def cell(self, p: np.ndarray) -> np.ndarray:
        return np.clip(self.grid.index(p), 0, np.asarray(self.grid.shape) - 1)

    def center(self, idx: np.ndarray) -> np.ndarray:
        return self.grid.center_of(idx)

    def to_grid(self, p: np.ndarray) -> np.ndarray:
        """World points -> continuous grid coordinates (voxel units)."""
        return (np.asarray(p, dtype=float) - self.grid.origin) / self.grid.voxel

    # -- updates ---------------------------------------------------------------------------------
    def integrate(self, origin: np.ndarray, ends: np.ndarray, hit: np.ndarray):
        """Carve one scan into the map; returns the touched index box (lo, hi) or None."""
        c = self.cfg
        box = integrate_scan(self.state, self.logodds, self.tsdf, self.tsdf_weight, self.hits, self.hit_lo,
                             self.hit_hi, self._pending, self._touched,
                             self.grid, origin, ends, hit, p_first=c.p_first, p_hit=c.p_hit, p_miss=c.p_miss,
                             p_min=c.p_min, p_max=c.p_max, p_occ=c.p_occ, trunc=c.tsdf_trunc)
        if box is not None:
            self._update_blocked(*box)
        return box

    def _update_blocked(self, lo: np.ndarray, hi: np.ndarray) -> None:
        k = max(self.k_occ, self.k_unk)
        shape = np.asarray(self.grid.shape)
        out_lo, out_hi = np.maximum(lo - k, 0), np.minimum(hi + k, shape - 1)
        in_lo, in_hi = np.maximum(out_lo - k, 0), np.minimum(out_hi + k, shape - 1)
        sl_in = tuple(slice(a, b + 1) for a, b in zip(in_lo, in_hi, strict=True))
        st = self.state[sl_in]
        # a voxel that ever held a return holds a piece of surface: misses only say part of it is free
        occ, unk = (st == OCCUPIED) | (self.hits[sl_in] > 0), st == UNKNOWN
        if self.k_occ:
            occ = dilate_cube(occ, self.k_occ)
        if self.k_unk:
            unk = dilate_cube(unk, self.k_unk)
        z0, z1 = self.plan_layers
        zz = np.arange(in_lo[2], in_hi[2] + 1)
        occ |= ((zz < z0) | (zz > z1))[None, None, :]
        if self.k_occ:  # the grid's x/y faces are walls: a wall whose face lies on the box's side is not in the map
            xx, yy = np.arange(in_lo[0], in_hi[0] + 1), np.arange(in_lo[1], in_hi[1] + 1)
            occ |= ((xx < self.k_occ) | (xx >= shape[0] - self.k_occ))[:, None, None]
            occ |= ((yy < self.k_occ) | (yy >= shape[1] - self.k_occ))[None, :, None]
        rel = tuple(slice(a - b, c - b + 1) for a, b, c in zip(out_lo, in_lo, out_hi, strict=True))
        out = tuple(slice(a, b + 1) for a, b in zip(out_lo, out_hi, strict=True))
        self.occ_blocked[out] = occ[rel]
        self.blocked[out] = (occ | unk)[rel]

    # -- queries ---------------------------------------------------------------------------------
    def clearance(self, points: np.ndarray, reach: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """Distances (m) from points (P, 3) to the nearest known surface (the returns' bounding box in
        each voxel) and to the nearest unknown voxel, capped at ``reach``."""
        from caveat.geometry.occupancy import surface_clearance

        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        k = max(1, math.ceil(reach / self.grid.voxel))
        return surface_clearance(pts, self.state, self.hits, self.hit_lo, self.hit_hi,
                                 self.grid.origin.astype(np.float64), float(self.grid.voxel), k)

    def free(self) -> np.ndarray:
        return self.state == FREE

    def occupied(self) -> np.ndarray:
        return self.state == OCCUPIED
