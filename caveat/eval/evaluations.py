"""What a task contributes to ``python -m caveat.eval``: one :class:`EvalTask` per task, named by the
task table (``caveat/common/tasks.py``, ``evaluation``). The driver (:mod:`caveat.eval.run`) runs every
variant's trials with ``run_trial``, then ``summarize``, ``write`` and ``pictures``; the command line
prints ``markdown``; ``python -m caveat.eval.report DIR`` re-renders a folder with ``refresh`` and
``write``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from caveat.common.tasks import resolve, task


def _same(summary: dict) -> dict:
    return summary


@dataclass(frozen=True)
class EvalTask:
    """``run_trial(cfg, index, policy) -> trial``: one seeded trial (a JSON-able dict);
    ``summarize(results, cfgs, cfg) -> summary``: variants' trials -> ``summary.json`` content;
    ``write(out_dir, summary)``: ``summary.json``, ``summary.md`` and the summary's figures;
    ``markdown(summary) -> str``: the tables; ``pictures(cfg, cfgs, results, out_dir)``: per-trial pictures;
    ``outputs``: the files ``write`` makes (for the closing line); ``refresh(summary) -> summary``:
    what re-rendering recomputes from the stored trials (default: nothing)."""

    name: str
    run_trial: Callable
    summarize: Callable
    write: Callable[[Path, dict], None]
    markdown: Callable[[dict], str]
    pictures: Callable
    outputs: tuple[str, ...]
    refresh: Callable[[dict], dict] = _same


def load(name: str) -> EvalTask:
    """The evaluation of task ``name`` (a :class:`~caveat.errors.ConfigError` for an unknown task)."""
    return resolve(task(name).evaluation)
