"""Scenes for target-directed visual servoing (paper Sec. III-C): a room with a wall-mounted tag.

``servoing``: one rectangular room (6-10 m x 5-8 m) with light clutter and a fiducial tag
(:mod:`caveat.sim.marker`) on a random wall, at a random position along it and a random height.
Clutter keeps out of a corridor in front of the tag, so the close view is always reachable.
``servoing_test``: larger rooms, taller ceilings and denser clutter than any training scene.

Starts for servoing come from :func:`sample_servo_start`: in front of the tag, at a distance and
viewing angle within ``servoing.start_*``, with a free straight path to the standoff point and the
tag in the camera's view, so every episode starts with the target seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from caveat.errors import ConfigError
from caveat.geometry.raycast import RayCaster
from caveat.sim.clutter import Rect
from caveat.sim.configuration import CameraConfig, ServoingConfig
from caveat.sim.families import CommonParams, draw, draw_int, family_rng, furnish
from caveat.sim.layout import Plan
from caveat.sim.marker import Marker, marker_view
from caveat.sim.scene import Scene


@dataclass(frozen=True)
class ServoingParams(CommonParams):
    length: tuple[float, float] = (6.0, 10.0)
    width: tuple[float, float] = (5.0, 8.0)
    marker_size: float = 0.8  # m, the printed square
    marker_height: tuple[float, float] = (1.0, 1.6)  # m above the floor, tag centre
    corner_gap: float = 1.2  # m between the tag's centre and a corner of its wall
    keepout: float = 3.0  # m in front of the tag kept free of clutter
    clutter_density: float = 0.06
    tags: tuple[int, int] = (0, 0)  # tag ids drawn from this range


@dataclass(frozen=True)
class ServoingTestParams(ServoingParams):
    length: tuple[float, float] = (10.5, 13.0)
    width: tuple[float, float] = (8.5, 10.0)
    height: tuple[float, float] = (3.3, 3.8)
    marker_height: tuple[float, float] = (1.1, 1.7)
    clutter_density: float = 0.09


def _servoing(family: str, seed: int, p: ServoingParams) -> Scene:
    rng = family_rng(family, seed)
    length, width, h, t = draw(rng, p.length), draw(rng, p.width), draw(rng, p.height), draw(rng, p.thickness)
    plan = Plan((0.0, 0.0), (length, width), h, t, door_height=p.door_height)
    boxes, openings = plan.boxes(rng)
    side = int(rng.integers(4))  # wall: 0 y=0, 1 x=L, 2 y=W, 3 x=0; the tag faces into the room
    along = length if side in (0, 2) else width
    s = draw(rng, (p.corner_gap, along - p.corner_gap))
    z = draw(rng, p.marker_height)
    eps = 0.002  # the tag plane sits just in front of the wall's face
    center, yaw = {0: ((s, eps, z), math.pi / 2), 1: ((length - eps, s, z), math.pi),
                   2: ((length - s, width - eps, z), -math.pi / 2), 3: ((eps, width - s, z), 0.0)}[side]
    marker = Marker(center, yaw, p.marker_size, draw_int(rng, p.tags))
    half = 0.5 * p.marker_size + 0.8
    c, n = np.asarray(center[:2]), marker.normal[:2]
    far = c + p.keepout * n
    keep = Rect(min(c[0], far[0]) - (half if n[1] else 0), min(c[1], far[1]) - (half if n[0] else 0),
                max(c[0], far[0]) + (half if n[1] else 0), max(c[1], far[1]) + (half if n[0] else 0))
    scene = furnish(family, seed, rng, plan, p, boxes, openings, keepouts=[keep])
    scene.markers = [marker]
    return scene


def servoing(seed: int, p: ServoingParams) -> Scene:
    return _servoing("servoing", seed, p)


def servoing_test(seed: int, p: ServoingTestParams) -> Scene:
    return _servoing("servoing_test", seed, p)


def goal_pose(marker: Marker, cfg: ServoingConfig, floor_z: float) -> tuple[np.ndarray, float]:
    """The close-view pose: ``cfg.standoff`` m in front of the tag, at its height (within the flight band
    ``cfg.z_band`` above the floor), facing it."""
    g = marker.standoff_point(cfg.standoff)
    g[2] = float(np.clip(g[2], floor_z + cfg.z_band[0], floor_z + cfg.z_band[1]))
    return g, float(math.atan2(-marker.normal[1], -marker.normal[0]))


def path_clear(scene: Scene, a: np.ndarray, b: np.ndarray, clearance: float, step: float = 0.05) -> bool:
    """Is every point of the segment ``a -> b`` at least ``clearance`` m from the scene?"""
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    pts = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
    return bool(np.all(scene.clearance(pts, cap=clearance + 0.1) >= clearance))


def servoing_start(cfg, scene: Scene, free, rng: np.random.Generator) -> tuple[float, float, float, float]:
    """``task=servoing``'s episode start (the task table's ``start``): :func:`sample_servo_start` with the
    config's servoing, camera, cage and start settings."""
    if not scene.markers:
        raise ConfigError(f"task=servoing needs a scene with a tag (env=servoing), got family {scene.family!r}")
    return sample_servo_start(scene, free, rng, cfg.servoing, cfg.sensors.camera, cfg.flight.radius,
                              cfg.env.start_margin, scene.floor_z + cfg.env.start_height,
                              caster=RayCaster(scene.primitives))


def sample_servo_start(scene: Scene, free, rng: np.random.Generator, cfg: ServoingConfig, camera: CameraConfig,
                       radius: float, margin: float, z: float, caster=None,
                       tries: int = 4000) -> tuple[float, float, float, float]:
    """A seeded start for servoing (see the module docstring); raises if none of ``tries`` draws fits."""
    marker = scene.markers[0]
    goal, _ = goal_pose(marker, cfg, scene.floor_z)
    centers = free.start_cells(z, margin)
    rel = centers[:, :2] - np.asarray(marker.center[:2])
    dist = np.linalg.norm(rel, axis=1)
    cos = rel @ marker.normal[:2] / np.maximum(dist, 1e-9)
    ok = ((dist >= cfg.start_distance[0]) & (dist <= cfg.start_distance[1])
          & (cos >= math.cos(math.radians(cfg.start_angle_deg))))
    cand = centers[ok]
    if len(cand) == 0:
        raise RuntimeError(f"{scene.family} seed {scene.seed}: no free start within {cfg.start_distance} m and "
                           f"{cfg.start_angle_deg} deg of the tag's normal")
    for _ in range(tries):
        p = cand[rng.integers(len(cand))].copy()
        p[2] = z
        to_tag = np.asarray(marker.center) - p
        yaw = math.atan2(to_tag[1], to_tag[0]) + math.radians(rng.uniform(-1.0, 1.0) * cfg.start_yaw_deg)
        if not path_clear(scene, p, goal, radius + cfg.path_margin):
            continue
        view = marker_view(marker, p, yaw, camera, caster)
        if view.visible and view.whole:
            return float(p[0]), float(p[1]), float(z), float(yaw)
    raise RuntimeError(f"{scene.family} seed {scene.seed}: no start with a clear path and the tag in view "
                       f"after {tries} draws")


def close_view(view: dict, cfg: ServoingConfig) -> bool:
    """Success: the camera within ``cfg.success_distance`` of the tag's centre, the centre in the field of
    view and unoccluded (``visible``)."""
    return bool(view["visible"] and view["distance"] <= cfg.success_distance)


def episode_outcome(c, ro) -> dict:
    """``task=servoing``'s attributes of a collected episode (the task table's ``outcome``): its
    ground-truth success, target losses, final distance and noise-injected steps."""
    out = servo_outcome(ro.targets, ro.distance, c.servoing, c.flight.decision_dt)
    return {"task": c.task, "success": bool(out["success"]), "target_losses": out["target_losses"],
            "final_target_distance": out["final_distance"], "perturbed_steps": int(ro.perturbed)}


def servo_outcome(views: list[dict], distance: list[float], cfg: ServoingConfig, dt: float) -> dict:
    """Ground-truth outcome of a servoing episode from the tag's view after each step (index 0: the
    start) and the cumulative distance flown: ``success`` (close view reached), ``success_step``,
    ``time_to_success`` (s), ``distance_to_success`` (m) (None without success), ``target_losses``
    (steps at which a tag that was in view left it) and the final / closest camera-tag distances."""
    hits = [k for k, v in enumerate(views) if close_view(v, cfg)]
    visible = [bool(v["visible"]) for v in views]
    losses = sum(1 for a, b in zip(visible[:-1], visible[1:], strict=True) if a and not b)
    first = hits[0] if hits else None
    return {"success": first is not None, "success_step": first,
            "time_to_success": None if first is None else first * dt,
            "distance_to_success": None if first is None else float(distance[first]),
            "target_losses": int(losses), "visible_fraction": float(np.mean(visible)) if visible else 0.0,
            "final_distance": float(views[-1]["distance"]) if views else float("nan"),
            "min_distance": float(min(v["distance"] for v in views)) if views else float("nan")}
