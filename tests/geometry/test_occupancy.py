import math

import numpy as np
import pytest

from caveat.geometry.occupancy import FREE, OCCUPIED, UNKNOWN, integrate_scan, logit, surface_clearance
from caveat.geometry.voxel import VoxelGrid


def empty(shape=(40, 10, 10), voxel=0.1):
    g = VoxelGrid(np.zeros(3), voxel, shape)
    arrays = dict(state=np.zeros(shape, np.uint8), logodds=np.zeros(shape, np.float32),
                  tsdf=np.zeros(shape, np.float32), tsdf_w=np.zeros(shape, np.float32),
                  hits=np.zeros(shape, np.uint16), hit_lo=np.full(shape + (3,), np.inf, np.float32),
                  hit_hi=np.full(shape + (3,), -np.inf, np.float32), pending=np.zeros(shape, np.uint8),
                  touched=np.zeros(100_000, np.int64))
    return g, arrays


def integrate(g, a, origin, ends, hit, **kw):
    return integrate_scan(a["state"], a["logodds"], a["tsdf"], a["tsdf_w"], a["hits"], a["hit_lo"], a["hit_hi"],
                          a["pending"], a["touched"], g, origin, ends, hit, **kw)


def test_beam_carves_free_space_and_marks_its_return():
    g, a = empty()
    o = np.array([0.05, 0.55, 0.55])
    box = integrate(g, a, o, np.array([[2.05, 0.55, 0.55]]), np.array([True]))
    row = a["state"][:, 5, 5]
    assert (row[:20] == FREE).all() and row[20] == OCCUPIED and (row[21:] == UNKNOWN).all()
    assert (a["state"][:, 4, 5] == UNKNOWN).all()  # a neighbouring row was never crossed
    np.testing.assert_array_equal(box[0], [0, 5, 5])
    np.testing.assert_array_equal(box[1], [20, 5, 5])
    assert a["logodds"][20, 5, 5] == pytest.approx(logit(0.8) + logit(0.65), abs=1e-6)
    assert a["logodds"][3, 5, 5] == pytest.approx(logit(0.8) + logit(0.35), abs=1e-6)
    assert a["hits"][20, 5, 5] == 1 and a["hits"].sum() == 1
    np.testing.assert_allclose(a["hit_lo"][20, 5, 5], [2.05, 0.55, 0.55], atol=1e-6)
    # TSDF (truncated at 0.2 m): positive in front of the return, about zero at it, negative behind
    t = a["tsdf"][:, 5, 5]
    assert t[19] == pytest.approx(0.1, abs=1e-5) and abs(t[20]) <= 0.05 and t[21] == pytest.approx(-0.1, abs=1e-5)
    assert a["tsdf_w"][16, 5, 5] == 0  # farther than the truncation from the return


def test_beam_without_return_carves_to_the_cut_off_and_repeated_misses_free_a_voxel():
    g, a = empty()
    o = np.array([0.05, 0.55, 0.55])
    integrate(g, a, o, np.array([[3.05, 0.55, 0.55]]), np.array([False]))
    assert (a["state"][:31, 5, 5] == FREE).all() and a["hits"].sum() == 0
    g, a = empty()
    integrate(g, a, o, np.array([[2.05, 0.55, 0.55]]), np.array([True]))  # occupied ...
    for _ in range(3):  # ... then seen through (the obstacle moved): misses free it
        integrate(g, a, o, np.array([[3.05, 0.55, 0.55]]), np.array([False]))
    assert a["logodds"][20, 5, 5] == pytest.approx(max(logit(0.8) + logit(0.65) + 3 * logit(0.35), logit(0.12)))
    assert a["logodds"][20, 5, 5] < logit(0.8)


def test_a_hit_wins_over_misses_in_the_same_scan():
    g, a = empty()
    o = np.array([0.05, 0.55, 0.55])
    ends = np.array([[2.05, 0.55, 0.55], [3.05, 0.56, 0.55], [3.05, 0.54, 0.56]])
    integrate(g, a, o, ends, np.array([True, False, False]))
    assert a["state"][20, 5, 5] == OCCUPIED


def test_surface_clearance_uses_sub_voxel_returns():
    g, a = empty()
    o = np.array([0.05, 0.55, 0.55])
    integrate(g, a, o, np.array([[2.03, 0.55, 0.55]]), np.array([True]))
    pts = np.array([[1.5, 0.55, 0.55], [2.03, 0.85, 0.55]])
    surf, unk = surface_clearance(pts, a["state"], a["hits"], a["hit_lo"], a["hit_hi"], g.origin, g.voxel, 8)
    np.testing.assert_allclose(surf, [0.53, 0.3], atol=1e-6)  # to the return itself, not its voxel
    assert unk[0] == pytest.approx(0.05, abs=1e-6)  # the unknown row beside the carved beam
    assert math.isclose(unk[1], 0.0)  # that point sits in unknown space
