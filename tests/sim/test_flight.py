import numpy as np
import pytest

from caveat.config import FlightConfig
from caveat.geometry.bvh import TriangleBVH
from caveat.geometry.distance import PrimitiveSet
from caveat.sim.flight import FlightLayer, FlightState

LO, HI = np.array([-10.0, -10.0, 0.0]), np.array([10.0, 10.0, 3.0])


def layer(prims, **kw):
    return FlightLayer(FlightConfig(**kw), prims, LO, HI, 0.0)


def empty():
    return PrimitiveSet()


def test_limits_are_respected_and_target_reached():
    cfg = dict(v_max=0.5, a_max=1.0, yaw_rate_max=1.0, yaw_acc_max=2.0)
    fl = layer(empty(), **cfg)
    s = FlightState(np.array([0.0, 0.0, 1.0]), 0.0)
    paths, yaws = [], []
    for _ in range(8):
        r = fl.step(s, np.array([2.0, 1.0, 1.5]), 2.5)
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
def test_flying_into_a_wall_stops_before_penetration(kind, v_max):
    if kind == "box":
        prims = PrimitiveSet(box_center=[[2.0, 0, 1.5]], box_rot=[np.eye(3)], box_half=[[0.01, 5, 2]])
    else:
        q = np.array([[2, -5, -1], [2, 5, -1], [2, 5, 4], [2, -5, 4]], float)
        prims = PrimitiveSet(mesh=TriangleBVH.build(q[[[0, 1, 2], [0, 2, 3]]]))
    fl = layer(prims, v_max=v_max, a_max=20.0)
    s = FlightState(np.array([0.0, 0.0, 1.0]), 0.0)
    hit = False
    for _ in range(12):
        r = fl.step(s, np.array([6.0, 0.0, 1.0]), 0.0)
        s = r.state
        hit |= r.collided
        assert prims.distance(r.path, cap=1.0).min() >= 0.2 - 1e-9
        assert (r.path[:, 0] < 2.0).all()  # never on the other side
    assert hit
    face = 2.0 - (0.01 if kind == "box" else 0.0)
    assert face - 0.2 - s.pos[0] == pytest.approx(0.0, abs=5e-3)  # stopped at the contact
    np.testing.assert_array_equal(s.vel, 0.0)
    back = fl.step(s, np.array([0.0, 1.0, 1.0]), 0.0)  # it can fly away from the wall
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
