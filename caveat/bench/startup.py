"""Start-up: the CPU time a fresh process spends importing what a command needs before its first step.

Every evaluation (``python -m caveat.eval``) and every trial worker it spawns pays it, as do the
deployment node and DAgger's learners, which load a policy the same way. Measured in a fresh
interpreter each time: the import of the evaluation's entry module as it is now (``eval_cpu_s``),
against the same import after ``from diffusers import DDIMScheduler, DDPMScheduler``
(``eval_baseline_cpu_s``: what the policy module imported before ``caveat.models.diffusion`` replaced
diffusers' schedulers, docs/benchmarks.md). The two alternate, each going first in every other pair,
so both see the same machine load; medians over ``repeat`` pairs (at most 5). User + system CPU
seconds of the child, and wall seconds. Training is not measured: its optimizer (``torch.optim``)
imports ``torch._dynamo`` anyway, which is most of what diffusers cost.
"""

from __future__ import annotations

import os
import platform
import resource
import statistics
import subprocess
import sys
import time

ENTRIES = {"eval": "caveat.eval.run"}
BASELINE = "from diffusers import DDIMScheduler, DDPMScheduler"


def _import_cost(code: str) -> tuple[float, float]:
    """(CPU s, wall s) of a fresh ``python -c code``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"python -c {code!r} failed:\n{done.stderr[-2000:]}")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            fields = dict((k.strip(), v) for k, v in (line.split(":", 1) for line in f if ":" in line))
        return f"{fields['model name'].strip()} (model {fields['model'].strip()})"
    except (OSError, KeyError):
        return platform.processor() or platform.machine()


def run(repeat: int = 5, seed: int = 0) -> dict:
    del seed  # nothing is random here
    try:
        import diffusers  # noqa: F401  (the baseline needs it: pip install -e .[dev])
    except ImportError as e:
        raise RuntimeError("the start-up baseline imports diffusers: pip install -e '.[dev]'") from e
    n = max(1, min(repeat, 5))
    out: dict = {}
    for name, module in ENTRIES.items():
        ours, base = [], []
        for i in range(n):
            first, second = (ours, base) if i % 2 == 0 else (base, ours)
            for runs in (first, second):
                runs.append(_import_cost(f"import {module}" if runs is ours else f"{BASELINE}; import {module}"))
        cpu, cpu_base = statistics.median(c for c, _ in ours), statistics.median(c for c, _ in base)
        out[f"{name}_cpu_s"] = round(cpu, 2)
        out[f"{name}_baseline_cpu_s"] = round(cpu_base, 2)
        out[f"{name}_cpu_saved_s"] = round(cpu_base - cpu, 2)
        out[f"{name}_wall_s"] = round(statistics.median(w for _, w in ours), 2)
        out[f"{name}_baseline_wall_s"] = round(statistics.median(w for _, w in base), 2)
    import torch

    out["repeats"] = n
    out["machine"] = (f"{_cpu_model()}, {os.cpu_count()} cpu, python {platform.python_version()}, "
                      f"torch {torch.__version__}")
    return out
