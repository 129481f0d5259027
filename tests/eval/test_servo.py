"""Servoing evaluation: test-time camera degradation, the task's configuration, trials, the report,
and the whole servoing pipeline from the command line."""

import json

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from caveat.config import CONFIG_DIR, AugmentConfig, EvalConfig, register_configs, to_object
from caveat.data.augment import fixed
from caveat.eval import servoing
from caveat.eval.run import evaluate, variants
from tests.conftest import run_module
from tests.train.fixtures import tiny_model_args

SMALL = ["sensors.os2.columns=256"]


def _compose(name: str, overrides: list[str]):
    register_configs()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return to_object(compose(config_name=name, overrides=overrides))


def test_task_servoing_selects_scenes_expert_and_folders_in_every_entry_point():
    c = _compose("collect", ["task=servoing"])
    assert (c.task, c.env.family, c.expert.kind, c.env.max_steps) == ("servoing", "servoing", "servoing", 60)
    e = _compose("eval", ["task=servoing"])
    assert (e.env.family, e.env.scene_seed, e.runs_dir, e.max_steps) == ("servoing_test", None, "runs/servoing", 60)
    t = _compose("train", ["task=servoing"])
    assert t.data == ["data/servoing"] and t.runs_dir == "runs/servoing"
    # exploration is unchanged, and an explicit env wins over the task's
    ev = _compose("eval", [])  # protocol v2: layouts x starts of A_test
    assert ev.env.family == "complex_topology_test" and ev.env.scene_seed is None and ev.n_trials == 20
    assert _compose("collect", []).env.family == "four_rooms" and _compose("train", []).data == ["data/demos"]
    assert _compose("eval", ["task=servoing", "env=servoing"]).env.family == "servoing"


def test_eval_config_checks_policies_and_degradations():
    base = OmegaConf.structured(EvalConfig)
    with pytest.raises(ValueError, match="names none of checkpoints"):
        OmegaConf.to_object(OmegaConf.merge(base, {"policy": "augmented"}))
    with pytest.raises(ValueError, match="unknown operations"):
        OmegaConf.to_object(OmegaConf.merge(base, {"degrade": {"fog": 1.0}}))
    with pytest.raises(ValueError, match="evaluates planner caveat or expert"):
        OmegaConf.to_object(OmegaConf.merge(base, {"task": "servoing", "planner": "random_walk"}))


def test_degradation_sweep_variants():
    e = _compose("eval", ["task=servoing", "ablation=degradation"])
    vs = variants(e)
    assert len(vs) == 9 and vs["expert"].planner == "expert"
    assert vs["plain_clean"].policy == "plain" and vs["plain_clean"].degrade == {}
    assert vs["augmented_blur"].degrade == {"gaussian_blur": 2.5} and vs["augmented_blur"].policy == "augmented"
    assert servoing.level_name(vs["plain_noise"].degrade) == "noise 0.1"
    pol = variants(_compose("eval", ["task=servoing", "ablation=policies"]))
    assert {n: (v.planner, v.policy, v.degrade) for n, v in pol.items()} == {
        "expert": ("expert", "", {}), "plain": ("caveat", "plain", {}), "augmented": ("caveat", "augmented", {})}
    # held out: every test-time level is stronger than the training maximum of that operation
    for v in vs.values():
        for op, s in v.degrade.items():
            assert s > getattr(AugmentConfig(), op).strength


def test_degrade_applies_exact_strengths_and_is_identity_without_levels():
    rng = np.random.default_rng(0)
    img = (rng.random((100, 160)) * 255).astype(np.uint8)
    g = torch.Generator().manual_seed(0)
    assert servoing.degrade(img, {}, g) is img
    assert servoing.degrade(img, {"noise": 0.0}, g) is img
    blurred = servoing.degrade(img, {"gaussian_blur": 2.5}, g)
    np.testing.assert_allclose(blurred, fixed(torch.from_numpy(img), "gaussian_blur", 2.5).round().numpy(), atol=1)
    assert blurred.std() < 0.5 * img.std()
    n1 = servoing.degrade(img, {"noise": 0.1}, torch.Generator().manual_seed(3))
    n2 = servoing.degrade(img, {"noise": 0.1}, torch.Generator().manual_seed(3))
    assert np.array_equal(n1, n2)  # seeded
    d = n1.astype(float) - img
    assert 0.08 * 255 < d[(img > 60) & (img < 195)].std() < 0.12 * 255  # std 0.1 of full range (unclipped pixels)


def test_wilson_interval():
    lo, hi = servoing.wilson(8, 10)
    assert lo == pytest.approx(0.490, abs=1e-3) and hi == pytest.approx(0.943, abs=1e-3)
    assert servoing.wilson(0, 5)[0] == 0.0 and servoing.wilson(5, 5)[1] == 1.0


def test_expert_servoing_evaluation_succeeds_and_reports(tmp_path):
    e = _compose("eval", ["task=servoing", "planner=expert", "trials=3", "workers=1", "progress=false",
                          f"out_dir={tmp_path / 'ev'}", "trial_plots=1", *SMALL])
    out, summary = evaluate(e)
    v = summary["variants"]["expert"]
    assert v["trials"] == 3 and v["successes"] == 3 and v["collisions"] == 0 and v["trials_with_loss"] == 0
    assert 0 < v["time_to_success_s"] < 20 and v["reasons"] == {"success": 3}
    seeds = [t["seed"] for t in v["per_trial"]]
    assert len(set(seeds)) == 3 and len({t["scene_seed"] for t in v["per_trial"]}) == 3  # new layout per trial
    assert "| expert | clean | 3/3 (100%)" in (out / "summary.md").read_text()
    for f in ("success.png", "approaches.png", "degradations.png", "trajectories/expert_00.png"):
        assert (out / f).stat().st_size > 5_000, f
    (out / "summary.md").unlink()
    from caveat.eval.report import rerender

    rerender(out)  # python -m caveat.eval.report DIR works on servoing evaluations too
    assert "| expert | clean | 3/3 (100%)" in (out / "summary.md").read_text()


@pytest.mark.slow
def test_servoing_collect_train_eval_end_to_end(tmp_path):
    run_module("-m", "caveat.expert.collect", "task=servoing", "episodes=3", "seed=0", "progress=false", *SMALL,
         cwd=tmp_path)
    assert (tmp_path / "data/servoing/servoing.h5").is_file()  # the task's demo folder
    for name, extra in (("plain", []), ("augmented", ["train.augment.enabled=true"])):
        stdout = run_module("-m", "caveat.train", "task=servoing", "train=quick", f"run_dir=runs/servoing/{name}",
                      "progress=false", *tiny_model_args(), *extra, cwd=tmp_path)
        assert "demo files (1): data/servoing/servoing.h5" in stdout
    stdout = run_module("-m", "caveat.eval", "task=servoing", "ablation=degradation", "trials=1", "workers=2",
                  "servoing.max_steps=4", "trial_plots=0", "out_dir=ev", "progress=false", *SMALL, cwd=tmp_path)
    assert "runs/servoing/plain" in stdout and "runs/servoing/augmented" in stdout
    summary = json.loads((tmp_path / "ev/summary.json").read_text())
    assert len(summary["variants"]) == 9 and summary["task"] == "servoing"
    for name, v in summary["variants"].items():
        assert v["trials"] == 1 and v["collisions"] == 0 and v["plan_ms"] > 0, name
        assert v["policy"] == ("" if name == "expert" else name.split("_")[0])
        t = v["per_trial"][0]
        assert len(t["views"]) == t["steps"] + 1 <= 5
    same = {v["per_trial"][0]["seed"] for v in summary["variants"].values()}
    assert len(same) == 1  # every variant flies from the same start
    text = (tmp_path / "ev/summary.md").read_text()
    assert "Success rate by camera degradation" in text and "| gaussian_blur 2.5 |" in text


def test_mcnemar_exact_p_values():
    a = [True] * 6 + [False] * 4
    b = [False] * 6 + [False] * 4
    m = servoing.mcnemar(a, b)
    assert (m["a_only"], m["b_only"]) == (6, 0) and m["p"] == pytest.approx(2 / 64)
    assert servoing.mcnemar(a, a)["p"] == 1.0
    m = servoing.mcnemar([True, False, True], [False, True, True])
    assert (m["a_only"], m["b_only"], m["p"]) == (1, 1, 1.0)
