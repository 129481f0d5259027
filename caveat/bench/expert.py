"""Expert benchmark on a ``four_rooms`` scene (or ``--family``): map carving, path search and the full
decision step.

* ``carve_rays_per_s``: forward-LiDAR beams integrated into the occupancy/TSDF map per second
  (numba DDA with per-scan deduplication); baseline in the same run: the same carving written as a
  plain Python loop over beams and voxels (``python_carve_rays_per_s``) on a subset of beams;
* ``astar_ms``: a 26-connected A* path across the explored map (a :class:`PathSearch` reused
  between calls, as the expert keeps one; ``astar_fresh_workspace_ms``: the same search allocating
  its grid-sized workspace on every call; since 2026-12-24 both read each expanded cell's
  neighbourhood once, so neither is the code timed before that date); baseline: scipy's compiled
  Dijkstra (``scipy.sparse.csgraph``) on the same grid graph, graph construction excluded;
* ``dilate_ms``: the planning grid's inflation (the (2k+1)^3-cube dilation of the occupied voxels,
  k = 2 by default) over the whole final map, as three separable 1-D running maxima; baseline in the same run:
  ``scipy.ndimage.binary_dilation`` with the cube (the same mask, test);
* ``tsp_ms``: the tour over 30 random asymmetric instances of 11-29 viewpoints and the start (OR-Tools' greedy
  descent, costs as a matrix); baseline in the same run: the same search with the costs read
  through a Python callback (``tsp_callback_ms``, the same tours, checked);
* ``expert_step_ms_median``: a full ``FrontierExpert.act`` (integration, frontier update,
  viewpoints, tour, refinement, path, safety check) along a whole episode. With another family than
  ``four_rooms`` (``--family building``: the building-scale case, its episode as long as an
  evaluation's scene budget, caveat/eval/budget.py), the same run also flies ``four_rooms`` seed 0 as
  the baseline (``four_rooms_step_ms_median``, and the ratio).
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from caveat.bench import median_seconds


def _python_carve(state, origin_g, ends_g):
    """Reference carving: per beam, walk voxels in small steps and mark free / the end occupied."""
    nx, ny, nz = state.shape
    for e in ends_g:
        d = e - origin_g
        length = float(np.linalg.norm(d))
        n = max(1, int(math.ceil(length / 0.25)))
        for s in range(n + 1):
            p = origin_g + d * (s / n)
            i, j, k = int(p[0]), int(p[1]), int(p[2])
            if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
                state[i, j, k] = 2 if s == n else max(state[i, j, k], 1)


def _tsp(seed: int, n: int = 30) -> tuple[float, float]:
    """Mean seconds per tour with the costs as a matrix and through a Python callback (same tours)."""
    from caveat.expert.tsp import _ortools

    rng = np.random.default_rng(seed)
    costs = []
    for _ in range(n):
        k = int(rng.integers(12, 31))
        pts = rng.uniform(0, 20, (k, 2))
        costs.append(np.linalg.norm(pts[:, None] - pts[None], axis=2) * rng.uniform(1, 1.5, (k, k)))
    _ortools(costs[0], 2.0)  # warm-up: OR-Tools' first model
    seconds = {}
    for arcs in ("matrix", "callback"):
        t0 = time.perf_counter()
        seconds[arcs] = [_ortools(c, 2.0, arcs) for c in costs]
        seconds[arcs + "_s"] = (time.perf_counter() - t0) / n
    if seconds["matrix"] != seconds["callback"]:
        raise RuntimeError("the matrix and the callback gave different tours")
    return seconds["matrix_s"], seconds["callback_s"]


def _episode(family: str, seed: int):
    """A whole expert episode in scene ``seed`` of ``family``: (env, expert, rollout, decision seconds).
    The episode may run as long as an evaluation's budget for the scene."""
    from caveat.config import sim_config
    from caveat.eval.budget import scene_caps
    from caveat.expert.configuration import ExpertConfig
    from caveat.expert.explorers import make_expert
    from caveat.expert.rollout import run_expert
    from caveat.sim.env import CaveatEnv
    from caveat.sim.registry import family as family_of

    cfg = sim_config(env={"family": family}, sensors={"camera": {"enabled": False}})
    env = CaveatEnv(cfg)
    steps = ExpertConfig().max_steps
    if family_of(family).budget == "scene":
        env.reset(seed=seed, options={"scene_seed": seed})
        area = env.coverage.reference.floor_area(env.scene.storeys, cfg.coverage.z_band)
        steps = scene_caps(area)[0]
        env.budget_steps = steps
    expert = make_expert(ExpertConfig(max_steps=steps), cfg.flight, cfg.sensors.forward)
    times = []
    orig = expert.act

    def timed(scan, pose):
        t0 = time.perf_counter()
        out = orig(scan, pose)
        times.append(time.perf_counter() - t0)
        return out

    expert.act = timed
    ro = run_expert(env, expert, seed=seed, max_steps=steps, options={"scene_seed": seed}, record=False)
    return env, expert, ro, times


def run(repeat: int = 30, seed: int = 0, family: str = "four_rooms") -> dict:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from caveat.geometry.search import _COST, _OFFS, PathSearch

    env, expert, ro, times = _episode(family, seed)
    baseline = {}
    if family != "four_rooms":
        base_env, _, base_ro, base_times = _episode("four_rooms", 0)
        base_env.close()
        baseline = {"four_rooms_step_ms_median": round(1e3 * statistics.median(base_times), 1),
                    "step_ratio_to_four_rooms": round(statistics.median(times) / statistics.median(base_times), 1)}
    m = expert.map
    scan = env.world.scan_forward()
    n_beams = len(scan.ranges)

    def carve():
        m.integrate(scan.origin, scan.endpoints, scan.hit)

    t_carve = median_seconds(carve, repeat)
    sub = scan.endpoints[:: max(1, n_beams // 256)]
    scratch = np.zeros(m.grid.shape, np.uint8)
    t0 = time.perf_counter()
    _python_carve(scratch, m.to_grid(scan.origin), m.to_grid(sub))
    t_py = time.perf_counter() - t0

    free = np.argwhere(~m.blocked)
    d = np.linalg.norm(free[:, None, :2] - free[None, :1, :2], axis=2)[:, 0] if len(free) else np.zeros(0)
    start, goal = free[0], free[int(np.argmax(d))]
    search = PathSearch()  # its workspace reused between calls, as the expert's
    path = search(m.blocked, start, goal)  # also the warm-up of the timed calls
    t_astar = median_seconds(lambda: search(m.blocked, start, goal), max(3, repeat // 5), warmup=0)
    if not np.array_equal(PathSearch()(m.blocked, start, goal), path):
        raise RuntimeError("a reused PathSearch found another path than a fresh one")
    t_astar_fresh = median_seconds(lambda: PathSearch()(m.blocked, start, goal), max(3, repeat // 5), warmup=0)
    idx = -np.ones(m.grid.shape, np.int64)
    idx[tuple(free.T)] = np.arange(len(free))
    rows, cols, w = [], [], []
    for off, c in zip(_OFFS, _COST, strict=True):
        b = free + off
        ok = np.all((b >= 0) & (b < np.asarray(m.grid.shape)), axis=1)
        a, b = free[ok], b[ok]
        ok = idx[tuple(b.T)] >= 0
        rows.append(idx[tuple(a[ok].T)])
        cols.append(idx[tuple(b[ok].T)])
        w.append(np.full(int(ok.sum()), c))
    g = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(len(free), len(free))).tocsr()
    t0 = time.perf_counter()
    dijkstra(g, indices=int(idx[tuple(start)]))
    t_dij = time.perf_counter() - t0
    from scipy import ndimage

    from caveat.expert.map import dilate_cube

    occupied = m.occupied() | (m.hits > 0)
    k = max(1, m.k_occ)  # 2 at the default 0.1 m voxels and 0.2 m inflation
    if not np.array_equal(dilate_cube(occupied, k), ndimage.binary_dilation(occupied, np.ones((2 * k + 1,) * 3, bool))):
        raise RuntimeError("separable dilation differs from scipy's binary_dilation")
    t_dilate = median_seconds(lambda: dilate_cube(occupied, k), max(3, repeat // 3))
    t_scipy_dilate = median_seconds(lambda: ndimage.binary_dilation(occupied, np.ones((2 * k + 1,) * 3, bool)),
                                    max(3, repeat // 3))
    t_tsp, t_tsp_cb = _tsp(seed)
    env.close()
    return {
        "scene": f"{family} seed {seed}, expert episode of {ro.steps} steps, {ro.coverage[-1]:.1f} % coverage",
        "carve_rays_per_s": round(n_beams / t_carve),
        "python_carve_rays_per_s": round(len(sub) / t_py),
        "carve_speedup": round((t_py / len(sub)) / (t_carve / n_beams), 1),
        "astar_ms": round(1e3 * t_astar, 2),
        "astar_path_cells": int(len(path)),
        "astar_fresh_workspace_ms": round(1e3 * t_astar_fresh, 2),
        "scipy_dijkstra_ms": round(1e3 * t_dij, 2),
        "astar_speedup_vs_scipy_dijkstra": round(t_dij / t_astar, 1),
        "dilate_ms": round(1e3 * t_dilate, 2),
        "scipy_binary_dilation_ms": round(1e3 * t_scipy_dilate, 2),
        "dilate_speedup": round(t_scipy_dilate / t_dilate, 1),
        "tsp_ms": round(1e3 * t_tsp, 2),
        "tsp_callback_ms": round(1e3 * t_tsp_cb, 2),
        "tsp_speedup": round(t_tsp_cb / t_tsp, 1),
        "expert_step_ms_median": round(1e3 * statistics.median(times), 1),
        "expert_step_ms_p90": round(1e3 * float(np.percentile(times, 90)), 1),
        **baseline,
        "map_voxels": int(m.grid.size),
    }
