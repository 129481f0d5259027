import mujoco
import numpy as np
import pytest
import trimesh

from caveat.config import SimConfig, sim_config
from caveat.geometry.bvh import TriangleBVH
from caveat.geometry.distance import PrimitiveSet
from caveat.geometry.raycast import RayCaster
from caveat.geometry.transforms import axis_rotation, rot_z
from caveat.sim.registry import make_scene
from caveat.sim.world import World


def sphere_dirs(n, seed=0):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_primitive_hits_are_analytic():
    ps = PrimitiveSet(box_center=[[3, 0, 0]], box_rot=[rot_z(0.0)], box_half=[[0.5, 1, 1]],
                      cyl_center=[[0, 4, 0]], cyl_rot=[axis_rotation("z")], cyl_radius=[0.5], cyl_half=[1.0])
    rc = RayCaster(ps)
    dirs = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)
    r = rc.cast(np.zeros(3), dirs, 50.0)
    np.testing.assert_allclose(r[:2], [2.5, 3.5])
    assert np.isinf(r[2:]).all()
    assert np.isinf(rc.cast(np.zeros(3), dirs[:1], 2.0)).all()  # beyond max range


def test_ray_caster_equals_mj_multiray_on_a_family_scene():
    scene = make_scene("complex_topology", 3)
    world = World(scene, SimConfig(), render=False)
    origin = world.state.pos + np.array([0.0, 0.0, 0.12])
    dirs = np.concatenate([world.os2.dirs, sphere_dirs(4000)])
    ours = world.caster.cast(origin, dirs, 50.0)
    geomid = np.zeros(len(dirs), np.int32)
    dist = np.zeros(len(dirs))
    mujoco.mj_multiRay(world.model, world.data, origin, dirs.ravel(), None, 1, world.handles.uav_body, geomid,
                       dist, None, len(dirs), 50.0)
    theirs = np.where(geomid >= 0, dist, np.inf)
    np.testing.assert_array_equal(np.isfinite(ours), np.isfinite(theirs))
    hit = np.isfinite(ours)
    np.testing.assert_allclose(ours[hit], theirs[hit], atol=1e-9)


def test_column_groups_do_not_change_results():
    scene = make_scene("four_rooms", 2)
    rc = RayCaster(scene.primitives)
    world = World(scene, SimConfig(), render=False)
    o = world.os2.origin(world.state.pos, world.state.yaw)
    grouped = rc.cast(o, world.os2.dirs, 50.0, world.os2.groups)
    np.testing.assert_array_equal(grouped, rc.cast(o, world.os2.dirs, 50.0))


@pytest.mark.parametrize("family", ["four_rooms", "occluded_long_room_test"])
def test_os2_ranges_match_trimesh_on_the_exported_mesh(family):
    """The issue's independent check: OS-2 ranges against trimesh ray casts, within 1 mm."""
    scene = make_scene(family, 1)
    world = World(scene, SimConfig(), render=False)
    scan = world.scan_os2()
    origin = world.os2.origin(world.state.pos, world.state.yaw)
    dirs_w = world.os2.dirs @ rot_z(world.state.yaw).T
    pick = np.random.default_rng(0).choice(len(dirs_w), 3000, replace=False)
    mesh = scene.to_trimesh(sections=512)
    locs, ray_idx, _ = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        np.repeat(origin[None], len(pick), 0), dirs_w[pick], multiple_hits=True)
    ref = np.full(len(pick), np.inf)
    np.minimum.at(ref, ray_idx, np.linalg.norm(locs - origin, axis=1))
    ours = scan.ranges[pick]
    assert np.isfinite(ours).all() and np.isfinite(ref).all()  # closed building: every beam returns
    assert np.abs(ours - ref).max() < 1e-3


def test_mesh_rays_hit_both_sides_of_open_surfaces():
    quad = np.array([[[2, -1, -1], [2, 1, -1], [2, 1, 1]], [[2, -1, -1], [2, 1, 1], [2, -1, 1]]], float)
    rc = RayCaster(PrimitiveSet(mesh=TriangleBVH.build(quad)))
    assert rc.cast(np.zeros(3), np.array([[1.0, 0, 0]]), 10.0)[0] == pytest.approx(2.0)
    assert rc.cast(np.array([4.0, 0, 0]), np.array([[-1.0, 0, 0]]), 10.0)[0] == pytest.approx(2.0)
    assert np.isinf(rc.cast(np.zeros(3), np.array([[-1.0, 0, 0]]), 10.0)[0])


# -- Embree (the [embree] extra): the same answers as the exact caster ------------------------------
def _embree():
    pytest.importorskip("embreex")
    from caveat.geometry.embree import EmbreeCaster

    return EmbreeCaster


def test_embree_hits_primitives_and_both_sides_of_open_surfaces():
    embree = _embree()
    ps = PrimitiveSet(box_center=[[3, 0, 0]], box_rot=[rot_z(0.3)], box_half=[[0.5, 1, 1]],
                      cyl_center=[[0, 4, 0]], cyl_rot=[axis_rotation("z")], cyl_radius=[0.5], cyl_half=[1.0])
    dirs = np.concatenate([[[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 1]], sphere_dirs(5000)])
    exact, ours = RayCaster(ps).cast(np.zeros(3), dirs, 50.0), embree(ps).cast(np.zeros(3), dirs, 50.0)
    both = np.isfinite(exact) & np.isfinite(ours)
    # a tessellated cylinder may differ from the true one only for beams that graze its silhouette
    assert (np.isfinite(exact) != np.isfinite(ours)).sum() <= 2
    pts = dirs * np.where(np.isfinite(ours), ours, 0)[:, None]
    on_cyl = both & (np.abs(pts[:, 1] - 4) < 0.6) & (np.abs(pts[:, 2]) < 1 - 1e-6)  # its curved side
    radial = np.hypot(pts[on_cyl, 0], pts[on_cyl, 1] - 4)
    assert on_cyl.sum() > 30 and np.all((radial > 0.5 - 1e-5) & (radial < 0.5 + 2.1e-4))  # within 0.2 mm
    assert np.abs(exact[both & ~on_cyl] - ours[both & ~on_cyl]).max() < 1e-5  # boxes: exact triangles
    assert np.isinf(embree(ps).cast(np.zeros(3), dirs[:1], 2.0)).all()  # beyond max range
    inside = embree(ps).cast(np.array([3.0, 0, 0]), np.array([[0, 0, 1.0]]), 50.0)[0]
    assert inside == pytest.approx(1.0, abs=1e-5)  # from inside a solid: its exit, as the exact caster
    quad = np.array([[[2, -1, -1], [2, 1, -1], [2, 1, 1]], [[2, -1, -1], [2, 1, 1], [2, -1, 1]]], float)
    rc = embree(PrimitiveSet(mesh=TriangleBVH.build(quad)))
    assert rc.cast(np.zeros(3), np.array([[1.0, 0, 0]]), 10.0)[0] == pytest.approx(2.0)
    assert rc.cast(np.array([4.0, 0, 0]), np.array([[-1.0, 0, 0]]), 10.0)[0] == pytest.approx(2.0)
    assert np.isinf(rc.cast(np.zeros(3), np.array([[-1.0, 0, 0]]), 10.0)[0])


@pytest.mark.parametrize("where", ["four_rooms", "office"])
def test_embree_os2_ranges_equal_the_exact_casters_within_1mm(where):
    """The 1 mm agreement for both backends: a family scene of boxes and a building mesh."""
    from caveat.config import MeshEnvConfig
    from caveat.sim.mesh_scene import load_mesh_scene
    from tests.conftest import ROOT

    embree = _embree()
    scene = (make_scene(where, 1) if where != "office"
             else load_mesh_scene(MeshEnvConfig(path=str(ROOT / "assets/meshes/office.obj"))))
    world = World(scene, SimConfig(), render=False)
    origin = world.os2.origin(world.state.pos, world.state.yaw)
    dirs = np.concatenate([world.os2.dirs @ rot_z(world.state.yaw).T, sphere_dirs(3000)])
    exact = RayCaster(scene.primitives).cast(origin, dirs, 50.0)
    ours = embree(scene.primitives).cast(origin, dirs, 50.0)
    assert (np.isfinite(exact) != np.isfinite(ours)).sum() <= 0.001 * len(dirs)
    both = np.isfinite(exact) & np.isfinite(ours)
    assert both.mean() > 0.9 and np.abs(exact[both] - ours[both]).max() < 1e-3


def test_ray_backend_choice(monkeypatch):
    from caveat.errors import ConfigError
    from caveat.geometry import embree as E

    quad = np.array([[[2, -1, -1], [2, 1, -1], [2, 1, 1]]], float)
    mesh, boxes = PrimitiveSet(mesh=TriangleBVH.build(quad)), make_scene("two_rooms", 0).primitives
    assert isinstance(E.make_caster(boxes, "auto"), RayCaster)  # boxes and cylinders: exact is faster
    assert isinstance(E.make_caster(mesh, "caveat"), RayCaster)
    if E.available():
        assert isinstance(E.make_caster(mesh, "auto"), E.EmbreeCaster)
    monkeypatch.setattr(E, "available", lambda: False)
    assert isinstance(E.make_caster(mesh, "auto"), RayCaster)  # no embreex: the exact caster
    with pytest.raises(ConfigError, match=r"\[embree\]"):
        E.make_caster(mesh, "embree")
    with pytest.raises(ConfigError, match="sensors.ray_backend"):
        E.make_caster(mesh, "optix")
    with pytest.raises(ConfigError, match="sensors.ray_backend"):
        sim_config(sensors={"ray_backend": "optix"})
