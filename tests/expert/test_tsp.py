import numpy as np
import pytest

from caveat.expert.tsp import brute_force, path_cost, solve_open_atsp


@pytest.mark.parametrize("n", range(1, 9))
def test_exact_solver_is_optimal_against_brute_force(n):
    rng = np.random.default_rng(n)
    for _ in range(5):
        cost = rng.uniform(0, 10, (n + 1, n + 1))
        order = solve_open_atsp(cost)
        assert sorted(order) == list(range(1, n + 1))
        assert path_cost(cost, order) == pytest.approx(brute_force(cost)[1])


def test_open_path_ignores_the_return_to_the_start():
    cost = np.array([[0, 1, 5, 5], [99, 0, 1, 5], [99, 5, 0, 1], [99, 5, 5, 0]], float)
    assert solve_open_atsp(cost) == [1, 2, 3]


def test_large_instances_use_ortools_deterministically():
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 10, (25, 2))
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    a, b = solve_open_atsp(cost, exact_max=8), solve_open_atsp(cost, exact_max=8)
    assert a == b and sorted(a) == list(range(1, 25))
    greedy, here, left = [], 0, set(range(1, 25))
    while left:
        here = min(left, key=lambda j: cost[here, j])
        greedy.append(here)
        left.remove(here)
    assert path_cost(cost, a) <= path_cost(cost, greedy) + 1e-9  # at least as good as nearest neighbour
    with pytest.raises(ValueError):
        solve_open_atsp(np.zeros((3, 4)))



def test_ortools_cost_matrix_gives_the_tours_of_a_python_callback():
    from caveat.expert.tsp import _ortools

    rng = np.random.default_rng(3)
    for k in range(30):
        n = int(rng.integers(12, 30))
        pts = rng.uniform(0, 20, (n, 2))
        cost = np.linalg.norm(pts[:, None] - pts[None], axis=2) * rng.uniform(1, 1.5, (n, n))  # asymmetric
        if k % 3 == 0:
            cost[rng.integers(n), rng.integers(n)] = np.inf
        cost[:, 0] = 0.0  # as solve_open_atsp hands it over: the return to the start is free
        # greedy descent stops at its local optimum long before 60 s: the limit never decides the tour, so
        # a loaded machine cannot cut one variant's search short (2 s, the default, could under the suite)
        order = _ortools(cost, 60.0, arc_costs="matrix")
        assert order == _ortools(cost, 60.0, arc_costs="callback") == solve_open_atsp(cost, exact_max=8,
                                                                                         time_limit=60.0)
        assert sorted(order) == list(range(1, n))


def test_the_descent_is_bounded_by_work_not_time():
    """Beyond exact_tsp, tours end at the local optimum or after ``solutions`` improving solutions: bounds
    on work, so a loaded CPU cannot change a tour (the time limit is far above them). A bound smaller
    than the descent needs stops it early, at a costlier tour; the default bound leaves a 60-node tour,
    a room's size and more, at its optimum; every bound gives the same tour twice."""
    from caveat.expert.tsp import _ortools

    rng = np.random.default_rng(11)
    pts = rng.uniform(0, 40, (61, 2))
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=2) * rng.uniform(1, 1.3, (61, 61))
    cost[:, 0] = 0.0

    def length(order):
        path = [0, *order]
        return sum(cost[a, b] for a, b in zip(path[:-1], path[1:], strict=False))

    free = _ortools(cost, 60.0)
    assert solve_open_atsp(cost) == free  # the default bound (200 solutions) is not reached here
    early = _ortools(cost, 60.0, solutions=3)
    assert early == _ortools(cost, 60.0, solutions=3) and sorted(early) == list(range(1, 61))
    assert length(early) > length(free) + 1e-6
