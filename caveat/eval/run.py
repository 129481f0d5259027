"""Evaluation driver: variants x trials, in parallel, then the report (see :mod:`caveat.eval`)."""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor, as_completed
from datetime import datetime
from multiprocessing import get_context
from pathlib import Path

from omegaconf import OmegaConf

from caveat.config import EvalConfig
from caveat.eval import report
from caveat.utils import progress

_POLICIES: dict = {}


def resolve_checkpoint(c: EvalConfig) -> str:
    """The checkpoint to evaluate: ``checkpoint``, else the latest training run's last checkpoint."""
    from caveat.train.checkpoint import CheckpointError, resolve
    from caveat.train.trainer import latest_run

    if c.checkpoint:
        return str(resolve(c.checkpoint))
    run = latest_run(c.runs_dir)
    if run is None:
        raise CheckpointError(f"no checkpoint= given and no training run in {c.runs_dir}: train one with "
                              "python -m caveat.train, or pass checkpoint=PATH")
    return str(resolve(run))


def checkpoint_of(c: EvalConfig) -> str | None:
    """The checkpoint a variant evaluates: its named ``policy`` of ``checkpoints``, else ``checkpoint`` /
    the latest run; None for planners without a policy."""
    if c.planner != "caveat":
        return None
    if c.policy:
        from caveat.train.checkpoint import CheckpointError, resolve

        try:
            return str(resolve(c.checkpoints[c.policy]))
        except CheckpointError as e:
            raise CheckpointError(f"checkpoints.{c.policy}: {e}; train it (docs/servoing.md) or set "
                                  f"checkpoints.{c.policy}=RUN_DIR") from e
    return resolve_checkpoint(c)


def variants(c: EvalConfig) -> dict[str, EvalConfig]:
    if not c.ablation.variants:
        return {c.planner: c}
    base = OmegaConf.structured(c)
    out = {}
    for name, over in c.ablation.variants.items():
        dot = OmegaConf.from_dotlist([f"{k}={v}" for k, v in over.items()])
        out[name] = OmegaConf.to_object(OmegaConf.merge(base, dot))
    return out


def _policy(checkpoint: str | None):
    if checkpoint is None:
        return None
    if checkpoint not in _POLICIES:
        from caveat.train.checkpoint import load_policy

        _POLICIES.clear()
        _POLICIES[checkpoint] = load_policy(checkpoint)
    return _POLICIES[checkpoint]


def _task(cfg_yaml: str, name: str, index: int, checkpoint: str | None, threads: int) -> tuple[str, dict]:
    import torch

    from caveat.eval.trial import run_trial

    torch.set_num_threads(threads)
    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), OmegaConf.create(cfg_yaml)))
    if c.planner != "caveat":
        c.sensors.camera.enabled = False  # only the policy looks at images
    if c.task == "servoing":
        from caveat.eval.servo import run_servo_trial

        return name, run_servo_trial(c, index, _policy(checkpoint))
    return name, run_trial(c, index, _policy(checkpoint if c.planner == "caveat" else None))


def evaluate(c: EvalConfig) -> tuple[Path, dict]:
    vs = variants(c)
    ckpts = {name: checkpoint_of(v) for name, v in vs.items()}
    checkpoint = next((k for k in ckpts.values() if k), None)
    label = c.ablation.name or c.planner
    out = Path(c.out_dir or Path(c.runs_dir) / "eval" / f"{datetime.now():%Y%m%d-%H%M%S}_{c.env.family}_{label}")
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        results = _run_trials(c, vs, ckpts, out)
    finally:  # an evaluation that failed before writing anything leaves no empty folder behind
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
    if c.task == "servoing":
        return out, _servo_report(c, vs, results, ckpts, out, label)
    summary = report.summarize(results, c.max_distance, c.grid_step, c.auc_cap or c.max_distance)
    summary["env"] = c.env.family
    summary["checkpoint"] = checkpoint
    summary["seed"] = c.seed
    title = f"{c.env.family}: {label} ({c.trials} trials, seed {c.seed})"
    summary["title"] = title
    report.write(out, summary, title)
    if c.trial_plots:
        _trial_pictures(c, vs, results, out)
    return out, summary


def _run_trials(c: EvalConfig, vs: dict, ckpts: dict, out: Path) -> dict[str, list[dict]]:
    """Every variant's trials (in parallel per ``runner``/``workers``), sorted by trial index."""
    print(f"evaluating {', '.join(vs)} on {c.env.family} ({c.trials} trials each) -> {out}")
    for k in dict.fromkeys(x for x in ckpts.values() if x):
        print(f"checkpoint: {k} ({', '.join(n for n, x in ckpts.items() if x == k)})")
    # grouped by checkpoint, so that a worker loads each policy once
    tasks = [(OmegaConf.to_yaml(OmegaConf.structured(v)), name, i, ckpts[name])
             for name, v in sorted(vs.items(), key=lambda kv: str(ckpts[kv[0]])) for i in range(c.trials)]
    results: dict[str, list[dict]] = {name: [] for name in vs}
    bar = progress(total=len(tasks), desc="trials", unit="trial", enabled=c.progress)
    if c.runner == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(num_cpus=c.workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
        remote = ray.remote(num_cpus=1)(_task)
        refs = [remote.remote(*t, 1) for t in tasks]
        for ref in refs:
            name, r = ray.get(ref)
            results[name].append(r)
            bar.update()
    elif c.workers > 1:
        with ProcessPoolExecutor(c.workers, mp_context=get_context("spawn")) as pool:
            futs = [pool.submit(_task, *t, 1) for t in tasks]
            for f in as_completed(futs):
                name, r = f.result()
                results[name].append(r)
                bar.update()
    else:
        for t in tasks:
            name, r = _task(*t, 2)
            results[name].append(r)
            bar.update()
    bar.close()
    for trials in results.values():
        trials.sort(key=lambda r: r["index"])
    return results


def _trial_pictures(c: EvalConfig, vs: dict, results: dict, out: Path) -> None:
    import numpy as np

    from caveat.sim.env import load_scene
    from caveat.sim.topdown import save_figure, scene_figure

    pics = out / "trajectories"
    pics.mkdir(exist_ok=True)
    scenes = {}
    for name, trials in results.items():
        for t in trials[: c.trial_plots]:
            if t["scene_seed"] not in scenes:
                scenes[t["scene_seed"]] = load_scene(vs[name], t["scene_seed"])
            scene = scenes[t["scene_seed"]]
            title = (f"{name}, trial {t['index']}: {t['coverage'][-1]:.1f}% in {t['distance'][-1]:.1f} m "
                     f"({t['reason']})")
            fig = scene_figure(scene, trajectory=np.asarray(t["poses"]), start=t["start"], title=title)
            save_figure(fig, pics / f"{name}_{t['index']:02d}.png", dpi=70)


def _servo_report(c: EvalConfig, vs: dict, results: dict, ckpts: dict, out: Path, label: str) -> dict:
    from caveat.eval import servo

    summary = servo.summarize(results, vs)
    summary.update(env=c.env.family, seed=c.seed, checkpoints=ckpts, servoing=dataclasses.asdict(c.servoing),
                   title=f"{c.env.family}: {label} ({c.trials} trials, seed {c.seed})")
    servo.write(out, summary, summary["title"], c.servoing)
    servo.degradation_strip(vs, out / "degradations.png")
    if c.trial_plots:
        servo.trial_pictures(vs, results, out, c.trial_plots)
    return summary
