import numpy as np
import pytest
from scipy import ndimage

from caveat.expert.map import dilate_cube


@pytest.mark.parametrize("k", [1, 2, 3])
def test_separable_dilation_equals_scipy_binary_dilation(k):
    rng = np.random.default_rng(k)
    mask = rng.random((23, 17, 11)) < 0.03
    mask[0, 0, 0] = mask[-1, -1, -1] = True  # corners: the border counts as empty in both
    ref = ndimage.binary_dilation(mask, np.ones((2 * k + 1,) * 3, bool))
    out = dilate_cube(mask, k)
    assert out.dtype == bool and out.shape == mask.shape
    np.testing.assert_array_equal(out, ref)
    assert out.sum() > mask.sum()


def test_separable_dilation_of_a_non_contiguous_slice():
    mask = np.zeros((20, 20, 20), bool)
    mask[10, 10, 10] = True
    view = mask[::2, 1:, :]
    np.testing.assert_array_equal(dilate_cube(view, 1), ndimage.binary_dilation(view, np.ones((3, 3, 3), bool)))
