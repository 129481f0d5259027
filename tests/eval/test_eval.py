import json
import math

import numpy as np
import pytest
import scipy.stats
from omegaconf import OmegaConf

from caveat.config import CollectConfig, EvalConfig
from caveat.errors import DataNotFoundError
from caveat.eval import report
from caveat.eval.exploration import run_trial
from caveat.eval.metrics import auc, distance_to, on_grid
from caveat.eval.run import variants
from caveat.expert.collect import regenerate
from tests.conftest import ROOT, examples, run_module
from tests.train.fixtures import tiny_model_args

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


def synthetic_trial(i, cov, layout=0, steps=2):
    return {"index": i, "seed": i, "layout": layout, "start_index": i, "scene_seed": layout, "start": [0, 0, 1, 0],
            "distance": [0.0, 2.0, 4.0], "coverage": [0.0, cov, cov], "collisions": 0, "fallbacks": i,
            "steps": steps, "reason": "step_cap", "plan_ms_mean": 1.0, "plan_ms_median": 1.0}


def test_summary_statistics_per_variant_use_sample_std_and_count_unreached_trials():
    trials = [synthetic_trial(i, cov, layout=i % 2) for i, cov in enumerate([60.0, 90.0, 85.0])]
    s = report.summarize({"a": trials}, max_distance=4.0, grid_step=1.0, cap=4.0)["variants"]["a"]
    np.testing.assert_allclose(s["coverage_mean"], [0, 0, 235 / 3, 235 / 3, 235 / 3])  # reached by each distance
    np.testing.assert_allclose(s["coverage_std"][2], np.std([60, 90, 85], ddof=1))  # ddof 1 everywhere
    assert s["final_coverage_std"] == pytest.approx(np.std([60, 90, 85], ddof=1))
    assert s["auc_std"] == pytest.approx(np.std(s["auc_per_trial"], ddof=1))
    half = 4.302653 * np.std([60, 90, 85], ddof=1) / np.sqrt(3)  # t(0.975, 2) * s / sqrt(n)
    assert s["coverage_ci95"][2] == pytest.approx(half, rel=1e-5)
    assert s["fallbacks"] == 3 and s["distance_grid"] == [0, 1, 2, 3, 4]
    # d80: 2 of 3 trials reach it (not an average over those two); the mean curve (78.3 %) never does
    assert s["reached_80"] == 2 and s["reached_80_fraction"] == pytest.approx(2 / 3)
    assert s["mean_curve_distance_to_80"] is None and s["median_trial_distance_to_80"] == pytest.approx(2.0)
    assert report.curve_distance_to(np.asarray(s["coverage_mean"]), np.arange(5.0), 70.0) == 2.0
    assert s["median_trial_distance_to_90"] is None  # only one of three trials got there
    assert s["auc"] == pytest.approx(np.mean([np.trapezoid([0, 0, c, c, c]) / 4 for c in (60, 90, 85)]))
    assert s["per_layout"]["0"] == {"trials": 2, "auc": pytest.approx(np.mean(s["auc_per_trial"][::2])),
                                    "final_coverage": pytest.approx(72.5)}
    assert "| 0 (2 starts) |" in report.markdown({"auc_cap_m": 4.0, "variants": {"a": s}}, "t")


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
    trial = run_trial(config(EvalConfig, planner="expert", seed=3, max_steps=30, min_steps=1000, stall_steps=1000,
                             stall_distance=1e6, layout_seeds="trial"), 1)  # the layout from the seed, as collected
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
    # the tiny model: this test is the command line's plumbing (model=small trains in the demo's test)
    stdout = run_module("-m", "caveat.train", "train=quick", "progress=false", *tiny_model_args(), cwd=tmp_path)
    assert "demo files (1): data/demos/two_rooms.h5" in stdout
    stdout = run_module("-m", "caveat.eval", "env=two_rooms", "ablation=baselines", "trials=2",
                  "max_steps=6", "trial_plots=1", "out_dir=ev", "progress=false", *small, cwd=tmp_path)
    assert "checkpoint: runs/" in stdout  # the latest run's last checkpoint, named
    ev = tmp_path / "ev"
    summary = json.loads((ev / "summary.json").read_text())
    assert set(summary["variants"]) == {"caveat", "expert", "random_walk"}
    for name, v in summary["variants"].items():
        assert v["trials"] == 2 and len(v["coverage_mean"]) == len(v["distance_grid"])
        assert 0 < v["auc"] <= 100 and v["collisions"] == 0, name
        assert [t["seed"] for t in v["per_trial"]] == [t["seed"] for t in summary["variants"]["expert"]["per_trial"]]
        for t in v["per_trial"]:  # the flown path, for caveat.eval.paths
            assert len(t["poses"]) == len(t["distance"]) == t["steps"] + 1 and len(t["poses"][0]) == 4
            assert t["poses"][0][:3] == pytest.approx(t["start"][:3], abs=1e-3)
    assert summary["variants"]["caveat"]["plan_ms"] > 0
    from caveat.eval.paths import compare_groups

    paths = compare_groups([[f"{ev}:expert"], [f"{ev}:random_walk"]])
    assert paths["pairs"][0]["gain_per_m"]["n"] == 2 and all(g["length"] > 0 for g in paths["groups"])
    assert "| caveat |" in (ev / "summary.md").read_text()
    assert (ev / "coverage_vs_distance.png").stat().st_size > 10_000
    assert len(list((ev / "trajectories").glob("*.png"))) == 3

    # Hydra multirun: a training sweep, then an evaluation sweep over its runs (caveat/common/sweep.py)
    stdout = run_module("-m", "caveat.train", "-m", "train=quick", "train.max_steps=3,6", "progress=false",
                        "hydra.sweep.dir=sw_train", *tiny_model_args(), cwd=tmp_path)
    rows = json.loads((tmp_path / "sw_train" / "sweep_summary.json").read_text())
    assert [(r["job"], r["overrides"], r["step"]) for r in rows] == [(0, "train.max_steps=3", 3),
                                                                       (1, "train.max_steps=6", 6)]
    assert all(np.isfinite(r["train/loss"]) and r["train/loss"] > 0 for r in rows)
    for job in (0, 1):  # each job trained into its own folder
        assert sorted(p.name for p in (tmp_path / "sw_train" / str(job) / "checkpoints").glob("*.pt"))[-1] == \
            f"step_{3 * (job + 1):08d}.pt"
    assert "| 1 | train.max_steps=6 |" in stdout
    stdout = run_module("-m", "caveat.eval", "-m", "env=two_rooms", "planner=caveat", "trials=1", "max_steps=4",
                        "trial_plots=0", "progress=false", "checkpoint=sw_train/0,nowhere,sw_train/1",
                        "hydra.sweep.dir=sw_eval", *small, cwd=tmp_path, status=2)  # a job failed: status 2
    rows = json.loads((tmp_path / "sw_eval" / "sweep_summary.json").read_text())
    assert [(r["overrides"], r.get("variant"), r.get("trials")) for r in rows] == [
        ("checkpoint=sw_train/0", "caveat", 1), ("checkpoint=nowhere", None, None),
        ("checkpoint=sw_train/1", "caveat", 1)]
    assert "nowhere" in rows[1]["error"]  # a bad job fails alone, with its message; the sweep goes on
    rows = [rows[0], rows[2]]
    for job, r in zip((0, 2), rows, strict=True):
        ran = json.loads((tmp_path / "sw_eval" / str(job) / "summary.json").read_text())
        assert r["auc"] == ran["variants"]["caveat"]["auc"] and 0 < r["auc"] <= 100 and r["collisions"] == 0
    assert "Every job: env=two_rooms planner=caveat" in (tmp_path / "sw_eval" / "sweep_summary.md").read_text()


@pytest.mark.xdist_group("ray")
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


def test_paired_comparison_equals_scipy_and_a_known_answer():
    from scipy import stats

    rng = np.random.default_rng(1)
    b = rng.uniform(30, 70, 20)
    diff = np.r_[np.full(10, 1.5), np.full(10, 0.5)]  # mean difference exactly 1.0
    a = b + diff
    c = report.paired(a, b)
    assert c["mean_diff"] == pytest.approx(1.0) and (c["won"], c["lost"], c["tied"]) == (20, 0, 0)
    t_by_hand = 1.0 / (np.std(diff, ddof=1) / np.sqrt(20))
    assert c["t"] == pytest.approx(t_by_hand) and c["t_p"] == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert c["wilcoxon_p"] == pytest.approx(stats.wilcoxon(a, b).pvalue)
    ref = stats.bootstrap((a, b), lambda x, y, axis=-1: np.mean(x - y, axis=axis), paired=True, vectorized=True,
                          n_resamples=9999, method="BCa", random_state=np.random.default_rng(0)).confidence_interval
    assert c["ci95"] == pytest.approx([ref.low, ref.high]) and 0.5 <= c["ci95"][0] < 1.0 < c["ci95"][1] <= 1.5
    same = report.paired(b, b)
    assert same["wilcoxon_p"] == 1.0 and same["tied"] == 20 and same["ci95"] == [0.0, 0.0]


def test_the_cluster_bootstrap_against_independent_references():
    """The layout (cluster) bootstrap: (1) one start per layout is the ordinary percentile bootstrap of
    the trials (scipy.stats.bootstrap, within Monte Carlo error); (2) starts that agree within each
    layout make it the bootstrap of the layout means; (3) layouts that differ while their starts agree
    widen it against the trial bootstrap, which treats the 4 starts as independent; (4) it is seeded.
    Mutation caught: resampling starts across layouts (a trial bootstrap) fails (3)."""
    from scipy import stats

    rng = np.random.default_rng(4)
    diff = rng.normal(2.0, 3.0, 40)
    ref = stats.bootstrap((diff,), np.mean, n_resamples=9999, method="percentile",
                          random_state=np.random.default_rng(1)).confidence_interval
    lo, hi = report.cluster_bootstrap_ci(diff, list(range(40)))
    assert abs(lo - ref.low) < 0.15 and abs(hi - ref.high) < 0.15  # MC error of 9999 resamples
    layout_effect = rng.normal(0.0, 4.0, 10)
    same_within = np.repeat(layout_effect, 4)  # 10 layouts x 4 starts that agree
    clusters = np.repeat(np.arange(10), 4).tolist()
    lo, hi = report.cluster_bootstrap_ci(same_within, clusters)
    ref = stats.bootstrap((layout_effect,), np.mean, n_resamples=9999, method="percentile",
                          random_state=np.random.default_rng(2)).confidence_interval
    assert abs(lo - ref.low) < 0.15 and abs(hi - ref.high) < 0.15
    noisy = same_within + rng.normal(0.0, 0.5, 40)
    cluster = report.paired(noisy + 50, np.full(40, 50.0), clusters=clusters)
    trials = report.paired(noisy + 50, np.full(40, 50.0))
    assert cluster["ci"] == "cluster" and cluster["layouts"] == 10 and "ci" not in trials
    width = cluster["ci95"][1] - cluster["ci95"][0]
    assert width > 1.6 * (trials["ci95"][1] - trials["ci95"][0])  # about 2 = sqrt(4 starts) here
    assert cluster == report.paired(noisy + 50, np.full(40, 50.0), clusters=clusters)  # seeded
    uneven = report.cluster_bootstrap_ci(noisy[:-1], clusters[:-1])  # a layout with 3 starts: the general path
    assert uneven[0] < noisy[:-1].mean() < uneven[1]
    assert report.paired([1.0, 2.0, 3.0], [0.0, 1.0, 2.0], clusters=[0, 0, 1])["ci95"] == [1.0, 1.0]
    with pytest.raises(ValueError, match="2 cluster labels for 3 trials"):
        report.paired([1.0, 2.0, 3.0], [0.0, 1.5, 2.0], clusters=[0, 1])


def test_holm_against_statsmodels_and_a_known_answer():
    from statsmodels.stats.multitest import multipletests

    assert report.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])  # by hand
    assert report.holm([0.5, None, 0.01]) == [pytest.approx(0.5), None, pytest.approx(0.02)]
    rng = np.random.default_rng(0)
    for k in (1, 2, 5, 12):
        p = rng.uniform(0, 0.2, k).tolist()
        np.testing.assert_allclose(report.holm(p), multipletests(p, method="holm")[1])


def test_candidates_against_one_reference_are_holm_adjusted(tmp_path, capsys):
    def folder(name, covs):
        trials = [{**synthetic_trial(i, cov), "scene_seed": i // 2} for i, cov in enumerate(covs)]
        s = report.summarize({"caveat": trials}, 4.0, 1.0, 4.0)
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(s))
        return str(tmp_path / name)

    ref = folder("ref", [50.0, 55.0, 60.0, 65.0, 40.0, 45.0])
    cands = [folder("c1", [60.0, 60.0, 70.0, 75.0, 50.0, 52.0]), folder("c2", [49.0, 56.0, 61.0, 64.0, 41.0, 44.0])]
    rows = report.against_reference(ref, cands)
    singles = [report.pair_runs(c, ref) for c in cands]
    assert [r["layouts"] for r in rows] == [3, 3] and rows[0]["ci95"] == singles[0]["ci95"]
    assert [r["t_p_holm"] for r in rows] == pytest.approx(report.holm([s["t_p"] for s in singles]))
    assert rows[0]["t_p_holm"] >= rows[0]["t_p"]
    assert report.main(["--against", ref, *cands]) == 0
    out = capsys.readouterr().out
    assert "Holm over 2 candidates" in out and out.count("(Holm ") == 4
    s = json.loads((tmp_path / "c1" / "summary.json").read_text())
    assert s["ci"] == "cluster"  # a new evaluation records how its comparisons resample


def test_comparisons_pair_the_trials_by_index():
    a = [synthetic_trial(i, cov) for i, cov in enumerate([80.0, 90.0, 70.0])]
    b = [synthetic_trial(i, cov) for i, cov in enumerate([40.0, 95.0, 60.0])]
    s = report.summarize({"a": a, "b": b[::-1]}, 4.0, 1.0, 4.0)  # order of the trials must not matter
    (c,) = s["comparisons"]
    assert c["against"] == "b" and (c["won"], c["lost"]) == (2, 1)
    assert c["mean_diff"] == pytest.approx(s["variants"]["a"]["auc"] - s["variants"]["b"]["auc"])
    md = report.markdown(s, "t")
    assert "| a - b |" in md and "won / lost / tied" in md and "Welch" not in md


def test_the_summary_names_planner_settings_beyond_the_defaults():
    from dataclasses import asdict

    from caveat.config import PlannerConfig

    s = report.summarize({"a": [synthetic_trial(i, c) for i, c in enumerate([80.0, 60.0])]}, 4.0, 1.0, 4.0)
    plain = json.loads(json.dumps(asdict(PlannerConfig())))
    changed = {**plain, "trail_masked": True, "guidance": {**plain["guidance"], "d_min": 0.4}}
    changed.pop("history")  # a key an older summary lacks is not a change
    assert "beyond the defaults" not in report.markdown({**s, "inference": {"a": plain}}, "t")
    assert "beyond the defaults" not in report.markdown(s, "t")  # summaries from before the record
    md = report.markdown({**s, "inference": {"a": changed}}, "t")
    assert "Planner settings beyond the defaults (inference.*): a: guidance.d_min=0.4, trail_masked=true" in md


def test_two_evaluation_folders_pair_only_the_trials_they_share(tmp_path, capsys):

    def folder(name, covs, start=(0, 0, 1, 0)):
        trials = [{**synthetic_trial(i, cov), "start": list(start)} for i, cov in enumerate(covs)]
        s = report.summarize({"caveat": trials, "other": trials}, 4.0, 1.0, 4.0)
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(s))
        return s["variants"]["caveat"]["auc_per_trial"]

    a, b = folder("a", [80.0, 90.0, 70.0]), folder("b", [40.0, 95.0, 60.0])
    r = report.pair_runs(str(tmp_path / "a"), str(tmp_path / "b:other"), ci="trials")
    assert r == report.paired(a, b) and (r["won"], r["lost"]) == (2, 1)
    assert report.main(["--pair", str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    assert "over 3 paired trials" in capsys.readouterr().out
    folder("elsewhere", [50.0, 50.0, 50.0], start=(5, 5, 1, 0))  # another environment: other starts
    # a second environment (other starts), pooled with the first: folder k of one side pairs with folder k
    c, d = folder("c", [10.0, 20.0], start=(2, 2, 1, 0)), folder("d", [30.0, 10.0], start=(2, 2, 1, 0))
    A, B, C, D = (str(tmp_path / n) for n in ("a", "b:other", "c", "d"))
    pooled = report.pair_runs([A, C], [B, D], ci="trials")
    assert pooled == report.paired(a + c, b + d) and pooled["n"] == 5
    assert report.pair_runs([C, A], [D, B], ci="trials") == pooled  # the order the pairs are listed in does not matter
    with pytest.raises(DataNotFoundError, match="share no trial"):  # a with d: other environments
        report.pair_runs([A, C], [D, B])
    assert report.main(["--pair", f"{A},{C}", f"{tmp_path / 'b'},{D}"]) == 0
    assert "over 5 paired trials" in capsys.readouterr().out
    with pytest.raises(DataNotFoundError, match="A lists 2 evaluation folders and B lists 1"):
        report.pair_runs([A, C], [B])
    with pytest.raises(DataNotFoundError, match="empty evaluation folder name"):
        report.pair_runs(f"{A},".split(","), f"{B},".split(","))  # what --pair makes of a trailing comma
    with pytest.raises(DataNotFoundError, match="listed twice"):
        report.pair_runs([A, A], [B, D])
    assert report.pair_runs(A, [B]) == report.pair_runs(A, B)  # one folder, as a string or a list
    with pytest.raises(DataNotFoundError, match="share no trial"):
        report.pair_runs(str(tmp_path / "a"), str(tmp_path / "elsewhere"))
    with pytest.raises(DataNotFoundError, match="no variant 'expert'"):
        report.pair_runs(str(tmp_path / "a:expert"), str(tmp_path / "b"))
    # DIR1+DIR2: each trial's AUC averaged over the folders (e.g. two training seeds of one recipe)
    e = folder("e", [60.0, 70.0, 90.0])
    E = str(tmp_path / "e")
    mean_ae = [(x + y) / 2 for x, y in zip(a, e, strict=True)]
    assert report.pair_runs(f"{A}+{E}", B, ci="trials") == report.paired(mean_ae, b)
    pooled_ae = report.pair_runs([f"{E}+{A}", C], [B, D], ci="trials")  # order-free, pooled
    assert pooled_ae == report.paired(mean_ae + c, b + d)  # order-free, pooled
    assert report.main(["--pair", f"{A}+{E},{C}", f"{B},{D}"]) == 0
    assert "over 5 paired trials" in capsys.readouterr().out
    with pytest.raises(DataNotFoundError, match="does not fly the trials of"):
        report.pair_runs(f"{A}+{C}", B)  # other starts: no trial-by-trial mean
    with pytest.raises(DataNotFoundError, match="listed twice"):
        report.pair_runs(f"{A}+{A}", B)
    with pytest.raises(DataNotFoundError, match="empty evaluation folder name"):
        report.pair_runs(f"{A}+", B)
    assert report.pool_runs([[f"{A}+{E}"]])["means"] == [pytest.approx(np.mean(mean_ae))]


def test_the_stall_rule_never_fires_while_coverage_grows_within_its_window():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from caveat.eval.exploration import stalled

    c = config(EvalConfig)

    @settings(max_examples=examples(300))  # the profile (tests/conftest.py) is seeded, no deadline
    @given(st.lists(st.tuples(st.floats(0, 0.6), st.floats(0, 1.0), st.floats(-0.5, 0.5)), min_size=1, max_size=250))
    def check(steps):
        dist, cov, pos = [0.0], [0.0], [[0.0, 0.0, 1.2]]
        for k, (dd, dc, dx) in enumerate(steps):
            dist.append(dist[-1] + dd)
            cov.append(cov[-1] + (c.stall_gain if k % 20 == 0 else dc * 0.01))  # a gain every 20 steps
            pos.append([pos[-1][0] + dx, 0.0, 1.2])  # wandering back and forth
            assert not stalled(dist, cov, pos, c)  # every window of >= 20 steps grew by >= stall_gain

    check()
    # a hovering UAV with no gain stops after stall_steps steps; one flying away is never stopped
    n = c.stall_steps + 1
    assert stalled([0.0] * n, [50.0] * n, [[0, 0, 1.2]] * n, c)
    assert not stalled(list(np.arange(n) * 0.5), [50.0] * n, [[0.5 * k, 0, 1.2] for k in range(n)], c)
    # back and forth over 30 m of flight without coverage: stalled by distance before stall_steps
    m = 61
    dist, pos = list(np.arange(m) * 0.5), [[(k % 2) * 0.5, 0, 1.2] for k in range(m)]
    assert m <= c.stall_steps and stalled(dist, [50.0] * m, pos, c)


def test_protocol_v2_layouts_and_starts_and_the_old_trials_key():
    c = config(EvalConfig, layouts=3, starts=2)
    assert c.n_trials == 6 and [c.layout_of(i) for i in range(6)] == [0, 0, 1, 1, 2, 2]
    old = config(EvalConfig, trials=5)  # protocol v1: N starts on one layout
    assert (old.layouts, old.starts, old.n_trials, old.layout_of(4)) == (1, 5, 5, 0)
    with pytest.raises(ValueError, match="env.scene_seed=3 fixes one layout, but layouts=3"):
        config(EvalConfig, layouts=3, env={"scene_seed": 3})
    assert config(EvalConfig, layouts=1, env={"scene_seed": 3}).layout_of(0) == 3
    assert config(EvalConfig, layout_seeds="trial").layout_of(3) is None
    mesh = config(EvalConfig, env={"family": "mesh", "mesh": {"path": "m.obj"}})
    assert mesh.layouts == 1 and mesh.layout_of(2) == 0


def test_variants_fly_identical_scenes_and_starts(tmp_path):
    from caveat.eval.run import evaluate

    c = config(EvalConfig, layouts=2, starts=2, max_steps=3, trial_plots=0, progress=False, workers=1,
               out_dir=str(tmp_path / "ev"), ablation={"name": "pair", "variants": {
                   "walk": {"planner": "random_walk"}, "walk_again": {"planner": "random_walk", "seed": 0}}})
    _, summary = evaluate(c)
    a, b = (summary["variants"][k]["per_trial"] for k in ("walk", "walk_again"))
    assert [(t["scene_seed"], t["start"]) for t in a] == [(t["scene_seed"], t["start"]) for t in b]
    assert [t["scene_seed"] for t in a] == [0, 0, 1, 1] and a[0]["start"] != a[1]["start"]
    from caveat.sim.registry import load_scene

    fingerprint = {t["scene_seed"]: load_scene(c, t["scene_seed"]).summary() for t in a}
    assert fingerprint[0] != fingerprint[1]  # two layouts, not one
    assert summary["protocol"]["layouts"] == 2 and "| 0 (2 starts) |" in (tmp_path / "ev" / "summary.md").read_text()


@pytest.mark.slow
def test_every_planner_flies_a_mesh_with_the_same_outputs(tmp_path):
    from caveat.eval.run import evaluate
    from caveat.train.trainer import train
    from tests.train.fixtures import tiny_run, write_synthetic

    demo = write_synthetic(tmp_path / "demo.h5")  # 64 points, 24 x 32 images
    run = train(tiny_run([str(demo)], str(tmp_path / "runs")))
    planners = ("caveat", "expert", "nearest_frontier", "random_walk")
    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), {
        "env": {"family": "mesh", "mesh": {"path": str(ROOT / "assets/meshes/office.obj")}},
        "sensors": {"os2": {"columns": 256, "num_points": 64}, "camera": {"width": 32, "height": 24}},
        "starts": 2, "max_steps": 4, "trial_plots": 1, "progress": False, "workers": 1, "checkpoint": str(run),
        "out_dir": str(tmp_path / "ev"),
        "ablation": {"name": "all", "variants": {p: {"planner": p} for p in planners}}}))
    _, summary = evaluate(c)
    assert c.layouts == 1 and list(summary["variants"]) == list(planners)
    for name, v in summary["variants"].items():
        assert v["trials"] == 2 and v["collisions"] == 0 and 550 < v["reference_m3"] < 700, name
        assert [t["start"] for t in v["per_trial"]] == [t["start"] for t in summary["variants"]["caveat"]["per_trial"]]
    assert len(summary["comparisons"]) == 3 and len(list((tmp_path / "ev" / "trajectories").glob("*.png"))) == 4
    import hashlib  # the summary names the exact weights flown, whatever machine-local path they had
    from pathlib import Path

    ckpt = Path(summary["checkpoints"]["caveat"])
    assert ckpt.is_file() and summary["weights_sha256"]["caveat"] == hashlib.sha256(ckpt.read_bytes()).hexdigest()
    assert summary["weights_sha256"]["expert"] is None
    assert list(summary["inference"]) == ["caveat"] and summary["inference"]["caveat"]["guidance"]["d_min"] == 0.5
    assert list(summary["expert"]) == ["expert", "nearest_frontier"]  # the map planners' settings, as flown
    assert summary["expert"]["expert"]["progress_steps"] == c.expert.progress_steps > 0
    assert [summary["expert"][k]["kind"] for k in ("expert", "nearest_frontier")] == ["fuel", "nearest_frontier"]


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_a_single_trial_runs_in_this_process_and_flies_as_in_a_worker(tmp_path):
    """With one trial and workers=2 the evaluation spawns no pool (caveat/common/parallel.py). The trial runs
    here with a worker's single torch thread, and flies exactly as trial 0 of a two-trial evaluation,
    which the pool's workers fly; the process keeps its own thread count."""
    import torch

    from caveat.eval import run as ev_run
    from caveat.train.trainer import train
    from tests.train.fixtures import tiny_run, write_synthetic

    run = train(tiny_run([str(write_synthetic(tmp_path / "demo.h5"))], str(tmp_path / "runs")))
    small = {"sensors": {"os2": {"columns": 256, "num_points": 64}, "camera": {"width": 32, "height": 24}},
             "planner": "caveat", "max_steps": 5, "trial_plots": 0, "progress": False, "workers": 2,
             "checkpoint": str(run)}

    threads = torch.get_num_threads()
    torch.set_num_threads(2)  # not a worker's 1, so that the restore below is seen
    trials = {}
    try:
        for n in (2, 1):
            ev_run._POLICIES.clear()
            _, summary = ev_run.evaluate(config(EvalConfig, **small, trials=n, out_dir=str(tmp_path / f"ev{n}")))
            trials[n] = summary["variants"]["caveat"]["per_trial"]
            assert torch.get_num_threads() == 2
            assert len(ev_run._POLICIES) == (n == 1)  # the policy was loaded here only for the single trial
    finally:
        torch.set_num_threads(threads)
    assert len(trials[2]) == 2 and len(trials[1]) == 1
    assert trials[1][0]["seed"] == trials[2][0]["seed"] and trials[1][0]["steps"] == 5
    for key in ("coverage", "distance", "fallbacks"):  # the distance flown per step: the same waypoints
        assert trials[1][0][key] == trials[2][0][key], key


def test_pooling_evaluation_folders_gives_each_groups_mean_and_their_spread(tmp_path, capsys):

    def folder(name, covs, start=(0, 0, 1, 0)):
        trials = [{**synthetic_trial(i, cov), "start": list(start)} for i, cov in enumerate(covs)]
        s = report.summarize({"caveat": trials}, 4.0, 1.0, 4.0)
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(json.dumps(s))
        return s["variants"]["caveat"]["auc_per_trial"]

    # two seeds of one recipe, each flown in two environments (other starts)
    s0 = folder("s0_a", [80.0, 90.0, 70.0]) + folder("s0_b", [10.0, 20.0], start=(2, 2, 1, 0))
    s1 = folder("s1_a", [40.0, 95.0, 60.0]) + folder("s1_b", [30.0, 10.0], start=(2, 2, 1, 0))
    P = lambda *names: [str(tmp_path / n) for n in names]  # noqa: E731
    r = report.pool_runs([P("s0_a", "s0_b"), P("s1_b", "s1_a")])  # the order of the folders does not matter
    m0, m1 = float(np.mean(s0)), float(np.mean(s1))
    assert r["trials"] == 5 and r["means"] == pytest.approx([m0, m1])
    assert r["mean"] == pytest.approx((m0 + m1) / 2) and r["std"] == pytest.approx(abs(m0 - m1) / np.sqrt(2))
    assert (r["min"], r["max"]) == (pytest.approx(min(m0, m1)), pytest.approx(max(m0, m1)))
    # trial by trial (aligned by seed, scene and start, not by the order the folders are listed in)
    (agree,) = r["agreement"]
    d = np.abs(np.array(s0) - np.array(s1))
    assert agree["groups"] == (0, 1) and agree["mean_abs_diff"] == pytest.approx(d.mean())
    assert agree["max_abs_diff"] == pytest.approx(d.max()) and d.max() > 0
    assert agree["corr"] == pytest.approx(scipy.stats.pearsonr(s0, s1)[0])
    assert report.pool_runs([P("s0_a", "s0_b")])["std"] == 0.0  # one group: no spread
    folder("flat_a", [50.0, 50.0, 50.0])
    folder("flat_b", [50.0, 50.0], start=(2, 2, 1, 0))
    three = report.pool_runs([P("s0_a", "s0_b"), P("s1_a", "s1_b"), P("flat_a", "flat_b")])["agreement"]
    assert [a["groups"] for a in three] == [(0, 1), (0, 2), (1, 2)]
    assert three[1]["corr"] is None and three[1]["mean_abs_diff"] > 0  # one group's AUCs all equal: no correlation
    assert three[2]["corr"] is None and three[0]["corr"] is not None
    folder("z_other_name_a", [40.0, 95.0, 60.0])  # a seed's folders named otherwise: their name order differs
    assert report.pool_runs([P("s0_a", "s0_b"), P("s1_b", "z_other_name_a")])["means"] == pytest.approx([m0, m1])
    assert report.main(["--pool", ",".join(P("s0_a", "s0_b")), ",".join(P("s1_a", "s1_b"))]) == 0
    out = capsys.readouterr().out
    assert f"mean AUC {m0:.1f} over 5 trials" in out and f"range {min(m0, m1):.1f}-{max(m0, m1):.1f}" in out
    assert f"groups 1 and 2, trial by trial: AUC differs by {d.mean():.1f} points on average" in out
    with pytest.raises(DataNotFoundError, match="does not fly the trials"):  # one environment against two
        report.pool_runs([P("s0_a", "s0_b"), P("s1_a")])
    with pytest.raises(DataNotFoundError, match="listed twice"):
        report.pool_runs([P("s0_a", "s0_a")])
    s = json.loads((tmp_path / "s0_a" / "summary.json").read_text())  # one folder, two variants
    s["variants"]["other"] = s["variants"]["caveat"]
    (tmp_path / "s0_a" / "summary.json").write_text(json.dumps(s))
    A0 = str(tmp_path / "s0_a")
    with pytest.raises(DataNotFoundError, match="more than once"):  # its trials would pair by chance
        report.pool_runs([[f"{A0}:caveat", f"{A0}:other"]])
    with pytest.raises(DataNotFoundError, match="empty evaluation folder name"):
        report.pool_runs([[str(tmp_path / "s0_a"), ""]])
    with pytest.raises(DataNotFoundError, match="no evaluation folder to pool"):
        report.pool_runs([])
    with pytest.raises(SystemExit) as e:
        report.main(["--help"])
    assert e.value.code == 0 and "--pool" in capsys.readouterr().out


def test_coverage_at_the_papers_distances_is_the_mean_curve_with_its_ci(tmp_path, capsys):
    trials = [synthetic_trial(i, cov) for i, cov in enumerate([60.0, 90.0, 85.0])]  # 0, cov at 2 m, held
    s = report.summarize({"a": trials}, max_distance=4.0, grid_step=1.0, cap=4.0)
    at = report.coverage_at(s, [1.0, 2.0, 10.0])["a"]
    assert [m for m, _ in at] == pytest.approx([0.0, 235 / 3, 235 / 3])  # held after the trial ends
    assert at[1][1] == pytest.approx(4.302653 * np.std([60, 90, 85], ddof=1) / np.sqrt(3), rel=1e-5)
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "summary.json").write_text(json.dumps(s))
    assert report.main(["--at", "2,10", str(tmp_path / "e")]) == 0
    assert "a: 78.3 +- " in capsys.readouterr().out


def test_report_errors_are_one_line_not_tracebacks(tmp_path, capsys):
    """Mutation caught: @user_errors lost from report.main (a folder without summary.json raised)."""
    with pytest.raises(SystemExit) as e:
        report.main(["--at", "40", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "holds no summary.json" in err and "Traceback" not in err


def test_only_a_reviving_map_planner_makes_the_explored_rule_revive():
    """The explored rule's parallel map revives its dormant clusters only for a map-based planner that
    does so itself (expert.revive_dormant): a learned planner's trials keep protocol v2's rule."""
    from caveat.eval.exploration import ExplorationHooks

    def hooks(planner, revive):
        return ExplorationHooks(config(EvalConfig, planner=planner, expert={"revive_dormant": revive})).revives

    assert hooks("expert", True) and hooks("nearest_frontier", True)
    assert not hooks("expert", False) and not hooks("caveat", True) and not hooks("random_walk", True)


@pytest.mark.parametrize("planner", ["expert", "random_walk"])
def test_a_planner_that_reads_no_policy_sensor_skips_them_with_the_same_record(planner, monkeypatch):
    """The expert and the random walk read neither the OS-2 points nor the camera, so their trials
    compute neither (the evaluation's largest saving, docs/benchmarks.md) and record exactly what a
    trial computing both records. Mutations caught: the skip leaking into what a planner reads (a
    different record), or no skip at all (the camera rendered)."""
    from caveat.eval import adapters
    from caveat.sim.world import World

    calls = {"render": 0, "scan_os2": 0}
    for name in calls:
        real = getattr(World, name)

        def counted(self, *args, _real=real, _name=name, **kwargs):
            calls[_name] += 1
            return _real(self, *args, **kwargs)

        monkeypatch.setattr(World, name, counted)
    c = config(EvalConfig, planner=planner, max_steps=20, seed=2)
    skipped = run_trial(c, 0)
    assert calls == {"render": 0, "scan_os2": 0}
    monkeypatch.setattr(adapters.planner_class(planner), "reads", ("points", "image"))
    full = run_trial(c, 0)
    assert calls["render"] == calls["scan_os2"] == full["steps"] + 1  # the reset's observation and every step's
    timing = ("seconds", "plan_ms_mean", "plan_ms_median")
    assert {k: v for k, v in skipped.items() if k not in timing} == {k: v for k, v in full.items() if k not in timing}
    assert adapters.planner_class("caveat").reads == ("points", "image")


def test_a_two_storey_trajectory_is_cut_by_storey_for_its_pictures():
    """Each storey's picture draws the flight between its floor and the next one's; a line through the
    NaNs breaks where the UAV climbed, and every position is on exactly one storey."""
    from caveat.eval.exploration import storey_tracks

    z = np.array([1.0, 1.5, 2.9, 3.1, 4.2, 2.0, 6.5])
    poses = np.stack([np.arange(7.0), np.zeros(7), z, np.zeros(7)], axis=1)
    tracks = storey_tracks(poses, [0.0, 3.0])
    assert len(tracks) == 2 and all(t.shape == (7, 3) for t in tracks)
    on = [~np.isnan(t[:, 0]) for t in tracks]
    assert on[0].tolist() == [True, True, True, False, False, True, False]
    assert np.array_equal(on[0], ~on[1]) and np.array_equal(tracks[1][on[1]], poses[on[1], :3])
    assert len(storey_tracks(poses, [0.0])) == 1 and not np.isnan(storey_tracks(poses, [0.0])[0]).any()


def test_an_interrupted_evaluation_resumes_with_the_same_summary(tmp_path, monkeypatch):
    """Each finished trial is kept in out_dir/partial_trials; the same command after an interruption flies
    only the others (and any kept file cut short), and its summary.json equals an uninterrupted run's
    (timings aside). An evaluation with other settings is refused that folder by name; one whose first
    attempt failed before any trial finished leaves nothing to refuse. Mutations caught: trials not kept,
    kept trials flown again, the identity not checked, an empty first attempt's identity kept."""
    from caveat.errors import ConfigError
    from caveat.eval import run as ev_run
    from caveat.eval.run import evaluate

    def cfg(out, **over):
        settings = {"layouts": 2, "starts": 2, "max_steps": 4, "trial_plots": 0, "progress": False, "workers": 1} | over
        return config(EvalConfig, out_dir=str(tmp_path / out), **settings, ablation={"name": "pair", "variants": {
            "walk": {"planner": "random_walk"}, "walk_seed1": {"planner": "random_walk", "seed": 1}}})

    timing = ("seconds", "plan_ms_mean", "plan_ms_median", "plan_ms")

    def untimed(x):
        if isinstance(x, dict):
            return {k: untimed(v) for k, v in x.items() if k not in timing}
        return [untimed(v) for v in x] if isinstance(x, list) else x

    def written(out):
        return untimed(json.loads((tmp_path / out / "summary.json").read_text()))

    evaluate(cfg("ref"))
    flown, trial = [], ev_run._trial

    def failing_after(n):
        def fly(*job):
            if len(flown) == n:
                raise RuntimeError("interrupted")
            flown.append(job[1:3])
            return trial(*job)
        return fly

    monkeypatch.setattr(ev_run, "_trial", failing_after(0))  # fails before any trial is kept ...
    with pytest.raises(Exception, match="interrupted"):
        evaluate(cfg("ev", max_steps=5))
    assert not (tmp_path / "ev").exists()  # ... and leaves nothing behind to refuse the corrected command
    monkeypatch.setattr(ev_run, "_trial", failing_after(2))
    with pytest.raises(Exception, match="interrupted"):
        evaluate(cfg("ev"))
    partial = tmp_path / "ev" / ev_run.PARTIAL
    kept_files = sorted(partial.glob("*/trial_*.json"))
    assert len(kept_files) == 2 and not (tmp_path / "ev" / "summary.json").exists()
    with pytest.raises(ConfigError, match="another evaluation.*max_steps"):
        evaluate(cfg("ev", max_steps=5))
    kept_files[1].write_text(kept_files[1].read_text()[:40])  # a file the interruption cut short
    flown[:] = []
    monkeypatch.setattr(ev_run, "_trial", failing_after(10**6))
    evaluate(cfg("ev", progress=True))  # the progress bar is not part of a trial's identity
    intact, cut = ((f.parent.name, int(f.stem.split("_")[1])) for f in kept_files)
    assert len(flown) == 8 - 1 and intact not in flown and cut in flown
    assert written("ev") == written("ref")
    assert not partial.exists()


def test_a_resume_takes_settings_added_since_at_their_default_and_removed_ones_that_were_off():
    """The identity of kept trials against today's settings: a key the code gained since counts only away
    from its default, a key it lost only where it was on (caveat.expert.collect.REMOVED_OFF)."""
    from caveat.eval.run import _differences

    stored = {"planner": "expert", "expert.voxel": 0.1, "expert.vp_lift": 0.0}
    now = {"planner": "expert", "expert.voxel": 0.1, "expert.revive_dormant": True}  # a key since, at its default
    assert _differences(stored, now) == []
    assert _differences(stored, now | {"expert.revive_dormant": False}) == ["expert.revive_dormant"]
    assert _differences(stored | {"expert.vp_lift": 0.5}, now) == ["expert.vp_lift"]
    assert _differences(stored, now | {"expert.voxel": 0.2}) == ["expert.voxel"]
