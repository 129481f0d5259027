import mujoco
import numpy as np
import pytest
import trimesh

from caveat.config import SimConfig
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
