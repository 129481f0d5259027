"""Gymnasium environment ids (docs/simulator.md, "Gymnasium ids"): ``import caveat`` registers
``caveat/Explore-v0`` (exploration, any family) and ``caveat/Servo-v0`` (visual servoing toward a
wall-mounted tag). Registration stores the ids only; nothing is built until ``gymnasium.make``::

    import caveat, gymnasium as gym
    env = gym.make("caveat/Explore-v0", family="complex_topology_test", max_steps=200)

    def make():  # runs in each worker process, which must import caveat itself
        import caveat
        return gym.make("caveat/Explore-v0", family="four_rooms")

    envs = gym.vector.AsyncVectorEnv([make] * 4, context="spawn")

Keyword arguments: ``family`` (``env.family``), ``max_steps`` (``env.max_steps``), ``render_mode``,
and any other section of :class:`caveat.config.SimConfig` as a nested dict (``sensors={"camera":
{"enabled": False}}``, ``flight={"trajectory": "min_snap"}``). The episode length is the config's
``env.max_steps``, so no ``TimeLimit`` wrapper is added.
"""

from __future__ import annotations

from typing import Any

from caveat.errors import ConfigError

IDS = {"caveat/Explore-v0": ("exploration", "four_rooms"), "caveat/Servo-v0": ("servoing", "servoing")}


def _make(task: str, default_family: str, family: str | None = None, max_steps: int | None = None,
          render_mode: str | None = None, **sections: Any):
    from caveat.config import sim_config
    from caveat.sim.env import CaveatEnv
    from caveat.sim.registry import family as known_family

    env = dict(sections.pop("env", {}))
    env["family"] = family or env.get("family") or default_family  # env={"family": ...} counts too
    known_family(env["family"])  # an unknown family is refused here, naming the known ones, not at reset()
    if max_steps is not None:
        try:
            env["max_steps"] = int(max_steps)
        except (TypeError, ValueError, OverflowError) as e:  # NaN, inf, a word
            raise ConfigError(f"env.max_steps (max_steps=) must be a positive integer, got {max_steps!r}") from e
    return CaveatEnv(sim_config(task=task, env=env, **sections), render_mode=render_mode)


def make_explore(**kwargs: Any):
    """``gymnasium.make("caveat/Explore-v0", ...)``."""
    return _make("exploration", "four_rooms", **kwargs)


def make_servo(**kwargs: Any):
    """``gymnasium.make("caveat/Servo-v0", ...)``."""
    return _make("servoing", "servoing", **kwargs)


def register() -> None:
    """Register the ids with gymnasium (idempotent)."""
    import gymnasium

    for env_id, entry in (("caveat/Explore-v0", "make_explore"), ("caveat/Servo-v0", "make_servo")):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=f"caveat.sim.gym:{entry}", disable_env_checker=True,
                               order_enforce=False)
