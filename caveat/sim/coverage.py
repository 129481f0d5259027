"""Ground-truth exploration coverage (docs/design.md, interpretation 2).

Reference set: voxels (default 0.1 m) of free space inside the exploration box and the altitude
band (default 0.5-2.0 m above the floor; in a building of several storeys, from that band of the
lowest floor to that of the highest, the whole volume between) that the UAV's cage can reach. Concretely, let ``C`` be
the 6-connected component, containing the start, of voxels whose centre has clearance >= the cage
radius (where the cage centre can go). The reference is every voxel with a centre outside the
solids (clearance > 0) that lies within one cage radius of ``C``: the space the cage can sweep.

A voxel is observed once a forward-LiDAR beam passes through it or ends in it (the return voxel,
or the voxel at max range for a beam with no return). Coverage = observed reference voxels /
reference voxels, in percent. It is monotone by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from caveat.geometry.voxel import VoxelGrid, mark_segments
from caveat.sim.freespace import FreeSpace


@dataclass
class CoverageReference:
    grid: VoxelGrid
    mask: np.ndarray  # bool (X, Y, Z): the reference voxels
    reachable: np.ndarray  # bool (X, Y, Z): the component C of cage-centre positions
    free: FreeSpace

    @property
    def count(self) -> int:
        return int(self.mask.sum())

    def floor_area(self, floors: list[float], band: tuple[float, float] | None) -> float:
        """The free floor area the reference spans (m2): per storey (floor height in ``floors``), the
        footprint of its voxels in ``band`` above that floor (None: the whole box, one footprint)."""
        g = self.grid
        if band is None:
            return float(self.mask.any(axis=2).sum() * g.voxel ** 2)
        zc = g.origin[2] + (np.arange(g.shape[2]) + 0.5) * g.voxel
        return float(sum(self.mask[:, :, (zc >= f + band[0]) & (zc <= f + band[1])].any(axis=2).sum()
                         for f in floors) * g.voxel ** 2)

    @classmethod
    def build(cls, scene, start: np.ndarray, voxel: float, radius: float,
              z_band: tuple[float, float] | None) -> CoverageReference:
        """Reference set of ``scene`` for a UAV of cage ``radius`` starting at ``start`` (m).

        ``z_band`` is relative to ``scene.floor_z`` (in a building of several storeys, from the band of
        the lowest floor to that of the highest, :meth:`Scene.span`); None uses the full height of the box.
        """
        return cls.from_free(band_space(scene, voxel, radius, z_band), start)

    @classmethod
    def from_free(cls, free: FreeSpace, start: np.ndarray) -> CoverageReference:
        """Reference set from precomputed free space (see :func:`band_space`)."""
        voxel, radius = free.grid.voxel, free.radius
        reach = free.component_at(np.asarray(start, dtype=float))
        if not reach.any():
            raise ValueError(f"start {np.round(start, 3).tolist()} is not in the free space "
                             "(outside the coverage band or box, or too close to a surface)")
        dist_to_reach = ndimage.distance_transform_edt(~reach) * voxel
        mask = (free.clearance > 0) & (dist_to_reach <= radius + 1e-9)
        return cls(free.grid, mask, reach, free)


def band_space(scene, voxel: float, radius: float, z_band: tuple[float, float] | None,
               cap: float | None = None) -> FreeSpace:
    """Free space of the exploration box, limited to ``z_band`` above the floor (None: full box); in a
    building of several storeys, from the band of the lowest to the band of the highest."""
    lo, hi = (np.asarray(b, dtype=float).copy() for b in scene.bounds)
    if z_band is not None:
        lo[2], hi[2] = scene.span(z_band)
    return FreeSpace.compute(scene, lo, hi, voxel, radius, cap=cap)


class CoverageTracker:
    """Accumulates observed voxels from forward-LiDAR scans."""

    def __init__(self, reference: CoverageReference) -> None:
        self.reference = reference
        self.observed = np.zeros(reference.grid.shape, np.uint8)
        self._weight = reference.mask.astype(np.uint8)
        self.seen = 0

    def update(self, origin: np.ndarray, endpoints: np.ndarray) -> int:
        """Mark voxels along beams ``origin`` -> ``endpoints`` (K, 3); returns new reference voxels."""
        gained = mark_segments(self.observed, self.reference.grid, origin, endpoints, self._weight)
        self.seen += gained
        return gained

    @property
    def fraction(self) -> float:
        return self.seen / max(self.reference.count, 1)

    @property
    def percent(self) -> float:
        return 100.0 * self.fraction
