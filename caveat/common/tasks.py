"""The task table: what ``task=<name>`` means to every entry point, one entry per task.

A task names its default folders (collection writes demos to ``demo_dir``, training reads them and
writes runs to ``runs_dir``), the expert it collects with and evaluates as ``planner=expert``, the
evaluation planners that apply to it, how episodes draw their starts, its own episode cap, and its
evaluation (:class:`caveat.eval.evaluations.EvalTask`: trial runner, summary, report, pictures). Code of
higher layers is named by ``"module:attribute"`` targets, resolved when used (as diffusion_policy's
task configs name their env runner and dataset), so this table sits below every layer that reads it.

Adding a task: one module with its evaluation (trial hooks, summary, report; see
``caveat/eval/servoing.py``), one entry below, and ``configs/task/<name>.yaml`` (one line, ``task:
<name>``, so that ``task=<name>`` selects it); its scene and expert defaults per entry point
(``configs/task_collect/``, ``configs/task_eval/``) are optional (docs/architecture.md, "Extending").
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from caveat.errors import ConfigError


@dataclass(frozen=True)
class Task:
    """One task. ``evaluation``, ``start`` and ``outcome`` are ``"module:attribute"`` targets (see the module
    docstring)."""

    name: str
    demo_dir: str  # where collection writes and training reads (relative to the working directory)
    runs_dir: str  # where training runs go (and evaluation looks for the latest one)
    evaluation: str  # its caveat.eval.evaluations.EvalTask
    expert: str | None = None  # expert.kind it collects with and evaluates as planner=expert (None: any)
    planners: tuple[str, ...] | None = None  # evaluation planners that apply (None: all)
    start: str | None = None  # start(cfg, scene, free, rng) -> (x, y, z, yaw); None: any free start
    max_steps: str | None = None  # dotted config key of the task's own episode cap (None: env.max_steps)
    outcome: str | None = None  # outcome(cfg, rollout) -> extra attributes of a collected episode
    pretrained: str | None = None  # shipped policy (assets/policies/<name>) evaluated when no run exists


TASKS: dict[str, Task] = {
    "exploration": Task("exploration", "data/demos", "runs", "caveat.eval.exploration:EXPLORATION",
                        pretrained="caveat-small"),
    "servoing": Task("servoing", "data/servoing", "runs/servoing", "caveat.eval.servoing:SERVOING",
                     expert="servoing", planners=("caveat", "expert"), start="caveat.sim.servoing:servoing_start",
                     max_steps="servoing.max_steps", outcome="caveat.sim.servoing:episode_outcome"),
}


def task(name: str) -> Task:
    if name not in TASKS:
        raise ConfigError(f"task must be one of {sorted(TASKS)}, got {name!r}")
    return TASKS[name]


def resolve(target: str) -> Any:
    """The object a ``"module:attribute"`` target names."""
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def dotted(obj: Any, key: str) -> Any:
    """``obj.a.b`` for ``key`` ``"a.b"``."""
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj
