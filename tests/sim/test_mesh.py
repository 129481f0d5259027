import numpy as np
import pytest
import trimesh

from caveat.config import MeshEnvConfig
from caveat.sim.mesh_scene import load_mesh_scene, transform_vertices

ASSET = "assets/meshes/l_building.obj"


def test_up_axis_and_scale():
    v = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(transform_vertices(v, "z", 2.0), [[2, 4, 6]])
    np.testing.assert_allclose(transform_vertices(v, "y", 1.0), [[1, -3, 2]])  # y up -> z up
    np.testing.assert_allclose(transform_vertices(v, "-z", 1.0), [[1, -2, -3]])
    with pytest.raises(ValueError):
        transform_vertices(v, "w", 1.0)


def test_large_mesh_is_fast_enough_to_fly(tmp_path):
    """A 100k-triangle building (small triangles, like a scan) loads and flies through the BVH."""
    from caveat.config import sim_config
    from caveat.sim.env import CaveatEnv

    m = trimesh.load(ASSET, force="mesh")
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=0.1)
    p = tmp_path / "dense.ply"
    trimesh.Trimesh(v, f).export(p)
    env = CaveatEnv(sim_config(env={"family": "mesh", "mesh": {"path": str(p), "up_axis": "y"}},
                               sensors={"os2": {"columns": 512}}))
    obs, info = env.reset(seed=0)
    assert len(env.scene.meshes[0].faces) > 90_000
    world = env.world
    for _ in range(3):
        obs, _, _, _, info = env.step(np.array([0.4, 0.0, 1.2, 0.0]))
        assert np.isfinite(obs["points"]).all()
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


def test_the_automatic_start_is_never_in_a_sealed_closet():
    """office.obj has a sealed 1.4 m x 1.4 m closet at x in [20, 21.4], y in [0, 1.4]; with the default
    (the largest free component) no seed starts there, and the coverage reference is the whole floor."""
    from caveat.config import sim_config
    from caveat.sim.env import CaveatEnv

    def in_closet(p):
        return 20.0 < p[0] < 21.4 and 0.0 < p[1] < 1.4

    closet_cells = 0
    for seed in range(4):
        scene = load_mesh_scene(MeshEnvConfig(path="assets/meshes/office.obj"), seed=seed)
        assert not in_closet(scene.start)
        anywhere = load_mesh_scene(MeshEnvConfig(path="assets/meshes/office.obj", start_in_largest=False), seed=seed)
        closet_cells += in_closet(anywhere.start)
    env = CaveatEnv(sim_config(env={"family": "mesh", "mesh": {"path": "assets/meshes/office.obj"}},
                               sensors={"os2": {"columns": 256}, "camera": {"enabled": False}}))
    env.reset(seed=0)
    ref = env.coverage.reference
    volume = ref.count * ref.grid.voxel ** 3
    assert 550 < volume < 700  # 30 m x 14 m x 1.5 m band, less walls' margins and the closet
    env.close()


def test_top_down_pictures_draw_mesh_cross_sections_not_triangle_edges():
    from matplotlib.collections import LineCollection, PolyCollection

    from caveat.sim.topdown import mesh_sections, scene_figure

    scene = load_mesh_scene(MeshEnvConfig(path="assets/meshes/office.obj"), seed=0)
    segs = mesh_sections(scene, [scene.floor_z + 1.0])
    assert segs.shape[1:] == (2, 2) and len(segs) > 20
    total = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1).sum()
    assert 150 < total < 260  # the walls' length in plan (outer 88 m, corridor and office walls, closet)
    fig = scene_figure(scene)
    kinds = [type(c) for c in fig.axes[0].collections]
    assert LineCollection in kinds and PolyCollection not in kinds


def test_up_axis_auto_picks_the_thinnest_extent_of_each_building():
    from caveat.sim.mesh_scene import auto_up_axis, read_mesh

    assert auto_up_axis(read_mesh("assets/meshes/office.obj").vertices) == "z"  # written z-up
    assert auto_up_axis(read_mesh(ASSET).vertices) == "y"  # written y-up
    auto = load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="auto"), seed=0)
    explicit = load_mesh_scene(MeshEnvConfig(path=ASSET, up_axis="y"), seed=0)
    np.testing.assert_allclose(auto.bounds[0], explicit.bounds[0])
    np.testing.assert_allclose(auto.bounds[1], explicit.bounds[1])
    assert auto.params["up_axis"] == "y" and auto.start == explicit.start
    office = load_mesh_scene(MeshEnvConfig(path="assets/meshes/office.obj"), seed=0)
    assert np.ptp(np.stack(office.bounds), axis=0)[2] == pytest.approx(3.0, abs=0.05)  # 3 m storey, z up
