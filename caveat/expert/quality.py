"""Expert quality against the nearest-frontier baseline: ``python -m caveat.expert.quality``.

For every family and seed, both explorers fly the same scene from the same start (the episode
seed fixes both) until they are done or ``max_steps``. Reported per family: final coverage (mean,
minimum), collisions, distance to reach 90 % coverage for each explorer and their ratio (FUEL-style
/ nearest-frontier, per scene; a baseline that never reaches 90 % counts as an infinite distance).
The issue's bar: >= 95 % final coverage and zero collisions for the FUEL-style expert on every
scene, and a median ratio <= 0.8.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from caveat.common.parallel import run_all
from caveat.config import RUNNERS
from caveat.errors import user_errors
from caveat.sim.registry import names

FAMILIES = names("train", "test")  # the exploration families, training and test


def run_case(family: str, seed: int, max_steps: int) -> dict:
    from caveat.config import sim_config
    from caveat.expert.configuration import ExpertConfig
    from caveat.expert.explorers import make_expert
    from caveat.expert.rollout import run_expert
    from caveat.sim.env import CaveatEnv

    cfg = sim_config(env={"family": family, "max_steps": max_steps}, sensors={"camera": {"enabled": False}})
    env = CaveatEnv(cfg)
    out = {"family": family, "seed": seed}
    for kind in ("fuel", "nearest_frontier"):
        expert = make_expert(ExpertConfig(kind=kind, max_steps=max_steps), cfg.flight, cfg.sensors.forward)
        ro = run_expert(env, expert, seed=seed, record=False)
        out[kind] = {"steps": ro.steps, "coverage": ro.coverage[-1], "distance": ro.distance[-1],
                     "d90": ro.distance_to(90.0), "collisions": ro.collisions, "done": ro.done,
                     "ms_per_step": 1e3 * ro.seconds / max(ro.steps, 1), "scene_seed": ro.scene_seed}
    env.close()
    return out


def summarize(rows: list[dict]) -> dict:
    fams = {}
    for fam in dict.fromkeys(r["family"] for r in rows):
        rs = [r for r in rows if r["family"] == fam]
        f = [r["fuel"] for r in rs]
        n = [r["nearest_frontier"] for r in rs]
        ratio = [a["d90"] / b["d90"] if math.isfinite(b["d90"]) else 0.0 for a, b in zip(f, n, strict=True)]
        fams[fam] = {
            "scenes": len(rs),
            "fuel_coverage_mean": float(np.mean([x["coverage"] for x in f])),
            "fuel_coverage_min": float(np.min([x["coverage"] for x in f])),
            "fuel_collisions": int(sum(x["collisions"] for x in f)),
            "fuel_d90_mean": float(np.mean([x["d90"] for x in f])),
            "nf_coverage_mean": float(np.mean([x["coverage"] for x in n])),
            "nf_collisions": int(sum(x["collisions"] for x in n)),
            "nf_d90_mean": float(np.mean([x["d90"] for x in n])),
            "nf_reached90": int(sum(math.isfinite(x["d90"]) for x in n)),
            "d90_ratio_median": float(np.median(ratio)),
            "fuel_ms_per_step": float(np.mean([x["ms_per_step"] for x in f])),
        }
        s = fams[fam]
        s["pass"] = bool(s["fuel_coverage_min"] >= 95.0 and s["fuel_collisions"] == 0 and s["d90_ratio_median"] <= 0.8)
    return fams


def table(fams: dict) -> str:
    head = ("| family | scenes | FUEL coverage mean / min (%) | FUEL collisions | FUEL d90 (m) | NF coverage (%) | "
            "NF collisions | NF d90 (m), reached | d90 ratio (median) | pass |")
    lines = [head, "|" + "---|" * 10]
    for fam, s in fams.items():
        lines.append(f"| {fam} | {s['scenes']} | {s['fuel_coverage_mean']:.1f} / {s['fuel_coverage_min']:.1f} | "
                     f"{s['fuel_collisions']} | {s['fuel_d90_mean']:.1f} | {s['nf_coverage_mean']:.1f} | "
                     f"{s['nf_collisions']} | {s['nf_d90_mean']:.1f}, {s['nf_reached90']}/{s['scenes']} | "
                     f"{s['d90_ratio_median']:.2f} | {'yes' if s['pass'] else 'no'} |")
    return "\n".join(lines)


@user_errors
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m caveat.expert.quality", description=__doc__.splitlines()[0])
    ap.add_argument("--families", nargs="+", default=FAMILIES)
    ap.add_argument("--seeds", type=int, default=10, help="scenes per family (episode seeds 0..N-1)")
    ap.add_argument("--max-steps", type=int, default=600)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runner", choices=RUNNERS, default="local", help="local process pool, or Ray tasks")
    ap.add_argument("--out", default=None, help="write the per-scene results and summary as JSON here")
    args = ap.parse_args(argv)
    cases = [(f, s, args.max_steps) for f in args.families for s in range(args.seeds)]
    t0 = time.perf_counter()
    rows = run_all(run_case, cases, args.runner, args.workers, desc="scenes", unit="scene",
                   label=lambda case: f"{case[0]} seed {case[1]}")
    fams = summarize(rows)
    print(table(fams))
    print(f"\n{len(cases)} scenes x 2 explorers in {time.perf_counter() - t0:.0f} s")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"summary": fams, "scenes": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
