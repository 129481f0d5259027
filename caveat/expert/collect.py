"""Collect expert demonstrations: ``python -m caveat.expert.collect env=four_rooms episodes=N seed=S
workers=K out=PATH``.

Episode ``i`` of a run uses the seed :func:`episode_seed` ``(S, i)`` (scene layout and start follow
from it), so any single episode can be regenerated (:func:`regenerate`), and the file does not
depend on how many workers ran or in which order they finished.

Reliability. Every finished episode is first written to its own part file in ``<out>.parts/``,
atomically (temporary file, fsync, rename), so a crash never leaves half an episode. When all
episodes are done, the demo file is assembled from the parts (and from the episodes an earlier run
already put into ``out``) into a temporary file that atomically replaces ``out``; then the parts
are removed. Rerunning the same command after ``kill -9`` therefore resumes: finished episodes are
kept, the rest are collected, and the result is byte-for-byte the file of an uninterrupted run. An
existing ``out`` that is not a caveat demo file, or was collected with a different configuration,
is an error, never overwritten. A failing episode is reported with its seed and retried, skipped or
fatal per ``on_error``.

``runner=local`` runs episodes in ``workers`` processes; ``runner=ray`` as Ray tasks (a local
cluster unless one is running). ``dataset=paper`` collects the paper's mix, one file per family.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import hydra
import numpy as np
from omegaconf import OmegaConf

from caveat.common.parallel import Failure, Runner
from caveat.common.runtime import episode_seed, exclusive_lock, progress
from caveat.common.tasks import resolve, task
from caveat.config import CONFIG_DIR, CollectConfig, compose, register_configs, to_object
from caveat.config.help import quick_help
from caveat.data.format import (
    DemoFormatError,
    Episode,
    check_file,
    demo_names,
    env_args,
    read_episode,
    read_part,
    write_file,
    write_part,
)
from caveat.errors import CaveatError, ConfigError, user_errors

IDENTITY_EXCLUDE = ("workers", "runner", "out", "progress", "episodes", "on_error", "retries", "dataset")


# keys added after demo files were first written, at the value that files written before them had in
# effect: dropped from the identity at that value, so that those files keep theirs
LATER_KEYS = {("expert", "demo_noise_p"): 0.0, ("expert", "demo_noise_pos"): 0.35,
              ("expert", "demo_noise_yaw_deg"): 15.0, ("flight", "trajectory"): "tracker",
              ("learner", "plan_labels"): False,
              ("learner", "inference", "backend"): "torch",
              ("learner", "inference", "onnx_dir"): None,
              ("learner", "inference", "pace_m"): 0.0, ("learner", "inference", "history"): "window",
              ("sensors", "ray_backend"): "caveat"}
# planner and expert options since removed (docs/studies/novelty-selection.md, v17-escape.md,
# v2-v3-twice-the-data.md, vertical-frontiers.md, surface-frontiers.md): a file written while they
# existed, with them off, has the identity of one written without them
REMOVED_OFF = {("learner", "inference", "novelty"): lambda v: isinstance(v, dict) and not v.get("enabled"),
               ("learner", "inference", "escape"): lambda v: isinstance(v, dict) and not v.get("enabled"),
               ("expert", "vp_lift"): lambda v: v == 0, ("expert", "clear_views"): lambda v: v == 0,
               ("expert", "view_incidence"): lambda v: v == 0, ("expert", "behind_is_solid"): lambda v: not v}


def canonical(d: dict) -> dict:
    """A collection config (a plain dict) reduced to what determines its episodes: the entry point's
    keys (``IDENTITY_EXCLUDE``), the mesh settings of a procedural family, the learner section of an
    expert-flown collection, the ``LATER_KEYS`` at their earlier value and the ``REMOVED_OFF`` options while
    off are dropped; an ``auto`` ray
    backend becomes the backend it resolves to."""
    d = {k: v for k, v in d.items() if k not in IDENTITY_EXCLUDE}
    sensors = d.get("sensors")
    if isinstance(sensors, dict) and sensors.get("ray_backend") == "auto":  # the caster it means here
        from caveat.geometry.embree import resolve_backend

        d["sensors"] = {**sensors, "ray_backend": resolve_backend("auto", d.get("env", {}).get("family") == "mesh")}
    if d.get("env", {}).get("family") != "mesh":  # the mesh settings cannot change a procedural family's episodes
        d["env"] = {k: v for k, v in d.get("env", {}).items() if k != "mesh"}
    if (d.get("learner") or {}).get("policy") is None:  # no learner: the expert flies and labels
        d.pop("learner", None)
    for *path, key in LATER_KEYS:
        node = d
        for p in path:
            node = node.get(p) if isinstance(node.get(p), dict) else {}
        if key in node and node[key] == LATER_KEYS[(*path, key)]:
            node.pop(key)
    for *path, key in REMOVED_OFF:
        node = d
        for p in path:
            node = node.get(p) if isinstance(node.get(p), dict) else {}
        if key in node and REMOVED_OFF[(*path, key)](node[key]):
            node.pop(key)
    return d


def identity(c: CollectConfig) -> str:
    """The resolved configuration that determines the episodes' content, as YAML (stored in the file).
    ``sensors.ray_backend`` counts as the backend it resolves to for the family (:func:`canonical`:
    ``auto`` means Embree for meshes where embreex is installed), so files keep one caster per identity."""
    return OmegaConf.to_yaml(canonical(OmegaConf.to_container(OmegaConf.structured(c), resolve=True)), sort_keys=True)


def same_identity(stored: str, ident: str) -> bool:
    """Whether a file's stored identity (written by this or an earlier version) is ``ident``."""
    try:
        old = OmegaConf.to_container(OmegaConf.create(stored or "{}"), resolve=True)
    except Exception:  # noqa: BLE001 - an unparsable identity is simply another configuration
        return False
    return isinstance(old, dict) and OmegaConf.to_yaml(canonical(old), sort_keys=True) == ident


def collect_config(c: CollectConfig, overrides: dict | None = None) -> CollectConfig:
    """The collection part of a larger entry point's config ``c`` (the demo's, DAgger's: subclasses of
    :class:`CollectConfig`) as a plain :class:`CollectConfig`, with ``overrides`` merged in."""
    fields = set(CollectConfig.__dataclass_fields__)
    plain = {k: v for k, v in OmegaConf.to_container(OmegaConf.structured(c)).items() if k in fields}
    return compose(CollectConfig, plain, overrides or {})


# ---------------------------------------------------------------------------------------------
# one episode (runs in a worker)

_CACHE: dict[str, tuple] = {}


def _env_and_expert(cfg_yaml: str):
    if cfg_yaml not in _CACHE:
        from caveat.expert.explorers import make_expert
        from caveat.sim.env import CaveatEnv

        c = compose(CollectConfig, OmegaConf.create(cfg_yaml))
        _CACHE.clear()
        _CACHE[cfg_yaml] = (c, CaveatEnv(c), make_expert(c.expert, c.flight, c.sensors.forward), learner_of(c))
    return _CACHE[cfg_yaml]


LEARNER = "caveat.dagger.learner:PolicyLearner"  # DAgger's learner, named by target (a higher layer)


def learner_of(c: CollectConfig):
    """The DAgger learner ``learner.policy`` names, or None (the expert flies)."""
    return None if c.learner.policy is None else resolve(LEARNER)(c)


def record_episode(c: CollectConfig, env, expert, index: int, seed: int, learner=None) -> Episode:
    """Episode ``index`` of ``c`` with ``seed``: the expert flies (with noise injection when configured),
    or, with a DAgger ``learner`` (:func:`learner_of`), the learner and the expert mix by
    ``learner.beta`` while the expert labels every step."""
    from caveat.expert.rollout import run_expert

    if learner is None and c.learner.policy is not None:
        raise ConfigError("learner.policy is set: pass its learner (learner_of(c)) to record_episode")
    horizon = learner.horizon if learner is not None and c.learner.plan_labels else 0
    ro = run_expert(env, expert, seed=seed, learner=learner, beta=c.learner.beta, plan_horizon=horizon)
    t = ro.steps
    spec = task(c.task)
    extra = resolve(spec.outcome)(c, ro) if spec.outcome else {}  # the task's own episode attributes
    n, h, w = c.sensors.os2.num_points, c.sensors.camera.height, c.sensors.camera.width
    return Episode(
        points=np.asarray(ro.points, np.float32).reshape(t, n, 3),
        image=np.asarray(ro.images, np.uint8).reshape(t, h, w),
        pose=np.asarray(ro.poses, np.float32).reshape(t, 7),
        actions=np.asarray(ro.actions, np.float32).reshape(t, 4),
        coverage=np.asarray(ro.coverage[1:], np.float32),
        distance=np.asarray(ro.distance[1:], np.float32),
        executed=np.asarray(ro.executed, np.float32).reshape(t, 4),
        source=np.asarray(ro.sources, np.uint8).reshape(t),
        plans=np.asarray(ro.plans, np.float32).reshape(t, horizon, 4) if horizon else None,
        attrs={"episode": index, "episode_seed": seed, "scene_seed": ro.scene_seed, "env_family": c.env.family,
               "start_pose": np.asarray(ro.start, np.float64), "coverage": float(ro.coverage[-1]),
               "distance": float(ro.distance[-1]), "collisions": int(ro.collisions), "expert": expert.name,
               "done": bool(ro.done), "perturbed_steps": int(ro.perturbed),
               "policy_steps": int(np.sum(np.asarray(ro.sources) == 2)),
               **({"learner": str(c.learner.policy), "beta": float(c.learner.beta)} if c.learner.policy else {}),
               **extra},
    )


def regenerate(c: CollectConfig, index: int) -> Episode:
    """Episode ``index`` of the run ``c`` describes, collected again on its own (same data as in the
    run's file: the episode depends only on the configuration and ``episode_seed(c.seed, index)``)."""
    _, env, expert, learner = _env_and_expert(OmegaConf.to_yaml(OmegaConf.structured(c)))
    return record_episode(c, env, expert, index, episode_seed(c.seed, index), learner)


def run_one(cfg_yaml: str, index: int, seed: int, part: str) -> dict:
    """Collect episode ``index`` and write it to ``part``; returns a summary (raises on failure)."""
    c, env, expert, learner = _env_and_expert(cfg_yaml)
    t0 = time.perf_counter()
    ep = record_episode(c, env, expert, index, seed, learner)
    write_part(Path(part), ep, c.points_dtype)
    return {"index": index, "steps": ep.num_samples, "coverage": ep.attrs["coverage"],
            "collisions": ep.attrs["collisions"], "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------------------------------------
# one family


@dataclass
class CollectResult:
    out: Path
    episodes: int
    steps: int
    collected: int  # episodes collected by this call (the rest were already there)
    skipped: list[int]
    seconds: float


def _existing(out: Path, ident: str) -> dict[int, str]:
    """Episodes already in ``out`` (a valid demo file of the same configuration)."""
    if not out.exists():
        return {}
    attrs = check_file(out)
    if not same_identity(attrs.get("config", ""), ident):
        raise DemoFormatError(f"{out} holds demonstrations of a different configuration; choose another out= "
                              "or remove the file")
    return {int(n.split("_")[1]): n for n in demo_names(out)}


def collect_family(c: CollectConfig, out: Path) -> CollectResult:
    """Collect the episodes of ``c`` missing from ``out`` (resuming from ``<out>.parts``), holding an
    exclusive lock on ``out`` meanwhile: a second collection into the same file is refused at once."""
    with exclusive_lock(out, "another collection"):
        parts = Path(str(out) + ".parts")
        try:
            return _collect_locked(c, out, parts)
        finally:  # a collection that failed before finishing an episode leaves nothing behind
            if parts.is_dir() and not any(parts.iterdir()):
                parts.rmdir()


def _collect_locked(c: CollectConfig, out: Path, parts: Path) -> CollectResult:
    ident = identity(c)
    existing = _existing(out, ident)
    if any(i >= c.episodes for i in existing):
        raise ConfigError(f"{out} already holds {len(existing)} episodes, the last of index {max(existing)}, beyond "
                          f"episodes={c.episodes}; ask for episodes={max(existing) + 1} or more, or another out=")
    parts.mkdir(parents=True, exist_ok=True)
    for tmp in parts.glob("*.tmp"):  # an interrupted write; the episode is collected again
        tmp.unlink()
    done_parts = {}
    for p in sorted(parts.glob("episode_*.h5")):
        try:
            read_part(p)
            done_parts[int(p.stem.split("_")[1])] = p
        except DemoFormatError:
            p.unlink()
    todo = [i for i in range(c.episodes) if i not in existing and i not in done_parts]
    cfg_yaml = OmegaConf.to_yaml(OmegaConf.structured(c))
    # workers > 1 keeps its pool even for a last episode: a learner flies there with a worker's torch threads,
    # so a resumed collection stays byte for byte the uninterrupted one
    runner = Runner(c.runner, c.workers)
    attempts = {i: 0 for i in todo}
    skipped: list[int] = []
    t0 = time.perf_counter()
    steps = 0
    bar = progress(total=len(todo), desc=f"collect {c.env.family}", unit="ep", enabled=c.progress)
    pending = {}
    queue = list(todo)
    try:
        while queue or pending:
            while queue and len(pending) < max(1, c.workers):
                i = queue.pop(0)
                attempts[i] += 1
                fut = runner.submit(run_one, cfg_yaml, i, episode_seed(c.seed, i), str(parts / f"episode_{i:06d}.h5"))
                pending[fut] = i
            for fut in runner.wait(set(pending)):
                i = pending.pop(fut)
                r = runner.result(fut)
                if isinstance(r, Failure):
                    if isinstance(r.exception, CaveatError):  # a user error: retrying cannot help
                        raise r.exception
                    msg = f"episode {i} (seed {episode_seed(c.seed, i)}) failed: {r.error}"
                    if c.on_error == "retry" and attempts[i] <= c.retries:
                        print(f"{msg}; retrying ({attempts[i]}/{c.retries})")
                        queue.append(i)
                    elif c.on_error == "skip":
                        print(f"{msg}; skipped")
                        skipped.append(i)
                        bar.update()
                    else:
                        raise RuntimeError(f"{msg}\n{r.traceback}")
                    continue
                steps += r["steps"]
                dt = time.perf_counter() - t0
                bar.update()
                bar.set_postfix(ep_s=f"{bar.n / dt:.2f}", steps_s=f"{steps / dt:.1f}", cov=f"{r['coverage']:.0f}%")
    finally:
        bar.close()
        runner.close()
    # assemble: the earlier file's episodes and the new parts, in index order, atomically
    loaders = {i: (lambda n=n: read_episode(out, n)) for i, n in existing.items()}
    for p in sorted(parts.glob("episode_*.h5")):
        i = int(p.stem.split("_")[1])
        loaders[i] = lambda p=p: read_part(p)
    write_file(out, loaders, {"env_family": c.env.family, "config": ident, "env_args": robomimic_env_args(c)},
               c.points_dtype)
    shutil.rmtree(parts)
    return CollectResult(out, len(loaders), _total(out), len(todo) - len(skipped), skipped, time.perf_counter() - t0)


def robomimic_env_args(c: CollectConfig) -> str:
    """The file's ``env_args``: the gymnasium id of the collection's task (caveat.sim.gym) and the keyword
    arguments that re-create its environment (family, max_steps and the simulator sections)."""
    from caveat.sim.gym import IDS

    env_id = next(k for k, (t, _) in IDS.items() if t == c.task)
    d = OmegaConf.to_container(OmegaConf.structured(c), resolve=True)
    env = {k: v for k, v in d["env"].items() if k not in ("family", "max_steps")}
    return env_args(env_id, c.env.family, max_steps=c.env.max_steps, env=env,
                    **{k: d[k] for k in ("sensors", "flight", "coverage", "servoing")})


def _total(path: Path) -> int:
    import h5py

    with h5py.File(path, "r") as f:
        return int(f["data"].attrs["total"])


def collect(c: CollectConfig) -> list[CollectResult]:
    """Collect one family (``env``) or every family of ``dataset``; returns one result per file."""
    from caveat.expert.explorers import EXPERTS

    if c.expert.kind not in EXPERTS:  # fail before any worker starts
        raise ConfigError(f"expert.kind must be one of {sorted(EXPERTS)}, got {c.expert.kind!r}")
    if c.dataset.families:
        root = Path(c.out or Path(task(c.task).demo_dir) / c.dataset.name)
        results = []
        for family, n in c.dataset.families.items():
            fc = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(c), {"env": {"family": family},
                                                                                "episodes": n, "dataset": {}}))
            results.append(collect_family(fc, root / f"{family}.h5"))
        return results
    out = Path(c.out or Path(task(c.task).demo_dir) / f"{c.env.family}.h5")
    if out.suffix not in (".h5", ".hdf5"):
        raise ConfigError(f"out must be an .h5/.hdf5 file for a single family, got {out}")
    return [collect_family(c, out)]


@quick_help("collect", example="env=four_rooms episodes=4 seed=1 out=data/demos/four_rooms.h5")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="collect")
@user_errors
def main(cfg) -> None:
    c = to_object(cfg)
    results = collect(c)
    print(f"{'file':<40} {'episodes':>8} {'steps':>7} {'new':>5} {'skipped':>7} {'seconds':>8}")
    for r in results:
        print(f"{str(r.out):<40} {r.episodes:>8} {r.steps:>7} {r.collected:>5} {len(r.skipped):>7} {r.seconds:>8.1f}")


register_configs()

if __name__ == "__main__":
    main()
