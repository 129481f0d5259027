"""Run an expert (a map-based explorer, or the servoing expert) in a :class:`CaveatEnv` episode and
record it at 1 Hz."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from caveat.sim.env import CaveatEnv


@dataclass
class Rollout:
    """One episode: per step ``t`` the observation before the command and the command itself."""

    points: list[np.ndarray] = field(default_factory=list)
    images: list[np.ndarray] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)  # odometry frame (7,)
    actions: list[np.ndarray] = field(default_factory=list)  # odometry frame [x, y, z, yaw]: the labels
    executed: list[np.ndarray] = field(default_factory=list)  # odometry frame: the waypoints flown
    sources: list[int] = field(default_factory=list)  # per step, index into caveat.data.format.SOURCES
    plans: list[np.ndarray] = field(default_factory=list)  # odometry frame (H, 4): the expert's look-ahead
    world: list[np.ndarray] = field(default_factory=list)  # world [x, y, z, yaw] before each command
    coverage: list[float] = field(default_factory=list)  # % after each step (index 0: after reset)
    distance: list[float] = field(default_factory=list)  # m, cumulative, same indexing
    collisions: int = 0
    perturbed: int = 0  # steps that executed a perturbed waypoint (noise injection; the label is the expert's)
    done: bool = False  # the expert finished (explorers: no frontier cluster with a viewpoint left)
    targets: list[dict] = field(default_factory=list)  # servoing: the tag's view after each step (index 0: reset)
    seconds: float = 0.0
    scene_seed: int = 0
    start: tuple = ()

    @property
    def steps(self) -> int:
        return len(self.actions)

    def distance_to(self, pct: float) -> float:
        """Distance (m) at which coverage first reached ``pct`` %, inf if never."""
        cov = np.asarray(self.coverage)
        hit = np.flatnonzero(cov >= pct)
        return float(self.distance[hit[0]]) if len(hit) else float("inf")


def run_expert(env: CaveatEnv, expert, seed: int, max_steps: int | None = None, options: dict | None = None,
               record: bool = True, on_step=None, learner=None, beta: float = 1.0, plan_horizon: int = 0) -> Rollout:
    """Reset ``env`` with ``seed`` and fly ``expert`` until it is done or the episode ends.

    With a ``learner`` (DAgger; ``reset(seed)``, ``act(env, obs) -> odometry waypoint``), each step the
    expert's waypoint is executed with probability ``beta`` and the learner's otherwise; the expert
    maps from the same observations either way, and its waypoint is always the recorded label.

    ``plan_horizon`` H > 0 also records per step the expert's H-waypoint look-ahead from the state
    reached (``expert.plan_ahead``, odometry frame), the whole-plan label of a DAgger step."""
    if plan_horizon > 0 and not hasattr(expert, "plan_ahead"):
        raise TypeError(f"{type(expert).__name__} has no plan_ahead: it cannot label whole plans")
    obs, info = env.reset(seed=seed, options=options)
    lo, hi = env.scene.bounds
    pose = info["pose_world"]
    extra = {"env": env} if getattr(expert, "privileged", False) else {}  # ground-truth experts see the env
    if len(env.scene.storeys) > 1:  # a building of several storeys: the box reaches the highest one's band
        extra["top_floor_z"] = env.scene.storeys[-1]
    expert.reset(lo, hi, env.scene.floor_z, pose, env.start_clearance, **extra)
    ro = Rollout(coverage=[info["coverage"]], distance=[0.0], scene_seed=env.scene.seed, start=tuple(env.start))
    if "target" in info:
        ro.targets.append(info["target"].as_dict())
    limit = max_steps or env.cfg.env.max_steps
    perturb = getattr(expert, "perturb", None) if record else None  # noise injection (collection only)
    noise_rng = np.random.default_rng([int(seed), 0x5E7])
    mix_rng = np.random.default_rng([int(seed), 0xDA6])
    if learner is not None:
        learner.reset(seed)
    t0 = time.perf_counter()
    for _ in range(limit):
        wp = expert.act(info["forward_scan"], pose)
        if expert.done:
            ro.done = True
            break
        p, yaw = env.odom.to_odom(wp[:3], wp[3])
        action = np.array([*p, yaw], np.float32)
        if record:
            ro.points.append(obs["points"])
            ro.images.append(obs["image"])
            ro.poses.append(obs["pose"])
            ro.world.append(pose.copy())
        ro.actions.append(action)
        if plan_horizon > 0:
            ahead = expert.plan_ahead(wp, plan_horizon)  # before anyone else flies: the expert's own plan
            ro.plans.append(np.array([[*q, y] for q, y in (env.odom.to_odom(w[:3], w[3]) for w in ahead)],
                                     np.float32))
        executed, source = action, 0
        offered = learner.act(env, obs) if learner is not None else None  # planned every step: its history
        if offered is not None and mix_rng.random() >= beta:
            executed, source = np.asarray(offered, np.float32), 2
            pos, yaw = env.odom.to_world(executed[:3], executed[3])
            expert.follow(np.array([*pos, yaw]))
        moved = perturb(wp, noise_rng) if perturb is not None and source == 0 else None
        if moved is not None:
            flight = env.world.flight
            step = flight.step(env.world.state, moved[:3], moved[3])
            if not (step.collided or flight.step(step.state, step.state.pos, step.state.yaw).collided):
                p, yaw = env.odom.to_odom(moved[:3], moved[3])
                executed, source = np.array([*p, yaw], np.float32), 1
                ro.perturbed += 1
        ro.executed.append(executed)
        ro.sources.append(source)
        obs, _, terminated, truncated, info = env.step(executed)
        pose = info["pose_world"]
        ro.coverage.append(info["coverage"])
        ro.distance.append(info["distance"])
        ro.collisions = info["collisions"]
        if "target" in info:
            ro.targets.append(info["target"].as_dict())
        if on_step is not None:
            on_step(env, expert, info)
        if terminated or truncated:
            break
    ro.seconds = time.perf_counter() - t0
    return ro
