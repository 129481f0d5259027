"""Waypoint flight layer: interpolation under limits, and exact collision handling.

Paper Sec. II: sparse waypoints are "interpolated subject to velocity, acceleration,
angular-velocity and angular-acceleration constraints" before tracking. Here a point-mass
tracker moves the UAV toward the commanded 4-D waypoint for one decision period at
``control_dt`` steps: the desired velocity points at the waypoint with magnitude
``min(v_max, sqrt(2 a_max d))`` (so it brakes to a stop at the waypoint) and the velocity change
per step is clipped to ``a_max * dt``; yaw follows the same law with the yaw-rate and
yaw-acceleration limits. Velocity carries over between decision steps.

The cage sphere is then swept along the sampled path on the scene's exact distance field
(:meth:`PrimitiveSet.sweep_sphere`, a certified subdivision: no sampling, so nothing tunnels
through a wall at any speed). At the first contact the UAV stops just short of it (clearance
about ``radius + contact_tol``), its velocity is zeroed and the step reports the collision. From
there it can fly away or along the wall, never into it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from caveat.geometry.distance import PrimitiveSet
from caveat.geometry.minsnap import min_snap
from caveat.geometry.transforms import wrap_angle
from caveat.sim.configuration import FlightConfig


@dataclass
class FlightState:
    pos: np.ndarray  # (3,) m, world frame
    yaw: float  # rad
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s
    yaw_rate: float = 0.0  # rad/s

    def copy(self) -> FlightState:
        return FlightState(self.pos.copy(), self.yaw, self.vel.copy(), self.yaw_rate)


@dataclass
class FlightResult:
    state: FlightState  # state at the end of the decision period
    path: np.ndarray  # (K, 3) positions flown, start included
    yaws: np.ndarray  # (K,) yaw at each path sample
    distance: float  # m flown
    collided: bool
    clipped: bool  # the waypoint was moved into the flight box


def _axis_step(e: float, v: float, v_max: float, a_max: float, dt: float) -> float:
    """Next velocity of a 1-D braking tracker with error ``e`` and velocity ``v``."""
    d = abs(e)
    v_des = math.copysign(min(v_max, math.sqrt(2.0 * a_max * d), d / dt), e) if d > 0 else 0.0
    dv = max(-a_max * dt, min(a_max * dt, v_des - v))
    return v + dv


def interpolate(c: FlightConfig, state: FlightState, target: np.ndarray, target_yaw: float) -> tuple:
    """The flight layer's motion toward ``target``/``target_yaw`` for one decision period, ignoring
    obstacles: sampled path (K, 3), yaws (K,) and the final :class:`FlightState`. Deterministic, so a
    planner can predict exactly what a command will do. ``flight.trajectory`` picks the braking tracker
    (the module docstring) or :func:`min_snap_motion`."""
    if c.trajectory == "min_snap":
        return min_snap_motion(c, state, target, target_yaw)
    n = max(1, int(round(c.decision_dt / c.control_dt)))
    dt = c.decision_dt / n
    # scalar arithmetic on the three axes: a 3-vector per control tick costs more in numpy calls than in
    # arithmetic (8x faster per call); agrees with the vector form to 1e-15 m (numpy's norm may fuse
    # multiply-adds)
    tx, ty, tz = (float(t) for t in target)
    px, py, pz = (float(q) for q in state.pos)
    vx, vy, vz = (float(q) for q in state.vel)
    yaw, wr = float(state.yaw), float(state.yaw_rate)
    v_max, a_dt = c.v_max, c.a_max * dt
    path, yaws = [(px, py, pz)], [yaw]
    for _ in range(n):
        ex, ey, ez = tx - px, ty - py, tz - pz
        d = math.sqrt(ex * ex + ey * ey + ez * ez)
        if d > 1e-12:
            s = min(v_max, math.sqrt(2.0 * c.a_max * d), d / dt)
            dx, dy, dz = ex / d * s - vx, ey / d * s - vy, ez / d * s - vz
        else:
            dx, dy, dz = -vx, -vy, -vz
        nd = math.sqrt(dx * dx + dy * dy + dz * dz)
        if nd > a_dt:
            f = a_dt / nd
            dx, dy, dz = dx * f, dy * f, dz * f
        vx, vy, vz = vx + dx, vy + dy, vz + dz
        px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
        wr = _axis_step(wrap_angle(target_yaw - yaw), wr, c.yaw_rate_max, c.yaw_acc_max, dt)
        yaw = wrap_angle(yaw + wr * dt)
        path.append((px, py, pz))
        yaws.append(yaw)
    p, v = np.array([px, py, pz]), np.array([vx, vy, vz])
    return np.array(path), np.array(yaws), FlightState(p, yaw, v, wr)


def min_snap_motion(c: FlightConfig, state: FlightState, target: np.ndarray, target_yaw: float) -> tuple:
    """One decision period of ``flight.trajectory=min_snap``: the minimum-snap polynomial
    (:func:`caveat.geometry.minsnap.min_snap`) from the current position, velocity, yaw and yaw rate
    (acceleration and jerk taken as zero: carried over, they can leave no feasible stop at a near
    waypoint) to rest at the waypoint, yaw the short way round; position and yaw are two polynomials,
    each timed to its own limits; flown for ``decision_dt`` at ``control_dt`` steps (it holds the
    waypoint once there). The next period starts from the state it reached.

    Waypoints are meant to be one decision period apart (a plan's spacing, at most
    ``v_max * decision_dt``): a single polynomial to rest over a long way is slow (its speed peaks at
    v_max only half-way), and a waypoint more than about 0.3 m away is not reached within one second,
    so the UAV cruises below ``v_max`` where the tracker would not. Same return values as
    :func:`interpolate`."""
    n = max(1, int(round(c.decision_dt / c.control_dt)))
    vel = np.asarray(state.vel, float)
    speed = float(np.linalg.norm(vel))
    if speed > c.v_max:  # never after a min-snap period; guards a state made elsewhere
        vel = vel * (c.v_max / speed)
    rate = max(-c.yaw_rate_max, min(c.yaw_rate_max, float(state.yaw_rate)))
    yaw0 = float(state.yaw)
    pos0, pos1 = np.asarray(state.pos, float), np.asarray(target, float)
    # position and heading are timed apart (as the tracker's axes are): a large turn on the spot must not
    # slow the translation, nor a long way the turn
    move = min_snap(np.array([[*pos0, 0.0], [*pos1, 0.0]]), c.v_max, c.a_max, c.yaw_rate_max, c.yaw_acc_max,
                    start_vel=vel)
    turn = min_snap(np.array([[*pos0, yaw0], [*pos0, yaw0 + wrap_angle(target_yaw - yaw0)]]), c.v_max, c.a_max,
                    c.yaw_rate_max, c.yaw_acc_max, start_yaw_rate=rate)
    t = np.arange(n + 1) * (c.decision_dt / n)
    path = move.evaluate(t)[:, :3]
    yaws = wrap_angle(turn.evaluate(t)[:, 3])
    v = move.evaluate(t[-1:], 1)[0, :3]  # zero once the trajectory has ended (evaluate clamps to its end)
    w = float(turn.evaluate(t[-1:], 1)[0, 3])
    path[0] = pos0  # exactly where the period starts (the polynomial passes it to rounding)
    return path, yaws, FlightState(path[-1].copy(), float(yaws[-1]), v.copy(), w)


class FlightLayer:
    """Executes waypoints for a UAV with cage ``cfg.radius`` inside the box ``[lo, hi]``."""

    def __init__(self, cfg: FlightConfig, primitives: PrimitiveSet, lo: np.ndarray, hi: np.ndarray,
                 floor_z: float, top_floor_z: float | None = None) -> None:
        self.cfg = cfg
        self.primitives = primitives
        r = cfg.radius
        top = floor_z if top_floor_z is None else top_floor_z  # the highest storey's floor (one storey: floor_z)
        self.lo = np.array([lo[0] + r, lo[1] + r, floor_z + cfg.z_min])
        self.hi = np.array([hi[0] - r, hi[1] - r, top + cfg.z_max])
        if np.any(self.hi < self.lo):
            raise ValueError(f"flight box is empty: lo={self.lo}, hi={self.hi}")

    def clamp(self, target: np.ndarray) -> tuple[np.ndarray, bool]:
        t = np.clip(target, self.lo, self.hi)
        return t, bool(np.any(t != target))

    def step(self, state: FlightState, target: np.ndarray, target_yaw: float) -> FlightResult:
        """Fly toward ``target`` (world, m) and ``target_yaw`` for one decision period."""
        target = np.asarray(target, dtype=float)
        if not (np.all(np.isfinite(target)) and math.isfinite(target_yaw)):
            raise ValueError(f"waypoint must be finite, got {target.tolist()} yaw {target_yaw}")
        target, clipped = self.clamp(target)
        path, yaws, end = interpolate(self.cfg, state, target, target_yaw)
        k, _, ks, ts = self.primitives.sweep_sphere(path, self.cfg.radius, self.cfg.contact_tol)
        collided = k >= 0
        if collided:
            stop = path[ks] + ts * (path[ks + 1] - path[ks])
            # the cage stops just short of the contact; yaw keeps following its profile
            flown = np.concatenate([path[: ks + 1], stop[None]])
            path = np.concatenate([flown, np.repeat(stop[None], len(yaws) - len(flown), axis=0)])
            end = FlightState(stop.copy(), end.yaw, np.zeros(3), end.yaw_rate)
        distance = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        return FlightResult(end, path, yaws, distance, collided, clipped)
