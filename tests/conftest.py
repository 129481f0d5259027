"""Shared fixtures. Importing caveat first makes MuJoCo render headless (MUJOCO_GL=egl)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

# Under pytest-xdist each worker gets its share of the cores (pytest_configure below): set before numpy,
# numba and torch are imported, so that their thread pools (OpenBLAS, OpenMP) read it too.
if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1:
    os.environ["OMP_NUM_THREADS"] = str(max(1, len(os.sched_getaffinity(0))
                                            // int(os.environ["PYTEST_XDIST_WORKER_COUNT"])))

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

import caveat  # noqa: F401, E402  (sets the headless GL default before MuJoCo is imported)
from caveat.config import SimConfig, sim_config  # noqa: E402
from caveat.sim.layout import Plan  # noqa: E402
from caveat.sim.registry import names  # noqa: E402
from caveat.sim.scene import Box, Scene  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]  # the checkout: tests run from any working directory
TRAIN_FAMILIES = names("train")  # A_train..D_train
TEST_FAMILIES = names("test")  # A_test, B_test
FAMILIES = TRAIN_FAMILIES + TEST_FAMILIES
BUILDING_FAMILIES = names("building", "building_test")  # building floors (training and unseen)


# -- hypothesis: two profiles, chosen by HYPOTHESIS_PROFILE ------------------------------------------
# ``ci`` (the default, what `make test` and .ci/run use): every example count as written, seeded
# (derandomize), so a failure reproduces. ``dev`` (`make test-fast`): a quarter of the examples, same seeds.
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "dev"):
    raise pytest.UsageError(f"HYPOTHESIS_PROFILE must be 'ci' or 'dev', got {PROFILE!r}")
for _name in ("ci", "dev"):
    settings.register_profile(_name, derandomize=True, deadline=None, database=None,
                              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
settings.load_profile(PROFILE)


def examples(n: int) -> int:
    """``n`` hypothesis examples under the ``ci`` profile, a quarter of them (at least 10) under ``dev``."""
    return n if PROFILE == "ci" else max(10, n // 4)


# Under CI every extra that `make test` installs is present, so a test skipped for a missing import (or
# for any other reason) is a failure there, not a line in -ra's summary that nobody reads.
CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def _ci_skip_failure(report, where: str) -> None:
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    report.outcome = "failed"
    report.longrepr = f"skipped under CI=true ({where}): {reason}; `make test` installs every extra a test needs"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """A module skipped at import (``pytest.importorskip`` at module level) fails under CI."""
    outcome = yield
    report = outcome.get_result()
    if CI and report.skipped:
        _ci_skip_failure(report, "the whole module")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A skipped test fails under CI (xfail is not a skip: it stays as it is)."""
    outcome = yield
    report = outcome.get_result()
    if CI and report.skipped and not hasattr(report, "wasxfail"):
        _ci_skip_failure(report, report.when)


def pytest_terminal_summary(terminalreporter) -> None:
    """Every skipped test, by name and reason, whatever the -r flags (an empty list says so)."""
    skipped = terminalreporter.stats.get("skipped", [])
    terminalreporter.section("skipped tests")
    for rep in skipped:
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        terminalreporter.line(f"SKIPPED {rep.nodeid or rep.fspath}: {reason}")
    terminalreporter.line(f"{len(skipped)} skipped" + (" (CI=true turns any skip into a failure)" if not CI else ""))


def pytest_configure(config) -> None:
    """Under pytest-xdist (`make test` runs one worker per core), each worker and every process it
    starts (subprocess.run, spawned pools: they inherit OMP_NUM_THREADS) get an equal share of the
    cores. Intra-op threads of busy processes that oversubscribe the cores spin against each other (a
    tiny training step ran about 10x slower beside the suite than alone)."""
    if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1:
        import torch

        torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))  # in case torch came in first


# Groups for what really conflicts between two xdist workers (`--dist loadgroup`): a fixed resource that
# two processes cannot share. Any other test runs in its module's group, so a module-scoped fixture (a
# tiny training run, an ONNX export, a reference collection) is built once, on one worker.
CONFLICTS = {
    "dds": "DDS domain 97 (tests/deploy): two participants on one domain would read each other's topics",
    "ray": "a local Ray cluster (tests/eval, tests/expert): one at a time keeps the two cores to one cluster",
    "rerun": "Rerun's catalog server and viewer (tests/viz)",
}


def pytest_collection_modifyitems(config, items) -> None:
    """Every test without an ``xdist_group`` of :data:`CONFLICTS` joins its module's group; modules
    with a ``slow`` test are collected first, each module's tests in their order. `make test` passes
    ``--no-loadscope-reorder``, so xdist hands the groups out in this order (slow modules first) and a
    long end-to-end module no longer starts last and leaves the other worker idle at the end."""
    for item in items:
        marks = [m.kwargs.get("name", m.args[0] if m.args else None) for m in item.iter_markers("xdist_group")]
        unknown = set(marks) - set(CONFLICTS)
        if unknown:
            raise pytest.UsageError(f"{item.nodeid}: xdist_group {sorted(unknown)} is not one of "
                                    f"tests/conftest.py CONFLICTS {sorted(CONFLICTS)}")
        if not marks:
            item.add_marker(pytest.mark.xdist_group(item.path.relative_to(ROOT).as_posix()))
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)  # stable: the order within each group stays


def tiny_room(length: float = 3.0, width: float = 2.5, height: float = 2.4, crate: bool = True) -> Scene:
    """A closed box room (floor, ceiling, four walls), optionally with one crate in a corner."""
    boxes, openings = Plan((0.0, 0.0), (length, width), height, 0.1).boxes(np.random.default_rng(0))
    if crate:
        boxes.append(Box((length - 0.6, 0.4, 0.4), (0.3, 0.3, 0.4), kind="crate", material="wood"))
    return Scene("tiny_room", 0, (np.zeros(3), np.array([length, width, height])), 0.0,
                 (1.0, 1.2, 1.2, 0.0), boxes=boxes, openings=openings)


@pytest.fixture
def room() -> Scene:
    return tiny_room()


@pytest.fixture
def cfg() -> SimConfig:
    return SimConfig()


@pytest.fixture
def fast_cfg() -> SimConfig:
    """Defaults with a 512-column OS-2 (same code paths, less work)."""
    return sim_config(sensors={"os2": {"columns": 512}})



def run_module(*args: str, cwd, status: int = 0) -> str:
    """``python -m ...`` from ``cwd`` with this checkout importable; asserts its exit status (``status``,
    success by default), returns stdout."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    out = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == status, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout
