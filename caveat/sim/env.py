"""Gymnasium environment: one exploration episode per reset, 1 Hz waypoint actions.

Observation (docs/design.md, contracts), all in the odometry frame of the episode (origin at the
start position projected to the floor, x along the initial heading: docs/design.md, interpretation 6):

* ``points``: float32 (N, 3), the OS-2 scan after farthest-point sampling, sensor frame;
* ``image``: uint8 (H, W), forward mono camera, rendered at 640 x 400 and resized;
* ``pose``: float32 (7,), position and unit quaternion (w, x, y, z).

Action: float32 (4,) waypoint ``[x, y, z, yaw]`` in the odometry frame, executed by the flight
layer for one decision period. Reward: coverage gained this step, in percentage points.
``info`` carries ``coverage`` (%), ``distance`` (m, cumulative), ``collision`` (this step),
``collisions`` (count), ``forward_scan`` (:class:`ForwardScan`, world frame, for the expert), the
world pose and, in scenes with a tag, ``target`` (:class:`~caveat.sim.marker.MarkerView`). A task may
draw its own starts (``start`` in the task table, ``caveat/common/tasks.py``: ``task=servoing`` draws them
in front of the tag, with it in view). ``terminated`` on collision only if
``env.terminate_on_collision``; ``truncated`` after ``env.max_steps`` steps.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from caveat.common.tasks import resolve, task
from caveat.config import SimConfig
from caveat.errors import ActionError, ConfigError
from caveat.geometry.transforms import rot_z, wrap_angle, yaw_to_quat
from caveat.sim.coverage import CoverageReference, CoverageTracker, band_space
from caveat.sim.flight import FlightState
from caveat.sim.registry import load_scene
from caveat.sim.scene import Scene
from caveat.sim.world import World


class OdometryFrame:
    """World <-> odometry frame: origin ``(x0, y0, floor_z)``, x axis along ``yaw0``."""

    def __init__(self, origin: np.ndarray, yaw0: float) -> None:
        self.origin = np.asarray(origin, dtype=float)
        self.yaw0 = float(yaw0)
        self._r = rot_z(self.yaw0)

    def to_world(self, p: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        return self.origin + self._r @ np.asarray(p, dtype=float), float(wrap_angle(yaw + self.yaw0))

    def to_odom(self, p: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
        return self._r.T @ (np.asarray(p, dtype=float) - self.origin), float(wrap_angle(yaw - self.yaw0))

    def pose7(self, p_world: np.ndarray, yaw_world: float) -> np.ndarray:
        p, yaw = self.to_odom(p_world, yaw_world)
        return np.concatenate([p, yaw_to_quat(yaw)]).astype(np.float32)


POLICY_SENSORS = frozenset({"points", "image"})  # the observations only the learned policy reads


class CaveatEnv(gym.Env):
    """Exploration of one scene per episode (see the module docstring for the interface)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, cfg: SimConfig | None = None, render_mode: str | None = None) -> None:
        self.cfg = cfg or SimConfig()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        s = self.cfg.sensors
        lim = float(s.os2.max_range)
        self.observation_space = gym.spaces.Dict({
            "points": gym.spaces.Box(-lim, lim, (s.os2.num_points, 3), np.float32),
            "image": gym.spaces.Box(0, 255, (s.camera.height, s.camera.width), np.uint8),
            "pose": gym.spaces.Box(-1e4, 1e4, (7,), np.float32),
        })
        big = 1e3
        self.action_space = gym.spaces.Box(np.array([-big, -big, -big, -math.pi], np.float32),
                                           np.array([big, big, big, math.pi], np.float32))
        self.world: World | None = None
        self.scene: Scene | None = None
        self._loaded = False  # self.scene came from load_scene (not from options), so it can be reused
        self.coverage: CoverageTracker | None = None
        self.odom: OdometryFrame | None = None
        self.budget_steps: int | None = None  # an evaluation trial's step cap, when it exceeds env.max_steps
        # the policy's sensors that observations compute; one left out reads zeros of its shape (an
        # evaluation of a planner that reads neither, the expert or the random walk, skips the OS-2 scan
        # and the camera: caveat/eval/trial.py). The forward scan and the coverage are always computed.
        self.observed: frozenset[str] = POLICY_SENSORS

    @property
    def start_clearance(self) -> float:
        """Free radius (m) guaranteed around every start: the cage radius plus ``env.start_margin``."""
        return self.cfg.flight.radius + self.cfg.env.start_margin

    # -- episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """New episode. ``options``: ``scene`` (a :class:`Scene`), ``scene_seed`` (int), ``start``
        ([x, y, z, yaw], world frame). Otherwise the layout comes from ``env.scene_seed`` or the
        episode's random stream, and the start is drawn in free space (``env.random_start``)."""
        super().reset(seed=seed)
        options = dict(options or {})
        cfg = self.cfg
        if "scene" in options:
            scene = options["scene"]
            self._loaded = False
        else:
            scene_seed = options.get("scene_seed", cfg.env.scene_seed)
            if scene_seed is None:
                scene_seed = int(self.np_random.integers(2**31 - 1))
            same = self.scene is not None and self.scene.seed == int(scene_seed) and self._loaded
            scene = self.scene if same else load_scene(cfg, int(scene_seed))
            self._loaded = True
        free = band_space(scene, cfg.coverage.voxel, cfg.flight.radius, cfg.coverage.z_band,
                          cap=self.start_clearance + cfg.coverage.voxel)
        if "start" in options:
            start = tuple(float(v) for v in options["start"])
        elif task(cfg.task).start and cfg.env.random_start:  # the task draws its own starts
            start = resolve(task(cfg.task).start)(cfg, scene, free, self.np_random)
        elif cfg.env.random_start:
            # in the free component of the scene's own start (a mesh box may hold unreachable pockets)
            region = free.component_at(np.asarray(scene.start[:3]))
            start = free.sample_start(self.np_random, scene.floor_z + cfg.env.start_height, cfg.env.start_margin,
                                      region=region if region.any() else None)
        else:
            start = tuple(scene.start)
        if len(start) != 4:
            raise ConfigError(f"start must be [x, y, z, yaw], got {start}")
        clearance = float(scene.clearance(np.array(start[:3])[None], cap=10.0)[0])
        if clearance < self.start_clearance - 1e-9:
            raise ConfigError(f"start {np.round(start, 3).tolist()} is {clearance:.3f} m from a surface; starts need "
                             f"{self.start_clearance:.2f} m (flight.radius + env.start_margin): explorers rely on it")
        if self.world is None or scene is not self.scene:  # a new layout needs a new model
            if self.world is not None:
                self.world.close()
            self.world = World(scene, cfg, render=True)
        self.scene = scene
        self.world.set_state(FlightState(np.array(start[:3]), float(start[3])))
        self.coverage = CoverageTracker(CoverageReference.from_free(free, np.array(start[:3])))
        self.odom = OdometryFrame(np.array([start[0], start[1], scene.floor_z]), start[3])
        self.start = start
        self.steps = 0
        self.distance = 0.0
        self.collisions = 0
        obs, scan = self._observe()
        self.coverage.update(scan.origin, scan.endpoints)
        return obs, self._info(scan, collided=False, clipped=False, gain=0.0, path=self.world.state.pos[None])

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        try:
            a = np.asarray(action, dtype=float).reshape(-1)
        except (TypeError, ValueError) as e:
            raise ActionError(f"action must be a 4-D waypoint [x, y, z, yaw] of numbers, got {action!r:.80}") from e
        if a.shape != (4,):
            raise ActionError(f"action must be a 4-D waypoint [x, y, z, yaw], got shape {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ActionError(f"action contains NaN or inf: {a.tolist()}")
        target, target_yaw = self.odom.to_world(a[:3], a[3])
        result = self.world.fly(target, target_yaw)
        self.steps += 1
        self.distance += result.distance
        self.collisions += int(result.collided)
        obs, scan = self._observe()
        before = self.coverage.percent
        self.coverage.update(scan.origin, scan.endpoints)
        gain = self.coverage.percent - before
        terminated = bool(result.collided and self.cfg.env.terminate_on_collision)
        truncated = self.steps >= max(self.cfg.env.max_steps, self.budget_steps or 0)
        info = self._info(scan, result.collided, result.clipped, gain, result.path)
        return obs, float(gain), terminated, truncated, info

    # -- observation -----------------------------------------------------------------------------
    def _observe(self):
        w = self.world
        space = self.observation_space
        if "points" in self.observed:
            points = w.os2.sample(w.scan_os2(self.np_random))
        else:
            points = np.zeros(space["points"].shape, np.float32)
        image = w.render() if "image" in self.observed else np.zeros(space["image"].shape, np.uint8)
        pose = self.odom.pose7(w.state.pos, w.state.yaw)
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(pose))):
            raise FloatingPointError(f"non-finite observation at step {self.steps}: "
                                     f"points finite={np.isfinite(points).all()}, pose={pose.tolist()}")
        return {"points": points, "image": image, "pose": pose}, w.scan_forward()

    def _info(self, scan, collided: bool, clipped: bool, gain: float, path: np.ndarray) -> dict[str, Any]:
        s = self.world.state
        return {
            "coverage": self.coverage.percent,
            "coverage_gain": gain,
            "distance": self.distance,
            "collision": bool(collided),
            "collisions": self.collisions,
            "clipped": bool(clipped),
            "step": self.steps,
            "forward_scan": scan,
            "pose_world": np.array([*s.pos, s.yaw]),
            "path": path,
            "scene_seed": self.scene.seed,
            **({"target": self.target_view()} if self.scene.markers else {}),
        }

    def target_view(self):
        """The scene's first tag as the camera sees it now (:class:`~caveat.sim.marker.MarkerView`)."""
        from caveat.sim.marker import marker_view

        s = self.world.state
        return marker_view(self.scene.markers[0], s.pos, s.yaw, self.cfg.sensors.camera, self.world.caster)

    def render(self):
        if self.render_mode != "rgb_array" or self.world is None or self.world.camera is None:
            return None
        return self.world.camera.rgb(self.world.data)

    def close(self) -> None:
        if self.world is not None:
            self.world.close()
            self.world = None
