import numpy as np
import pytest

from caveat.config import sim_config
from caveat.geometry.transforms import rot_z
from caveat.sim.flight import FlightState
from caveat.sim.world import World
from tests.conftest import tiny_room


def test_os2_beam_pattern_and_sensor_frame(room):
    w = World(room, sim_config(sensors={"os2": {"min_range": 0.0}}), render=False)
    assert w.os2.dirs.shape == (32 * 1024, 3)
    el = np.degrees(np.arcsin(w.os2.dirs[:, 2]))
    assert el.max() == pytest.approx(11.25) and el.min() == pytest.approx(-11.25)
    w.set_state(FlightState(np.array([1.0, 1.25, 1.2]), 0.7))
    scan = w.scan_os2()
    assert scan.hit.all()  # a closed room returns every beam
    # sensor-frame points rotated by the yaw and shifted to the mount land on the room's walls
    world_pts = scan.points @ rot_z(0.7).T + w.os2.origin(w.state.pos, w.state.yaw)
    assert np.abs(room.clearance(world_pts, cap=1.0)).max() < 1e-9
    # the UAV's own cage never appears: nothing closer than the walls allow
    assert scan.ranges.min() > 0.8


def test_os2_noise_dropout_and_range_limits(room):
    base = World(room, sim_config(), render=False).scan_os2()
    noisy = World(room, sim_config(sensors={"os2": {"noise_std": 0.05, "dropout": 0.3}}), render=False)
    scan = noisy.scan_os2(np.random.default_rng(0))
    kept = scan.hit
    assert 0.66 < kept.mean() < 0.74
    resid = scan.ranges[kept] - base.ranges[kept]
    assert abs(resid.std() - 0.05) < 0.005 and abs(resid.mean()) < 0.005
    short = World(room, sim_config(sensors={"os2": {"max_range": 1.0}}), render=False).scan_os2()
    assert (short.ranges[short.hit] <= 1.0).all() and not short.hit.all()


def test_fps_points_are_a_subset_of_the_scan(room):
    """1024 distinct returns of the scan, on the room's surfaces, spread as farthest-point sampling
    spreads them: no return lies farther from its nearest sample than the closest two samples lie apart
    (each greedy pick was the farthest remaining return, so its distance bounds every later one)."""
    from scipy.spatial import cKDTree

    w = World(room, sim_config(), render=False)
    scan = w.scan_os2()
    pts = w.os2.sample(scan)
    assert pts.shape == (1024, 3) and pts.dtype == np.float32
    hits = scan.points[scan.hit].astype(np.float32)
    assert np.isin(pts.view("V12"), hits.view("V12")).all()
    assert len(np.unique(pts, axis=0)) == 1024  # far more returns than samples: none repeated
    world_pts = pts.astype(float) @ rot_z(w.state.yaw).T + w.os2.origin(w.state.pos, w.state.yaw)
    assert np.abs(room.clearance(world_pts, cap=1.0)).max() < 1e-5  # on the walls (float32 coordinates)
    separation = cKDTree(pts).query(pts, k=2)[0][:, 1].min()
    covering = cKDTree(pts).query(hits)[0].max()
    assert 0.05 < covering <= separation + 1e-6, (covering, separation)


def test_forward_lidar_fov_and_range():
    room = tiny_room(length=12.0, width=3.0)
    w = World(room, sim_config(), render=False)
    w.set_state(FlightState(np.array([1.0, 1.5, 1.2]), 0.0))
    f = w.scan_forward()
    c = w.cfg.sensors.forward
    assert f.dirs.shape == (c.columns * c.rows, 3)
    az = np.degrees(np.arctan2(f.dirs[:, 1], f.dirs[:, 0]))
    assert az.max() == pytest.approx(45.0) and az.min() == pytest.approx(-45.0)
    assert np.isinf(f.ranges).any()  # the far wall is 11 m away, beyond 5 m
    ends = f.endpoints
    assert np.linalg.norm(ends - f.origin, axis=1).max() <= c.max_range + 1e-9


def test_camera_image_is_structured_and_changes_with_pose():
    from caveat.sim.registry import make_scene

    w = World(make_scene("four_rooms", 0), sim_config())
    a = w.render()
    assert a.shape == (100, 160) and a.dtype == np.uint8
    assert a.std() > 10 and len(np.unique(a)) > 40
    s = w.state
    w.set_state(FlightState(s.pos.copy(), s.yaw + 1.2))
    b = w.render()
    w.set_state(FlightState(s.pos + np.array([0.3, 0.0, 0.0]), s.yaw))
    c = w.render()
    assert np.abs(a.astype(int) - b).mean() > 5
    assert np.abs(a.astype(int) - c).mean() > 1
    w.set_state(s)
    np.testing.assert_array_equal(w.render(), a)  # rendering is deterministic
    w.close()


def test_camera_pixels_are_mujoco_renderers_and_cameras_share_the_gl_context():
    import mujoco

    from caveat.sim.registry import make_scene
    from caveat.sim.sensors import _GL_CONTEXTS, resize_gray, to_gray

    worlds = [World(make_scene(f, 1), sim_config()) for f in ("four_rooms", "complex_topology_test")]
    alone = [w.render() for w in worlds]
    assert len(_GL_CONTEXTS) == 1  # one OpenGL context for the process, whatever the number of cameras
    for w in worlds:
        cam = w.camera
        ref = mujoco.Renderer(w.model, cam.cfg.native_height, cam.cfg.native_width)  # its own GL context
        ref.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        ref.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        for dyaw in (0.0, 2.0):
            s = w.state
            w.set_state(FlightState(s.pos.copy(), s.yaw + dyaw))
            ref.update_scene(w.data, camera=cam.camera_id, scene_option=cam.option)
            rgb = ref.render()
            np.testing.assert_array_equal(cam.rgb(w.data), rgb)
            np.testing.assert_array_equal(w.render(), resize_gray(to_gray(rgb), cam.cfg.height, cam.cfg.width))
            w.set_state(s)
        ref.close()
    worlds[0].close()  # closing one camera leaves the others rendering as before
    np.testing.assert_array_equal(worlds[1].render(), alone[1])
    cam = worlds[1].camera
    worlds[1].close()
    with pytest.raises(RuntimeError, match="closed"):
        cam.render(worlds[1].data)


def test_camera_never_sees_the_cage():
    room = tiny_room(length=6.0)
    # a camera mounted behind the cage would see it if the cage group were drawn
    w = World(room, sim_config(sensors={"camera": {"mount": [-0.6, 0.0, 0.0]}}))
    w.set_state(FlightState(np.array([2.0, 1.25, 1.2]), 0.0))
    hidden = w.render()
    w.camera.option.geomgroup[3] = 1
    shown = w.render()
    assert np.abs(hidden.astype(int) - shown).mean() > 1.0
    w.close()


def test_box_resize_equals_the_float32_block_mean_rounded_half_to_even():
    """The recorded image is the block mean of the gray render, as numpy's float32 mean rounds it
    (the definition every recorded dataset used). Every sum of a 4 x 4 block (0 .. 4080, ties
    included) and random images at the recorded sizes; a 3 x 3 block (a division that is not exact).
    Mutations caught: rounding half up, or truncating instead of rounding."""
    from caveat.sim.sensors import resize_gray

    def reference(img, h, w):
        fh, fw = img.shape[0] // h, img.shape[1] // w
        return img.reshape(h, fh, w, fw).mean(axis=(1, 3), dtype=np.float32).round().astype(np.uint8)

    sums = np.arange(0, 16 * 255 + 1)
    blocks = np.zeros((len(sums), 16), np.uint8)  # block k holds 16 values summing to sums[k]
    for k, s in enumerate(sums):
        blocks[k, : s // 255], blocks[k, s // 255: s // 255 + 1] = 255, s % 255
    img = blocks.reshape(len(sums), 4, 4).transpose(1, 0, 2).reshape(4, 4 * len(sums))
    np.testing.assert_array_equal(resize_gray(img, 1, len(sums)), reference(img, 1, len(sums)))
    rng = np.random.default_rng(3)
    for shape, size in (((400, 640), (100, 160)), ((200, 320), (100, 160)), ((300, 480), (100, 160))):
        img = rng.integers(0, 256, shape, dtype=np.uint8)
        np.testing.assert_array_equal(resize_gray(img, *size), reference(img, *size))
