"""Every candidate policy of issue 12 on one yardstick: A_test's and B_test's layouts 0-4 (20 trials
each), the one set that every candidate flew (docs/studies/candidates.md).

``python docs/studies/candidates/candidates.py OUT.png --against LABEL --expert B_DIR@expert A_DIR@expert
NAME=WHAT:B_DIR[@VARIANT]:A_DIR[@VARIANT] ...``

For each candidate it prints one markdown row: its mean AUC on each family; its paired difference to
the candidate named by ``--against`` over the 40 trials (95 % bootstrap CI, :func:`caveat.eval.report.
pair_runs`); and its paired gap to the expert per family, the quantities the issue's targets are set
on (B_test within 15 AUC points, A_test within 5). The plot puts each candidate at its two gaps (the
``--against`` one with its CIs) and shades the target region.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from caveat.errors import DataNotFoundError
from caveat.eval.report import pair_runs

TRIALS = "trials"  # the study's CIs resampled trials alone (before the cluster bootstrap): kept so it reproduces

TARGET_B, TARGET_A = -15.0, -5.0  # AUC points from the expert (issue 12)


def spec(folder: str) -> str:
    """``DIR@VARIANT`` (this script's form, as v1-larger-budget/data_curve.py's) -> ``DIR:VARIANT`` (pair_runs')."""
    d, _, v = folder.partition("@")
    return f"{d}:{v}" if v else d


def mean_auc(folder: str) -> float:
    import json

    d, _, v = folder.partition("@")
    summary = json.loads((Path(d) / "summary.json").read_text())
    return float(np.mean(summary["variants"][v or "caveat"]["auc_per_trial"]))


def fmt(p: dict) -> str:
    lo, hi = p["ci95"]
    return f"{p['mean_diff']:+.1f} [{lo:+.1f}, {hi:+.1f}]"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", help="the plot (PNG)")
    ap.add_argument("candidates", nargs="+", help="NAME=WHAT:B_DIR[@VARIANT]:A_DIR[@VARIANT]")
    ap.add_argument("--against", required=True, help="the NAME every candidate is paired with")
    ap.add_argument("--expert", nargs=2, required=True, metavar=("B_DIR@VARIANT", "A_DIR@VARIANT"))
    a = ap.parse_args()
    rows = []
    for c in a.candidates:
        head, sep1, rest = c.partition(":")
        b, sep2, af = rest.partition(":")
        name, _, what = head.partition("=")
        if not (sep1 and sep2 and name and b and af):
            print(f"error: candidate {c!r} is not NAME=WHAT:B_DIR[@VARIANT]:A_DIR[@VARIANT]", file=sys.stderr)
            return 2
        rows.append((name, what, b, af))
    names = [r[0] for r in rows]
    if a.against not in names:
        print(f"error: --against {a.against!r} names no candidate (given: {', '.join(names)})", file=sys.stderr)
        return 2
    ref = rows[names.index(a.against)]
    eb, ea = a.expert
    try:
        print(f"| candidate | what changed | B_test | A_test | both (40) - {a.against} | B_test - expert | "
              "A_test - expert |")
        print("|---|---|---|---|---|---|---|")
        points = []
        for name, what, b, af in rows:
            both = ("" if name == a.against
                    else fmt(pair_runs([spec(b), spec(af)], [spec(ref[2]), spec(ref[3])], TRIALS)))
            gb, ga = pair_runs(spec(b), spec(eb), TRIALS), pair_runs(spec(af), spec(ea), TRIALS)
            points.append((name, gb, ga))
            print(f"| {name} | {what} | {mean_auc(b):.1f} | {mean_auc(af):.1f} | {both} | {fmt(gb)} | {fmt(ga)} |")
        print(f"| expert | | {mean_auc(eb):.1f} | {mean_auc(ea):.1f} | | | |")
    except DataNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    plot(points, Path(a.out), a.against)
    print(f"\nwrote {a.out}")
    return 0


def plot(points: list, out: Path, against: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6.5))
    xs = [p[2]["mean_diff"] for p in points]
    ys = [p[1]["mean_diff"] for p in points]
    lo_x, lo_y = min(min(xs), TARGET_A) - 3, min(min(ys), TARGET_B) - 3
    ax.fill_between([TARGET_A, 5], TARGET_B, 5, color="tab:green", alpha=0.15, label="issue 12's targets")
    for (name, gb, ga), x, y in zip(points, xs, ys, strict=True):
        if name == against:  # its CIs only: the others' are in the printed table
            ax.errorbar(x, y, xerr=[[x - ga["ci95"][0]], [ga["ci95"][1] - x]],
                        yerr=[[y - gb["ci95"][0]], [gb["ci95"][1] - y]], fmt="o", ms=7, color="tab:red",
                        capsize=3, lw=1.0, zorder=3, label=f"{against}, with its 95 % paired bootstrap CIs")
        else:
            ax.plot(x, y, "o", ms=4, color="tab:blue", alpha=0.7)
        ax.annotate(name, (x, y), xytext=(4, 3), textcoords="offset points", fontsize=7)
    ax.axhline(TARGET_B, color="tab:green", lw=0.8, ls="--")
    ax.axvline(TARGET_A, color="tab:green", lw=0.8, ls="--")
    ax.set_xlim(lo_x, 3)
    ax.set_ylim(lo_y, 3)
    ax.set_xlabel("A_test (complex_topology_test): AUC - expert, points (layouts 0-4, 20 paired trials)")
    ax.set_ylabel("B_test (occluded_long_room_test): AUC - expert, points (layouts 0-4)")
    ax.set_title("Issue 12's candidates against its targets: mean paired gap to the expert")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
