"""Evaluation throughput: ``python -m caveat.bench eval [--repeat N]``.

The main job's comparison, ``python -m caveat.eval ablation=baselines`` on A_test
(``complex_topology_test``, protocol v2: layouts 0.. x 4 starts): the shipped policy, the expert and
the random walk, N trials each (default 20), in this process and one thread per trial, as one
evaluation worker flies them. For each planner: trials per hour, and each part's share of its time
(the planner's decisions, the OS-2 scan with its farthest-point sampling, the camera, the forward
scan, the coverage update, the flight layer; the rest is resets, checks and bookkeeping).

In-run baseline: the expert's and the random walk's trials flown again computing every sensor, as
every trial did before planners named what they read (``reads``, caveat/eval/adapters.py); their
records must equal the fast trials' (timings aside), and ``speedup`` is the whole evaluation's time
before over after (the policy's trials, which read both sensors, count the same in both).
"""

from __future__ import annotations

import time

TIMED = {"scan_os2": "os2", "render": "camera", "scan_forward": "forward_scan", "fly": "flight"}
TIMING_KEYS = ("seconds", "plan_ms_mean", "plan_ms_median")


class _Clock:
    """Wall time spent in named methods, patched on their classes for the duration of a ``with``."""

    def __init__(self, targets: list[tuple[type, str, str]]) -> None:
        self.targets, self.seconds, self._saved = targets, {}, []

    def __enter__(self) -> _Clock:
        for cls, method, name in self.targets:
            real = getattr(cls, method)

            def timed(*args, _real=real, _name=name, **kwargs):
                t0 = time.perf_counter()
                try:
                    return _real(*args, **kwargs)
                finally:
                    self.seconds[_name] = self.seconds.get(_name, 0.0) + time.perf_counter() - t0

            self._saved.append((cls, method, real))
            setattr(cls, method, timed)
        return self

    def __exit__(self, *exc) -> None:
        for cls, method, real in reversed(self._saved):
            setattr(cls, method, real)
        self._saved.clear()


def _fly(cfg, planner: str, trials: int, policy, every_sensor: bool = False) -> tuple[list[dict], float, dict]:
    """``trials`` trials of ``planner`` in this process: (records, seconds, seconds per part)."""
    import copy

    from caveat.eval import adapters
    from caveat.eval.exploration import run_trial
    from caveat.sim.coverage import CoverageTracker
    from caveat.sim.world import World

    c = copy.deepcopy(cfg)
    c.planner = planner
    cls = adapters.planner_class(planner)
    reads = cls.reads
    if "image" not in reads:
        c.sensors.camera.enabled = False  # as evaluation workers fly them (caveat/eval/run.py)
    targets = [(World, m, name) for m, name in TIMED.items()] + [(cls, "act", "planner"),
                                                                 (CoverageTracker, "update", "coverage")]
    if every_sensor:
        cls.reads = ("points", "image")
    try:
        with _Clock(targets) as clock:
            t0 = time.perf_counter()
            records = [run_trial(c, i, policy if planner == "caveat" else None) for i in range(trials)]
            seconds = time.perf_counter() - t0
    finally:
        cls.reads = reads
    return records, seconds, clock.seconds


def run(repeat: int = 20, seed: int = 0) -> dict:
    """N = ``repeat`` trials per planner (``--repeat``; about 25 min at 20 on the 2-core EPYC)."""
    import torch

    from caveat.config import EvalConfig, compose_entry, to_object
    from caveat.eval.run import resolve_checkpoint
    from caveat.train.sources import load_policy

    torch.set_num_threads(1)  # one thread per trial, as an evaluation's workers
    trials = max(1, int(repeat))
    cfg = to_object(compose_entry("eval", ["env=complex_topology_test", f"seed={seed}", "starts=4",
                                           f"layouts={-(-trials // 4)}"]))
    assert isinstance(cfg, EvalConfig)
    policy = load_policy(resolve_checkpoint(cfg))
    out: dict = {"trials": f"{trials} per planner on complex_topology_test (A_test), seed {seed}, one thread"}
    total_after = total_before = 0.0
    for planner in ("caveat", "expert", "random_walk"):
        _fly(cfg, planner, 1, policy)  # warm-up: compiled kernels, the traced policy, the GL context
        records, seconds, parts = _fly(cfg, planner, trials, policy)
        total_after += seconds
        out[f"{planner}_trials_per_hour"] = round(3600.0 * trials / seconds, 1)
        out[f"{planner}_steps_per_s"] = round(sum(r["steps"] for r in records) / seconds, 1)
        for name in ("planner", *TIMED.values(), "coverage"):
            out[f"{planner}_{name}_share_pct"] = round(100.0 * parts.get(name, 0.0) / seconds, 1)
        if planner == "caveat":
            total_before += seconds
            continue
        before, seconds_before, _ = _fly(cfg, planner, trials, policy, every_sensor=True)
        same = all({k: v for k, v in a.items() if k not in TIMING_KEYS} == {k: v for k, v in b.items()
                                                                             if k not in TIMING_KEYS}
                   for a, b in zip(records, before, strict=True))
        if not same:
            raise RuntimeError(f"{planner}: trials computing every sensor recorded something else than the "
                               "trials that skip what it does not read")
        total_before += seconds_before
        out[f"{planner}_every_sensor_trials_per_hour"] = round(3600.0 * trials / seconds_before, 1)
    out["evaluation_minutes"] = round(total_after / 60.0, 2)
    out["every_sensor_evaluation_minutes"] = round(total_before / 60.0, 2)
    out["speedup"] = round(total_before / total_after, 2)
    out["records_identical"] = True
    return out
