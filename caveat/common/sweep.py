"""Hydra multirun (``-m``) for ``python -m caveat.train`` and ``python -m caveat.eval``.

``python -m caveat.eval -m inference.steps=5,10 env=complex_topology_test,occluded_long_room_test``
runs one job per combination, one after another (Hydra's basic launcher). Each job writes into its
own folder, ``multirun/<date-time>/<job number>/`` (``hydra.sweep.dir``, ``hydra.sweep.subdir``):
the evaluation's summary, report and plots, or the training run's checkpoints and metrics. An
explicit ``out_dir=`` or ``run_dir=`` wins over that folder, so give it a per-job value
(``'out_dir=ev/${hydra:job.num}'``) or the jobs will share it.

A job that fails with a user error (a bad value among its overrides) records the message and
the sweep goes on; any other error stops the sweep, as Hydra does. A sweep in which any job failed
ends, after its summary, with one line naming the failed jobs and exit status 2.

Every job leaves ``job.json`` in its folder (its overrides and headline figures); when the sweep
ends, :class:`SweepSummary` (a Hydra callback, configured in ``configs/train.yaml`` and
``configs/eval.yaml``) collects them into ``sweep_summary.md`` and ``sweep_summary.json`` in the
sweep folder and prints the table. It reads the folders, not the launcher's memory, so it works for
any launcher whose jobs share this file system. See docs/evaluation.md, "Sweeps".
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from caveat.errors import CaveatError

JOB_FILE = "job.json"


def _hydra():
    """The running Hydra job's config, or None outside one (a test calling the API)."""
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get() if HydraConfig.initialized() else None


def job_dir() -> Path | None:
    """This job's own output folder when it runs in a multirun sweep, else None."""
    from hydra.types import RunMode

    h = _hydra()
    if h is None or h.mode != RunMode.MULTIRUN:
        return None
    return Path(h.runtime.output_dir)


def record_job(kind: str, rows: list[dict[str, Any]], where: str | Path) -> None:
    """Leave this job's ``job.json`` (``kind``: train or eval; one row per result line) in its sweep
    folder; a no-op outside a multirun."""
    d = job_dir()
    if d is None:
        return
    h = _hydra()
    doc = {"kind": kind, "job": int(h.job.num), "overrides": list(h.overrides.task), "output": str(where),
           "rows": rows}
    (d / JOB_FILE).write_text(json.dumps(doc, indent=1))


@contextmanager
def sweep_job(kind: str) -> Iterator[None]:
    """Inside a multirun, a user error (a bad value in one job's overrides) fails that job only: its
    message is printed and kept in its ``job.json``, and the sweep goes on. Outside one, it
    propagates as usual (a message and exit status 2)."""
    try:
        yield
    except CaveatError as e:
        if job_dir() is None:
            raise
        print(f"error: {e}", file=sys.stderr)
        record_job(kind, [{"error": str(e)}], "-")


def train_rows(run_dir: str | Path) -> list[dict[str, Any]]:
    """The headline figures of a finished training run, from its ``metrics.jsonl``: the last logged
    training loss and the last validation metrics."""
    last: dict[str, Any] = {}
    path = Path(run_dir) / "metrics.jsonl"
    for line in path.read_text().splitlines() if path.is_file() else []:
        rec = json.loads(line)
        last.update({k: v for k, v in rec.items() if k in ("step", "train/loss", "val/loss", "val/sample_error_m")})
    return [last]


def eval_rows(summary: dict) -> list[dict[str, Any]]:
    """One row per evaluated variant: the summary's headline figures (exploration: AUC, final coverage,
    collisions, fallbacks; servoing: success rate and final distance)."""
    keys = ("trials", "auc", "final_coverage", "collisions", "fallbacks", "success_rate", "final_distance_m")
    return [{"variant": name, **{k: v[k] for k in keys if k in v}} for name, v in summary["variants"].items()]


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def summarise(sweep_dir: str | Path) -> tuple[str, list[dict[str, Any]]] | None:
    """The sweep's table (markdown: the overrides every job shares, then one row per job and result,
    with the overrides that vary) and its rows, from every job folder's ``job.json``; None when no
    job left one (a sweep of another entry point, or one whose jobs all failed)."""
    start = Path(sweep_dir) / "multirun.yaml"  # Hydra writes it when the sweep starts
    since = start.stat().st_mtime if start.is_file() else 0.0
    jobs = sorted((json.loads(p.read_text()) for p in Path(sweep_dir).glob(f"*/{JOB_FILE}")
                   if p.stat().st_mtime >= since), key=lambda j: j["job"])  # not a reused folder's old jobs
    if not jobs:
        return None
    shared = [o for o in jobs[0]["overrides"] if all(o in j["overrides"] for j in jobs)]
    rows = [{"job": j["job"], "overrides": " ".join(o for o in j["overrides"] if o not in shared) or "(none)",
             **r, "output": j["output"]} for j in jobs for r in j["rows"]]
    cols = list(dict.fromkeys(k for r in rows for k in r))
    cols.remove("output")
    cols.append("output")
    lines = [f"Every job: {' '.join(shared) or '(no shared overrides)'}", "",
             "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n", rows


class SweepSummary(Callback):
    """Writes ``sweep_summary.md`` / ``.json`` into the sweep folder when a multirun ends."""

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep = Path(config.hydra.sweep.dir)
        done = summarise(sweep)
        if done is None:
            print(f"sweep {sweep}: no job left a {JOB_FILE}; no summary written")
            return
        table, rows = done
        (sweep / "sweep_summary.md").write_text(f"# Sweep {sweep}\n\n{table}")
        (sweep / "sweep_summary.json").write_text(json.dumps(rows, indent=1))
        print(f"\nsweep of {len({r['job'] for r in rows})} jobs:\n{table}\nwrote {sweep}/sweep_summary.md, "
              "sweep_summary.json", flush=True)
        failed = failed_jobs(rows)
        if failed:  # the summary is written, but the sweep did not do what it was asked: say so, exit 2
            print(f"error: {len(failed)} of {len({r['job'] for r in rows})} sweep jobs failed: "
                  + "; ".join(failed), file=sys.stderr)
            sys.exit(2)  # SystemExit passes Hydra's callback runner, which only warns about an Exception


def failed_jobs(rows: list[dict[str, Any]]) -> list[str]:
    """``job N (its overrides): its error`` for every job of the summary's ``rows`` that failed."""
    return [f"job {r['job']} ({r['overrides']}): {r['error']}" for r in rows if r.get("error")]
