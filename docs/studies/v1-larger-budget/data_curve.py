"""AUC against recorded demonstration steps, per test family, from protocol-v2 evaluation folders:
``python docs/studies/v1-larger-budget/data_curve.py OUT.png LABEL:STEPS:B_DIR[@VARIANT]:A_DIR[@VARIANT] ...``
(docs/studies/v1-larger-budget.md); a LABEL starting with ``<`` is written on its point's left.

Each point is the mean AUC of the CAVEAT variant over its 20 trials with a 95 % bootstrap interval
(10,000 resamples, seed 0); ``-`` for a family not evaluated. The expert's and the random walk's means
(from the folders named by ``--reference B_DIR A_DIR``) are drawn as horizontal lines.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def auc(folder: str, variant: str = "caveat") -> tuple[float, float, float] | None:
    if folder == "-":
        return None
    v = json.loads((Path(folder) / "summary.json").read_text())["variants"][variant]
    a = np.asarray(v["auc_per_trial"], float)
    boot = np.random.default_rng(0).choice(a, (10_000, len(a))).mean(axis=1)
    return float(a.mean()), float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))


def split(spec: str) -> tuple[str, str]:
    folder, _, variant = spec.partition("@")
    return folder, variant or "caveat"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out")
    ap.add_argument("points", nargs="+", help="LABEL:STEPS:B_DIR[@VARIANT]:A_DIR[@VARIANT]")
    ap.add_argument("--reference", nargs=2, metavar=("B_DIR", "A_DIR"),
                    help="folders holding the expert and random_walk variants")
    a = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for k, (ax, title) in enumerate(zip(axes, ("B_test (occluded_long_room_test)", "A_test (complex_topology_test)"),
                                        strict=True)):
        for i, spec in enumerate(a.points):
            label, steps, b, c = spec.split(":")
            r = auc(*split((b, c)[k]))
            if r is None:
                continue
            m, lo, hi = r
            ax.errorbar([int(steps)], [m], yerr=[[m - lo], [hi - m]], fmt="o", capsize=4, color=f"C{i}")
            left = label.startswith("<")  # "<LABEL": the label on the point's left, clear of its neighbours
            ax.annotate(label.lstrip("<"), (int(steps), m), textcoords="offset points", xytext=(-6 if left else 6, 4),
                        ha="right" if left else "left", fontsize=8)
        most = max(int(p.split(":")[1]) for p in a.points)
        ax.set(xscale="log", xlim=(1500, 1.9 * most), xlabel="recorded demonstration steps", title=title)
        ticks = [t for t in (2000, 4000, 8000, 16000, 32000, 64000, 128000) if t <= 1.9 * most]
        ax.set_xticks(ticks, [f"{t // 1000} k" for t in ticks])
        ax.minorticks_off()
        if a.reference:
            for name, style in (("expert", "--"), ("random_walk", ":")):
                ref = auc(a.reference[k], name)
                if ref:
                    ax.axhline(ref[0], ls=style, color="gray", lw=1)
                    ax.text(1600, ref[0] + 0.8, name.replace("_", " "), fontsize=8, color="gray")
    axes[0].set_ylabel("AUC to 200 m (%), mean and 95 % CI over 20 trials")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
