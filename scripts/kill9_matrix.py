"""The kill -9 matrix of docs/reliability.md: every long-running command is killed with SIGKILL at
seeded moments, rerun with the same arguments, and its result compared with an uninterrupted run.

    python scripts/kill9_matrix.py [--out DIR] [--seed 0] [--kills 3]

Rows (tiny sizes, about 10 minutes on 2 cores):

* collection, 1 and 2 workers: killed once after its first finished episode, and ``--kills`` times
  at random moments; the rerun's file must be byte-identical to the uninterrupted one, with no part,
  temporary or lock file left behind.
* training (model=small, train=quick over the collected file, longer): killed after its first
  checkpoint, and at random moments; ``resume=true`` must end with bit-identical model and EMA weights
  and a metrics.jsonl without repeated steps. Also with the newest checkpoint truncated after the kill
  (the fallback to the newest intact one).
* evaluation: killed at a random moment; the same command into the same out_dir resumes (the trials
  kept in out_dir/partial_trials are not flown again) and must reproduce the uninterrupted per-trial
  coverage exactly.

Prints a markdown table; exits 1 if any row fails.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
TINY = ["env=two_rooms", "+env.params.length=[6.0,6.5]", "+env.params.width=[4.0,4.5]", "env.max_steps=12",
        "sensors.os2.columns=256", "sensors.os2.num_points=128", "sensors.camera.width=64",
        "sensors.camera.height=40", "sensors.forward.columns=48", "sensors.forward.rows=32", "progress=false"]
TRAIN = ["train=quick", "train.max_steps=40", "train.ckpt_every=5", "train.log_every=1", "train.val_every=10",
         "progress=false"]


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", *args]


def run(cmd: list[str], cwd: Path) -> None:
    out = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=1200)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {out.stderr[-2000:]}")


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def kill_when(cmd: list[str], cwd: Path, ready=None, after: float | None = None, timeout: float = 600) -> bool:
    """Start ``cmd`` and SIGKILL its whole process group once ``ready()`` holds or ``after`` seconds have
    passed. Returns whether it was killed (False: it finished first)."""
    proc = subprocess.Popen(cmd, cwd=cwd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < timeout:
        if (ready is not None and ready()) or (after is not None and time.time() - t0 >= after):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.02)
    proc.wait()
    return False


def timed(cmd: list[str], cwd: Path) -> float:
    t0 = time.time()
    run(cmd, cwd)
    return time.time() - t0


def leftovers(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.endswith((".parts", ".tmp", ".lock")))


# -- rows ------------------------------------------------------------------------------------------
def collection_rows(work: Path, rng: random.Random, kills: int) -> tuple[list[dict], Path]:
    rows = []
    ref_dir = work / "collect_ref"
    ref_dir.mkdir(parents=True)
    base = command("caveat.expert.collect", *TINY, "episodes=4", "seed=3")
    seconds = timed([*base, f"out={ref_dir / 'two_rooms.h5'}"], ref_dir)
    ref = (ref_dir / "two_rooms.h5").read_bytes()
    for workers in (1, 2):
        for case in ["after the first episode"] + [f"at a random moment ({k + 1})" for k in range(kills)]:
            d = work / f"collect_w{workers}_{len(rows)}"
            d.mkdir()
            out = d / "two_rooms.h5"
            cmd = [*base, f"workers={workers}", f"out={out}"]
            parts = d / "two_rooms.h5.parts"
            if case.startswith("after"):
                killed = kill_when(cmd, d, ready=lambda p=parts: any(p.glob("episode_*.h5")))
            else:
                killed = kill_when(cmd, d, after=rng.uniform(0.1, 0.9) * seconds)
            had = len(list(parts.glob("episode_*.h5"))) if parts.is_dir() else 0
            run(cmd, d)
            ok = out.read_bytes() == ref and not leftovers(d)
            rows.append({"command": f"collect workers={workers}", "kill": case, "killed": killed,
                         "state at the kill": f"{had} finished episode parts",
                         "check": "rerun: file byte-identical, no parts/tmp/lock left", "ok": ok})
    return rows, ref_dir / "two_rooms.h5"


def _weights(run_dir: Path) -> dict:
    ckpt = torch.load(run_dir / "checkpoints" / (run_dir / "checkpoints" / "last").read_text().strip(),
                      weights_only=True)
    return {"model": ckpt["model"], "ema": ckpt["ema"], "step": ckpt["step"]}


def _same(a: dict, b: dict) -> bool:
    return a["step"] == b["step"] and all(torch.equal(a[k][n], b[k][n]) for k in ("model", "ema") for n in a[k])


def _unique_steps(run_dir: Path) -> bool:
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    keys = [(r["step"], tuple(sorted(r))) for r in rows]
    return len(keys) == len(set(keys))


def training_rows(work: Path, demo: Path, rng: random.Random, kills: int) -> list[dict]:
    rows = []
    ref = work / "train_ref"
    base = command("caveat.train", *TRAIN, f"data=[{demo}]")
    seconds = timed([*base, f"run_dir={ref}", f"runs_dir={work / 'runs_ref'}"], work)
    want = _weights(ref)
    cases = ["after the first checkpoint"] + [f"at a random moment ({k + 1})" for k in range(kills)]
    cases.append("after a checkpoint, newest checkpoint then truncated")
    for i, case in enumerate(cases):
        run_dir, runs = work / f"train_{i}", work / f"runs_{i}"
        cmd = [*base, f"run_dir={run_dir}", f"runs_dir={runs}"]
        ckpts = run_dir / "checkpoints"
        if case.startswith("at a random"):
            killed = kill_when(cmd, work, after=rng.uniform(0.3, 0.95) * seconds)
        else:
            n = 1 if case.startswith("after the first") else 2
            killed = kill_when(cmd, work, ready=lambda c=ckpts, n=n: len(list(c.glob("step_*.pt"))) >= n)
        steps = sorted(ckpts.glob("step_*.pt")) if ckpts.is_dir() else []
        state = f"checkpoints {[int(p.stem[5:]) for p in steps]}"
        if case.endswith("truncated") and steps:
            steps[-1].write_bytes(steps[-1].read_bytes()[: steps[-1].stat().st_size // 3])
            state += f", step {int(steps[-1].stem[5:])} truncated"
        resume = [*cmd, "resume=true"] if steps else cmd
        run(resume, work)
        ok = _same(_weights(run_dir), want) and _unique_steps(run_dir)
        rows.append({"command": "train train=quick (40 steps)", "kill": case, "killed": killed,
                     "state at the kill": state,
                     "check": "resume=true: model and EMA weights bit-identical, metrics steps unique", "ok": ok})
    return rows


def eval_rows(work: Path, rng: random.Random) -> list[dict]:
    base = command("caveat.eval", *TINY,
                   "planner=random_walk", "trials=4", "max_steps=10", "trial_plots=0", "workers=2")
    seconds = timed([*base, f"out_dir={work / 'eval_ref'}"], work)
    want = json.loads((work / "eval_ref" / "summary.json").read_text())
    killed = kill_when([*base, f"out_dir={work / 'eval_killed'}"], work, after=rng.uniform(0.3, 0.9) * seconds)
    killed_dir = work / "eval_killed"
    left = (f"out_dir holds {sorted(p.name for p in killed_dir.iterdir()) or 'nothing'}" if killed_dir.is_dir()
            else "no out_dir")
    kept = len(list(killed_dir.glob("partial_trials/*/trial_*.json")))
    run([*base, f"out_dir={killed_dir}"], work)
    got = json.loads((killed_dir / "summary.json").read_text())

    def trials(s):
        return [t["coverage"] for t in s["variants"]["random_walk"]["per_trial"]]

    return [{"command": "eval planner=random_walk trials=4", "kill": "at a random moment", "killed": killed,
             "state at the kill": f"{left}; {kept} trials kept",
             "check": "rerun into the same out_dir: per-trial coverage identical",
             "ok": trials(got) == trials(want)}]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="kill9_out", help="scratch folder (created; removed by nothing)")
    ap.add_argument("--seed", type=int, default=0, help="seeds the kill moments")
    ap.add_argument("--kills", type=int, default=3, help="random-moment kills per command")
    args = ap.parse_args(argv)
    work = Path(args.out).resolve()
    if work.exists() and any(work.iterdir()):
        raise SystemExit(f"{work} is not empty; choose another --out")
    work.mkdir(parents=True, exist_ok=True)
    rng = random.Random(args.seed)
    t0 = time.time()
    rows, demo = collection_rows(work, rng, args.kills)
    rows += training_rows(work, demo, rng, args.kills)
    rows += eval_rows(work, rng)
    cols = ["command", "kill", "killed", "state at the kill", "check", "ok"]
    print("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(("yes" if r[c] else "**no**") if c in ("killed", "ok") else str(r[c])
                                for c in cols) + " |")
    print(f"\n{sum(r['ok'] for r in rows)}/{len(rows)} rows pass; {time.time() - t0:.0f} s")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
