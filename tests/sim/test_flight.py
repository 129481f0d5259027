import math

import numpy as np
import pytest

from caveat.config import FlightConfig
from caveat.geometry.bvh import TriangleBVH
from caveat.geometry.distance import PrimitiveSet
from caveat.geometry.transforms import wrap_angle
from caveat.sim.flight import FlightLayer, FlightState, _axis_step, interpolate

LO, HI = np.array([-10.0, -10.0, 0.0]), np.array([10.0, 10.0, 3.0])


def layer(prims, **kw):
    return FlightLayer(FlightConfig(**kw), prims, LO, HI, 0.0)


def empty():
    return PrimitiveSet()


def carrot(s, goal, step, trajectory):
    """The command toward ``goal``: the goal itself for the tracker; for min-snap flight, which flies each
    waypoint to rest, a waypoint at most ``step`` ahead, as a plan spaces them (v_max * decision_dt)."""
    if trajectory == "tracker":
        return goal
    d = goal - s.pos
    n = float(np.linalg.norm(d))
    return goal if n <= step else s.pos + d * (step / n)


@pytest.mark.parametrize("trajectory", ["tracker", "min_snap"])
def test_limits_are_respected_and_target_reached(trajectory):
    cfg = dict(v_max=0.5, a_max=1.0, yaw_rate_max=1.0, yaw_acc_max=2.0, trajectory=trajectory)
    fl = layer(empty(), **cfg)
    s = FlightState(np.array([0.0, 0.0, 1.0]), 0.0)
    paths, yaws = [], []
    goal = np.array([2.0, 1.0, 1.5])
    for _ in range(8 if trajectory == "tracker" else 14):
        r = fl.step(s, carrot(s, goal, 0.5, trajectory), 2.5)
        paths.append(r.path[1:] if paths else r.path)
        yaws.append(r.yaws[1:] if yaws else r.yaws)
        s = r.state
    p, y = np.concatenate(paths), np.unwrap(np.concatenate(yaws))
    dt = 0.02
    v = np.diff(p, axis=0) / dt
    assert np.linalg.norm(v, axis=1).max() <= 0.5 + 1e-9
    assert np.linalg.norm(np.diff(v, axis=0), axis=1).max() / dt <= 1.0 + 1e-6
    w = np.diff(y) / dt
    assert np.abs(w).max() <= 1.0 + 1e-9 and np.abs(np.diff(w)).max() / dt <= 2.0 + 1e-6
    np.testing.assert_allclose(s.pos, [2.0, 1.0, 1.5], atol=1e-3)
    assert s.yaw == pytest.approx(2.5, abs=1e-3)


@pytest.mark.parametrize("kind", ["box", "mesh"])
@pytest.mark.parametrize("v_max", [0.5, 8.0])
@pytest.mark.parametrize("trajectory", ["tracker", "min_snap"])
def test_flying_into_a_wall_stops_before_penetration(kind, v_max, trajectory):
    if kind == "box":
        prims = PrimitiveSet(box_center=[[2.0, 0, 1.5]], box_rot=[np.eye(3)], box_half=[[0.01, 5, 2]])
    else:
        q = np.array([[2, -5, -1], [2, 5, -1], [2, 5, 4], [2, -5, 4]], float)
        prims = PrimitiveSet(mesh=TriangleBVH.build(q[[[0, 1, 2], [0, 2, 3]]]))
    fl = layer(prims, v_max=v_max, a_max=20.0, trajectory=trajectory)
    s = FlightState(np.array([0.0, 0.0, 1.0]), 0.0)
    hit = False
    for _ in range(12):
        r = fl.step(s, carrot(s, np.array([6.0, 0.0, 1.0]), v_max, trajectory), 0.0)
        s = r.state
        hit |= r.collided
        assert prims.distance(r.path, cap=1.0).min() >= 0.2 - 1e-9
        assert (r.path[:, 0] < 2.0).all()  # never on the other side
    assert hit
    face = 2.0 - (0.01 if kind == "box" else 0.0)
    assert face - 0.2 - s.pos[0] == pytest.approx(0.0, abs=5e-3)  # stopped at the contact
    np.testing.assert_array_equal(s.vel, 0.0)
    back = fl.step(s, carrot(s, np.array([0.0, 1.0, 1.0]), v_max, trajectory), 0.0)  # it can fly away from the wall
    assert not back.collided and back.distance > 0.1


def test_waypoints_are_clamped_into_the_flight_box_and_must_be_finite():
    fl = layer(empty(), v_max=5.0, a_max=20.0)
    s = FlightState(np.array([0.0, 0.0, 1.0]), 0.0)
    for _ in range(5):
        r = fl.step(s, np.array([0.0, 0.0, 9.0]), 0.0)
        s = r.state
    assert r.clipped and s.pos[2] == pytest.approx(2.2, abs=1e-3)
    with pytest.raises(ValueError, match="finite"):
        fl.step(s, np.array([np.nan, 0, 1]), 0.0)


def _vector_interpolate(c, state, target, target_yaw):
    """The flight layer's tracker written on numpy 3-vectors: an independent reference."""
    n = max(1, int(round(c.decision_dt / c.control_dt)))
    dt = c.decision_dt / n
    p, v, yaw, wr = state.pos.astype(float), state.vel.astype(float), float(state.yaw), float(state.yaw_rate)
    path, yaws = [p.copy()], [yaw]
    for _ in range(n):
        e = target - p
        d = float(np.linalg.norm(e))
        v_des = e / d * min(c.v_max, math.sqrt(2.0 * c.a_max * d), d / dt) if d > 1e-12 else np.zeros(3)
        dv = v_des - v
        if np.linalg.norm(dv) > c.a_max * dt:
            dv *= c.a_max * dt / np.linalg.norm(dv)
        v = v + dv
        p = p + v * dt
        err = float(np.mod(target_yaw - yaw + np.pi, 2 * np.pi) - np.pi)
        wr = _axis_step(err, wr, c.yaw_rate_max, c.yaw_acc_max, dt)
        yaw = float(np.mod(yaw + wr * dt + np.pi, 2 * np.pi) - np.pi)
        path.append(p.copy())
        yaws.append(yaw)
    return np.array(path), np.array(yaws), v


def test_interpolation_matches_the_vector_form():
    c = FlightConfig()
    rng = np.random.default_rng(0)
    for i in range(300):
        state = FlightState(rng.normal(0, 3, 3), float(rng.uniform(-3, 3)), rng.normal(0, 1, 3) * (i % 3 != 0),
                            float(rng.normal(0, 0.5)) * (i % 2))
        target = state.pos + rng.normal(0, 1.5, 3) * (i % 5 != 0)  # every 5th: already there
        yaw = float(rng.uniform(-4, 4))
        path, yaws, end = interpolate(c, state, target, yaw)
        ref_path, ref_yaws, ref_vel = _vector_interpolate(c, state, target, yaw)
        assert path.shape == ref_path.shape and yaws.shape == ref_yaws.shape
        np.testing.assert_allclose(path, ref_path, rtol=0, atol=1e-12)
        np.testing.assert_allclose(yaws, ref_yaws, rtol=0, atol=1e-12)
        np.testing.assert_allclose(end.vel, ref_vel, rtol=0, atol=1e-12)
        assert end.pos.shape == (3,) and isinstance(end.yaw, float)


def test_wrap_angle_scalars_equal_the_array_path():
    x = np.concatenate([np.random.default_rng(1).normal(0, 20, 2000), [np.pi, -np.pi, 0.0, -0.0, 3 * np.pi]])
    arr = wrap_angle(x)
    scalars = np.array([wrap_angle(float(v)) for v in x])
    np.testing.assert_array_equal(scalars, arr)
    assert np.all((arr >= -np.pi) & (arr < np.pi)) and isinstance(wrap_angle(7), float)


def test_min_snap_flight_is_the_minimum_snap_polynomial_and_stays_on_a_straight_line():
    """flight.trajectory=min_snap flies caveat.geometry.minsnap's polynomial from the current state:
    one period is its first decision_dt seconds (independently evaluated here), a straight command
    stays on its line and does not overshoot, velocity carries over, and a reached waypoint is held."""
    from caveat.geometry.minsnap import min_snap

    c = FlightConfig(v_max=0.5, a_max=1.0, trajectory="min_snap")
    s = FlightState(np.array([1.0, 2.0, 1.2]), 0.3, np.array([0.2, 0.0, 0.0]), 0.1)
    path, yaws, end = interpolate(c, s, np.array([1.6, 2.0, 1.2]), 0.5)
    # position and yaw: two polynomials, each timed to its own limits
    move = min_snap(np.array([[1.0, 2.0, 1.2, 0.0], [1.6, 2.0, 1.2, 0.0]]), 0.5, 1.0, c.yaw_rate_max, c.yaw_acc_max,
                    start_vel=[0.2, 0.0, 0.0])
    turn = min_snap(np.array([[1.0, 2.0, 1.2, 0.3], [1.0, 2.0, 1.2, 0.5]]), 0.5, 1.0, c.yaw_rate_max, c.yaw_acc_max,
                    start_yaw_rate=0.1)
    t = np.linspace(0.0, 1.0, len(path))
    np.testing.assert_allclose(path, move.evaluate(t)[:, :3], atol=1e-12)
    np.testing.assert_allclose(yaws, turn.evaluate(t)[:, 3], atol=1e-12)
    np.testing.assert_allclose(end.vel, move.evaluate([1.0], 1)[0, :3], atol=1e-12)
    assert end.yaw == pytest.approx(0.5, abs=1e-9)  # a 0.2 rad turn takes under a second
    assert np.abs(path[:, 1:] - [2.0, 1.2]).max() < 1e-9 and np.all(np.diff(path[:, 0]) >= -1e-12)
    assert end.vel[0] > 0.05 and path[-1, 0] < 1.6  # not there yet, still moving
    for _ in range(6):
        path, _, end = interpolate(c, end, np.array([1.6, 2.0, 1.2]), 0.5)
    assert path[:, 0].max() <= 1.6 + 1e-9  # no overshoot on the way
    np.testing.assert_allclose(end.pos, [1.6, 2.0, 1.2], atol=1e-9)
    np.testing.assert_allclose(end.vel, 0.0, atol=1e-9)
    with pytest.raises(Exception, match="tracker or min_snap"):
        FlightConfig(trajectory="spline")
