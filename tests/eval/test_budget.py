"""Trial budgets: the room families keep 400 steps / 200 m, the building families scale with the scene."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from caveat.config import EvalConfig
from caveat.errors import ConfigError
from caveat.eval import report
from caveat.eval.budget import METRES_PER_M3, rule_of, scene_caps, trial_budget
from caveat.eval.exploration import run_trial
from caveat.sim.registry import names, register_family
from tests.conftest import BUILDING_FAMILIES, FAMILIES, ROOT


def config(**over):
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), over))


def test_scene_caps_scale_with_the_reference_and_keep_the_fixed_floor():
    assert scene_caps(100.0) == (400, 200.0)  # a room cluster: the protocol's budget
    assert scene_caps(200.0 / METRES_PER_M3) == (400, 200.0)
    assert scene_caps(1300.0) == (1040, 520.0)  # 0.4 m per m3, rounded up to 10 m; 2 steps per metre
    assert scene_caps(1301.0) == (1060, 530.0)
    assert scene_caps(1300.0, max_steps=100, max_distance=50.0) == (1040, 520.0)


@pytest.mark.parametrize("family", FAMILIES + names("mesh"))
def test_room_families_and_meshes_keep_the_fixed_budget_by_default(family):
    env = {"family": family, **({"mesh": {"path": str(ROOT / "assets/meshes/office.obj")}} if family == "mesh" else {})}
    c = config(env=env)
    assert rule_of(c) == "fixed"
    b = trial_budget(c, 5000.0)  # however large the scene
    assert (b.max_steps, b.max_distance) == (400, 200.0)
    assert trial_budget(config(env=env, budget="scene"), 5000.0).max_distance == 2000.0


@pytest.mark.parametrize("family", BUILDING_FAMILIES)
def test_building_families_budget_from_their_scene_unless_fixed(family):
    assert rule_of(config(env={"family": family})) == "scene"
    assert trial_budget(config(env={"family": family}), 1300.0).max_distance == 520.0
    b = trial_budget(config(env={"family": family}, budget="fixed"), 1300.0)
    assert (b.max_steps, b.max_distance, b.rule) == (400, 200.0, "fixed")


def test_a_bad_budget_is_a_clear_error():
    with pytest.raises(ConfigError, match="budget must be auto, fixed or scene"):
        config(budget="huge")
    with pytest.raises(ConfigError, match="family budget must be one of"):
        register_family("nowhere", dict, budget="huge")


def test_a_scene_budget_trial_records_its_caps_and_is_scored_on_its_own_and_the_common_scale():
    small = {"sensors": {"os2": {"columns": 256}, "camera": {"enabled": False}}, "layouts": 1, "starts": 1,
             "planner": "random_walk"}
    # max_steps 4 of 200 m: the building's scene caps keep that ratio, so the trial ends at its own step cap
    c = config(env={"family": "building"}, max_steps=4, **small)
    t = run_trial(c, 0)
    ref = t["reference_m3"]
    steps, distance = scene_caps(ref, 4, 200.0)
    assert (t["max_steps"], t["max_distance"]) == (steps, distance) and distance > 200.0
    assert t["steps"] == steps and t["reason"] == "step_cap"
    fixed = run_trial(config(env={"family": "building"}, max_steps=4, budget="fixed", **small), 0)
    assert "max_steps" not in fixed and "max_distance" not in fixed and fixed["steps"] == 4  # as before budgets
    # scored to its own cap and to the common 200 m
    synthetic = {**t, "distance": [0.0, 100.0, 300.0], "coverage": [10.0, 50.0, 90.0]}
    s = report.summarize({"a": [synthetic]}, 200.0, 1.0, 200.0)
    grid = np.arange(0.0, distance + 1e-9)
    assert s["distance_grid"] == grid.tolist() and s["budget"] == "scene"
    v = s["variants"]["a"]
    curve = np.where(grid < 100, 10.0, np.where(grid < 300, 50.0, 90.0))
    assert v["auc"] == pytest.approx(np.trapezoid(curve, grid) / distance)
    keep = grid <= 200
    assert v["auc_to_cap"] == pytest.approx(np.trapezoid(curve[keep], grid[keep]) / 200.0)
    assert v["max_distance"] == distance and v["per_trial"][0]["max_distance"] == distance
    assert "AUC to its own cap" in report.markdown(s, "building")
    assert "budget" not in report.summarize({"a": [fixed]}, 200.0, 1.0, 200.0)
