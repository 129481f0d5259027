"""Fly a scripted tour through an environment and record what happened (demo, watch, tests)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from caveat.common.runtime import progress as progress_bar
from caveat.sim.env import CaveatEnv
from caveat.sim.scripted import tour


@dataclass
class EpisodeLog:
    poses: list[np.ndarray] = field(default_factory=list)  # world [x, y, z, yaw] per step
    coverage: list[float] = field(default_factory=list)  # % after each step
    distance: list[float] = field(default_factory=list)  # m, cumulative
    collisions: int = 0
    seconds: float = 0.0  # wall time spent in env.step

    @property
    def steps(self) -> int:
        return len(self.poses) - 1

    def row(self) -> dict[str, float]:
        return {"steps": self.steps, "distance_m": round(self.distance[-1], 2),
                "coverage_pct": round(self.coverage[-1], 2), "collisions": self.collisions,
                "env_steps_per_s": round(self.steps / max(self.seconds, 1e-9), 1)}


def fly_tour(env: CaveatEnv, max_steps: int, spin: bool = False, spacing: float = 1.5, on_step=None,
             progress: bool = True) -> EpisodeLog:
    """After ``env.reset``, fly the scripted tour (:func:`caveat.sim.scripted.tour`) for up to
    ``max_steps`` decision steps (``spacing``, ``spin``: see :func:`tour`). ``on_step(env, obs, info)``
    is called after every step."""
    start = np.asarray(env.start)
    waypoints = tour(env.coverage.reference.free, start, float(start[2]), spacing=spacing, spin=spin)
    log = EpisodeLog(poses=[np.asarray(env.world.state.pos.tolist() + [env.world.state.yaw])],
                     coverage=[env.coverage.percent], distance=[0.0])
    bar = progress_bar(total=min(max_steps, len(waypoints)), desc="flying", unit="step", enabled=progress,
                       leave=False)
    for w in waypoints[:max_steps]:
        p, yaw = env.odom.to_odom(w[:3], w[3])
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(np.r_[p, yaw])
        log.seconds += time.perf_counter() - t0
        log.poses.append(info["pose_world"])
        log.coverage.append(info["coverage"])
        log.distance.append(info["distance"])
        log.collisions = info["collisions"]
        if on_step is not None:
            on_step(env, obs, info)
        bar.update()
        bar.set_postfix(coverage=f"{info['coverage']:.1f}%")
        if terminated or truncated:
            break
    bar.close()
    return log
