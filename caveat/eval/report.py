"""Aggregation and outputs: summary.json, summary.md, coverage_vs_distance.png, trajectory pictures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from caveat.eval.metrics import THRESHOLDS, auc, distance_to, finite_or_none, fmt, on_grid


def summarize(results: dict[str, list[dict]], max_distance: float, grid_step: float, cap: float) -> dict:
    grid = np.arange(0.0, max_distance + 1e-9, grid_step)
    out = {"distance_grid": grid.tolist(), "auc_cap_m": cap, "variants": {}}
    for name, trials in results.items():
        curves = np.stack([on_grid(t["distance"], t["coverage"], grid) for t in trials])
        aucs = [auc(c, grid, cap) for c in curves]
        v = {
            "trials": len(trials),
            "distance_grid": out["distance_grid"],
            "coverage_mean": curves.mean(0).tolist(),
            "coverage_std": curves.std(0).tolist(),
            "auc": float(np.mean(aucs)), "auc_std": float(np.std(aucs)), "auc_per_trial": aucs,
            "final_coverage": float(np.mean([t["coverage"][-1] for t in trials])),
            "final_coverage_std": float(np.std([t["coverage"][-1] for t in trials])),
            "distance": float(np.mean([t["distance"][-1] for t in trials])),
            "collisions": int(sum(t["collisions"] for t in trials)),
            "fallbacks": int(sum(t["fallbacks"] for t in trials)),
            "plan_ms": float(np.mean([t["plan_ms_median"] for t in trials])),
            "reasons": {r: sum(t["reason"] == r for t in trials) for r in sorted({t["reason"] for t in trials})},
        }
        for pct in THRESHOLDS:
            d = [distance_to(t["distance"], t["coverage"], pct) for t in trials]
            reached = [x for x in d if math.isfinite(x)]
            v[f"distance_to_{int(pct)}"] = finite_or_none(float(np.mean(reached))) if reached else None
            v[f"reached_{int(pct)}"] = len(reached)
        v["per_trial"] = [{k: t[k] for k in ("index", "seed", "scene_seed", "start", "collisions", "fallbacks",
                                             "steps", "reason", "plan_ms_median", "distance", "coverage")}
                          for t in trials]
        out["variants"][name] = v
    out["comparisons"] = compare(out["variants"])
    return out


def compare(variants: dict) -> list[dict]:
    """AUC of the first variant against each other one: the gap; the gap in pooled standard deviations
    over trials (Cohen's d) and in the other variant's own standard deviation; and Welch's t (the gap
    over its standard error)."""
    names = list(variants)
    rows = []
    for other in names[1:]:
        a, b = variants[names[0]], variants[other]
        gap = a["auc"] - b["auc"]
        se = math.sqrt(a["auc_std"] ** 2 / max(a["trials"] - 1, 1) + b["auc_std"] ** 2 / max(b["trials"] - 1, 1))
        pooled = math.sqrt((a["auc_std"] ** 2 + b["auc_std"] ** 2) / 2)
        rows.append({"variant": names[0], "against": other, "auc_gap": gap,
                     "gap_in_pooled_std": gap / pooled if pooled > 0 else None,
                     "gap_in_std": gap / b["auc_std"] if b["auc_std"] > 0 else None,
                     "welch_t": gap / se if se > 0 else None})
    return rows


def markdown(summary: dict, title: str) -> str:
    cap = summary["auc_cap_m"]
    lines = [f"# {title}", "",
             f"| variant | trials | AUC to {cap:.0f} m (%) | final coverage (%) | distance (m) | d80 (m) | d90 (m) | "
             "d95 (m) | collisions | fallbacks | plan (ms) | ended by |",
             "|" + "---|" * 12]
    for name, v in summary["variants"].items():
        reasons = ", ".join(f"{k} {n}" for k, n in v["reasons"].items())
        lines.append(
            f"| {name} | {v['trials']} | {v['auc']:.1f} +- {v['auc_std']:.1f} | {v['final_coverage']:.1f} +- "
            f"{v['final_coverage_std']:.1f} | {v['distance']:.1f} | {fmt(v['distance_to_80'])} ({v['reached_80']}) | "
            f"{fmt(v['distance_to_90'])} ({v['reached_90']}) | {fmt(v['distance_to_95'])} ({v['reached_95']}) | "
            f"{v['collisions']} | {v['fallbacks']} | {v['plan_ms']:.1f} | {reasons} |")
    if summary.get("comparisons"):
        lines += ["", "| AUC gap | points | in pooled std (Cohen's d) | in std of the second | Welch t |",
                  "|---|---|---|---|---|"]
        for c in summary["comparisons"]:
            lines.append(f"| {c['variant']} - {c['against']} | {c['auc_gap']:+.1f} | {fmt(c['gap_in_pooled_std'])} | "
                         f"{fmt(c['gap_in_std'])} | {fmt(c['welch_t'])} |")
    lines += ["", "dXX: mean distance to reach XX % coverage over the trials that reached it (their number in "
              "brackets). AUC: mean coverage over the distance grid up to the cap (held after a trial ends)."]
    return "\n".join(lines)


def plot_curves(summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.asarray(summary["distance_grid"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, v in summary["variants"].items():
        m, s = np.asarray(v["coverage_mean"]), np.asarray(v["coverage_std"])
        line, = ax.plot(grid, m, lw=2, label=f"{name} (n={v['trials']})")
        ax.fill_between(grid, np.clip(m - s, 0, 100), np.clip(m + s, 0, 100), color=line.get_color(), alpha=0.2)
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("coverage [%]")
    ax.set_ylim(0, 101)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write(out_dir: Path, summary: dict, title: str) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary))
    (out_dir / "summary.md").write_text(markdown(summary, title) + "\n")
    plot_curves(summary, out_dir / "coverage_vs_distance.png", title)


def rerender(out_dir: Path) -> None:
    """Rewrite ``summary.md`` and the figures of an evaluation from its ``summary.json`` (what the task
    derives from the trials, e.g. comparisons, recomputed), e.g. after changing the report."""
    from caveat.eval.tasks import load

    summary = json.loads((Path(out_dir) / "summary.json").read_text())
    if not summary.get("title"):
        n = next(iter(summary["variants"].values()))["trials"]
        summary["title"] = f"{summary.get('env')}: {Path(out_dir).name} ({n} trials, seed {summary['seed']})"
    task = load(summary.get("task", "exploration"))
    task.write(Path(out_dir), task.refresh(summary))


if __name__ == "__main__":
    import sys

    for d in sys.argv[1:] or ["."]:
        rerender(Path(d))
        print(f"rewrote {d}/summary.md and its figures")
