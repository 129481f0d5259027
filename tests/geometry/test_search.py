import numpy as np

from caveat.geometry.frontier import _N6, _N26, grow_clusters, update_frontier_flags
from caveat.geometry.search import PathSearch, distance_field, line_of_sight, shortest_path


def _graph_distance(blocked: np.ndarray, start, moves: dict | None = None) -> np.ndarray:
    """Shortest 26-connected distances (voxels) from ``start`` computed independently of
    caveat.geometry.search: the graph of free cells, an edge to each neighbour whose move leaves every
    cell of its bounding box free (no corner cutting), weighted by its length; scipy's Dijkstra.
    ``moves``: other neighbours, {offset: weight}."""
    from itertools import product

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    shape = blocked.shape
    ids = np.arange(blocked.size).reshape(shape)
    rows, cols, weights = [], [], []
    if moves is None:
        moves = {off: np.linalg.norm(off) for off in product((-1, 0, 1), repeat=3) if off != (0, 0, 0)}
    for off, weight in moves.items():
        ok = ~blocked  # the move from free cell c to c + off: every cell c + b, b in the box of off, free
        for box in product(*[range(min(0, o), max(0, o) + 1) for o in off]):
            if box == (0, 0, 0):
                continue
            free = np.zeros(shape, bool)
            src = tuple(slice(max(0, -b), n - max(0, b)) for b, n in zip(box, shape, strict=True))
            dst = tuple(slice(max(0, b), n - max(0, -b)) for b, n in zip(box, shape, strict=True))
            free[src] = ~blocked[dst]
            ok &= free
        c = np.flatnonzero(ok.ravel())
        rows.append(c)
        cols.append(c + int(np.dot(off, [shape[1] * shape[2], shape[2], 1])))  # ok: c + off is in the grid
        weights.append(np.full(len(c), float(weight)))
    g = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(blocked.size, blocked.size)).tocsr()
    return dijkstra(g, indices=int(ids[tuple(start)])).reshape(shape)


def _check_path(blocked, path, start, goal):
    """Cells from start to goal, free, each step to a neighbour without cutting a blocked corner."""
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    assert not blocked[tuple(path.T)].any()
    steps = np.diff(path, axis=0)
    assert (np.abs(steps).max(axis=1) == 1).all()
    for cell, step in zip(path[:-1], steps, strict=True):
        for box in np.ndindex(*(abs(int(s)) + 1 for s in step)):
            assert not blocked[tuple(cell + np.sign(step) * box)]


def test_astar_is_optimal_and_avoids_obstacles():
    """Two fixed grids, so that both cases are checked for certain: one where the goal is reachable (A*'s
    path is free, never cuts a corner, and is as long as the Dijkstra field's and an independent scipy
    shortest path's distance), one where a wall seals it off (no path, an infinite distance).

    Mutation caught: an inadmissible heuristic in ``astar`` (the octile distance times 3: a longer path)."""
    rng = np.random.default_rng(0)
    blocked = rng.random((30, 30, 4)) < 0.25
    start, goal = (0, 0, 0), (29, 29, 3)
    blocked[start] = blocked[goal] = False
    d = distance_field(blocked, start)
    reference = _graph_distance(blocked, start)
    assert np.isfinite(d[goal])  # this grid's goal is reachable
    np.testing.assert_allclose(d, reference, atol=1e-9)  # the whole Dijkstra field, inf where unreachable
    path = shortest_path(blocked, start, goal)
    _check_path(blocked, path, start, goal)
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert abs(length - reference[goal]) < 1e-9  # A* length equals the shortest distance
    assert length > np.sqrt(29**2 + 29**2 + 3**2) + 1.0  # the obstacles made it detour: a real search

    walled = blocked.copy()
    walled[15] = True  # a wall across the whole grid at x = 15
    assert np.isinf(distance_field(walled, start)[goal]) and np.isinf(_graph_distance(walled, start)[goal])
    assert len(shortest_path(walled, start, goal)) == 0


def _reference_astar(blocked, start, goal):
    """A* written independently in plain Python with the documented order: 26 neighbours with their
    Euclidean lengths, no corner cutting, the octile heuristic, the open set ordered by (f, -g, i, j, k)."""
    import heapq
    from itertools import product

    shape = blocked.shape

    def free(c):
        return all(0 <= a < n for a, n in zip(c, shape, strict=True)) and not blocked[c]

    def h(c):
        d = sorted((abs(a - b) for a, b in zip(c, goal, strict=True)), reverse=True)
        return np.sqrt(3) * d[2] + np.sqrt(2) * (d[1] - d[2]) + (d[0] - d[1])

    moves = [m for m in product((-1, 0, 1), repeat=3) if m != (0, 0, 0)]
    if not free(goal):
        return []
    g, parent, heap = {start: 0.0}, {start: None}, [(h(start), -0.0, *start)]
    while heap:
        _, negd, *c = heapq.heappop(heap)
        c, d = tuple(c), -negd
        if d > g[c]:
            continue
        if c == goal:
            path = [c]
            while parent[path[-1]] is not None:
                path.append(parent[path[-1]])
            return path[::-1]
        for m in moves:
            box = product(*[range(min(0, o), max(0, o) + 1) for o in m])
            if not all(free(tuple(a + b for a, b in zip(c, o, strict=True))) for o in box if o != (0, 0, 0)):
                continue
            n = tuple(a + b for a, b in zip(c, m, strict=True))
            nd = d + float(np.linalg.norm(m))
            if nd < g.get(n, np.inf):
                g[n], parent[n] = nd, c
                heapq.heappush(heap, (nd + h(n), -nd, *n))
    return []


def test_astar_finds_the_reference_path_cell_for_cell():
    """Which of several equally short paths A* returns is fixed by its open set's order: on 20 random
    grids the compiled search returns exactly the path of a plain-Python A* with the documented order
    (so the expert's decisions do not depend on how the search is implemented).
    Mutation caught: ties in f broken by the shallower node, or by the cell's index reversed."""
    rng = np.random.default_rng(11)
    search = PathSearch()
    for _ in range(20):
        blocked = rng.random((14, 12, 4)) < 0.25
        start = tuple(int(rng.integers(0, n)) for n in blocked.shape)
        goal = tuple(int(rng.integers(0, n)) for n in blocked.shape)
        blocked[start] = False
        reference = _reference_astar(blocked, start, goal)
        assert [tuple(c) for c in search(blocked, start, goal)] == reference


def test_a_reused_path_search_equals_fresh_searches():
    """A :class:`PathSearch` keeps its workspace between calls (stale costs from the last search
    must not count): over 12 random grids of one shape and then one of another, every path equals a
    fresh search's cell for cell and is as long as the independent scipy distance, and an unreachable
    goal after a reachable one gives no path.

    Mutation caught: ``seen`` not compared with the call's stamp (old costs block new improvements)."""
    rng = np.random.default_rng(3)
    search = PathSearch()
    for trial in range(13):
        shape = (24, 20, 5) if trial < 12 else (16, 16, 3)
        blocked = rng.random(shape) < 0.3
        start = tuple(int(rng.integers(0, n)) for n in shape)
        goal = tuple(int(rng.integers(0, n)) for n in shape)
        blocked[start] = blocked[goal] = False
        path = search(blocked, start, goal)
        np.testing.assert_array_equal(path, PathSearch()(blocked, start, goal))
        reference = _graph_distance(blocked, start)[goal]
        if np.isfinite(reference):
            _check_path(blocked, path, start, goal)
            assert abs(np.linalg.norm(np.diff(path, axis=0), axis=1).sum() - reference) < 1e-9
        else:
            assert len(path) == 0
    assert search.shape == (16, 16, 3) and search.stamp == 1  # a new shape: a new workspace
    walled = np.zeros((16, 16, 3), bool)
    walled[8] = True
    assert len(search(walled, (0, 0, 0), (15, 15, 2))) == 0


def test_no_corner_cutting_and_planar_fields():
    blocked = np.zeros((5, 5, 1), bool)
    blocked[1, 0, 0] = blocked[0, 1, 0] = True
    assert np.isinf(distance_field(blocked, (0, 0, 0))[1, 1, 0])  # the diagonal squeezes between two walls
    plane = np.zeros((10, 10), bool)
    plane[5, :9] = True
    d = distance_field(plane, (0, 0))
    assert d.shape == (10, 10) and np.isfinite(d[9, 0]) and d[9, 0] > 9


def test_layered_field_equals_a_graph_search_with_storey_moves():
    """``rise``: 8-connected within a layer, straight up or down between layers at that cost; a
    slab (a blocked layer) is crossed only through its openings. Mutations caught: diagonal moves
    between layers (26-connected), or the rise cost ignored (1 voxel)."""
    rng = np.random.default_rng(4)
    blocked = rng.random((14, 12, 3)) < 0.2
    blocked[:, :, 1] = True  # the layer between two storeys: a slab ...
    blocked[10:12, 2:4, 1] = False  # ... with one stairwell
    start, goal = (0, 0, 0), (0, 1, 2)
    blocked[start] = blocked[goal] = False
    rise = 7.5
    moves = {(di, dj, 0): np.hypot(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)}
    moves |= {(0, 0, -1): rise, (0, 0, 1): rise}
    d = distance_field(blocked, start, rise=rise)
    reference = _graph_distance(blocked, start, moves)
    np.testing.assert_allclose(d, reference, atol=1e-9)
    assert np.isfinite(d[goal]) and d[goal] > 2 * rise + 2 * 9  # up the stairwell and back, not through the slab


def test_line_of_sight():
    blocked = np.zeros((20, 20, 3), bool)
    blocked[10, 5:15, :] = True
    assert not line_of_sight(blocked, np.array([2.5, 10.5, 1.5]), np.array([17.5, 10.5, 1.5]), 0.3)
    assert line_of_sight(blocked, np.array([2.5, 2.5, 1.5]), np.array([17.5, 2.5, 1.5]), 0.3)


def test_frontier_flags_and_26_connected_clusters():
    state = np.zeros((20, 20, 6), np.uint8)
    state[:10, :, :] = 1  # known free half-space ...
    state[:, 12:, :] = 1  # ... and a free strip: two frontier faces meeting in an L
    state[2:4, 2:4, 2] = 2  # an occupied block inside the free space is not a frontier
    flags = np.zeros(state.shape, bool)
    hits = np.zeros(state.shape, np.uint16)
    hits[9, 0, 2] = 1  # a free voxel that holds a return is surface, not frontier
    n = update_frontier_flags(state, hits, flags, np.array([0, 0, 0]), np.array([19, 19, 5]), 1, 4, _N6)
    assert n == flags.sum() > 0
    assert not flags[:, :, 0].any() and not flags[:, :, 5].any()  # outside the box's layers
    assert flags[9, 5, 2] and not flags[8, 5, 2] and not flags[2, 2, 2] and not flags[9, 0, 2]
    labels = np.full(state.shape, -1, np.int32)
    cells, offsets = grow_clusters(flags, labels, np.array([0, 0, 0]), np.array([19, 19, 5]), _N26, 0)
    assert len(offsets) == 2  # the L is one 26-connected cluster
    assert offsets[-1] == flags.sum() and (labels[flags] == 0).all()
