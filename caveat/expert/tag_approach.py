"""The servoing expert of ``task=servoing``: approaches the wall-mounted tag using its ground-truth pose.

Each decision step it moves up to ``flight.v_max * flight.decision_dt`` along the straight line to the
close-view pose (``servoing.standoff`` m in front of the tag, at its height, facing it) and turns toward
the tag's centre as seen from the new waypoint (yaw servoing: the tag stays in the camera's view all
the way, ``servoing.yaw_gain`` of the bearing error per step). During collection the executed waypoint
is perturbed now and then (:meth:`ServoExpert.perturb`, DART-style): the demos then also show the
expert correcting heading and position errors, which its own straight approach never makes. Starts
are drawn with a free straight
path to the standoff (:func:`caveat.sim.servoing.sample_servo_start`), so the expert needs no map. At
the standoff it hovers for ``servoing.hold_steps`` steps (the demonstrations teach the policy to stop)
and is then done. It is *privileged*: :func:`caveat.expert.rollout.run_expert` hands it the
environment, whose scene holds the tag.
"""

from __future__ import annotations

import math

import numpy as np

from caveat.expert.configuration import ExpertConfig
from caveat.geometry.transforms import wrap_angle
from caveat.sim.configuration import FlightConfig, ForwardLidarConfig


class ServoExpert:
    name = "servoing"
    privileged = True  # reads the tag's pose from the scene (ground truth), never from the sensors

    def __init__(self, cfg: ExpertConfig, flight: FlightConfig, forward: ForwardLidarConfig | None = None) -> None:
        self.cfg, self.flight = cfg, flight
        self.done = False

    def reset(self, lo, hi, floor_z: float, pose: np.ndarray, start_clearance: float | None = None,
              env=None) -> None:
        from caveat.sim.servoing import goal_pose

        if env is None or not env.scene.markers:
            raise ValueError("the servoing expert needs the environment of a scene with a tag (env=servoing)")
        self.servo = env.cfg.servoing
        self.marker = env.scene.markers[0]
        self.goal, self.goal_yaw = goal_pose(self.marker, self.servo, floor_z)
        self.held = 0
        self.done = False

    def perturb(self, waypoint: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """The waypoint the UAV executes instead of ``waypoint`` during collection (noise injection, see
        ``servoing.demo_noise_*``), or None to execute it as it is (also while holding the standoff)."""
        s = self.servo
        if self.held > 0 or s.demo_noise_p <= 0 or rng.random() >= s.demo_noise_p:
            return None
        out = np.asarray(waypoint, float).copy()
        out[:2] += rng.normal(0.0, s.demo_noise_pos, 2)
        out[3] = wrap_angle(out[3] + math.radians(rng.normal(0.0, s.demo_noise_yaw_deg)))
        return out

    def act(self, scan, pose: np.ndarray) -> np.ndarray:
        """The next waypoint ``[x, y, z, yaw]`` (world frame) from the UAV's pose ``[x, y, z, yaw]``."""
        p, yaw = np.asarray(pose[:3], float), float(pose[3])
        step = self.flight.v_max * self.flight.decision_dt
        d = self.goal - p
        dist = float(np.linalg.norm(d))
        wp = self.goal.copy() if dist <= step else p + d / dist * step
        to_tag = np.asarray(self.marker.center, float) - wp
        bearing = math.atan2(to_tag[1], to_tag[0]) if np.hypot(*to_tag[:2]) > 1e-6 else self.goal_yaw
        target_yaw = float(wrap_angle(yaw + self.servo.yaw_gain * wrap_angle(bearing - yaw)))
        if dist < 0.05 and abs(wrap_angle(self.goal_yaw - yaw)) < math.radians(3.0):
            self.held += 1
            if self.held > self.servo.hold_steps:
                self.done = True
        return np.array([*wp, target_yaw])
