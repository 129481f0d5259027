"""One way to spread independent jobs over processes, for collection, evaluation and the expert's
quality run: ``runner=local`` (this process for one worker, else a pool of spawned processes, each
with its own GL context) or ``runner=ray`` (Ray tasks on a local cluster unless one is running).
:func:`run_all` never starts more local workers than it has jobs, so a single job runs in this process
(a spawned worker costs a fresh interpreter and its imports, several seconds of CPU).

A job is ``fn(*args)`` with picklable arguments. A failing job never kills the pool: the worker
returns a :class:`Failure` (the error and its traceback), and the caller decides: retry, skip or
raise (:func:`run_all` raises :class:`JobError` naming the job).
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

from caveat.common.runtime import progress
from caveat.errors import CaveatError, ConfigError


@dataclass
class Failure:
    """What a failed job returns instead of its result."""

    error: str  # "<type>: <message>"
    traceback: str
    exception: BaseException | None = None  # the exception itself, where it pickles


class JobError(RuntimeError):
    """A job failed in a worker; the message names the job and holds the worker's traceback."""


def _guarded(fn: Callable, args: tuple) -> Any:
    try:
        return fn(*args)
    except Exception as e:  # reported to the parent, which decides what to do
        return Failure(f"{type(e).__name__}: {e}", traceback.format_exc(), e if _pickles(e) else None)


def _pickles(e: BaseException) -> bool:
    import pickle

    try:
        pickle.loads(pickle.dumps(e))
        return True
    except Exception:
        return False


class _Done:
    def __init__(self, value) -> None:
        self.value = value


RUNNERS = ("local", "ray")  # the kinds of Runner

class Runner:
    """``submit`` jobs, ``wait`` for some to finish, read their ``result`` (a value or a :class:`Failure`)."""

    def __init__(self, kind: str = "local", workers: int = 1) -> None:
        if kind not in RUNNERS:
            raise ConfigError(f"runner must be one of {RUNNERS}, got {kind!r}")
        self.kind, self.workers = kind, max(1, int(workers))
        self.pool = None
        if kind == "ray":
            # a local cluster on this machine only: no usage statistics, its node on 127.0.0.1 (Ray's
            # loopback switch is read when ray is first imported); a user's own settings are kept
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
            try:
                import ray
            except ImportError as e:
                raise ConfigError("runner=ray needs Ray: pip install 'caveat[ray]'") from e
            self.ray = ray
            if not ray.is_initialized():
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False,
                         configure_logging=False, _node_ip_address="127.0.0.1")
            self._remote = ray.remote(num_cpus=1)(_guarded)
        elif self.workers > 1:
            self.pool = ProcessPoolExecutor(self.workers, mp_context=get_context("spawn"))

    def submit(self, fn: Callable, *args):
        if self.kind == "ray":
            return self._remote.remote(fn, args)
        if self.pool is None:
            return _Done(_guarded(fn, args))
        return self.pool.submit(_guarded, fn, args)

    def wait(self, pending: Iterable) -> list:
        """At least one finished job of ``pending`` (all of them in this process)."""
        pending = list(pending)
        if self.kind == "ray":
            return self.ray.wait(pending, num_returns=1)[0]
        if self.pool is None:
            return pending
        return list(wait(pending, return_when=FIRST_COMPLETED)[0])

    def result(self, handle) -> Any:
        if self.kind == "ray":
            return self.ray.get(handle)
        return handle.value if isinstance(handle, _Done) else handle.result()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            self.pool = None

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_all(fn: Callable, jobs: list[tuple], kind: str = "local", workers: int = 1, desc: str = "jobs",
            unit: str = "job", show: bool = True, label: Callable[[tuple], str] = repr,
            on_result: Callable[[tuple, object], None] | None = None) -> list:
    """``[fn(*job) for job in jobs]`` over ``workers`` processes, in job order, with a progress bar;
    ``on_result(job, result)`` runs here as each job finishes (to keep it before the others end).
    The first failure raises: a project error (:class:`~caveat.errors.CaveatError`) as it is, anything
    else as :class:`JobError` with ``label(job)`` and the worker's traceback."""
    out: list = [None] * len(jobs)
    bar = progress(total=len(jobs), desc=desc, unit=unit, enabled=show)
    if kind == "local":  # no idle workers: one job runs here
        workers = max(1, min(int(workers), len(jobs)))
    with Runner(kind, workers) as runner:
        pending = {}
        queue = list(enumerate(jobs))
        try:
            while queue or pending:
                while queue and len(pending) < runner.workers:
                    i, job = queue.pop(0)
                    pending[runner.submit(fn, *job)] = i
                failed = None
                for handle in runner.wait(set(pending)):  # every finished job is handed on before a failure raises
                    i = pending.pop(handle)
                    r = runner.result(handle)
                    if isinstance(r, Failure):
                        failed = failed or (i, r)
                        continue
                    out[i] = r
                    if on_result is not None:
                        on_result(jobs[i], r)
                    bar.update()
                if failed is not None:
                    i, r = failed
                    if isinstance(r.exception, CaveatError):  # a user error: its message names the problem
                        raise r.exception
                    raise JobError(f"{desc} {label(jobs[i])} failed: {r.error}\n{r.traceback}")
        finally:
            bar.close()
    return out
