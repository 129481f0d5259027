import json
import math

import numpy as np
import pytest
from omegaconf import OmegaConf

from caveat.config import CollectConfig, EvalConfig
from caveat.eval import report
from caveat.eval.exploration import run_trial
from caveat.eval.metrics import auc, distance_to, on_grid
from caveat.eval.run import variants
from caveat.expert.collect import regenerate
from tests.conftest import run_module

SMALL = {"sensors": {"os2": {"columns": 256}}, "env": {"family": "two_rooms", "max_steps": 30}}


def config(schema, **over):
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(schema), SMALL, over))


def test_coverage_on_a_distance_grid_auc_and_thresholds():
    d = np.array([0.0, 1.0, 2.5, 4.0])
    c = np.array([10.0, 50.0, 85.0, 96.0])
    grid = np.arange(0.0, 7.0, 1.0)
    curve = on_grid(d, c, grid)
    np.testing.assert_array_equal(curve, [10, 50, 50, 85, 96, 96, 96])  # held after the trial ends
    assert auc(curve, grid, 6.0) == pytest.approx(np.trapezoid(curve, grid) / 6.0)
    assert auc(np.full(7, 40.0), grid, 3.0) == pytest.approx(40.0)
    assert distance_to(d, c, 80.0) == 2.5 and distance_to(d, c, 95.0) == 4.0
    assert math.isinf(distance_to(d, c, 99.0))


def test_summary_statistics_per_variant():
    trials = [{"index": i, "seed": i, "scene_seed": 0, "start": [0, 0, 1, 0], "distance": [0.0, 2.0, 4.0],
               "coverage": [0.0, cov, cov], "collisions": 0, "fallbacks": i, "steps": 2, "reason": "step_cap",
               "plan_ms_mean": 1.0, "plan_ms_median": 1.0}
              for i, cov in enumerate([60.0, 90.0])]
    s = report.summarize({"a": trials}, max_distance=4.0, grid_step=1.0, cap=4.0)["variants"]["a"]
    np.testing.assert_allclose(s["coverage_mean"], [0, 0, 75, 75, 75])  # coverage reached by each distance
    np.testing.assert_allclose(s["coverage_std"], [0, 0, 15, 15, 15])
    assert s["final_coverage"] == pytest.approx(75.0) and s["final_coverage_std"] == pytest.approx(15.0)
    assert s["fallbacks"] == 1 and s["distance_grid"] == [0, 1, 2, 3, 4]
    assert s["reached_80"] == 1 and s["distance_to_80"] == pytest.approx(2.0) and s["distance_to_95"] is None
    assert s["auc"] == pytest.approx(np.mean([np.trapezoid([0, 0, c, c, c]) / 4 for c in (60, 90)]))


def test_ablation_variants_override_the_base_config():
    base = config(EvalConfig, ablation={"name": "rolling", "variants": {
        "independent": {"planner": "caveat", "inference.rolling.enabled": False},
        "rolling": {"planner": "caveat", "inference.rolling.enabled": True}}})
    vs = variants(base)
    assert list(vs) == ["independent", "rolling"]
    assert not vs["independent"].inference.rolling.enabled and vs["rolling"].inference.rolling.enabled
    assert vs["rolling"].env.family == "two_rooms"


def test_expert_planner_in_eval_reproduces_collection_on_the_same_seed():
    ep = regenerate(config(CollectConfig, seed=3), 1)
    trial = run_trial(config(EvalConfig, planner="expert", seed=3, max_steps=30, min_steps=1000,
                             stall_steps=1000), 1)
    assert trial["seed"] == ep.attrs["episode_seed"] and trial["scene_seed"] == ep.attrs["scene_seed"]
    n = min(len(ep.coverage), trial["steps"])
    assert n >= 20
    np.testing.assert_allclose(trial["coverage"][1:n + 1], ep.coverage[:n], atol=1e-4)
    np.testing.assert_allclose(trial["distance"][1:n + 1], ep.distance[:n], atol=1e-4)
    assert trial["collisions"] == 0 and trial["fallbacks"] == 0


def test_random_walk_never_collides_and_trials_are_seeded():
    c = config(EvalConfig, planner="random_walk", max_steps=25, seed=1)
    a, b = run_trial(c, 0), run_trial(c, 0)
    assert a["collisions"] == 0 and a["steps"] == 25 and a["distance"][-1] > 3.0
    assert a["coverage"] == b["coverage"] and a["poses"] == b["poses"]
    assert run_trial(c, 1)["start"] != a["start"]




@pytest.mark.slow
def test_collect_train_eval_end_to_end(tmp_path):
    small = ["sensors.os2.columns=256", "env.max_steps=24"]
    run_module("-m", "caveat.expert.collect", "env=two_rooms", "episodes=2", "seed=0", "progress=false", *small,
         cwd=tmp_path)  # default output: data/demos/two_rooms.h5, where training looks by default
    stdout = run_module("-m", "caveat.train", "train=quick", "progress=false", cwd=tmp_path)
    assert "demo files (1): data/demos/two_rooms.h5" in stdout
    stdout = run_module("-m", "caveat.eval", "env=two_rooms", "ablation=baselines", "trials=2", "workers=2",
                  "max_steps=6", "trial_plots=1", "out_dir=ev", "progress=false", *small, cwd=tmp_path)
    assert "checkpoint: runs/" in stdout  # the latest run's last checkpoint, named
    ev = tmp_path / "ev"
    summary = json.loads((ev / "summary.json").read_text())
    assert set(summary["variants"]) == {"caveat", "expert", "random_walk"}
    for name, v in summary["variants"].items():
        assert v["trials"] == 2 and len(v["coverage_mean"]) == len(v["distance_grid"])
        assert 0 < v["auc"] <= 100 and v["collisions"] == 0, name
        assert [t["seed"] for t in v["per_trial"]] == [t["seed"] for t in summary["variants"]["expert"]["per_trial"]]
    assert summary["variants"]["caveat"]["plan_ms"] > 0
    assert "| caveat |" in (ev / "summary.md").read_text()
    assert (ev / "coverage_vs_distance.png").stat().st_size > 10_000
    assert len(list((ev / "trajectories").glob("*.png"))) == 3


@pytest.mark.slow
def test_ray_runner_gives_the_local_runners_trials(tmp_path):
    from caveat.eval.run import evaluate

    c = config(EvalConfig, planner="random_walk", trials=2, max_steps=6, trial_plots=0, progress=False)
    runs = {}
    for runner in ("local", "ray"):
        c.runner, c.out_dir = runner, str(tmp_path / runner)
        _, summary = evaluate(c)
        runs[runner] = summary["variants"]["random_walk"]["per_trial"]
    assert [t["coverage"] for t in runs["local"]] == [t["coverage"] for t in runs["ray"]]


def test_comparisons_report_the_auc_gap_in_standard_deviations():
    def trial(i, cov):
        return {"index": i, "seed": i, "scene_seed": 0, "start": [0, 0, 1, 0], "distance": [0.0, 2.0, 4.0],
                "coverage": [0.0, cov, cov], "collisions": 0, "fallbacks": 0, "steps": 2, "reason": "step_cap",
                "plan_ms_median": 1.0}

    s = report.summarize({"a": [trial(0, 80.0), trial(1, 90.0)], "b": [trial(0, 40.0), trial(1, 60.0)]}, 4.0, 1.0,
                         4.0)
    (c,) = s["comparisons"]
    a, b = s["variants"]["a"], s["variants"]["b"]
    assert c["against"] == "b" and c["auc_gap"] == pytest.approx(a["auc"] - b["auc"])
    assert c["gap_in_std"] == pytest.approx(c["auc_gap"] / b["auc_std"])
    assert c["gap_in_pooled_std"] == pytest.approx(c["auc_gap"] / np.sqrt((a["auc_std"] ** 2 + b["auc_std"] ** 2) / 2))
    assert c["welch_t"] == pytest.approx(c["auc_gap"] / np.sqrt(a["auc_std"] ** 2 + b["auc_std"] ** 2))  # n - 1 = 1
    assert "| a - b |" in report.markdown(s, "t")
