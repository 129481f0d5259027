from pathlib import Path

import numpy as np
import pytest
import trimesh

from caveat.config import MeshEnvConfig
from caveat.errors import ConfigError
from caveat.sim.mesh_scene import load_mesh_scene, transform_vertices

MESHES = Path(__file__).resolve().parents[2] / "assets" / "meshes"  # not the cwd: pytest may run from anywhere
ASSET = str(MESHES / "l_building.obj")
OFFICE = str(MESHES / "office.obj")


def test_up_axis_and_scale():
    v = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(transform_vertices(v, "z", 2.0), [[2, 4, 6]])
    np.testing.assert_allclose(transform_vertices(v, "y", 1.0), [[1, -3, 2]])  # y up -> z up
    np.testing.assert_allclose(transform_vertices(v, "-z", 1.0), [[1, -2, -3]])
    with pytest.raises(ValueError):
        transform_vertices(v, "w", 1.0)


def test_large_mesh_loads_flies_through_the_bvh_and_reuses_the_compiled_world(tmp_path):
    """A 100k-triangle building (small triangles, like a scan) loads; its LiDAR beams (the exact caster,
    ``ray_backend=caveat``) and the flight's collision sweep both go through the one triangle BVH of the
    scene, whose returns lie on the mesh; a reset in the same mesh scene reuses the compiled world. No
    timing is asserted (docs/benchmarks.md measures the speed)."""
    from caveat.config import sim_config
    from caveat.geometry.bvh import TriangleBVH
    from caveat.geometry.raycast import RayCaster
    from caveat.geometry.transforms import rot_z
    from caveat.sim.env import CaveatEnv

    m = trimesh.load(ASSET, force="mesh")
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=0.1)
    p = tmp_path / "dense.ply"
    trimesh.Trimesh(v, f).export(p)
    env = CaveatEnv(sim_config(env={"family": "mesh", "mesh": {"path": str(p), "up_axis": "y"}},
                               sensors={"os2": {"columns": 512}, "ray_backend": "caveat"}))
    obs, info = env.reset(seed=0)
    assert len(env.scene.meshes[0].faces) > 90_000
    world = env.world
    bvh = env.scene.primitives.mesh
    assert isinstance(bvh, TriangleBVH) and len(bvh.triangles) > 90_000
    assert 1 < bvh.depth <= 64  # the BVH queries' stacks hold 64 entries
    assert len(bvh.lo) > 1000  # a tree of nodes, not one leaf holding every triangle
    # the LiDAR's caster and the flight layer both query that BVH (not Embree, not a copy)
    assert type(world.caster) is RayCaster and world.caster.primitives.mesh is bvh
    assert world.flight.primitives.mesh is bvh
    for _ in range(3):
        obs, _, _, _, info = env.step(np.array([0.4, 0.0, 1.2, 0.0]))
        assert np.isfinite(obs["points"]).all()
    scan = world.scan_os2()
    assert scan.hit.mean() > 0.5
    on_mesh = scan.points[scan.hit] @ rot_z(world.state.yaw).T + world.os2.origin(world.state.pos, world.state.yaw)
    assert np.abs(env.scene.clearance(on_mesh[::50], cap=1.0)).max() < 1e-6  # the BVH's hits lie on triangles
    env.reset(seed=1)
    assert env.world is world  # same mesh scene: the compiled model is reused
    env.close()


def test_building_mesh_loads_with_an_indoor_start():
    s = load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="y"), seed=0)
    np.testing.assert_allclose(s.bounds[0], [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(s.bounds[1], [8, 9, 2.8], atol=1e-9)
    x, y, z, _ = s.start
    inside = (0 < x < 8 and 0 < y < 4) or (0 < x < 4 and 4 <= y < 9)
    assert inside and s.floor_z == pytest.approx(0.0) and 0.5 < z < 2.0
    assert s.clearance(np.array([[x, y, z]]), cap=5.0)[0] >= 0.5 - 0.06


def test_millimetre_mesh_scaled_and_cropped(tmp_path):
    m = trimesh.load(ASSET, force="mesh")
    m.apply_scale(1000.0)
    p = tmp_path / "mm.stl"
    m.export(p)
    cfg = MeshEnvConfig(path=str(p), up_axis="y", scale=0.001, bbox=[0, 0, 0, 8, 4, 2.8],
                        start=[2.0, 2.0, 1.2, 0.0])
    s = load_mesh_scene(cfg)
    tris = s.meshes[0].triangles
    assert tris[..., 1].max() <= 4.0 + 1e-9  # the crop cut room B away
    assert s.start == (2.0, 2.0, 1.2, 0.0) and s.floor_z == pytest.approx(0.0)


def test_clear_errors_for_bad_meshes(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_mesh_scene(MeshEnvConfig(path=str(tmp_path / "missing.obj")))
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"\x00garbage" * 7)
    with pytest.raises(ValueError):
        load_mesh_scene(MeshEnvConfig(path=str(bad)))
    with pytest.raises(ValueError, match="smaller than the UAV"):
        load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="y", scale=0.01))
    with pytest.raises(ValueError, match="env.mesh.scale"):  # millimetres read as metres
        load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="y", scale=1000.0))
    with pytest.raises(ValueError, match="closer than the cage"):
        load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="y", start=[0.05, 3.0, 1.2, 0.0]))
    with pytest.raises(ValueError, match="up_axis"):
        MeshEnvConfig(path=ASSET, up_axis="q")


def _room_with_a_sealed_closet(path: Path) -> str:
    """A closed 6 m x 4 m x 2.5 m room holding a closed 2.5 m x 2.5 m closet in its corner (x > 3.5,
    y > 1.5): two free components, the closet the smaller, but big enough to be drawn as a start."""
    room = trimesh.creation.box(extents=[6.0, 4.0, 2.5])
    room.apply_translation([3.0, 2.0, 1.25])
    closet = trimesh.creation.box(extents=[2.5, 2.5, 2.5])
    closet.apply_translation([4.75, 2.75, 1.25])
    trimesh.util.concatenate([room, closet]).export(path)
    return str(path)


def test_the_automatic_start_is_never_in_a_sealed_closet(tmp_path):
    """office.obj has a sealed 1.4 m x 1.4 m closet at x in [20, 21.4], y in [0, 1.4]; with the default
    (the largest free component) no seed starts there, and the coverage reference is the whole floor.
    The closet is a free component of its own with start-worthy cells, so only the filter keeps them
    out; the contrast is shown on a room whose closet is big enough to be drawn: with
    ``start_in_largest=False`` some of seeds 0-5 start in it, with the default none does.

    Mutation caught: ``load_mesh_scene`` ignoring ``cfg.start_in_largest`` (passing ``largest=True``
    always: the ``start_in_largest=False`` half finds no start in the closet; ``largest=False`` always: the
    default half starts seeds 1 and 2 in it)."""
    from caveat.config import sim_config
    from caveat.sim.env import CaveatEnv
    from caveat.sim.freespace import FreeSpace

    def in_closet(p):
        return 20.0 < p[0] < 21.4 and 0.0 < p[1] < 1.4

    for seed in range(4):
        scene = load_mesh_scene(MeshEnvConfig(path=OFFICE), seed=seed)
        assert not in_closet(scene.start)
    # the office's closet: a separate free component that holds cells a start could take (clearance
    # >= radius + margin, as choose_start asks), none of them in the largest component
    lo, hi = scene.bounds
    free = FreeSpace.compute(scene, lo, hi, 0.2, 0.2, cap=0.2 + 0.5 + 0.2)
    labels, n = free.components()
    centres = free.grid.center_of(np.argwhere(labels > 0))
    closet = np.array([in_closet(c) for c in centres])
    closet_labels = set(labels[labels > 0][closet].tolist())
    assert n == 2 and len(closet_labels) == 1  # the closet is one component, the rest the other
    roomy = free.clearance >= 0.2 + 0.5
    in_it = labels == closet_labels.pop()
    assert (roomy & in_it).sum() > 0 and not (free.largest_component() & in_it).any()

    sealed = _room_with_a_sealed_closet(tmp_path / "closet.ply")

    def in_small_closet(p):
        return 3.5 < p[0] < 6.0 and 1.5 < p[1] < 4.0

    largest = [in_small_closet(load_mesh_scene(MeshEnvConfig(path=sealed), seed=s).start) for s in range(6)]
    anywhere = [in_small_closet(load_mesh_scene(MeshEnvConfig(path=sealed, start_in_largest=False), seed=s).start)
                for s in range(6)]
    assert not any(largest), largest
    assert any(anywhere), anywhere  # seeds 1 and 2: without the filter the closet is a start like any other

    env = CaveatEnv(sim_config(env={"family": "mesh", "mesh": {"path": OFFICE}},
                               sensors={"os2": {"columns": 256}, "camera": {"enabled": False}}))
    env.reset(seed=0)
    ref = env.coverage.reference
    volume = ref.count * ref.grid.voxel ** 3
    assert 550 < volume < 700  # 30 m x 14 m x 1.5 m band, less walls' margins and the closet
    env.close()


def test_top_down_pictures_draw_mesh_cross_sections_not_triangle_edges():
    from matplotlib.collections import LineCollection, PolyCollection

    from caveat.sim.topdown import mesh_sections, scene_figure

    scene = load_mesh_scene(MeshEnvConfig(path=OFFICE), seed=0)
    segs = mesh_sections(scene, [scene.floor_z + 1.0])
    assert segs.shape[1:] == (2, 2) and len(segs) > 20
    total = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1).sum()
    assert 150 < total < 260  # the walls' length in plan (outer 88 m, corridor and office walls, closet)
    fig = scene_figure(scene)
    kinds = [type(c) for c in fig.axes[0].collections]
    assert LineCollection in kinds and PolyCollection not in kinds


def test_up_axis_auto_picks_the_thinnest_extent_of_each_building():
    from caveat.sim.mesh_scene import auto_up_axis, read_mesh

    assert auto_up_axis(read_mesh(OFFICE).vertices) == "z"  # written z-up
    assert auto_up_axis(read_mesh(ASSET).vertices) == "y"  # written y-up
    auto = load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="auto"), seed=0)
    explicit = load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="y"), seed=0)
    np.testing.assert_allclose(auto.bounds[0], explicit.bounds[0])
    np.testing.assert_allclose(auto.bounds[1], explicit.bounds[1])
    assert auto.params["up_axis"] == "y" and auto.start == explicit.start
    office = load_mesh_scene(MeshEnvConfig(path=OFFICE), seed=0)
    assert np.ptp(np.stack(office.bounds), axis=0)[2] == pytest.approx(3.0, abs=0.05)  # 3 m storey, z up


@pytest.mark.parametrize("name", ["office.obj", "l_building.obj", "office_2f.obj", "lab_building.obj"])
def test_every_mesh_in_the_repo_loads_connected_with_an_indoor_start(name):
    """The checks the procedural families get: one free component in the coverage band from the start
    (every storey of a building, joined through its atrium), an indoor start with its clearance."""
    from caveat.sim.coverage import CoverageReference

    levels = [0.0, 3.0] if name == "office_2f.obj" else None
    cfg = MeshEnvConfig(path=str(MESHES / name), up_axis="y" if name == "l_building.obj" else "auto", levels=levels)
    scene = load_mesh_scene(cfg, seed=0)
    start = np.array(scene.start[:3])
    assert scene.clearance(start[None], cap=2.0)[0] >= 0.2 + 0.5 - 1e-6
    ref = CoverageReference.build(scene, start, 0.2, 0.2, (0.5, 2.0))
    zc = ref.grid.origin[2] + (np.arange(ref.grid.shape[2]) + 0.5) * ref.grid.voxel
    if levels:  # the upper storey is in the reference, reached from the ground floor through the atrium
        assert scene.storeys == levels and ref.mask[:, :, zc > 3.5].sum() > 0.3 * ref.mask[:, :, zc < 2.0].sum()
    footprint = ref.mask.any(axis=2).sum() * 0.04
    lo, hi = scene.bounds
    assert footprint > 0.6 * (hi[0] - lo[0]) * (hi[1] - lo[1]) or name == "l_building.obj"


def test_mesh_levels_are_checked():
    with pytest.raises(ConfigError, match="mesh.levels must be finite floor heights, lowest first"):
        MeshEnvConfig(path=OFFICE, levels=[3.0, 0.0])
    with pytest.raises(ConfigError, match="lie outside the mesh box"):
        load_mesh_scene(MeshEnvConfig(path=OFFICE, levels=[0.0, 7.0]))
