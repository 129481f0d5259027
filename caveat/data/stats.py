"""The paper's Table I for any demo files: ``python -m caveat.data.stats FILES... [--json]``.

Steps per trajectory (mean, median, standard deviation, minimum, maximum), trajectories per
environment family, total trajectories and steps. Each file is checked first; a file that is not a
valid caveat demo file is reported by name.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter

import h5py
import numpy as np

from caveat.data.format import DemoFormatError, check_file


def dataset_stats(paths: list[str]) -> dict:
    steps: list[int] = []
    families: Counter = Counter()
    for path in paths:
        attrs = check_file(path)
        with h5py.File(path, "r") as f:
            for name in f["data"]:
                g = f["data"][name]
                steps.append(int(g.attrs["num_samples"]))
                families[str(g.attrs.get("env_family", attrs.get("env_family", "?")))] += 1
    if not steps:
        raise DemoFormatError(f"no trajectories in {paths}")
    s = np.asarray(steps)
    return {
        "steps": {"mean": float(s.mean()), "median": float(np.median(s)), "std": float(s.std(ddof=1)) if len(s) > 1
                  else 0.0, "min": int(s.min()), "max": int(s.max())},
        "trajectories": dict(sorted(families.items())),
        "total_trajectories": int(len(s)),
        "total_steps": int(s.sum()),
    }


def format_table(st: dict) -> str:
    left = [("Mean", f"{st['steps']['mean']:.2f}"), ("Median", f"{st['steps']['median']:.2f}"),
            ("Standard deviation", f"{st['steps']['std']:.2f}"), ("Minimum", str(st["steps"]["min"])),
            ("Maximum", str(st["steps"]["max"]))]
    right = list(st["trajectories"].items()) + [("Total", st["total_trajectories"])]
    rows = max(len(left), len(right))
    left += [("", "")] * (rows - len(left))
    right += [("", "")] * (rows - len(right))
    wl = max(len(a) for a, _ in left + [("Trajectory statistic", "")])
    wr = max(len(str(a)) for a, _ in right + [("Environment", "")])
    lines = [f"{'Trajectory statistic':<{wl}}  {'Steps':>8}   {'Environment':<{wr}}  {'Trajectories':>12}",
             "-" * (wl + wr + 28)]
    for (a, b), (c, d) in zip(left, right, strict=True):
        lines.append(f"{a:<{wl}}  {b:>8}   {c!s:<{wr}}  {d!s:>12}")
    lines.append(f"\n{st['total_trajectories']} trajectories, {st['total_steps']} recorded time steps")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m caveat.data.stats", description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="demo files (HDF5)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = ap.parse_args(argv)
    try:
        st = dataset_stats(args.files)
    except (DemoFormatError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(st) if args.json else format_table(st))
    return 0


if __name__ == "__main__":
    sys.exit(main())
