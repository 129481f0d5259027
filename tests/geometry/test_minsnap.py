import math

import numpy as np
import pytest

from caveat.geometry.minsnap import min_snap, solve_axis

LIMITS = dict(v_max=1.0, a_max=1.5, yaw_rate_max=1.0, yaw_acc_max=2.0)


def zigzag(n=6, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0, 0.6, (n, 4)), axis=0)
    pts[:, 2] = 1.2 + 0.1 * rng.normal(size=n)
    return pts


def test_passes_through_every_waypoint_and_rests_at_the_ends():
    w = zigzag()
    traj = min_snap(w, **LIMITS)
    at = traj.evaluate(traj.knots)
    np.testing.assert_allclose(at[:, :3], w[:, :3], atol=1e-8)
    np.testing.assert_allclose(at[:, 3], np.unwrap(w[:, 3]), atol=1e-8)
    for k in (1, 2, 3):
        np.testing.assert_allclose(traj.evaluate([0.0, traj.duration], k), 0.0, atol=1e-7)


def test_continuous_to_snap_at_the_joints():
    traj = min_snap(zigzag(), **LIMITS)
    eps = 1e-7
    for t in traj.knots[1:-1]:
        for k in range(5):  # position .. snap
            left, right = traj.evaluate(t - eps, k), traj.evaluate(t + eps, k)
            scale = max(1.0, float(np.abs(left).max()))
            assert np.abs(left - right).max() < 1e-4 * scale, (t, k, left, right)


def test_the_sampled_setpoints_respect_every_limit():
    sp = min_snap(zigzag(seed=3), **LIMITS).sample(rate=50.0)
    assert np.allclose(np.diff(sp.t)[:-1], 0.02)
    assert np.linalg.norm(sp.vel, axis=1).max() <= LIMITS["v_max"] * (1 + 1e-6)
    assert np.linalg.norm(sp.acc, axis=1).max() <= LIMITS["a_max"] * (1 + 1e-6)
    assert np.abs(sp.yaw_rate).max() <= LIMITS["yaw_rate_max"] * (1 + 1e-6)
    assert np.abs(sp.yaw_acc).max() <= LIMITS["yaw_acc_max"] * (1 + 1e-6)
    assert np.all((sp.yaw >= -math.pi) & (sp.yaw < math.pi))


def test_a_straight_line_stays_a_straight_line():
    a, b = np.array([0.0, 0.0, 1.0]), np.array([4.0, 2.0, 1.5])
    s = np.array([0.0, 0.2, 0.5, 0.55, 1.0])
    w = np.column_stack([a + s[:, None] * (b - a), np.full(len(s), 0.3)])
    sp = min_snap(w, **LIMITS).sample(100.0)
    d = (b - a) / np.linalg.norm(b - a)
    off = (sp.pos - a) - ((sp.pos - a) @ d)[:, None] * d
    assert np.abs(off).max() < 1e-8
    along = (sp.pos - a) @ d
    assert np.all(np.diff(along) > -1e-9)  # never turns back along the line
    np.testing.assert_allclose(sp.yaw, 0.3, atol=1e-9)


def test_one_piece_equals_the_closed_form_rest_to_rest_polynomial():
    """Rest-to-rest between two points in time T, the unique degree-7 polynomial is the standard
    smoothstep 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7."""
    c = solve_axis(np.array([0.0, 2.0]), np.array([3.0]))[0]
    np.testing.assert_allclose(c, 2.0 * np.array([0, 0, 0, 0, 35, -84, 70, -20]), atol=1e-8)


def test_start_velocity_is_honoured_and_bad_input_is_refused():
    traj = min_snap(zigzag(), **LIMITS, start_vel=np.array([0.5, 0.0, 0.0]))
    np.testing.assert_allclose(traj.evaluate(0.0, 1)[0, :3], [0.5, 0, 0], atol=1e-7)
    with pytest.raises(ValueError, match="waypoints must be"):
        min_snap(np.zeros((1, 4)), **LIMITS)
    with pytest.raises(ValueError, match="finite"):
        min_snap(np.array([[0, 0, 1, 0], [np.nan, 0, 1, 0]]), **LIMITS)
