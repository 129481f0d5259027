"""The simulator on the node's ROS 2 topics (``python -m caveat.deploy.sim_bridge``, docs/deployment.md).

Each step the bridge publishes the environment's observation as the node would receive it on a
UAV: the OS-2 samples as a ``PointCloud2`` in the sensor frame (``os2``), the mono camera as a
``mono8`` ``Image`` (``camera``), the pose as ``Odometry`` in ``frame_id``, all stamped with the
simulation time (step x decision_dt). It then waits for the node's ``PoseStamped`` of that stamp
and flies it; when none comes within ``command_timeout`` s it hovers and says so.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from caveat.config import SimBridgeConfig
from caveat.deploy.ros2 import msgs as M
from caveat.deploy.ros2.dds import COMMAND_QOS, SENSOR_QOS, participant, reader, take, writer
from caveat.geometry.transforms import quat_to_yaw

log = logging.getLogger("caveat.deploy.sim_bridge")


class SimBridge:
    def __init__(self, c: SimBridgeConfig, env, dp=None) -> None:
        self.c, self.env = c, env
        dp = dp if dp is not None else participant(c.dds)
        t = c.topics
        self.w_points = writer(dp, t.points, M.PointCloud2, SENSOR_QOS)
        self.w_image = writer(dp, t.image, M.Image, SENSOR_QOS)
        self.w_odom = writer(dp, t.odometry, M.Odometry, SENSOR_QOS)
        self.r_waypoint = reader(dp, t.waypoint, M.PoseStamped, COMMAND_QOS)
        self.r_plan = reader(dp, t.plan, M.Path, COMMAND_QOS)
        self.plans: list[np.ndarray] = []  # the node's plans, one per step flown
        self.timeouts = 0

    def publish(self, obs: dict, t: float) -> M.Time:
        st = M.stamp(t)
        for w, msg in zip((self.w_points, self.w_image, self.w_odom), M.observation_msgs(obs, st, self.c.frame_id),
                          strict=True):
            w.write(msg)
        return st

    def command(self, st: M.Time, obs: dict, resend) -> np.ndarray:
        """The node's waypoint for stamp ``st`` (a hover at the current pose after the timeout)."""
        deadline = time.monotonic() + self.c.command_timeout
        last_send = time.monotonic()
        plan = None
        while time.monotonic() < deadline:
            for p in take(self.r_plan, M.Path):
                if p.header.stamp == st:
                    plan = M.path_plan(p)
            for wp in take(self.r_waypoint, M.PoseStamped):
                if wp.header.stamp == st:
                    self.plans.append(plan if plan is not None else self._path_of(st))
                    return M.pose_waypoint(wp)
            if time.monotonic() - last_send > 0.5:  # best-effort sensor data: send the step again
                resend()
                last_send = time.monotonic()
            time.sleep(0.002)
        self.timeouts += 1
        log.warning("no waypoint for t = %.1f s within %g s: hovering", M.seconds(st), self.c.command_timeout)
        pose = obs["pose"]
        self.plans.append(np.zeros((0, 4), np.float32))
        return np.r_[pose[:3], quat_to_yaw(pose[3:7])].astype(np.float32)

    def _path_of(self, st: M.Time, grace: float = 0.5) -> np.ndarray:
        """The Path of stamp ``st`` when its waypoint came first (they travel on separate topics)."""
        end = time.monotonic() + grace
        while time.monotonic() < end:
            for p in take(self.r_plan, M.Path):
                if p.header.stamp == st:
                    return M.path_plan(p)
            time.sleep(0.001)
        log.warning("the waypoint for t = %.1f s came without its plan", M.seconds(st))
        return np.zeros((0, 4), np.float32)

    def run(self, steps: int | None = None) -> dict:
        """Fly ``steps`` decision steps (default ``c.steps`` or ``env.max_steps``) from a seeded reset."""
        n = steps or self.c.steps or self.env.cfg.env.max_steps
        obs, info = self.env.reset(seed=self.c.seed)
        dt = self.env.cfg.flight.decision_dt
        for k in range(n):
            st = self.publish(obs, k * dt)
            wp = self.command(st, obs, lambda o=obs, t=k * dt: self.publish(o, t))
            obs, _, terminated, truncated, info = self.env.step(wp)
            if terminated or truncated:
                break
        return {"steps": len(self.plans), "coverage": info["coverage"], "distance": info["distance"],
                "collisions": info["collisions"], "timeouts": self.timeouts}
