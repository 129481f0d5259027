"""How the labels of demo files compare: ``python docs/studies/v8-second-round/dagger_labels.py DIR [DIR ...]``
(docs/studies/v8-second-round.md). One line per folder of ``*.h5`` demo files.

The labels are training's (:meth:`caveat.data.dataset.SegmentDataset.all_plans`): a step's stored 8-waypoint
plan (``plans``: a DAgger round's whole-plan labels, every step) or, in an expert's demonstrations, its next
8 commands (the steps that have 8 ahead).

- **shift disagreement:** the mean xy distance between waypoints 1-7 of one step's label and waypoints 0-6
  of the next step's: 0 when consecutive labels are one plan followed step by step;
- **reach:** the xy distance from the pose to the label's last waypoint;
- **hover:** the share of steps whose first waypoint is within 0.1 m (xy) of the pose.

Each is given over all steps and over the steps the learner flew (``source`` 2).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import h5py
import numpy as np

from caveat.data.dataset import SegmentDataset, list_episodes


def measures(files: list[Path]) -> dict[str, np.ndarray]:
    shift, reach, first, src, src_next = [], [], [], [], []
    for ep in list_episodes([str(f) for f in files]):
        plans, pose = SegmentDataset([ep]).all_plans()  # (n, 8, 4) labels and their steps' poses
        with h5py.File(ep.file, "r") as f:
            g = f["data"][ep.name]  # files older than ``source`` were all flown by the expert (caveat/data/format.py)
            source = g["source"][:len(plans)] if "source" in g else np.zeros(len(plans), np.uint8)
        shift.append(np.linalg.norm(plans[:-1, 1:, :2] - plans[1:, :-1, :2], axis=-1).mean(-1))
        reach.append(np.linalg.norm(plans[:, -1, :2] - pose[:, :2], axis=-1))
        first.append(np.linalg.norm(plans[:, 0, :2] - pose[:, :2], axis=-1))
        src.append(source)
        src_next.append(source[:-1])
    return {k: np.concatenate(v) for k, v in
            dict(shift=shift, reach=reach, first=first, source=src, shift_source=src_next).items()}


def line(m: dict[str, np.ndarray]) -> str:
    def part(shift, reach, first) -> str:
        return (f"shift disagreement median {np.median(shift):.2f} m, > 1 m on {100 * np.mean(shift > 1.0):.0f} %; "
                f"reach median {np.median(reach):.2f} m; hover {100 * np.mean(first < 0.1):.0f} %")

    out = f"{len(m['reach'])} steps: " + part(m["shift"], m["reach"], m["first"])
    if (m["source"] == 2).any():
        flew = m["source"] == 2
        out += " | learner-flown: " + part(m["shift"][m["shift_source"] == 2], m["reach"][flew], m["first"][flew])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dirs", nargs="+", type=Path, help="folders of demo files")
    for d in ap.parse_args().dirs:
        files = sorted(d.glob("*.h5"))
        if not files:
            raise SystemExit(f"{d}: no demo files (*.h5)")
        print(f"{d}: {line(measures(files))}")


if __name__ == "__main__":
    main()
