"""The evaluation protocol's invalid-motion fallback (paper Sec. III-A).

If executing a plan's first waypoint would collide, the evaluation controller does not execute it:
it picks, among neighbouring motions (``directions`` headings at the commanded step length, then at
half of it), the collision-free one whose direction agrees best with the plan's predicted future
motion. ``collides(waypoint) -> bool`` is supplied by the caller (the simulator knows the truth):
:func:`would_collide` for a :class:`caveat.sim.env.CaveatEnv`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def fallback_waypoint(current: np.ndarray, plan: np.ndarray, collides: Callable[[np.ndarray], bool],
                      step: float, directions: int = 16, lookahead: int = 3) -> tuple[np.ndarray, bool]:
    """``(waypoint, replaced)``: the plan's first waypoint if it is safe, else the best safe neighbour
    (or hovering in place, the last resort). ``current`` is [x, y, z, yaw]; plan (H, 4)."""
    wp = np.asarray(plan[0], float)
    if not collides(wp):
        return wp, False
    cur = np.asarray(current, float)
    future = plan[min(lookahead, len(plan) - 1), :2] - cur[:2]
    if np.linalg.norm(future) < 1e-6:
        future = wp[:2] - cur[:2]
    if np.linalg.norm(future) < 1e-6:
        future = np.array([np.cos(cur[3]), np.sin(cur[3])])
    future = future / np.linalg.norm(future)
    dist = float(np.clip(np.linalg.norm(wp[:2] - cur[:2]), 0.5 * step, step))
    angles = 2 * np.pi * np.arange(directions) / directions
    dirs = np.stack([np.cos(angles), np.sin(angles)], 1)
    order = np.argsort(-(dirs @ future), kind="stable")
    for d in (dist, 0.5 * dist):
        for k in order:
            cand = np.array([cur[0] + d * dirs[k, 0], cur[1] + d * dirs[k, 1], wp[2], wp[3]])
            if not collides(cand):
                return cand, True
    return np.array([cur[0], cur[1], cur[2], wp[3]]), True


def would_collide(env, waypoint_odom: np.ndarray) -> bool:
    """Would executing this waypoint for one decision period touch the scene, or leave the UAV moving
    so that even hovering next would (exact, no side effects)? The second test keeps every executed
    motion recoverable: the flight layer limits acceleration, so a UAV that ends a step close to a
    wall while still flying toward it cannot stop in time."""
    flight = env.world.flight
    target, yaw = env.odom.to_world(waypoint_odom[:3], waypoint_odom[3])
    step = flight.step(env.world.state, target, yaw)
    return step.collided or flight.step(step.state, step.state.pos, step.state.yaw).collided


def current_odom(env) -> np.ndarray:
    """The UAV's pose [x, y, z, yaw] in the odometry frame (the simulator's state)."""
    s = env.world.state
    p, yaw = env.odom.to_odom(s.pos, s.yaw)
    return np.array([*p, yaw])


def safe_waypoint(env, plan: np.ndarray, step: float) -> tuple[np.ndarray, bool]:
    """:func:`fallback_waypoint` of ``plan`` against the simulator's exact geometry (:func:`would_collide`)
    from the UAV's current pose: ``(waypoint, replaced)`` in the odometry frame."""
    return fallback_waypoint(current_odom(env), plan, lambda w: would_collide(env, w), step)
