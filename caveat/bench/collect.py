"""Collection throughput: recorded demonstration steps per second of one worker.

One episode of each training family (``dataset=small``'s families, fixed episode seeds) is recorded
exactly as ``python -m caveat.expert.collect`` records it, in one process, twice in the same run:
with the default sensors (camera rendered at 640 x 400 and box-filtered to the recorded 160 x 100)
and with the camera rendered at 320 x 200 (``sensors.camera.native_width=320
sensors.camera.native_height=200``, a 2 x 2 box filter). The expert never sees the camera, so both
passes fly the same poses and their images can be compared pixel by pixel: ``image_mean_abs_diff``
(gray levels of 255) and ``image_pixels_over_8_pct`` say how much the cheaper rendering changes the
recorded data. ``*_share_pct`` splits the default pass's time between the expert's decision, the
camera, the two LiDAR scans (ray casting and point sampling) and the flight layer; the rest is the
episode's reset (scene build, renderer), coverage, recording and bookkeeping.

``--family building`` (or any other family) is the building-scale case instead: one episode of that
family as ``dataset=building`` records it (``env.max_steps``, 300 by default), default sensors, and one
``four_rooms`` episode in the same run as the in-run baseline (``four_rooms_steps_per_s``,
``ratio_to_four_rooms``).
"""

from __future__ import annotations

import time

import numpy as np
from omegaconf import OmegaConf


def families() -> list[str]:
    """``dataset=small``'s training families."""
    from pathlib import Path

    from caveat.config import CONFIG_DIR

    return list(OmegaConf.load(Path(CONFIG_DIR) / "dataset" / "small.yaml").families)


FAST_CAMERA = {"native_width": 320, "native_height": 200}


class _Timers:
    """Wall time spent in named methods of one environment and expert."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.on = False  # only the timed episodes count, not the warm-up

    def wrap(self, obj, method: str, name: str) -> None:
        real = getattr(obj, method)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return real(*args, **kwargs)
            finally:
                if self.on:
                    self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

        setattr(obj, method, timed)


def _pass(camera: dict, seed: int, timers: _Timers | None = None,
          max_steps: int | None = None, only: list[str] | None = None) -> tuple[int, float, list]:
    """Record one episode per family (``only``, default :func:`families`; after an untimed warm-up
    episode), of at most ``max_steps`` decision steps (None: the family's own cap); (steps, seconds, the
    timed episodes)."""
    from caveat.config import CollectConfig, to_object
    from caveat.expert.collect import episode_seed, record_episode
    from caveat.expert.explorers import make_expert
    from caveat.sim.env import CaveatEnv

    steps, seconds, episodes = 0, 0.0, []
    cap = {} if max_steps is None else {"max_steps": max_steps}
    for family in only or families():
        c = to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig),
                                      {"env": {"family": family, **cap}, "seed": seed,
                                       "sensors": {"camera": {"width": 160, "height": 100, **camera}}}))
        env = CaveatEnv(c)
        expert = make_expert(c.expert, c.flight, c.sensors.forward)
        if timers is not None:
            timers.wrap(expert, "act", "expert")
            methods = {"render": "camera", "scan_os2": "lidar", "scan_forward": "lidar", "fly": "flight"}

            def on_world(world, methods=methods):
                if getattr(world, "_bench_timed", False):  # a reset may keep the scene's world
                    return
                for method, name in methods.items():
                    timers.wrap(world, method, name)
                timers.wrap(world.os2, "sample", "lidar")  # the OS-2's farthest-point sampling
                world._bench_timed = True

            real_reset = env.reset

            def reset(*args, _real=real_reset, _env=env, **kwargs):
                out = _real(*args, **kwargs)
                on_world(_env.world)
                return out

            env.reset = reset
        record_episode(c, env, expert, 0, episode_seed(c.seed, 0))  # warm-up: compiled kernels, GL context
        if timers is not None:
            timers.on = True
        t0 = time.perf_counter()
        ep = record_episode(c, env, expert, 1, episode_seed(c.seed, 1))
        seconds += time.perf_counter() - t0
        if timers is not None:
            timers.on = False
        steps += len(ep.actions)
        episodes.append(ep)
        env.close()
    return steps, seconds, episodes


def run(seed: int = 0, family: str | None = None) -> dict:
    """One timed episode per family (about a minute a pass; ``--repeat`` does not apply), or the
    ``family`` case (module docstring)."""
    if family is not None:
        return _family_case(family, seed)
    timers = _Timers()
    steps, secs, eps = _pass({}, seed, timers)
    steps_f, secs_f, eps_f = _pass(FAST_CAMERA, seed)
    for a, b in zip(eps, eps_f, strict=True):
        if not (np.array_equal(a.pose, b.pose) and np.array_equal(a.actions, b.actions)):
            raise RuntimeError(f"the two passes flew different {a.attrs['env_family']} episodes: the camera "
                               "must not change what the expert does")
    diff = np.concatenate([np.abs(a.image.astype(np.int16) - b.image).ravel() for a, b in zip(eps, eps_f, strict=True)])
    out = {
        "episodes": f"one per family ({', '.join(families())}), {steps} recorded steps, single process",
        "steps_per_s": round(steps / secs, 1),
        "camera_320x200_steps_per_s": round(steps_f / secs_f, 1),
        "camera_320x200_speedup": round(secs / secs_f, 2),
        "image_mean_abs_diff": round(float(diff.mean()), 2),
        "image_pixels_over_8_pct": round(100.0 * float((diff > 8).mean()), 2),
    }
    return {**out, **_shares(timers, secs)}


def _shares(timers: _Timers, secs: float) -> dict:
    """Each timed part's share of ``secs`` (%): the expert's decision, the camera, the LiDAR, the flight."""
    return {f"{name}_share_pct": round(100.0 * timers.seconds.get(name, 0.0) / max(secs, 1e-9), 1)
            for name in ("expert", "camera", "lidar", "flight")}


def _family_case(family: str, seed: int, max_steps: int | None = None) -> dict:
    """One ``family`` episode with the default sensors and its step shares, then ``four_rooms`` as the
    in-run baseline, one process (episodes of at most ``max_steps``; None: each family's cap)."""
    timers = _Timers()
    steps, secs, _ = _pass({}, seed, timers, max_steps=max_steps, only=[family])
    base_steps, base_secs, _ = _pass({}, seed, max_steps=max_steps, only=["four_rooms"])
    rate, base = steps / secs, base_steps / base_secs
    out = {"episodes": f"one {family} episode ({steps} recorded steps) and one four_rooms episode "
                       f"({base_steps}), single process",
           "steps_per_s": round(rate, 1), "four_rooms_steps_per_s": round(base, 1),
           "ratio_to_four_rooms": round(rate / base, 2)}
    return {**out, **_shares(timers, secs)}
