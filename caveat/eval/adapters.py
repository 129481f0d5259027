"""Planners behind one interface for evaluation: CAVEAT, the FUEL-style expert, the nearest-frontier
baseline and a random walk.

``reset(env, info, seed)`` at the start of a trial; ``act(env, obs, info) -> (action, replaced)``
returns the odometry-frame waypoint to execute and whether the invalid-motion fallback replaced the
planner's own choice. The fallback and the random walk's collision test use the simulator's exact
geometry through the flight layer (the evaluation controller's knowledge, never the planner's).
"""

from __future__ import annotations

import math

import numpy as np

from caveat.common.tasks import task
from caveat.config import EvalConfig
from caveat.errors import ConfigError
from caveat.inference.fallback import current_odom as _current_odom
from caveat.inference.fallback import safe_waypoint, would_collide
from caveat.sim.env import CaveatEnv

PLANNERS: dict[str, type] = {}


def register(name: str):
    def deco(cls):
        PLANNERS[name] = cls
        cls.name = name
        return cls

    return deco


def planner_class(name: str) -> type:
    """The planner registered as ``name`` (``planner=``)."""
    if name not in PLANNERS:
        raise ConfigError(f"planner must be one of {sorted(PLANNERS)}, got {name!r}")
    return PLANNERS[name]


def is_map_planner(name: str) -> bool:
    """Whether planner ``name`` plans on its own exploration map (the expert and its baselines)."""
    return issubclass(planner_class(name), _MapPlanner)


@register("caveat")
class CaveatPlanner:
    """The learned policy through :class:`RecedingHorizonPlanner`, with the protocol's fallback."""

    reads = ("points", "image")  # the observations it needs (the pose always comes; caveat/eval/trial.py)

    def __init__(self, cfg: EvalConfig, policy) -> None:
        from caveat.inference.receding_horizon import RecedingHorizonPlanner

        self.cfg = cfg
        self.planner = RecedingHorizonPlanner(policy, cfg.inference, tuple(cfg.sensors.os2.mount))

    def reset(self, env: CaveatEnv, info: dict, seed: int) -> None:
        self.planner.reset(seed)

    def act(self, env: CaveatEnv, obs: dict, info: dict) -> tuple[np.ndarray, bool]:
        before = self.planner.invalid_plans
        plan = self.planner.act(obs)
        self.last_plan = plan  # what record=bag stores
        step = self.cfg.flight.v_max * self.cfg.flight.decision_dt
        wp, replaced = safe_waypoint(env, plan, step)
        return wp, replaced or self.planner.invalid_plans > before  # a hover for a non-finite plan counts too

    @property
    def latency_ms(self) -> list[float]:
        return self.planner.latency_ms

    @property
    def invalid_plans(self) -> int:
        return self.planner.invalid_plans


NO_CAP = 2**31 - 1  # steps


class _MapPlanner:
    expert_kind = "fuel"
    reads = ()  # plans on its own map from the forward scan and the pose

    @classmethod
    def flown(cls, cfg: EvalConfig):
        """The expert configuration this planner flies: ``cfg.expert`` with its kind (e.g. task=servoing:
        the tag-approach expert) and no step cap of its own (the trial's budget ends it,
        caveat/eval/budget.py, which a fixed budget's max_steps did before the expert's cap could fire)."""
        from omegaconf import OmegaConf

        kind = task(cfg.task).expert or cls.expert_kind
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cfg.expert), {"kind": kind,
                                                                                     "max_steps": NO_CAP}))

    def __init__(self, cfg: EvalConfig, policy=None) -> None:
        from caveat.expert.explorers import make_expert

        self.expert = make_expert(self.flown(cfg), cfg.flight, cfg.sensors.forward)
        self.latency_ms: list[float] = []

    def reset(self, env: CaveatEnv, info: dict, seed: int) -> None:
        lo, hi = env.scene.bounds
        extra = {"env": env} if getattr(self.expert, "privileged", False) else {}
        if len(env.scene.storeys) > 1:  # a building of several storeys: the box reaches the highest one's band
            extra["top_floor_z"] = env.scene.storeys[-1]
        self.expert.reset(lo, hi, env.scene.floor_z, info["pose_world"], env.start_clearance, **extra)
        self.latency_ms = []

    def act(self, env: CaveatEnv, obs: dict, info: dict) -> tuple[np.ndarray, bool]:
        import time

        t0 = time.perf_counter()
        wp = self.expert.act(info["forward_scan"], info["pose_world"])
        self.latency_ms.append(1e3 * (time.perf_counter() - t0))
        p, yaw = env.odom.to_odom(wp[:3], wp[3])
        return np.array([*p, yaw]), False

    @property
    def done(self) -> bool:
        return self.expert.done


@register("expert")
class ExpertPlanner(_MapPlanner):
    expert_kind = "fuel"


@register("nearest_frontier")
class NearestFrontierPlanner(_MapPlanner):
    expert_kind = "nearest_frontier"


@register("random_walk")
class RandomWalkPlanner:
    """Flies straight at 0.5 m per step in a random direction, at the start's altitude, and draws a new
    direction (seeded) whenever the next step would collide, or after a random 3-10 steps."""

    reads = ()  # the pose only

    def __init__(self, cfg: EvalConfig, policy=None) -> None:
        self.cfg = cfg
        self.latency_ms: list[float] = []

    def reset(self, env: CaveatEnv, info: dict, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.heading = float(self.rng.uniform(-math.pi, math.pi))
        self.left = int(self.rng.integers(3, 11))

    def act(self, env: CaveatEnv, obs: dict, info: dict) -> tuple[np.ndarray, bool]:
        cur = _current_odom(env)
        step = self.cfg.flight.v_max * self.cfg.flight.decision_dt
        z = float(obs["pose"][2])
        for attempt in range(32):
            if self.left <= 0 or attempt > 0:
                self.heading = float(self.rng.uniform(-math.pi, math.pi))
                self.left = int(self.rng.integers(3, 11))
            wp = np.array([cur[0] + step * math.cos(self.heading), cur[1] + step * math.sin(self.heading), z,
                           self.heading])
            if not would_collide(env, wp):
                self.left -= 1
                return wp, attempt > 0
        return np.array([cur[0], cur[1], z, cur[3]]), True
