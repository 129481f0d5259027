import numpy as np
import pytest

from caveat.geometry.voxel import VoxelGrid, mark_segments


def test_axis_aligned_segment_marks_exactly_its_voxels():
    g = VoxelGrid(np.zeros(3), 1.0, (10, 4, 4))
    marks = np.zeros(g.shape, np.uint8)
    n = mark_segments(marks, g, np.array([0.5, 1.5, 1.5]), np.array([[6.2, 1.5, 1.5]]))
    assert n == 7  # voxels 0..6 along x, the endpoint's voxel included
    assert marks[:7, 1, 1].all() and marks.sum() == 7


def test_diagonal_segment_is_connected_and_clipped_to_the_grid():
    g = VoxelGrid(np.zeros(3), 0.5, (8, 8, 8))
    marks = np.zeros(g.shape, np.uint8)
    mark_segments(marks, g, np.array([-1.0, -1.0, 0.3]), np.array([[6.0, 5.0, 0.3]]))
    idx = np.argwhere(marks)
    assert len(idx) > 0 and (idx[:, 2] == 0).all()
    # consecutive voxels along the ray differ by one step on one axis (a 6-connected walk)
    order = np.argsort(idx[:, 0] + idx[:, 1])
    steps = np.abs(np.diff(idx[order], axis=0)).sum(axis=1)
    assert (steps == 1).all()


def test_weights_count_only_new_reference_voxels():
    g = VoxelGrid(np.zeros(3), 1.0, (5, 1, 1))
    marks = np.zeros(g.shape, np.uint8)
    w = np.zeros(g.shape, np.uint8)
    w[[1, 3], 0, 0] = 1
    o = np.array([0.5, 0.5, 0.5])
    assert mark_segments(marks, g, o, np.array([[4.5, 0.5, 0.5]]), w) == 2
    assert mark_segments(marks, g, o, np.array([[4.5, 0.5, 0.5]]), w) == 0  # already observed
    with pytest.raises(ValueError):
        mark_segments(marks.astype(bool), g, o, np.array([[1.0, 0.5, 0.5]]))


def test_covering_grid_and_indices():
    g = VoxelGrid.covering(np.array([0.0, 0.0, 0.5]), np.array([1.0, 0.55, 2.0]), 0.1)
    assert g.shape == (10, 6, 15)
    c = g.centers()
    assert c.shape == (10, 6, 15, 3)
    np.testing.assert_array_equal(g.index(c[3, 2, 7]), [3, 2, 7])
    with pytest.raises(ValueError):
        VoxelGrid.covering(np.zeros(3), np.zeros(3), 0.1)
