import numpy as np
import pytest

from caveat.geometry.fps import farthest_point_sample, farthest_point_sample_naive


def lidar_like(columns=256, channels=16, seed=0):
    rng = np.random.default_rng(seed)
    az = np.linspace(0, 2 * np.pi, columns, endpoint=False)
    el = np.linspace(-0.2, 0.2, channels)
    a, e = np.meshgrid(az, el, indexing="ij")
    r = np.minimum(4 / np.maximum(np.abs(np.cos(a)), 1e-9), 3 / np.maximum(np.abs(np.sin(a)), 1e-9))
    r = r + rng.normal(0, 0.01, r.shape)
    return np.stack([r * np.cos(a), r * np.sin(a), r * np.tan(e)], -1).reshape(-1, 3)


@pytest.mark.parametrize("ordered", [False, True])
def test_bucketed_fps_equals_naive(ordered):
    pts = lidar_like()
    for first in (0, 17):
        a = farthest_point_sample(pts, 300, first=first, ordered=ordered)
        b = farthest_point_sample_naive(pts, 300, first=first)
        np.testing.assert_array_equal(a, b)
    cloud = np.random.default_rng(3).normal(size=(5000, 3)) * [4, 2, 1]
    np.testing.assert_array_equal(farthest_point_sample(cloud, 512), farthest_point_sample_naive(cloud, 512))


def test_fps_is_farthest_first():
    pts = np.array([[0, 0, 0], [1, 0, 0], [10, 0, 0], [5, 0, 0], [9, 0, 0]], float)
    np.testing.assert_array_equal(farthest_point_sample(pts, 3), [0, 2, 3])


def test_fps_pads_by_repeating_and_rejects_bad_input():
    pts = np.random.default_rng(0).normal(size=(5, 3))
    idx = farthest_point_sample(pts, 12)
    assert len(idx) == 12 and set(idx[:5]) == set(range(5))
    np.testing.assert_array_equal(idx[5:10], idx[:5])
    with pytest.raises(ValueError, match="NaN"):
        farthest_point_sample(np.array([[0, 0, np.nan]]), 4)
    with pytest.raises(ValueError, match="empty"):
        farthest_point_sample(np.zeros((0, 3)), 4)
    with pytest.raises(ValueError, match="shape"):
        farthest_point_sample(np.zeros((4, 2)), 4)
