"""Why does the expert stall? Fly trial 0 of an exploration family to decision STOP and report its target
cluster against the scene's true geometry (docs/studies/vertical-frontiers.md):

    python scripts/frontier_diagnosis.py building_2f_test 1330 [expert.<key>=<value> ...]

Printed: the cluster's size, extent and layers, how many of its cells' unknown face neighbours lie in
each direction, and the distance of the cells and of those neighbours to the nearest true surface
(negative: inside a solid). A cluster whose unknown neighbours all lie inside a solid is a frontier no
look can clear. Then the last ``HISTORY`` decisions (position, target, cluster, path length, bans so far,
known voxels), which show whether the UAV reaches the target's viewpoints at all.
"""

import sys

import numpy as np

from caveat.config import compose_entry, to_object
from caveat.eval.exploration import run_trial
from caveat.expert import explorers
from caveat.geometry.frontier import _N6
from caveat.geometry.occupancy import UNKNOWN
from caveat.sim.registry import make_scene

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
HISTORY = 80


def report(expert, family: str) -> None:
    m, cl = expert.map, expert.frontiers.clusters.get(expert.target[2]) if expert.target else None
    if cl is None:
        print(f"decision {expert.steps}: no target cluster")
        return
    z0, z1 = m.box_layers
    lo, hi = m.center(cl.cells).min(axis=0), m.center(cl.cells).max(axis=0)
    print(f"UAV at {np.round(expert.trace[-1], 2).tolist()}; cluster cells' centres span "
          f"{np.round(lo, 2).tolist()} - {np.round(hi, 2).tolist()} m")
    print(f"decision {expert.steps}: target cluster {cl.id}, {len(cl.cells)} cells in layers "
          f"{np.unique(cl.cells[:, 2]).tolist()}, viewpoint {np.round(expert.target[0], 2).tolist()}")
    unknown, counts = [], {}
    for name, off in zip(DIRECTIONS, _N6, strict=True):
        nb = cl.cells + off
        ok = np.all((nb >= 0) & (nb < m.state.shape), axis=1) & (nb[:, 2] >= z0) & (nb[:, 2] <= z1)
        nb = nb[ok][m.state[tuple(nb[ok].T)] == UNKNOWN]
        counts[name] = len(nb)
        unknown.append(nb)
    print("unknown face neighbours by direction:", counts)
    scene = make_scene(family, 0)
    inside = scene.clearance(m.center(cl.cells), 1.0)
    print("cells' distance to the true surface (m), min / median / max:", np.round(np.quantile(inside, [0, .5, 1]), 3))
    nb = np.unique(np.concatenate(unknown), axis=0)
    if len(nb):
        d = scene.clearance(m.center(nb), 1.0)
        print("their unknown neighbours' distance (m), min / median / max:", np.round(np.quantile(d, [0, .5, 1]), 3))


def main() -> None:
    family, stop, overrides = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    decide = explorers.MapExplorer.decide

    history = []

    def stopping(self, pose):
        waypoint = decide(self, pose)
        t = self.target
        history.append((self.steps, np.round(pose[:3], 2).tolist(), None if t is None else np.round(t[0], 2).tolist(),
                        None if t is None else t[2], round(float(self.info.get("path_length", 0.0)), 1),
                        self.bans, self.known[-1] if self.known else 0))
        del history[:-HISTORY]
        if self.steps == stop:
            report(self, family)
            print("decision, UAV position, target viewpoint, cluster, path length (m), bans so far, known voxels:")
            for row in history:
                print(*row)
            raise SystemExit(0)
        return waypoint

    explorers.MapExplorer.decide = stopping
    cfg = to_object(compose_entry("eval", ["planner=expert", "workers=1", f"env={family}", "budget=scene", *overrides]))
    run_trial(cfg, 0)
    print(f"the trial ended before decision {stop}")


if __name__ == "__main__":
    main()
