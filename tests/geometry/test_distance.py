import numpy as np
import pytest
import trimesh

from caveat.geometry import distance as D
from caveat.geometry.bvh import TriangleBVH
from caveat.geometry.distance import PrimitiveSet
from caveat.geometry.transforms import axis_rotation, rot_z


def test_box_signed_distance_matches_trimesh():
    rng = np.random.default_rng(0)
    c, half, yaw = np.array([0.5, -0.2, 1.0]), np.array([1.0, 0.3, 0.8]), 0.6
    ps = PrimitiveSet(box_center=[c], box_rot=[rot_z(yaw)], box_half=[half])
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot_z(yaw), c
    box = trimesh.creation.box(extents=2 * half, transform=t)
    p = rng.uniform(-2.5, 3.0, size=(3000, 3))
    ref = -trimesh.proximity.signed_distance(box, p)  # trimesh: positive inside
    np.testing.assert_allclose(ps.distance(p, cap=100.0), ref, atol=1e-9)


def test_cylinder_distance_matches_analytic_cases():
    ps = PrimitiveSet(cyl_center=[[0, 0, 1.0]], cyl_rot=[axis_rotation("x")], cyl_radius=[0.2], cyl_half=[1.5])
    # axis along world x: lateral, cap and edge regions, inside
    p = np.array([[0.0, 0.5, 1.0], [2.0, 0.0, 1.0], [2.0, 0.5, 1.0], [0.3, 0.0, 1.05], [0, 0, 1.0]])
    expected = [0.3, 0.5, np.hypot(0.5, 0.3), -0.15, -0.2]
    np.testing.assert_allclose(ps.distance(p, cap=10.0), expected, atol=1e-12)


def test_triangle_distance_matches_trimesh_and_respects_cap():
    rng = np.random.default_rng(1)
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    extra = trimesh.Trimesh(rng.uniform(-2, 2, (30, 3)), np.arange(30).reshape(10, 3))
    tris = np.concatenate([mesh.triangles, extra.triangles])
    ps = PrimitiveSet(mesh=TriangleBVH.build(tris))
    p = rng.uniform(-2.5, 2.5, size=(2000, 3))
    soup = trimesh.util.concatenate([mesh, extra])
    ref = np.linalg.norm(trimesh.proximity.closest_point(soup, p)[0] - p, axis=1)
    for cap in (0.25, 0.8, 10.0):
        np.testing.assert_allclose(ps.distance(p, cap=cap), np.minimum(ref, cap), atol=1e-9)


@pytest.mark.parametrize("family", ["occluded_long_room_test", "complex_topology"])
def test_binned_queries_equal_the_unbinned_kernel_bit_for_bit(family):
    """Large queries visit only the solids binned into their xy cell: the same distances, exactly, for
    points inside and around a scene with boxes, cylinders and a triangle mesh, at small and large caps."""
    from caveat.sim.registry import make_scene

    scene = make_scene(family, 3)
    ps = scene.primitives
    rng = np.random.default_rng(0)
    tris = rng.uniform(scene.bounds[0], scene.bounds[1], (40, 3, 3))  # a triangle soup through the scene
    ps = PrimitiveSet(**{f: getattr(ps, f) for f in ("box_center", "box_rot", "box_half", "cyl_center", "cyl_rot",
                                                     "cyl_radius", "cyl_half")}, mesh=TriangleBVH.build(tris))
    assert len(ps.cyl_center) > 0 and len(ps.box_center) >= D.BIN_MIN_SOLIDS
    p = rng.uniform(np.asarray(scene.bounds[0]) - 2, np.asarray(scene.bounds[1]) + 2, (3 * D.BIN_MIN_POINTS, 3))
    for cap in (0.05, 0.6, 4.0):
        ref = np.empty(len(p))
        D._distance_kernel(p, cap, *ps._args(), ref)
        got = ps.distance(p, cap=cap)
        assert np.array_equal(got, ref), cap
        assert 0.0 < (got < cap).mean() <= 1.0  # the points do reach the geometry
    # odd queries fall back or clamp, and still agree: NaN and far-away points, caps that are
    # negative, huge or infinite
    p[:5] = [[np.nan, 0, 1], [0, np.nan, 1], [1e30, 0, 1], [-1e30, 1e30, 1], [np.inf, -np.inf, 1]]
    for cap in (-0.3, 1e4, np.inf):
        ref = np.empty(len(p))
        D._distance_kernel(p, cap, *ps._args(), ref)
        assert np.array_equal(ps.distance(p, cap=cap), ref, equal_nan=True), cap


def test_distances_combine_all_primitive_kinds():
    ps = PrimitiveSet(box_center=[[3, 0, 0]], box_rot=[np.eye(3)], box_half=[[0.5, 0.5, 0.5]],
                      cyl_center=[[-3, 0, 0]], cyl_rot=[np.eye(3)], cyl_radius=[0.5], cyl_half=[1.0],
                      mesh=TriangleBVH.build(np.array([[[0, 3, -1], [0, 3, 1], [1, 3, 0]]], float)))
    d = ps.distance(np.array([[1.5, 0, 0], [-1.5, 0, 0], [0.5, 2.0, 0.0]]), cap=10.0)
    np.testing.assert_allclose(d, [1.0, 1.0, 1.0])


@pytest.mark.parametrize("kind", ["box", "mesh"])
def test_sweep_never_enters_the_clearance_of_a_thin_wall(kind):
    # a 1 cm wall crossed at 20 m per sample: sampling would tunnel, the sweep must not
    if kind == "box":
        ps = PrimitiveSet(box_center=[[0, 0, 0]], box_rot=[np.eye(3)], box_half=[[0.005, 5, 5]])
    else:  # a zero-thickness double-sided quad
        q = np.array([[0, -5, -5], [0, 5, -5], [0, 5, 5], [0, -5, 5]], float)
        ps = PrimitiveSet(mesh=TriangleBVH.build(q[[[0, 1, 2], [0, 2, 3]]]))
    r, tol = 0.2, 1e-3
    path = np.array([[-10.0, 0.3, 0.1], [10.0, -0.3, 0.1], [30.0, 0.0, 0.0]])
    k, t, ks, ts = ps.sweep_sphere(path, r, tol)
    assert k == 0
    stop = path[ks] + ts * (path[ks + 1] - path[ks])
    assert stop[0] < 0.0
    flown = np.linspace(path[0], stop, 20001)
    assert ps.distance(flown, cap=1.0).min() >= r - 1e-9  # certified: never inside the clearance
    assert ps.distance(stop[None], cap=1.0)[0] == pytest.approx(r + tol, abs=2 * tol)


def test_sweep_free_path_and_moving_away_from_contact():
    ps = PrimitiveSet(box_center=[[1.0, 0, 0]], box_rot=[np.eye(3)], box_half=[[0.1, 1, 1]])
    assert ps.sweep_sphere(np.array([[-1.0, 0, 0], [-1.0, 3.0, 0]]), 0.2)[0] == -1
    touching = np.array([0.9 - 0.2 - 1e-3, 0, 0])  # just at contact distance
    away = np.array([[*touching], [touching[0] - 0.3, 0.4, 0.0]])
    assert ps.sweep_sphere(away, 0.2, 1e-3)[0] == -1
    into = np.array([[*touching], [touching[0] + 0.3, 0.0, 0.0]])
    assert ps.sweep_sphere(into, 0.2, 1e-3)[0] == 0
