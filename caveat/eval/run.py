"""Evaluation driver: variants x trials, in parallel, then the report (see :mod:`caveat.eval`)."""

from __future__ import annotations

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
    return name, run_trial(c, index, _policy(checkpoint if c.planner == "caveat" else None))


def evaluate(c: EvalConfig) -> tuple[Path, dict]:
    vs = variants(c)
    checkpoint = resolve_checkpoint(c) if any(v.planner == "caveat" for v in vs.values()) else None
    label = c.ablation.name or c.planner
    out = Path(c.out_dir or Path(c.runs_dir) / "eval" / f"{datetime.now():%Y%m%d-%H%M%S}_{c.env.family}_{label}")
    out.mkdir(parents=True, exist_ok=True)
    print(f"evaluating {', '.join(vs)} on {c.env.family} ({c.trials} trials each) -> {out}")
    if checkpoint:
        print(f"checkpoint: {checkpoint}")
    tasks = [(OmegaConf.to_yaml(OmegaConf.structured(v)), name, i, checkpoint) for name, v in vs.items()
             for i in range(c.trials)]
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
