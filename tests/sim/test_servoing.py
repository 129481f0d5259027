"""The servoing scenes: the tag's texture, its projection and visibility, detection in rendered images,
and the servoing starts."""

import math

import numpy as np
import pytest
from PIL import Image

from caveat.config import CameraConfig, ServoingConfig, sim_config
from caveat.sim.env import CaveatEnv
from caveat.sim.marker import (
    ASSET,
    CELLS,
    Marker,
    detect,
    marker_view,
    project,
    read_cells,
    tag_bits,
    tag_cells,
    tag_image,
)
from caveat.sim.registry import make_scene
from caveat.sim.servoing import close_view, goal_pose, path_clear, servo_outcome

SERVO = {"env": {"family": "servoing", "max_steps": 60}, "task": "servoing", "sensors": {"os2": {"columns": 256}}}


def test_tag_pattern_has_a_border_and_no_rotational_symmetry():
    cells = tag_cells(0)
    assert cells.shape == (CELLS, CELLS)
    assert cells[0].all() and cells[-1].all() and cells[:, 0].all() and cells[:, -1].all()  # quiet zone
    assert not cells[1, 1:-1].any() and not cells[1:-1, 1].any()  # black border
    bits = tag_bits(0)
    assert 14 <= bits.sum() <= 22
    assert all((np.rot90(bits, k) != bits).any() for k in (1, 2, 3))
    assert not np.array_equal(tag_bits(0), tag_bits(1))


def test_the_asset_is_the_drawn_tag():
    png = np.asarray(Image.open(ASSET / "caveat_tag_0.png"))
    assert np.array_equal(png, tag_image(0)[..., 0])


def test_projection_of_the_optical_axis_and_sides():
    cam = CameraConfig()
    pos, yaw = np.array([1.0, 2.0, 1.2]), 0.7
    ahead = pos + np.array([math.cos(yaw), math.sin(yaw), 0.0]) * 3.0 + [0.18 * math.cos(yaw), 0.18 * math.sin(yaw), 0]
    uv, depth = project(ahead, pos, yaw, cam)
    np.testing.assert_allclose(uv, [cam.width / 2, cam.height / 2], atol=1e-9)
    assert depth == pytest.approx(3.0)
    left = ahead + 0.5 * np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    up = ahead + [0, 0, 0.5]
    assert project(left, pos, yaw, cam)[0][0] < cam.width / 2  # left of the axis: left in the image
    assert project(up, pos, yaw, cam)[0][1] < cam.height / 2  # above: up in the image (row 0 at the top)
    # the image edge is at the horizontal half field of view
    edge = pos + 0.18 * np.array([math.cos(yaw), math.sin(yaw), 0]) + 2.0 * np.array(
        [math.cos(yaw + math.radians(45)), math.sin(yaw + math.radians(45)), 0])
    assert project(edge, pos, yaw, cam)[0][0] == pytest.approx(0.0, abs=1e-9)


def test_servoing_scene_is_seeded_and_keeps_clutter_off_the_approach():
    a, b = make_scene("servoing", 5), make_scene("servoing", 5)
    assert a.markers == b.markers and len(a.markers) == 1
    for seed in range(6):
        s = make_scene("servoing", seed)
        m = s.markers[0]
        lo, hi = s.bounds
        assert lo[0] - 1e-6 <= m.center[0] <= hi[0] + 1e-6 and lo[1] - 1e-6 <= m.center[1] <= hi[1] + 1e-6
        # the tag is on a wall: the wall is right behind it, free space in front
        assert s.clearance(np.array([m.center]) - 0.01 * m.normal, cap=1.0)[0] < 0.02
        goal, _ = goal_pose(m, ServoingConfig(), s.floor_z)
        front = np.asarray(m.center) + 0.5 * m.normal
        assert path_clear(s, front, goal + 1.5 * m.normal, 0.35), seed


def test_tag_is_visible_and_detected_at_its_projected_pixel():
    """Seeds 0-2 all face the tag within 45 deg (21 deg at most) and seeds 0 and 2 are within 4 m: the
    detection and cell-reading branches run for certain, and are counted.

    Mutation caught: ``detect()`` returning ``[]`` (the faced seeds' ``assert dets`` fails)."""
    env = CaveatEnv(sim_config(**SERVO))
    faced = read = 0  # seeds that took the detection branch, and the cell-reading branch
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        view = info["target"]
        assert view.visible and view.in_fov and view.whole
        cfg = env.cfg.servoing
        assert cfg.start_distance[0] - 0.2 < view.distance < cfg.start_distance[1] + 0.5
        dets = detect(obs["image"])
        if view.facing < math.radians(45):  # very oblique far views are too small to decode at 160 x 100
            faced += 1
            assert len(dets) == 1, f"seed {seed}: tag not detected ({view})"
        for d in dets:
            assert abs(d.center[0] - view.pixel[0]) < 1.5 and abs(d.center[1] - view.pixel[1]) < 1.5
            assert d.rotation == 0 and d.score >= 0.9
        # the corners read through the projected geometry match the tag's cells
        m = env.scene.markers[0]
        uv, _ = project(m.corners(inset_cells=1), env.world.state.pos, env.world.state.yaw, env.cfg.sensors.camera)
        if view.distance < 4.0 and view.facing < math.radians(45):
            read += 1
            match = (read_cells(obs["image"], uv) == tag_cells(0)[1:-1, 1:-1]).mean()
            assert match >= 0.9, (seed, match)
    assert (faced, read) == (3, 2)  # the checks above ran: every seed detected, seeds 0 and 2 read
    # turned away: out of view, nothing detected
    s = env.world.state
    env.world.set_state(type(s)(s.pos, s.yaw + math.pi))
    view = marker_view(env.scene.markers[0], s.pos, s.yaw + math.pi, env.cfg.sensors.camera, env.world.caster)
    assert not view.visible and not view.in_fov
    assert detect(env.world.render()) == []
    env.close()


def test_close_range_detection_at_the_standoff():
    env = CaveatEnv(sim_config(**SERVO))
    env.reset(seed=4)
    m = env.scene.markers[0]
    goal, yaw = goal_pose(m, env.cfg.servoing, env.scene.floor_z)
    env.world.set_state(type(env.world.state)(goal, yaw))
    image = env.world.render()
    view = marker_view(m, goal, yaw, env.cfg.sensors.camera, env.world.caster)
    assert close_view(view.as_dict(), env.cfg.servoing)
    assert view.pixel == pytest.approx((80.0, 50.0), abs=0.5)  # centred: the standoff faces the tag
    (d,) = detect(image)
    assert d.center == pytest.approx(view.pixel, abs=1.0)
    env.close()


def test_occluded_tag_is_not_visible():
    env = CaveatEnv(sim_config(**SERVO))
    env.reset(seed=1)
    m = env.scene.markers[0]
    p = np.asarray(m.center) + 2.0 * m.normal
    yaw = math.atan2(-m.normal[1], -m.normal[0])
    assert marker_view(m, p, yaw, env.cfg.sensors.camera, env.world.caster).visible
    # a viewpoint behind the tag's wall, looking at the wall's back: geometrically in view, occluded
    q = np.asarray(m.center) - 3.0 * m.normal
    view = marker_view(Marker(m.center, m.yaw + math.pi, m.size), q, m.yaw, env.cfg.sensors.camera, env.world.caster)
    assert view.in_fov and not view.visible
    env.close()


def test_servo_outcome_counts_losses_and_the_first_success():
    cfg = ServoingConfig()
    v = lambda d, vis: {"distance": d, "visible": vis}  # noqa: E731
    views = [v(4.0, True), v(3.5, False), v(3.0, True), v(2.5, True), v(2.0, False), v(1.4, True), v(1.2, True)]
    out = servo_outcome(views, [0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0], cfg, dt=1.0)
    assert out["target_losses"] == 2 and out["success"] and out["success_step"] == 5
    assert out["time_to_success"] == 5.0 and out["distance_to_success"] == 2.5
    assert out["min_distance"] == 1.2 and out["visible_fraction"] == pytest.approx(5 / 7)
    fail = servo_outcome([v(4.0, True), v(1.0, False)], [0, 3], cfg, dt=1.0)
    assert not fail["success"] and fail["time_to_success"] is None and fail["target_losses"] == 1
