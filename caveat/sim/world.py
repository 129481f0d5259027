"""The simulated world: one scene compiled to MuJoCo, the UAV, its sensors and its flight layer.

:class:`World` is the physics side of the environment, in the world frame. The gymnasium
environment (:mod:`caveat.sim.env`) adds episodes, the odometry frame, coverage and rewards.
"""

from __future__ import annotations

import mujoco
import numpy as np

from caveat.config import SimConfig
from caveat.geometry.embree import make_caster
from caveat.geometry.transforms import yaw_to_quat
from caveat.sim.builder import CAGE_GROUP, build_model
from caveat.sim.flight import FlightLayer, FlightResult, FlightState
from caveat.sim.scene import Scene
from caveat.sim.sensors import Camera, ForwardLidar, ForwardScan, LidarScan, Os2Lidar


class World:
    """A scene with the UAV at a pose; sensors and flight in the world frame (m, rad).

    MuJoCo holds the model for rendering the camera; LiDAR beams and collisions use the scene's
    exact geometry (:class:`~caveat.geometry.raycast.RayCaster` or Embree over its triangles,
    ``sensors.ray_backend``; :class:`PrimitiveSet`), so they agree with each other and
    with the exported mesh.
    """

    def __init__(self, scene: Scene, cfg: SimConfig, render: bool = True) -> None:
        self.scene = scene
        self.cfg = cfg
        self.model, self.handles = build_model(scene, cfg.flight.radius, cfg.sensors.camera)
        self.data = mujoco.MjData(self.model)
        self.caster = make_caster(scene.primitives, cfg.sensors.ray_backend)
        self.os2 = Os2Lidar(cfg.sensors.os2)
        self.forward = ForwardLidar(cfg.sensors.forward)
        self.camera = (Camera(self.model, cfg.sensors.camera, self.handles.camera, (CAGE_GROUP,))
                       if render and cfg.sensors.camera.enabled else None)
        lo, hi = scene.bounds
        self.flight = FlightLayer(cfg.flight, scene.primitives, lo, hi, scene.floor_z, scene.storeys[-1])
        x, y, z, yaw = scene.start
        self.state = FlightState(np.array([x, y, z], dtype=float), float(yaw))
        self.set_state(self.state)

    # -- pose ------------------------------------------------------------------------------------
    def set_state(self, state: FlightState) -> None:
        """Place the UAV (mocap body) and update kinematics and cameras (``mj_forward``)."""
        self.state = state
        self.data.mocap_pos[self.handles.mocap] = state.pos
        self.data.mocap_quat[self.handles.mocap] = yaw_to_quat(state.yaw)
        mujoco.mj_forward(self.model, self.data)

    @property
    def clearance(self) -> float:
        """Distance (m) from the UAV's centre to the nearest surface."""
        return float(self.scene.clearance(self.state.pos[None], cap=10.0)[0])

    # -- sensors ---------------------------------------------------------------------------------
    def scan_os2(self, rng: np.random.Generator | None = None) -> LidarScan:
        return self.os2.scan(self.caster, self.state.pos, self.state.yaw, rng)

    def scan_forward(self) -> ForwardScan:
        return self.forward.scan(self.caster, self.state.pos, self.state.yaw)

    def render(self) -> np.ndarray:
        if self.camera is None:
            c = self.cfg.sensors.camera
            return np.zeros((c.height, c.width), np.uint8)
        return self.camera.render(self.data)

    # -- motion ----------------------------------------------------------------------------------
    def fly(self, target: np.ndarray, target_yaw: float) -> FlightResult:
        """Execute one waypoint (world frame) for one decision period and move the UAV."""
        result = self.flight.step(self.state, target, target_yaw)
        self.set_state(result.state)
        return result

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
            self.camera = None
