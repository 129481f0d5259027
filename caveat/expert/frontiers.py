"""Frontier clusters and their viewpoints, maintained incrementally (FUEL's frontier finder).

After each scan, inside the box it touched: clusters that overlap the box and lost a cell are
deleted; frontier cells not in a cluster are region-grown (26-connected) from seeds in the box
grown by (1, 1, 0.5) m; clusters below ``cluster_min`` cells are dropped; clusters wider than
``cluster_size_xy`` are split along the first principal axis of their xy spread, recursively.
Each new cluster gets viewpoints: candidates on rings around its mean at its mean height, yaw
toward its downsampled cells, kept if they see at least ``vp_min_coverage`` of those cells through
free space; the ``vp_top`` best are stored. A cluster without viewpoints is *dormant*: kept (so
it is not regrown every step), never planned for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from caveat.expert.configuration import ExpertConfig
from caveat.expert.map import ExplorationMap
from caveat.geometry.frontier import (
    _N4,
    _N6,
    _N26,
    clear_of_unknown,
    grow_clusters,
    update_frontier_flags,
    viewpoint_coverage,
)
from caveat.sim.configuration import ForwardLidarConfig


@dataclass
class Cluster:
    id: int
    cells: np.ndarray  # (M, 3) voxel indices
    mean: np.ndarray  # (3,) world
    down: np.ndarray  # (D, 3) world, downsampled cells
    lo: np.ndarray  # (3,) index box
    hi: np.ndarray
    viewpoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (V, 4) [x, y, z, yaw] world
    coverage: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def active(self) -> bool:
        return len(self.viewpoints) > 0


def _split(cells: np.ndarray, grid, max_xy: float, ds: int) -> list[np.ndarray]:
    pts = grid.center_of(cells)
    down = _downsample(cells, grid, ds)
    mean = pts.mean(axis=0)
    if len(cells) < 2 or np.linalg.norm(down[:, :2] - mean[:2], axis=1).max() <= max_xy:
        return [cells]
    xy = pts[:, :2] - mean[:2]
    w, v = np.linalg.eigh(xy.T @ xy)
    side = xy @ v[:, np.argmax(w)] >= 0
    if side.all() or not side.any():
        return [cells]
    return _split(cells[side], grid, max_xy, ds) + _split(cells[~side], grid, max_xy, ds)


def _downsample(cells: np.ndarray, grid, ds: int) -> np.ndarray:
    keys = cells // ds
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    pts = grid.center_of(cells)
    sums = np.zeros((inv.max() + 1, 3))
    np.add.at(sums, inv, pts)
    return sums / np.bincount(inv)[:, None]


class FrontierManager:
    """Frontier clusters of an :class:`ExplorationMap`."""

    def __init__(self, emap: ExplorationMap, cfg: ExpertConfig, forward: ForwardLidarConfig,
                 planar: bool = False) -> None:
        self.map, self.cfg, self.forward = emap, cfg, forward
        self.neighbours = _N4 if planar else _N6  # planar: unknown only counts beside a cell, not above/below
        shape = emap.grid.shape
        self.flags = np.zeros(shape, bool)
        self.labels = np.full(shape, -1, np.int32)
        self.clusters: dict[int, Cluster] = {}
        self._next = 0
        self.visited: list[np.ndarray] = []  # poses the expert reached: their viewpoints are spent

    @property
    def active(self) -> list[Cluster]:
        return [c for c in self.clusters.values() if c.active]

    def update(self, box) -> None:
        """Incremental update after a scan touched the index box ``(lo, hi)``."""
        if box is None:
            return
        m, g = self.map, self.map.grid
        lo, hi = np.asarray(box[0]) - 1, np.asarray(box[1]) + 1
        z0, z1 = m.box_layers
        update_frontier_flags(m.state, m.hits, self.flags, lo, hi, z0, z1, self.neighbours)
        released = []
        for cid, c in list(self.clusters.items()):
            if np.any(c.hi < lo) or np.any(c.lo > hi):
                continue
            if not self.flags[c.cells[:, 0], c.cells[:, 1], c.cells[:, 2]].all():
                self.labels[c.cells[:, 0], c.cells[:, 1], c.cells[:, 2]] = -1
                released.append(c.cells)
                del self.clusters[cid]
        grow = np.array([1.0, 1.0, 0.5]) / g.voxel
        s_lo, s_hi = np.floor(lo - grow).astype(np.int64), np.ceil(hi + grow).astype(np.int64)
        found = [grow_clusters(self.flags, self.labels, s_lo, s_hi, _N26, self._next)]
        if released:  # still-frontier cells of deleted clusters outside the search box must not be orphaned
            allc = np.concatenate(released)
            found.append(grow_clusters(self.flags, self.labels, allc.min(axis=0), allc.max(axis=0), _N26,
                                       self._next + 10**6))
        for cells, offsets in found:
            for a, b in zip(offsets[:-1], offsets[1:], strict=True):
                self._add(cells[a:b])

    def rescue(self, reach: float = 1.0, unknown_share: float = 0.3) -> int:
        """When no cluster is left to plan for, let frontier fragments below ``cluster_min`` (a doorway
        seen at a grazing angle, say) become clusters too, down to a fifth of that size, if they face
        much unknown space: at least ``unknown_share`` of the box band within ``reach`` m of them is
        unknown (a fragment beside a crate faces little). Returns the number of new clusters. FUEL
        would stop here (its issue #37)."""
        m = self.map
        lo = np.zeros(3, np.int64)
        hi = np.asarray(m.grid.shape, np.int64) - 1
        cells, offsets = grow_clusters(self.flags, self.labels, lo, hi, _N26, self._next)
        before = len(self.clusters)
        z0, z1 = m.box_layers
        k = max(1, round(reach / m.grid.voxel))
        for a, b in zip(offsets[:-1], offsets[1:], strict=True):
            part = cells[a:b]
            c = part.mean(axis=0).round().astype(np.int64)
            box = m.state[max(c[0] - k, 0):c[0] + k + 1, max(c[1] - k, 0):c[1] + k + 1, z0:z1 + 1]
            if (box == 0).mean() >= unknown_share:
                self._add(part, min_cells=max(8, self.cfg.cluster_min // 5))
            else:
                self.labels[part[:, 0], part[:, 1], part[:, 2]] = -1
        return len(self.clusters) - before

    def revive(self) -> int:
        """Recompute the viewpoints of every dormant cluster (one with none): they were computed when the
        cluster last changed, on the map as it was then, and the space around a cluster can become known
        since (the room in front of a door it is seen through) while its cells stay the same. Returns
        the number of clusters that got viewpoints."""
        revived = 0
        for cl in self.clusters.values():
            if not len(cl.viewpoints):
                self._viewpoints(cl)
                revived += int(len(cl.viewpoints) > 0)
        return revived

    def _add(self, cells: np.ndarray, min_cells: int | None = None) -> None:
        c, g = self.cfg, self.map.grid
        min_cells = c.cluster_min if min_cells is None else min_cells
        self.labels[cells[:, 0], cells[:, 1], cells[:, 2]] = -1
        if len(cells) < min_cells:
            return  # too small to plan for; regrown when the map changes around it
        for part in _split(cells, g, c.cluster_size_xy, c.down_sample):
            if len(part) < max(4, min_cells // 4):
                continue
            cid = self._next
            self._next += 1
            cl = Cluster(cid, part, g.center_of(part).mean(axis=0), _downsample(part, g, c.down_sample),
                         part.min(axis=0), part.max(axis=0))
            self.labels[part[:, 0], part[:, 1], part[:, 2]] = cid
            self._viewpoints(cl)
            self.clusters[cid] = cl

    def _viewpoints(self, cl: Cluster) -> None:
        c, m = self.cfg, self.map
        band = (m.plan_band[0] + 0.1, m.plan_band[1] - 0.1)
        z = float(np.clip(cl.mean[2], *band))
        phi = np.arange(c.vp_bearings) * 2 * math.pi / c.vp_bearings
        pts = np.concatenate([np.stack([cl.mean[0] + r * np.cos(phi), cl.mean[1] + r * np.sin(phi),
                                        np.full_like(phi, z)], -1) for r in c.vp_radii])
        self._score_viewpoints(cl, pts)

    def _score_viewpoints(self, cl: Cluster, pts: np.ndarray) -> None:
        """The cluster's viewpoints among the candidate positions ``pts`` (N, 3): free, clear of unknown
        space, not spent, seeing at least ``vp_min_coverage`` of its cells; the best ``vp_top``."""
        c, m = self.cfg, self.map
        g = m.grid
        idx = g.index(pts)
        inside = g.contains(idx)
        pts, idx = pts[inside], idx[inside]
        rxy = max(1, round(0.2 / g.voxel))
        ok = clear_of_unknown(m.state, m.blocked, idx, rxy, max(1, round(0.1 / g.voxel)))
        for v in self.visited:
            ok &= np.linalg.norm(pts - v[:3], axis=1) > 0.3
        pts = pts[ok]
        if len(pts) == 0:
            cl.viewpoints, cl.coverage = np.zeros((0, 4)), np.zeros(0, np.int64)
            return
        rel = cl.down[None, :, :2] - pts[:, None, :2]
        yaw = np.arctan2(np.sin(np.arctan2(rel[..., 1], rel[..., 0])).mean(1),
                         np.cos(np.arctan2(rel[..., 1], rel[..., 0])).mean(1))
        cands = np.concatenate([m.to_grid(pts), yaw[:, None]], axis=1)
        cov = viewpoint_coverage(m.state, cands, m.to_grid(cl.down), math.radians(self.forward.hfov_deg) / 2,
                                 math.radians(self.forward.vfov_deg) / 2, c.vp_range / g.voxel)
        keep = cov >= min(c.vp_min_coverage, len(cl.down))
        order = np.argsort(-cov[keep], kind="stable")[: c.vp_top]
        cl.viewpoints = np.concatenate([pts[keep], yaw[keep, None]], axis=1)[order]
        cl.coverage = cov[keep][order]

    def spend(self, pose: np.ndarray) -> None:
        """The expert reached ``pose``: viewpoints near it are used up (the clusters they serve remain
        only if the view did not clear them)."""
        self.visited.append(np.asarray(pose, dtype=float).copy())
        for cl in self.clusters.values():
            if len(cl.viewpoints):
                far = np.linalg.norm(cl.viewpoints[:, :3] - pose[:3], axis=1) > 0.3
                cl.viewpoints, cl.coverage = cl.viewpoints[far], cl.coverage[far]
