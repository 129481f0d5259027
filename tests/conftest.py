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

import caveat  # noqa: F401, E402  (sets the headless GL default before MuJoCo is imported)
from caveat.config import SimConfig, sim_config  # noqa: E402
from caveat.sim.layout import Plan  # noqa: E402
from caveat.sim.registry import names  # noqa: E402
from caveat.sim.scene import Box, Scene  # noqa: E402

TRAIN_FAMILIES = names("train")  # A_train..D_train
TEST_FAMILIES = names("test")  # A_test, B_test
FAMILIES = TRAIN_FAMILIES + TEST_FAMILIES


def pytest_configure(config) -> None:
    """Under pytest-xdist (`make test` runs one worker per core), each worker and every process it
    starts (subprocess.run, spawned pools: they inherit OMP_NUM_THREADS) get an equal share of the
    cores. Intra-op threads of busy processes that oversubscribe the cores spin against each other (a
    tiny training step ran about 10x slower beside the suite than alone). Tests that open loopback
    ports (DDS, Rerun's catalog server, Ray, torch.distributed) carry
    ``@pytest.mark.xdist_group("loopback")``: with ``--dist loadgroup`` they run one at a time, on one
    worker. The tests that share an expensive module-scoped fixture (an ONNX export, a reference
    collection) are a group of their own, so that one worker builds the fixture once. xdist joins every
    group mark of a test and its module into one name, so a ``loopback`` test never also carries a
    module-wide group mark."""
    if int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1:
        import torch

        torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))  # in case torch came in first


def pytest_collection_modifyitems(config, items) -> None:
    """Modules with a ``slow`` test are collected first, each module's tests in their order. Under
    ``--dist loadgroup`` xdist hands out the ``xdist_group`` groups first (largest first), then single
    tests in collection order, so a long end-to-end test no longer starts last and leaves the other
    worker idle at the end; modules stay whole, so module-scoped fixtures are not rebuilt."""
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


ROOT = Path(__file__).resolve().parents[1]


def run_module(*args: str, cwd) -> str:
    """``python -m ...`` from ``cwd`` with this checkout importable; asserts success, returns stdout."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    out = subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout
