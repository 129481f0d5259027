"""Open asymmetric TSP from the current state (FUEL's global tour).

The cost matrix ``C`` is (N + 1) x (N + 1): row/column 0 is the current state, and FUEL sets
column 0 to zero so the tour is an open path that starts at 0 and ends anywhere. Up to
``exact_max`` clusters the Held-Karp dynamic program gives the optimum; beyond that, OR-Tools'
routing solver (cheapest-arc start, then greedy local descent: deterministic).
"""

from __future__ import annotations

import itertools

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _held_karp(c):
    """Optimal open path 0 -> all of 1..n (no return): c (n+1, n+1). Returns (order of 1..n, cost)."""
    n = c.shape[0] - 1
    full = (1 << n) - 1
    dp = np.full((1 << n, n), np.inf)
    par = np.full((1 << n, n), -1, np.int64)
    for j in range(n):
        dp[1 << j, j] = c[0, j + 1]
    for mask in range(1, full + 1):
        for j in range(n):
            if not (mask >> j) & 1:
                continue
            d = dp[mask, j]
            if d == np.inf:
                continue
            for k in range(n):
                if (mask >> k) & 1:
                    continue
                m2 = mask | (1 << k)
                nd = d + c[j + 1, k + 1]
                if nd < dp[m2, k]:
                    dp[m2, k] = nd
                    par[m2, k] = j
    best, last = np.inf, -1
    for j in range(n):
        if dp[full, j] < best:
            best, last = dp[full, j], j
    order = np.empty(n, np.int64)
    mask = full
    for q in range(n - 1, -1, -1):
        order[q] = last + 1
        prev = par[mask, last]
        mask &= ~(1 << last)
        last = prev
    return order, best


def path_cost(cost: np.ndarray, order) -> float:
    """Cost of the open path 0 -> order[0] -> order[1] -> ..."""
    seq = [0, *order]
    return float(sum(cost[a, b] for a, b in zip(seq[:-1], seq[1:], strict=True)))


def brute_force(cost: np.ndarray) -> tuple[list[int], float]:
    """Reference: the best open path by enumeration (n! orders; tests only)."""
    n = cost.shape[0] - 1
    best = min(itertools.permutations(range(1, n + 1)), key=lambda o: path_cost(cost, o))
    return list(best), path_cost(cost, best)


def _ortools(cost: np.ndarray, time_limit: float, arc_costs: str = "matrix", solutions: int = 0) -> list[int]:
    """OR-Tools' greedy descent from the cheapest-arc path, stopped at a local optimum or after
    ``solutions`` improving solutions (0: no bound), whichever comes first. ``arc_costs="callback"``
    reads the costs through a Python transit callback instead of a matrix: the same tours, 5x slower
    (the former code, kept as the expert benchmark's baseline)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = cost.shape[0]
    scale = 1000.0 / max(float(np.max(cost[np.isfinite(cost)])), 1e-9)
    c = np.where(np.isfinite(cost), cost * scale, 1e9).round().astype(np.int64)
    c[:, 0] = 0  # open path: returning to the start is free
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    # the costs as a matrix OR-Tools reads natively: the same arc costs, and so the same tours, as a
    # Python transit callback, without a Python call per arc evaluation (docs/benchmarks.md)
    if arc_costs == "matrix":
        cb = routing.RegisterTransitMatrix(c.tolist())
    else:
        cb = routing.RegisterTransitCallback(lambda i, j: int(c[manager.IndexToNode(i), manager.IndexToNode(j)]))
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    # greedy descent stops at a local optimum, or after a number of solutions: bounds on work, so the
    # tour never depends on the machine's speed or load. A time limit does: at building scale a tour of
    # 170 clusters took 1.6 s beside a training run and more under heavier load, past the former 2 s
    # limit, and runs of one trial parted there (docs/studies/stretch-bans.md). The time limit is a
    # safety net far above that
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GREEDY_DESCENT
    params.time_limit.FromMilliseconds(max(1, int(1000 * time_limit)))
    if solutions:
        params.solution_limit = solutions
    sol = routing.SolveWithParameters(params)
    if sol is None:
        raise RuntimeError("OR-Tools found no tour")
    order, idx = [], routing.Start(0)
    while True:
        idx = sol.Value(routing.NextVar(idx))
        if routing.IsEnd(idx):
            break
        order.append(manager.IndexToNode(idx))
    return order


def solve_open_atsp(cost: np.ndarray, exact_max: int = 11, time_limit: float = 60.0, solutions: int = 200) -> list[int]:
    """Visiting order of nodes 1..N (an open path from node 0) for the (N+1, N+1) matrix ``cost``."""
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.shape[0] != cost.shape[1] or cost.shape[0] < 1:
        raise ValueError(f"cost must be a square (N+1, N+1) matrix, got {cost.shape}")
    n = cost.shape[0] - 1
    if n == 0:
        return []
    if n == 1:
        return [1]
    c = cost.copy()
    c[:, 0] = 0.0
    if n <= exact_max:
        big = np.where(np.isfinite(c), c, 1e9)
        return [int(v) for v in _held_karp(big)[0]]
    return _ortools(c, time_limit, solutions=solutions)
