"""The exploration task's evaluation (``task=exploration``): trial stopping rules, summary, pictures.

A trial ends (``reason``) when the coverage reference is observed (``complete``: ``full_coverage``
%); when a parallel FUEL-style map, fed the same forward-LiDAR scans (never given to the planner),
has no frontier cluster with a viewpoint left (``explored``, after ``min_steps``); at the budget's
distance (``distance_cap``: ``max_distance``, or the scene's, caveat/eval/budget.py); when the UAV
stalled (:func:`stalled`: no coverage gain and no net displacement over the last ``stall_distance`` m
flown or ``stall_steps`` steps, scaled with a scene budget's caps); or by the common rules of
:func:`caveat.eval.trial.fly`. None of these can stop a planner that still gains coverage, and the AUC
holds a trial's final coverage to the cap, so the rules do not decide the result (docs/evaluation.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caveat.config import EvalConfig
from caveat.eval import report
from caveat.eval.adapters import is_map_planner
from caveat.eval.evaluations import EvalTask
from caveat.eval.trial import TrialHooks, fly


class ExplorationHooks(TrialHooks):
    def __init__(self, cfg: EvalConfig) -> None:
        self.cfg = cfg
        # a map-based planner that revives its dormant clusters (expert.revive_dormant) is not stopped while its
        # own map would still find a target: the parallel map revives too. For a learned planner the rule is
        # protocol v2's as it stands, so its trials reproduce
        self.revives = is_map_planner(cfg.planner) and cfg.expert.revive_dormant

    def begin(self, env, obs, info, seed) -> None:
        from caveat.expert.frontiers import FrontierManager
        from caveat.expert.map import ExplorationMap

        lo, hi = env.scene.bounds
        c = self.cfg.expert  # the stop rule's map takes the expert's settings (a map planner's own)
        self.map = ExplorationMap(lo, hi, env.scene.floor_z, c, env.scene.storeys[-1])
        self.frontiers = FrontierManager(self.map, c, self.cfg.sensors.forward)
        self._integrate(info)
        self.coverage = [info["coverage"]]

    def _integrate(self, info) -> None:
        scan = info["forward_scan"]
        self.frontiers.update(self.map.integrate(scan.origin, scan.endpoints, scan.hit))

    def stop_after_step(self, step: int, info: dict, trial: dict) -> str | None:
        c = self.cfg
        self._integrate(info)
        self.coverage.append(info["coverage"])
        if info["coverage"] >= c.full_coverage:
            return "complete"
        if step + 1 >= c.min_steps and not self.frontiers.active and not (self.revives and self.frontiers.revive()):
            return "explored"
        if info["distance"] >= trial.get("max_distance", c.max_distance):
            return "distance_cap"
        if stalled(trial["distance"], self.coverage, trial["poses"], c, trial.get("stall_distance"),
                   trial.get("stall_steps")):  # a scene budget's own window, else c's
            return "stalled"
        return None

    def result(self, reason, trial, env) -> dict:
        ref = env.coverage.reference
        return {"coverage": self.coverage, "reference_m3": float(ref.count * ref.grid.voxel ** 3)}


def stalled(distance: list[float], coverage: list[float], poses: list, c: EvalConfig,
            stall_distance: float | None = None, stall_steps: int | None = None) -> bool:
    """Whether the trial's trailing stretch shows no progress: over the last ``stall_distance`` m flown
    (once that much has been flown), or over the last ``stall_steps`` steps, coverage grew by less than
    ``c.stall_gain`` points *and* the UAV ended less than ``c.stall_move`` m from where that stretch
    began. The window defaults to ``c``'s (a scene budget's trial passes its own, caveat/eval/budget.py).
    ``distance``, ``coverage`` and ``poses`` (x, y, z, ...) are per step, oldest first."""
    window = c.stall_distance if stall_distance is None else stall_distance
    steps = c.stall_steps if stall_steps is None else stall_steps
    d = np.asarray(distance, float)
    n = len(d)
    starts = []
    if n and d[-1] - d[0] >= window:  # the latest step from which at least the window was flown
        starts.append(int(np.flatnonzero(d[-1] - d >= window)[-1]))
    if n > steps:
        starts.append(n - 1 - steps)
    for a in starts:
        moved = float(np.linalg.norm(np.asarray(poses[-1][:3], float) - np.asarray(poses[a][:3], float)))
        if coverage[-1] - coverage[a] < c.stall_gain and moved < c.stall_move:
            return True
    return False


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
    summary["comparisons"] = report.compare(summary["variants"], summary.get("ci", "trials"))
    return summary


def storey_tracks(poses, storeys: list[float]) -> list[np.ndarray]:
    """A trajectory (T, >=3) cut by storey: for storey k (floor heights, lowest first) the positions from
    its floor up to the next storey's floor (the lowest storey: from below, the top one: upwards), the
    others NaN, so that a line drawn through them breaks where the UAV left the storey."""
    p = np.asarray(poses, dtype=float)[:, :3]
    bounds = [-np.inf, *storeys[1:], np.inf]
    return [np.where(((p[:, 2] >= lo) & (p[:, 2] < hi))[:, None], p, np.nan)
            for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]


def pictures(c: EvalConfig, cfgs: dict[str, EvalConfig], results: dict[str, list[dict]], out: Path) -> None:
    """Top-down pictures of the first ``trial_plots`` trials of each variant (``trajectories/``); in a
    building of several storeys one per storey (``<variant>_<trial>_storey<k>.png``), each with that
    storey's walls and the part of the flight spent on it."""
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
            stem = f"{name}_{t['index']:02d}"
            if len(scene.storeys) == 1:
                fig = scene_figure(scene, trajectory=np.asarray(t["poses"]), start=t["start"], title=title)
                save_figure(fig, pics / f"{stem}.png", dpi=70)
                continue
            band = cfgs[name].coverage.z_band
            for k, (floor, track) in enumerate(zip(scene.storeys, storey_tracks(t["poses"], scene.storeys),
                                                   strict=True)):
                fig = scene_figure(scene, trajectory=track, start=t["start"], title=f"{title}, storey {k}",
                                   band=(floor + band[0], floor + band[1]) if band else None)
                save_figure(fig, pics / f"{stem}_storey{k}.png", dpi=70)


EXPLORATION = EvalTask("exploration", run_trial, summarize, write, markdown, pictures,
                       ("summary.json", "summary.md", "coverage_vs_distance.png"), refresh)
