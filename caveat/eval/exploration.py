"""The exploration task's evaluation (``task=exploration``): trial stopping rules, summary, pictures.

A trial ends (``reason``) when a parallel FUEL-style map, fed the same forward-LiDAR scans (never
given to the planner), has no frontier cluster with a viewpoint left (``explored``, after
``min_steps``); when coverage grew by less than ``stall_gain`` points while the UAV moved less than
``stall_move`` m over the last ``stall_steps`` steps (``local_minimum``); at ``max_distance``
(``distance_cap``); or by the common rules of :func:`caveat.eval.trial.fly`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caveat.config import EvalConfig
from caveat.eval import report
from caveat.eval.tasks import EvalTask
from caveat.eval.trial import TrialHooks, fly


class ExplorationHooks(TrialHooks):
    def __init__(self, cfg: EvalConfig) -> None:
        self.cfg = cfg

    def begin(self, env, obs, info, seed) -> None:
        from caveat.expert.frontiers import FrontierManager
        from caveat.expert.map import ExplorationMap

        lo, hi = env.scene.bounds
        self.map = ExplorationMap(lo, hi, env.scene.floor_z, self.cfg.expert)
        self.frontiers = FrontierManager(self.map, self.cfg.expert, self.cfg.sensors.forward)
        self._integrate(info)
        self.coverage = [info["coverage"]]

    def _integrate(self, info) -> None:
        scan = info["forward_scan"]
        self.frontiers.update(self.map.integrate(scan.origin, scan.endpoints, scan.hit))

    def stop_after_step(self, step: int, info: dict, trial: dict) -> str | None:
        c = self.cfg
        self._integrate(info)
        cov, poses = self.coverage, trial["poses"]
        cov.append(info["coverage"])
        if step + 1 >= c.min_steps and not self.frontiers.active:
            return "explored"
        if info["distance"] >= c.max_distance:
            return "distance_cap"
        if len(cov) > c.stall_steps:
            moved = np.linalg.norm(np.asarray(poses[-1][:3]) - np.asarray(poses[-1 - c.stall_steps][:3]))
            if cov[-1] - cov[-1 - c.stall_steps] < c.stall_gain and moved < c.stall_move:
                return "local_minimum"
        return None

    def result(self, reason, trial, env) -> dict:
        return {"coverage": self.coverage}


def run_trial(cfg: EvalConfig, index: int, policy=None, env=None) -> dict:
    """One exploration trial (see the module docstring): the common record plus ``coverage`` (%)."""
    return fly(cfg, index, policy if cfg.planner == "caveat" else None, ExplorationHooks(cfg), env)


def summarize(results: dict[str, list[dict]], cfgs: dict[str, EvalConfig], c: EvalConfig) -> dict:
    return report.summarize(results, c.max_distance, c.grid_step, c.auc_cap or c.max_distance)


def write(out_dir: Path, summary: dict) -> None:
    report.write(Path(out_dir), summary, summary.get("title") or str(summary.get("env")))


def markdown(summary: dict) -> str:
    return report.markdown(summary, str(summary.get("env")))


def refresh(summary: dict) -> dict:
    summary["comparisons"] = report.compare(summary["variants"])
    return summary


def pictures(c: EvalConfig, cfgs: dict[str, EvalConfig], results: dict[str, list[dict]], out: Path) -> None:
    """Top-down pictures of the first ``trial_plots`` trials of each variant (``trajectories/``)."""
    if not c.trial_plots:
        return
    from caveat.sim.registry import load_scene
    from caveat.sim.topdown import save_figure, scene_figure

    pics = Path(out) / "trajectories"
    pics.mkdir(exist_ok=True)
    scenes = {}
    for name, trials in results.items():
        for t in trials[: c.trial_plots]:
            if t["scene_seed"] not in scenes:
                scenes[t["scene_seed"]] = load_scene(cfgs[name], t["scene_seed"])
            scene = scenes[t["scene_seed"]]
            title = (f"{name}, trial {t['index']}: {t['coverage'][-1]:.1f}% in {t['distance'][-1]:.1f} m "
                     f"({t['reason']})")
            fig = scene_figure(scene, trajectory=np.asarray(t["poses"]), start=t["start"], title=title)
            save_figure(fig, pics / f"{name}_{t['index']:02d}.png", dpi=70)


EXPLORATION = EvalTask("exploration", run_trial, summarize, write, markdown, pictures,
                       ("summary.json", "summary.md", "coverage_vs_distance.png"), refresh)
