"""Simulator benchmark on a ``four_rooms`` scene, single process, single Python thread.

Measured, each as the median over ``repeat`` runs after a warm-up:

* ``lidar_rays_per_s``: one OS-2 frame (32 x 1024 beams) with caveat's ray caster; baselines in
  the same run: MuJoCo's ``mj_multiRay`` on the same beams (``mujoco_multiray_rays_per_s``) and a
  Python loop of ``mj_ray`` over a 1024-beam subset (``mujoco_ray_loop_rays_per_s``);
* ``fps_ms``: farthest-point sampling of that frame to 1024 points, against the naive O(N M) loop;
* ``camera_fps``: render 640 x 400, convert to gray, resize to 160 x 100;
* ``env_steps_per_s``: a full ``CaveatEnv.step`` at the training resolutions (flight with exact
  collision sweep, OS-2 + FPS, forward LiDAR, camera, coverage update) along a scripted tour;
* ``mesh_lidar_rays_per_s``: an OS-2 frame inside a ~100k-triangle building mesh (BVH), against
  ``mj_multiRay`` on the same mesh;
* ``free_space_ms``: the connectivity check of scene building on ``occluded_long_room_test``, with
  the distance kernel's xy bins, against visiting every solid for every point
  (``free_space_unbinned_ms``; the grids are checked equal);
* with embreex installed (the ``[embree]`` extra), Intel Embree on the same beams of both scenes
  (``embree_rays_per_s``, ``mesh_embree_rays_per_s``; the box scene triangulated,
  :mod:`caveat.geometry.embree`), which decides ``sensors.ray_backend=auto``.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

from caveat.bench import median_seconds
from caveat.geometry.raycast import RayCaster


def _mesh_case(cfg, repeat: int) -> dict:
    """OS-2 frame inside a dense building mesh (the L-building asset subdivided to ~100k triangles)."""
    import tempfile
    from pathlib import Path

    import mujoco
    import trimesh

    from caveat.sim.configuration import MeshEnvConfig
    from caveat.sim.mesh_scene import load_mesh_scene
    from caveat.sim.world import World

    src = Path(__file__).resolve().parents[2] / "assets" / "meshes" / "l_building.obj"
    m = trimesh.load(src, force="mesh")
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=0.1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dense.ply"
        trimesh.Trimesh(v, f).export(path)
        scene = load_mesh_scene(MeshEnvConfig(path=str(path), up_axis="y"))
    world = World(scene, cfg, render=False)
    origin = world.os2.origin(world.state.pos, world.state.yaw)
    dirs = world.os2.dirs
    n = len(dirs)
    exact = RayCaster(scene.primitives)  # whatever sensors.ray_backend=auto picked for the world
    t_cast = median_seconds(lambda: exact.cast(origin, dirs, 50.0, world.os2.groups), repeat, warmup=2)
    geomid, dist = np.zeros(n, np.int32), np.zeros(n)
    flat = np.ascontiguousarray(dirs.ravel())
    t_mj = median_seconds(lambda: mujoco.mj_multiRay(world.model, world.data, origin, flat, None, 1,
                                                     world.handles.uav_body, geomid, dist, None, n, 50.0),
                          repeat, warmup=2)
    out = {"mesh_triangles": int(len(scene.meshes[0].faces)), "mesh_lidar_rays_per_s": round(n / t_cast),
           "mesh_mujoco_multiray_rays_per_s": round(n / t_mj), "mesh_lidar_speedup": round(t_mj / t_cast, 2)}
    return {**out, **_embree_case("mesh_", scene.primitives, origin, dirs, 50.0, t_cast, t_mj, repeat)}


def _embree_case(prefix: str, primitives, origin, dirs, max_range: float, t_cast: float, t_mj: float,
                 repeat: int) -> dict:
    """Embree on the same beams, with its ratios to caveat's caster and to ``mj_multiRay``; empty
    without embreex."""
    from caveat.geometry.embree import EmbreeCaster, available

    if not available():
        return {f"{prefix}embree": "not installed (pip install -e .[embree])"}
    t0 = time.perf_counter()
    emb = EmbreeCaster(primitives)
    t_build = time.perf_counter() - t0
    t_emb = median_seconds(lambda: emb.cast(origin, dirs, max_range), repeat, warmup=2)
    return {f"{prefix}embree_rays_per_s": round(len(dirs) / t_emb), f"{prefix}embree_triangles": len(emb.triangles),
            f"{prefix}embree_build_ms": round(1e3 * t_build, 1), f"{prefix}caveat_vs_embree": round(t_emb / t_cast, 2),
            f"{prefix}embree_vs_mj_multiRay": round(t_mj / t_emb, 2)}


def _free_space_case(repeat: int) -> dict:
    """The connectivity check of scene building (``check_space``: clearance on a 0.1 m grid of the
    flight band) for ``occluded_long_room_test`` seed 0, with the distance kernel's xy bins, against
    the same check visiting every solid for every point (the in-run baseline; the same grid, exactly)."""
    from caveat.geometry import distance
    from caveat.sim.families import check_space
    from caveat.sim.registry import make_scene

    scene = make_scene("occluded_long_room_test", 0)
    t_bins = median_seconds(lambda: check_space(scene), repeat)
    binned = check_space(scene).clearance
    saved = distance.BIN_MIN_POINTS
    distance.BIN_MIN_POINTS = 1 << 62  # never bin: every point against every solid
    try:
        t_all = median_seconds(lambda: check_space(scene), repeat)
        same = bool(np.array_equal(check_space(scene).clearance, binned))
    finally:
        distance.BIN_MIN_POINTS = saved
    if not same:
        raise RuntimeError("binned and unbinned clearance grids differ")
    solids = len(scene.primitives.box_center) + len(scene.primitives.cyl_center)
    return {"free_space_scene": f"occluded_long_room_test seed 0 ({binned.size} grid points, {solids} solids)",
            "free_space_ms": round(1e3 * t_bins, 1), "free_space_unbinned_ms": round(1e3 * t_all, 1),
            "free_space_speedup": round(t_all / t_bins, 1)}


def run(repeat: int = 30, seed: int = 0) -> dict:
    import mujoco

    from caveat.config import SimConfig
    from caveat.geometry.fps import farthest_point_sample, farthest_point_sample_naive
    from caveat.sim.env import CaveatEnv
    from caveat.sim.scripted import tour

    cfg = SimConfig()
    env = CaveatEnv(cfg)
    env.reset(seed=seed, options={"scene_seed": seed})
    world = env.world
    os2 = world.os2
    pos, yaw = world.state.pos, world.state.yaw
    origin = os2.origin(pos, yaw)
    dirs = os2.dirs @ np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]).T
    n = len(dirs)

    t_cast = median_seconds(lambda: world.caster.cast(origin, dirs, cfg.sensors.os2.max_range, os2.groups), repeat,
                            warmup=2)  # a box scene: ray_backend=auto is caveat's exact caster
    geomid = np.zeros(n, np.int32)
    dist = np.zeros(n)
    flat = np.ascontiguousarray(dirs.ravel())
    body = world.handles.uav_body
    t_mj = median_seconds(lambda: mujoco.mj_multiRay(world.model, world.data, origin, flat, None, 1, body, geomid,
                                                     dist, None, n, cfg.sensors.os2.max_range), repeat, warmup=2)
    sub = dirs[:: max(1, n // 1024)]
    gid = np.zeros(1, np.int32)

    def ray_loop():
        for d in sub:
            mujoco.mj_ray(world.model, world.data, origin, d, None, 1, body, gid, None)

    t_loop = median_seconds(ray_loop, max(3, repeat // 5), warmup=1)
    boxes_embree = _embree_case("", world.scene.primitives, origin, dirs, cfg.sensors.os2.max_range, t_cast, t_mj,
                                repeat)

    scan = world.scan_os2()
    pts = scan.points[scan.hit]
    t_fps = median_seconds(lambda: farthest_point_sample(pts, 1024, ordered=True), repeat, warmup=2)
    t_fps_naive = median_seconds(lambda: farthest_point_sample_naive(pts, 1024), max(3, repeat // 5), warmup=1)

    t_cam = median_seconds(world.render, repeat, warmup=2)

    env.reset(seed=seed, options={"scene_seed": seed})
    start = np.asarray(env.start)
    waypoints = tour(env.coverage.reference.free, start, float(start[2]))
    steps = []
    for w in waypoints[: max(repeat, 60)]:
        p, y = env.odom.to_odom(w[:3], w[3])
        t0 = time.perf_counter()
        env.step(np.r_[p, y])
        steps.append(time.perf_counter() - t0)
    t_step = statistics.median(steps[2:])
    env.close()

    mesh = _mesh_case(cfg, repeat)
    free = _free_space_case(max(1, repeat // 10))

    return {
        "scene": f"four_rooms seed {seed} ({world.model.ngeom - 1} geoms)",
        "lidar_rays_per_s": round(n / t_cast),
        "mujoco_multiray_rays_per_s": round(n / t_mj),
        "lidar_speedup_vs_mj_multiRay": round(t_mj / t_cast, 2),
        "mujoco_ray_loop_rays_per_s": round(len(sub) / t_loop),
        "lidar_speedup_vs_mj_ray_loop": round((t_loop / len(sub)) / (t_cast / n), 1),
        "os2_scan_ms": round(1e3 * t_cast, 3),
        **boxes_embree,
        "fps_ms": round(1e3 * t_fps, 3),
        "fps_naive_ms": round(1e3 * t_fps_naive, 3),
        "fps_speedup": round(t_fps_naive / t_fps, 1),
        "fps_input_points": int(len(pts)),
        "camera_fps": round(1.0 / t_cam, 1),
        "camera": "640x400 render -> gray -> 160x100",
        "env_steps_per_s": round(1.0 / t_step, 1),
        "env_step_ms": round(1e3 * t_step, 2),
        **mesh,
        **free,
        "machine": f"{platform.machine()} {os.cpu_count()} cpu, {platform.python_implementation()} "
                   f"{platform.python_version()}, mujoco {mujoco.__version__}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}",
    }
