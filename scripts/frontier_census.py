"""Which frontier cells can a look clear? A census of the expert's frontier cells against the scene's true
geometry, and how well rules computed from the map alone tell the two kinds apart
(docs/studies/surface-frontiers.md):

    python scripts/frontier_census.py building_2f_test 300,600 [expert.<key>=<value> ...]

Flies trial 0 of the family with the expert and, at each listed decision, takes every frontier cell of
the clusters that have viewpoints (the cells the expert may fly to). Its truth: a cell is
**solid-backed** when the centre of every unknown face neighbour lies inside a solid (the scene's
clearance below 0: no view can make one of them free), otherwise **open**. (For the generated families:
a mesh's clearance is unsigned, so in a mesh every cell would count as open.) A rule *discounts* unknown
neighbours; a cell stays a frontier while one of its unknown neighbours is not discounted. Printed per
rule: the solid-backed cells still frontiers (want none) and the open cells still frontiers (want all).
The rules:

- ``tsdf``: the neighbour lies behind a LiDAR return (the map's TSDF has a weight there and is negative:
  a beam ended on a surface at most ``expert.tsdf_trunc`` before it); what ``expert.behind_is_solid`` did
  (commit b3e46e4);
- ``tsdf<-v/2``: the same, the TSDF below minus half a voxel;
- ``shadow D``: the neighbour lies within D m past a return along its beam (marked by this script);
- ``plane``: at least 2 of the neighbour's 4 neighbours across the face normal hold returns (a hole in a
  surface hit around it);
- ``hit26``: any of its 26 neighbours holds a return.
"""

import sys
import weakref

import numpy as np

from caveat.config import compose_entry, to_object
from caveat.eval.exploration import run_trial
from caveat.expert import explorers
from caveat.expert.map import ExplorationMap
from caveat.geometry.frontier import _N6, _N26
from caveat.geometry.occupancy import UNKNOWN
from caveat.sim.registry import make_scene

SHADOWS = (0.3, 0.5, 1.0)  # m past a return
LATERAL = {a: [o for o in _N6 if o[a] == 0] for a in range(3)}  # the 4 neighbours across a face's normal
shadow: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # per map: voxels within each depth past a return


def count_hits(m, u: np.ndarray, offsets) -> np.ndarray:
    shape = np.asarray(m.state.shape)
    return sum((m.hits[tuple(np.clip(u + o, 0, shape - 1).T)] > 0).astype(int) for o in offsets)


def discounts(m, u: np.ndarray, axis: int) -> dict[str, np.ndarray]:
    """Per rule: which of the unknown voxels ``u`` (N, 3), neighbours of frontier cells along ``axis``, it
    discounts."""
    idx = tuple(u.T)
    weighted = m.tsdf_weight[idx] > 0
    return {"none": np.zeros(len(u), bool),
            "tsdf": weighted & (m.tsdf[idx] < 0),
            "tsdf<-v/2": weighted & (m.tsdf[idx] < -m.grid.voxel / 2),
            **{f"shadow {d}": shadow[m][d][idx] for d in SHADOWS},
            "plane": count_hits(m, u, LATERAL[axis]) >= 2,
            "hit26": count_hits(m, u, _N26) > 0}


def census(expert, scene) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The truth (``solid``, per cell) and, per rule, which cells stay frontiers."""
    m = expert.map
    z0, z1 = m.box_layers
    shape = np.asarray(m.state.shape)
    cells = np.concatenate([c.cells for c in expert.frontiers.active] or [np.zeros((0, 3), np.int64)])
    has_open = np.zeros(len(cells), bool)
    keep: dict[str, np.ndarray] = {}
    for off in _N6:
        nb = cells + off
        ok = np.all((nb >= 0) & (nb < shape), axis=1) & (nb[:, 2] >= z0) & (nb[:, 2] <= z1)
        ok[ok] = m.state[tuple(nb[ok].T)] == UNKNOWN
        if not ok.any():
            continue
        u = nb[ok]
        has_open[ok] |= scene.clearance(m.center(u), 1.0) >= 0
        for name, d in discounts(m, u, int(np.flatnonzero(off)[0])).items():
            keep.setdefault(name, np.zeros(len(cells), bool))[ok] |= ~d
    return ~has_open, keep


def summarise(solid: np.ndarray, keep: dict[str, np.ndarray]) -> None:
    def share(k, sel):
        return f"{int(k[sel].sum()):>8} ({100 * k[sel].mean() if sel.any() else 0:5.1f} %)"

    print(f"  {len(solid)} frontier cells in clusters with viewpoints: {int(solid.sum())} solid-backed, "
          f"{int((~solid).sum())} open")
    print(f"  {'rule':<11} solid-backed cells still frontier   open cells still frontier")
    for name, k in keep.items():
        print(f"  {name:<11} {share(k, solid)}              {share(k, ~solid)}")


def mark_shadows(integrate):
    def integrating(self, origin, ends, hit):
        if self not in shadow:
            shadow[self] = {d: np.zeros(self.state.shape, bool) for d in SHADOWS}
        marks = shadow[self]
        e = np.asarray(ends, float)[np.asarray(hit, bool)]
        u = e - np.asarray(origin, float)[:3]
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-9)
        v = self.grid.voxel
        for d, mark in marks.items():
            for s in np.arange(v / 4, d + 1e-9, v / 4):
                idx = self.grid.index(e + s * u)
                ok = np.all((idx >= 0) & (idx < self.state.shape), axis=1)
                mark[tuple(idx[ok].T)] = True
        return integrate(self, origin, ends, hit)

    return integrating


def main() -> None:
    family, stops, overrides = sys.argv[1], sorted(int(s) for s in sys.argv[2].split(",")), sys.argv[3:]
    decide = explorers.MapExplorer.decide
    scene = make_scene(family, 0)

    def stopping(self, pose):
        waypoint = decide(self, pose)
        if self.steps in stops:
            print(f"decision {self.steps}: {self.known[-1] if self.known else 0} known voxels")
            summarise(*census(self, scene))
            sys.stdout.flush()
            if self.steps == stops[-1]:
                raise SystemExit(0)
        return waypoint

    explorers.MapExplorer.decide = stopping
    ExplorationMap.integrate = mark_shadows(ExplorationMap.integrate)
    cfg = to_object(compose_entry("eval", ["planner=expert", "workers=1", f"env={family}", "budget=scene", *overrides]))
    run_trial(cfg, 0)
    print(f"the trial ended before decision {stops[-1]}")


if __name__ == "__main__":
    main()
