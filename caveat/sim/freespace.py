"""Free space of a scene on a voxel grid: clearance, reachability, feasible starts.

The grid samples the exact distance field of the scene (:meth:`Scene.clearance`) at voxel
centres. A voxel is *free for the UAV* when its centre is at least ``radius`` from every surface
(the UAV's cage sphere fits there); the *reachable* set is the 6-connected component of free
voxels that contains the start. Scene generators use it to prove connectivity, the coverage
metric uses it to define its reference set, and environments use it to draw feasible starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from caveat.geometry.voxel import VoxelGrid

MAX_VOXELS = 40_000_000  # about 1 GB of centres and clearances


@dataclass
class FreeSpace:
    """Clearance sampled on ``grid`` (m, clipped at ``cap``) and the UAV-free mask for ``radius``."""

    grid: VoxelGrid
    clearance: np.ndarray
    radius: float
    cap: float

    @classmethod
    def compute(cls, scene, lo: np.ndarray, hi: np.ndarray, voxel: float, radius: float,
                cap: float | None = None) -> FreeSpace:
        grid = VoxelGrid.covering(lo, hi, voxel)
        if grid.size > MAX_VOXELS:
            ext = np.round(np.asarray(hi) - np.asarray(lo), 2).tolist()
            raise ValueError(f"a {ext} m box at {voxel} m voxels needs {grid.size:,} voxels (limit {MAX_VOXELS:,}); "
                             "check the scene units (env.mesh.scale), crop it (env.mesh.bbox), or use coarser "
                             "voxels (coverage.voxel) or a height band (coverage.z_band)")
        cap = float(radius + 2 * voxel if cap is None else cap)
        clearance = scene.clearance(grid.centers().reshape(-1, 3), cap=cap).reshape(grid.shape)
        return cls(grid, clearance.astype(np.float32), float(radius), cap)

    @property
    def free(self) -> np.ndarray:
        """Voxels whose centre fits the UAV sphere."""
        return self.clearance >= self.radius

    def components(self) -> tuple[np.ndarray, int]:
        """6-connected components of the UAV-free voxels: (labels, count)."""
        labels, n = ndimage.label(self.free)
        return labels, int(n)

    def component_at(self, point: np.ndarray) -> np.ndarray:
        """Boolean mask of the free component containing ``point`` (empty if it is not free)."""
        labels, _ = self.components()
        idx = self.grid.index(point)
        if not self.grid.contains(idx):
            return np.zeros(self.grid.shape, bool)
        lab = labels[tuple(idx)]
        if lab == 0:
            return np.zeros(self.grid.shape, bool)
        return labels == lab

    def largest_component(self) -> np.ndarray:
        labels, n = self.components()
        if n == 0:
            return np.zeros(self.grid.shape, bool)
        sizes = np.bincount(labels.ravel())[1:]
        return labels == (1 + int(np.argmax(sizes)))

    def sample_start(self, rng: np.random.Generator, z: float, margin: float,
                     region: np.ndarray | None = None) -> tuple[float, float, float, float]:
        """A start ``(x, y, z, yaw)`` with clearance >= radius + margin on the layer nearest ``z``.

        ``region`` restricts the choice (e.g. to one component); default: the largest component.
        """
        cand = self.start_cells(z, margin, region)
        if len(cand) == 0:
            need = self.radius + margin + 0.5 * self.grid.voxel
            raise RuntimeError(f"no feasible start: no voxel at z~{z:.2f} m has clearance >= {need:.2f} m")
        c = cand[rng.integers(len(cand))]
        return float(c[0]), float(c[1]), float(z), float(rng.uniform(-np.pi, np.pi))

    def start_cells(self, z: float, margin: float, region: np.ndarray | None = None) -> np.ndarray:
        """Centres (M, 3) of the voxels on the layer nearest ``z`` (inside ``region``, default the largest
        component) where a start at height ``z`` has clearance >= radius + margin."""
        region = self.largest_component() if region is None else region
        k = int(np.clip(np.floor((z - self.grid.origin[2]) / self.grid.voxel), 0, self.grid.shape[2] - 1))
        # the start is the voxel centre moved up to half a voxel to height z: the clearance bound must
        # hold there too (the distance field is 1-Lipschitz)
        need = self.radius + margin + 0.5 * self.grid.voxel
        if self.cap < need:
            raise ValueError(f"free space computed with cap {self.cap} m cannot certify {need:.2f} m of clearance")
        ij = np.argwhere(region[:, :, k] & (self.clearance[:, :, k] >= need))
        return self.grid.center_of(np.column_stack([ij, np.full(len(ij), k)]))
