"""DAgger's rounds with the map-based expert as labeller (``python -m caveat.dagger``, docs/policy.md).

Round r (0-based):

1. **Collect.** The current policy (``policy`` in round 0, round r-1's run after) flies fresh layouts of
   the families of ``dataset`` (episode seeds from ``seed + 1000 (r + 1)``: never the base
   demonstrations' layouts) through the receding-horizon planner with the evaluation's fallback. The
   FUEL-style expert maps alongside from the same observations and labels every visited state with its
   waypoint; with probability ``betas[r]`` per step the expert's waypoint is executed instead of the
   policy's. Each family's episodes are an ordinary demo file, ``<out>/round_<r>/<family>.h5`` (per-step
   ``source``: 0 the expert flew, 2 the policy flew), collected like any demonstrations: resumable after
   a crash, ``workers`` processes or ``runner=ray``.
2. **Train.** Fine-tune from the current policy (``init_from``: its weights and action normaliser) on
   the aggregate, ``base_data`` plus every round so far, with ``train=<train_preset>`` and
   ``train_args``, into ``<runs_dir>/round_<r>``; a killed round resumes its run.

Rerunning the same command continues where it stopped: finished episodes and finished runs are kept.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from caveat.config import DaggerConfig, compose_entry, to_object
from caveat.errors import ConfigError

ROUND_SEED = 1000  # round r collects with seed + ROUND_SEED * (r + 1)


def learner_source(c: DaggerConfig, r: int) -> str:
    """The policy that flies round ``r``: ``policy`` (a shipped name resolved to its folder) or the previous
    round's run."""
    from caveat.train.sources import policy_folder

    if r > 0:
        return str(Path(c.runs_dir) / f"round_{r - 1}")
    folder = policy_folder(c.policy)
    return str(folder) if folder is not None else c.policy


def collect_round(c: DaggerConfig, r: int, learner: str) -> list:
    from caveat.expert.collect import collect_config, collect_family

    beta = c.betas[min(r, len(c.betas) - 1)]
    results = []
    for family, n in c.dataset.families.items():
        fc = collect_config(c, {"env": {"family": family}, "episodes": n, "dataset": {},
                                "seed": c.seed + ROUND_SEED * (r + 1), "learner": {"policy": learner, "beta": beta}})
        results.append(collect_family(fc, Path(c.out) / f"round_{r}" / f"{family}.h5"))
    return results


def train_round(c: DaggerConfig, r: int, learner: str) -> Path:
    from caveat.train.checkpoint import checkpoint_dir
    from caveat.train.trainer import train

    run = Path(c.runs_dir) / f"round_{r}"
    data = [*c.base_data, *(str(Path(c.out) / f"round_{k}") for k in range(r + 1))]
    args = [f"train={c.train_preset}", f"data=[{','.join(data)}]", f"run_dir={run}", f"runs_dir={c.runs_dir}",
            f"init_from={learner}", f"progress={c.progress}", *c.train_args]
    tc = to_object(compose_entry("train", args))
    if sorted(checkpoint_dir(run).glob("step_*.pt")):
        from caveat.train.checkpoint import load_checkpoint

        if int(load_checkpoint(run)["step"]) >= (tc.train.max_steps or 0) > 0:
            print(f"round {r}: {run} is finished, kept")
            return run
        tc.resume = True
    return train(tc)


def round_table(r: int, results: list) -> list[dict]:
    import h5py

    rows = []
    for res in results:
        with h5py.File(res.out, "r") as f:
            eps = [f["data"][n] for n in f["data"]]
            src = np.concatenate([e["source"][()] for e in eps]) if eps else np.zeros(0)
            rows.append({"round": r, "file": str(res.out), "episodes": len(eps), "steps": int(len(src)),
                         "policy_flew_pct": round(100 * float(np.mean(src == 2)), 1) if len(src) else 0.0,
                         "coverage_pct": round(float(np.mean([e.attrs["coverage"] for e in eps])), 1) if eps else 0.0,
                         "collisions": int(sum(int(e.attrs["collisions"]) for e in eps))})
    return rows


def run_dagger(c: DaggerConfig) -> list[Path]:
    """Every round of ``c``; returns the round runs (the last one is the DAgger policy)."""
    from caveat.demo import print_table

    for d in c.base_data:
        if not Path(d).exists():
            raise ConfigError(f"base_data {d} does not exist: collect the base demonstrations first (e.g. "
                              "python -m caveat.expert.collect dataset=small workers=2)")
    from caveat.train.sources import load_policy

    runs = []
    for r in range(c.rounds):
        learner = learner_source(c, r)
        load_policy(learner)  # a policy that does not load is refused before its round's folder exists
        t0 = time.perf_counter()
        print(f"\n[round {r + 1}/{c.rounds}] {learner} flies, the expert labels (beta "
              f"{c.betas[min(r, len(c.betas) - 1)]}), into {Path(c.out) / f'round_{r}'}/", flush=True)
        rows = round_table(r, collect_round(c, r, learner))
        print_table(rows)
        t1 = time.perf_counter()
        runs.append(train_round(c, r, learner))
        print(f"round {r + 1}: collection {(t1 - t0) / 60:.1f} min, training {(time.perf_counter() - t1) / 60:.1f} "
              f"min; policy {runs[-1]}", flush=True)
    return runs
