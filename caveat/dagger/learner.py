"""The learner of a DAgger collection (``learner.policy``, docs/policy.md): the receding-horizon planner
of a policy, with the evaluation's invalid-motion fallback, behind the callable interface
:func:`caveat.expert.rollout.run_expert` takes (``reset(seed)``, ``act(env, obs) -> waypoint``).

Collection names it by target (``caveat.expert.collect.LEARNER``), so the expert layer never imports
inference.
"""

from __future__ import annotations

import numpy as np

from caveat.config import CollectConfig
from caveat.inference.fallback import safe_waypoint
from caveat.inference.receding_horizon import RecedingHorizonPlanner
from caveat.train.sources import load_policy


class PolicyLearner:
    """Plans every step (its history must see every observation, whoever flies) and offers the plan's
    first waypoint, made safe by the fallback, in the odometry frame."""

    def __init__(self, c: CollectConfig) -> None:
        import multiprocessing
        import os

        import torch

        if multiprocessing.parent_process() is not None and c.workers > 1:
            # a worker of local collection: the workers share the cores, and oversubscribed intra-op
            # threads spin against each other (Ray already gives each task one thread)
            torch.set_num_threads(min(torch.get_num_threads(), max(1, (os.cpu_count() or 1) // c.workers)))
        self.policy = load_policy(c.learner.policy)
        self.planner = RecedingHorizonPlanner(self.policy, c.learner.inference, tuple(c.sensors.os2.mount))
        self.step = c.flight.v_max * c.flight.decision_dt
        self.horizon = int(self.policy.cfg.horizon)  # the plan length its training targets have

    def reset(self, seed: int) -> None:
        self.planner.reset(seed)

    def act(self, env, obs: dict) -> np.ndarray:
        wp, _ = safe_waypoint(env, self.planner.act(obs), self.step)
        return np.asarray(wp, np.float32)
