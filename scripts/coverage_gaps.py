"""Where is the coverage an expert trial leaves, and why did the expert not go there? Flies trial 0 of a
family with the expert (docs/studies/surface-frontiers.md) and, when the trial ends, reads the
reference voxels no beam observed against the expert's own map:

    python scripts/coverage_gaps.py building_2f_test [expert.<key>=<value> ...] [--save gaps.npz]

Printed: the unobserved reference voxels by the expert map's state there (unknown / free / occupied),
how many of the unknown ones lie behind a return (the TSDF negative: what ``expert.behind_is_solid``,
commit b3e46e4, discounted), by height above the lowest floor and by distance to the true surface; the
largest 26-connected pieces of them with their extent; and the expert's frontier clusters left at the
end (with and without viewpoints). An unobserved voxel unknown to the expert, not behind a return and
next to free space it knows, is a frontier the expert gave up on; one behind a return is one the
discount hid. The clusters
without viewpoints near the largest piece are listed; ``--save`` writes the expert's map (state,
planning grid), the gap and those clusters' cells to an ``.npz`` for a closer look.
"""

import sys

import numpy as np
from scipy import ndimage

from caveat.config import compose_entry, to_object
from caveat.eval import exploration
from caveat.expert import explorers
from caveat.geometry.occupancy import FREE, OCCUPIED, UNKNOWN

last: dict = {}


def report(env, save: str | None = None) -> None:
    expert = last["expert"]
    m, ref, seen = expert.map, env.coverage.reference, env.coverage.observed > 0
    gap = ref.mask & ~seen
    idx = np.argwhere(gap)
    centres = ref.grid.center_of(idx)
    print(f"reference {ref.count} voxels, unobserved {len(idx)} ({100 * len(idx) / ref.count:.2f} %)")
    if not len(idx):
        return
    cell = m.cell(centres)
    inside = np.all(m.grid.index(centres) == cell, axis=1)
    state = m.state[tuple(cell.T)]
    behind = (m.tsdf_weight[tuple(cell.T)] > 0) & (m.tsdf[tuple(cell.T)] < 0) & (state == UNKNOWN)
    print(f"  in the expert's map: {int((~inside).sum())} outside its box; unknown {int((state == UNKNOWN).sum())} "
          f"(behind a return {int(behind.sum())}), free {int((state == FREE).sum())}, "
          f"occupied {int((state == OCCUPIED).sum())}")
    z = centres[:, 2] - env.scene.floor_z
    for lo, hi in ((-1, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 2.5), (2.5, 3.0), (3.0, 4.0), (4.0, 5.0), (5.0, 99)):
        k = (z >= lo) & (z < hi)
        if k.any():
            print(f"  z {lo:4.1f}-{hi:4.1f} m above the lowest floor: {int(k.sum()):6d}")
    d = env.scene.clearance(centres, 1.0)
    for lo, hi in ((0, 0.1), (0.1, 0.2), (0.2, 0.4), (0.4, 1.01)):
        print(f"  {lo:.1f}-{hi:.1f} m from the true surface: {int(((d >= lo) & (d < hi)).sum()):6d}")
    labels, n = ndimage.label(gap, structure=np.ones((3, 3, 3), bool))
    sizes = np.bincount(labels.ravel())[1:]
    print(f"  {n} pieces; the largest:")
    for k in np.argsort(sizes)[::-1][:12]:
        pts = ref.grid.center_of(np.argwhere(labels == k + 1))
        lo, hi = np.round(pts.min(axis=0), 2).tolist(), np.round(pts.max(axis=0), 2).tolist()
        print(f"    {sizes[k]:6d} voxels, {lo} - {hi}")
    clusters = list(expert.frontiers.clusters.values())
    dormant = [c for c in clusters if not c.active]
    print(f"  expert's clusters at the end: {len(clusters)}, of which without viewpoints {len(dormant)} "
          f"({sum(len(c.cells) for c in dormant)} cells); frontier cells {int(expert.frontiers.flags.sum())}")
    biggest = ref.grid.center_of(np.argwhere(labels == np.argmax(sizes) + 1))
    lo, hi = biggest.min(axis=0) - 1.5, biggest.max(axis=0) + 1.5
    near = [c for c in dormant if np.all((c.mean >= lo) & (c.mean <= hi))]
    print(f"  clusters without viewpoints within 1.5 m of the largest piece's box: {len(near)}")
    for c in near:
        pts = m.center(c.cells)
        print(f"    {len(c.cells):5d} cells, mean {np.round(c.mean, 2).tolist()}, "
              f"{np.round(pts.min(axis=0), 2).tolist()} - {np.round(pts.max(axis=0), 2).tolist()}")
    if save:
        np.savez_compressed(save, state=m.state, blocked=m.blocked, hits=m.hits > 0, origin=m.grid.origin,
                            voxel=m.grid.voxel, gap=gap, gap_origin=ref.grid.origin,
                            near=np.concatenate([c.cells for c in near] or [np.zeros((0, 3), np.int64)]))
        print(f"  saved {save}")


def main() -> None:
    args = sys.argv[1:]
    save = args[args.index("--save") + 1] if "--save" in args else None
    if save:
        del args[args.index("--save"):args.index("--save") + 2]
    family, overrides = args[0], args[1:]
    decide = explorers.MapExplorer.decide

    def keeping(self, pose):
        last["expert"] = self
        return decide(self, pose)

    explorers.MapExplorer.decide = keeping
    result = exploration.ExplorationHooks.result

    def reporting(self, reason, trial, env):
        out = result(self, reason, trial, env)
        print(f"trial ended: {reason} at {out['coverage'][-1]:.2f} % after {trial['distance'][-1]:.0f} m")
        report(env, save)
        return out

    exploration.ExplorationHooks.result = reporting
    cfg = to_object(compose_entry("eval", ["planner=expert", "workers=1", f"env={family}", "budget=scene", *overrides]))
    exploration.run_trial(cfg, 0)


if __name__ == "__main__":
    main()
