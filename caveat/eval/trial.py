"""The trial loop every task shares: a planner flies from a seeded start until a stopping rule fires.

:func:`fly` resets the environment with the trial's seed (``episode_seed(cfg.seed, index)``: scene,
unless ``env.scene_seed``, and start), builds the planner, and steps it; a task's
:class:`TrialHooks` see every observation and decide when the trial ends (``reason``). Common ends:
the planner declares itself done (``done``), the episode terminates (``terminated``, a collision with
``env.terminate_on_collision``) or reaches its step cap (``step_cap``).
"""

from __future__ import annotations

import time

import numpy as np

from caveat.common.runtime import episode_seed
from caveat.common.tasks import resolve
from caveat.config import EvalConfig
from caveat.eval.adapters import planner_class
from caveat.eval.budget import trial_budget
from caveat.sim.env import POLICY_SENSORS, CaveatEnv


class TrialHooks:
    """A task's part of a trial. ``begin`` sees the reset, ``observe`` may change what the planner sees
    (e.g. degrade the image), ``stop_before_act`` / ``stop_after_step`` return a reason to end the trial
    (or None), ``result`` adds the task's fields to the trial record."""

    def begin(self, env: CaveatEnv, obs: dict, info: dict, seed: int) -> None:
        pass

    def observe(self, obs: dict) -> dict:
        return obs

    def stop_before_act(self, info: dict) -> str | None:
        return None

    def stop_after_step(self, step: int, info: dict, trial: dict) -> str | None:
        return None

    def result(self, reason: str, trial: dict, env: CaveatEnv) -> dict:
        return {}


BAG = "caveat.deploy.bag:TrialBag"  # record=bag's writer, named by target (a higher layer)
RECORDERS = {"bag": BAG, "rerun": "caveat.viz.recording:EvalRecorder"}  # record=...: who writes the trial


def _bag(cfg: EvalConfig, index: int, seed: int, env: CaveatEnv, policy):
    import hashlib
    from pathlib import Path

    from omegaconf import OmegaConf


    meta = {"trial": index, "seed": seed, "planner": cfg.planner, "env": cfg.env.family, "scene_seed": env.scene.seed,
            "checkpoint": cfg.checkpoint, "inference": OmegaConf.to_container(OmegaConf.structured(cfg.inference)),
            "mount": list(cfg.sensors.os2.mount), "decision_dt": cfg.flight.decision_dt}
    if policy is not None:  # what replay checks it loads the same weights by
        from caveat.inference.onnx import policy_digest

        meta["policy_digest"] = policy_digest(policy)
    # the whole configuration: a rerun of the same evaluation (after a kill) keeps the bags it finished
    meta["config_digest"] = hashlib.sha256(OmegaConf.to_yaml(OmegaConf.structured(cfg)).encode()).hexdigest()[:16]
    folder = Path(cfg.record_dir or Path(cfg.out_dir or ".") / "bags" / cfg.planner)
    return resolve(BAG)(folder / f"trial_{index:03d}", meta, dt=cfg.flight.decision_dt)


def fly(cfg: EvalConfig, index: int, policy, hooks: TrialHooks, env: CaveatEnv | None = None) -> dict:
    """Trial ``index``: ``{index, seed, scene_seed, start, distance, poses, collisions, fallbacks, steps,
    reason, plan_ms_mean, plan_ms_median, seconds}`` plus the hooks' fields, and ``max_steps`` and
    ``max_distance`` (and the stall window, ``stall_steps`` and ``stall_distance``) when its budget came
    from the scene (caveat/eval/budget.py)."""
    seed = episode_seed(cfg.seed, index)
    env = env or CaveatEnv(cfg)
    planner = planner_class(cfg.planner)(cfg, policy)
    # skip the sensors the planner does not read (the record is the same), unless the trial is recorded
    env.observed = POLICY_SENSORS if cfg.record != "none" else frozenset(getattr(planner, "reads", POLICY_SENSORS))
    layout = cfg.layout_of(index)
    obs, info = env.reset(seed=seed, options=None if layout is None else {"scene_seed": layout})
    hooks.begin(env, obs, info, seed)
    obs = hooks.observe(obs)
    planner.reset(env, info, seed)
    area = env.coverage.reference.floor_area(env.scene.storeys, cfg.coverage.z_band)
    budget = trial_budget(cfg, area)
    env.budget_steps = budget.max_steps
    trial = {"distance": [0.0], "poses": [info["pose_world"].tolist()]}
    if budget.rule == "scene":  # the record states its own caps (a fixed budget's are the summary's)
        trial.update(max_steps=budget.max_steps, max_distance=budget.max_distance, floor_m2=round(area, 2),
                     stall_steps=budget.stall_steps, stall_distance=budget.stall_distance)
    bag = _bag(cfg, index, seed, env, policy) if cfg.record == "bag" else None
    viz = resolve(RECORDERS["rerun"])(cfg, index, seed, env, planner) if cfg.record == "rerun" else None
    fallbacks, reason, t0, finished = 0, "step_cap", time.perf_counter(), False
    try:
        for step in range(budget.max_steps):
            stop = hooks.stop_before_act(info)
            if stop:
                reason = stop
                break
            action, replaced = planner.act(env, obs, info)
            if getattr(planner, "done", False):  # a map-based planner has nothing left to explore
                reason = "done"
                break
            if bag is not None:
                plan = getattr(planner, "last_plan", None)
                bag.step(step, obs, np.asarray(action)[None] if plan is None else plan, action)
            if viz is not None:
                viz.step(step, obs, getattr(planner, "last_plan", None), action, replaced, trial["distance"][-1])
            fallbacks += int(replaced)
            obs, _, terminated, truncated, info = env.step(np.asarray(action, np.float32))
            obs = hooks.observe(obs)
            trial["distance"].append(info["distance"])
            trial["poses"].append(info["pose_world"].tolist())
            if viz is not None:
                viz.after(step, info)
            stop = hooks.stop_after_step(step, info, trial)
            if stop:
                reason = stop
                break
            if terminated or truncated:
                reason = "terminated" if terminated else "step_cap"
                break
        finished = True
    finally:
        if bag is not None:  # a trial that failed leaves its bag as an interrupted recording (<bag>.partial)
            bag.close(finished)
        if viz is not None:
            viz.close()
        env.observed = POLICY_SENSORS  # an environment used after the trial observes everything again
    extra = hooks.result(reason, trial, env)
    reason = extra.pop("reason", reason)
    lat = np.asarray(planner.latency_ms or [0.0])
    return {"index": index, "seed": seed, "layout": index // cfg.starts, "start_index": index % cfg.starts,
            "scene_seed": env.scene.seed, "start": list(env.start),
            "distance": trial["distance"], **{k: v for k, v in trial.items() if k not in ("distance",)},
            "collisions": int(info["collisions"]), "fallbacks": fallbacks, "steps": len(trial["poses"]) - 1,
            "reason": reason, **extra, "invalid_plans": int(getattr(planner, "invalid_plans", 0)),
            "plan_ms_mean": float(lat.mean()), "plan_ms_median": float(np.median(lat)),
            "seconds": time.perf_counter() - t0}
