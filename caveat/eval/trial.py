"""One evaluation trial: a planner flies from a seeded random start until the episode ends.

A trial ends (``reason``) when a parallel FUEL-style map, fed the same forward-LiDAR scans (never
given to the planner), has no frontier cluster with a viewpoint left (``explored``); when coverage
grew by less than ``stall_gain`` points while the UAV moved less than ``stall_move`` m over the last
``stall_steps`` steps (``local_minimum``); when a map-based planner declares itself done (``done``);
or at ``max_steps`` / ``max_distance`` (``step_cap`` / ``distance_cap``).
"""

from __future__ import annotations

import time

import numpy as np

from caveat.config import EvalConfig
from caveat.eval.planners import PLANNERS
from caveat.expert.collect import episode_seed
from caveat.sim.env import CaveatEnv


def run_trial(cfg: EvalConfig, index: int, policy=None, env: CaveatEnv | None = None) -> dict:
    from caveat.expert.frontiers import FrontierManager
    from caveat.expert.map import ExplorationMap

    seed = episode_seed(cfg.seed, index)
    env = env or CaveatEnv(cfg)
    planner = PLANNERS[cfg.planner](cfg, policy)
    obs, info = env.reset(seed=seed)
    planner.reset(env, info, seed)
    lo, hi = env.scene.bounds
    fmap = ExplorationMap(lo, hi, env.scene.floor_z, cfg.expert)
    frontiers = FrontierManager(fmap, cfg.expert, cfg.sensors.forward)
    frontiers.update(fmap.integrate(info["forward_scan"].origin, info["forward_scan"].endpoints,
                                    info["forward_scan"].hit))
    dist, cov, poses = [0.0], [info["coverage"]], [info["pose_world"].tolist()]
    fallbacks, reason, t0 = 0, "step_cap", time.perf_counter()
    for step in range(cfg.max_steps):
        action, replaced = planner.act(env, obs, info)
        if getattr(planner, "done", False):  # a map-based planner has nothing left to explore
            reason = "done"
            break
        fallbacks += int(replaced)
        obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float32))
        scan = info["forward_scan"]
        frontiers.update(fmap.integrate(scan.origin, scan.endpoints, scan.hit))
        dist.append(info["distance"])
        cov.append(info["coverage"])
        poses.append(info["pose_world"].tolist())
        n = len(cov)
        if step + 1 >= cfg.min_steps and not frontiers.active:
            reason = "explored"
            break
        if info["distance"] >= cfg.max_distance:
            reason = "distance_cap"
            break
        if n > cfg.stall_steps:
            moved = np.linalg.norm(np.asarray(poses[-1][:3]) - np.asarray(poses[-1 - cfg.stall_steps][:3]))
            if cov[-1] - cov[-1 - cfg.stall_steps] < cfg.stall_gain and moved < cfg.stall_move:
                reason = "local_minimum"
                break
        if terminated or truncated:
            reason = "terminated" if terminated else "step_cap"
            break
    lat = np.asarray(planner.latency_ms or [0.0])
    return {"index": index, "seed": seed, "scene_seed": env.scene.seed, "start": list(env.start),
            "distance": dist, "coverage": cov, "poses": poses, "collisions": int(info["collisions"]),
            "fallbacks": fallbacks, "steps": len(cov) - 1, "reason": reason,
            "plan_ms_mean": float(lat.mean()), "plan_ms_median": float(np.median(lat)),
            "seconds": time.perf_counter() - t0}
