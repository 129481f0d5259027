import numpy as np

from caveat.geometry.frontier import _N6, _N26, grow_clusters, update_frontier_flags
from caveat.geometry.search import distance_field, line_of_sight, shortest_path


def test_astar_is_optimal_and_avoids_obstacles():
    rng = np.random.default_rng(0)
    blocked = rng.random((30, 30, 4)) < 0.25
    blocked[0, 0, 0] = blocked[29, 29, 3] = False
    d = distance_field(blocked, (0, 0, 0))
    path = shortest_path(blocked, (0, 0, 0), (29, 29, 3))
    if np.isfinite(d[29, 29, 3]):
        steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert abs(steps.sum() - d[29, 29, 3]) < 1e-9  # A* length equals the Dijkstra distance
        assert not blocked[tuple(path.T)].any()
        assert (np.abs(np.diff(path, axis=0)).max(axis=1) == 1).all()
    else:
        assert len(path) == 0


def test_no_corner_cutting_and_planar_fields():
    blocked = np.zeros((5, 5, 1), bool)
    blocked[1, 0, 0] = blocked[0, 1, 0] = True
    assert np.isinf(distance_field(blocked, (0, 0, 0))[1, 1, 0])  # the diagonal squeezes between two walls
    plane = np.zeros((10, 10), bool)
    plane[5, :9] = True
    d = distance_field(plane, (0, 0))
    assert d.shape == (10, 10) and np.isfinite(d[9, 0]) and d[9, 0] > 9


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
