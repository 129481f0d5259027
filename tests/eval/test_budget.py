"""Trial budgets: the room families keep 400 steps / 200 m, the building families scale with the scene."""

import math

import numpy as np
import pytest
from omegaconf import OmegaConf

from caveat.config import EvalConfig
from caveat.errors import ConfigError
from caveat.eval import report
from caveat.eval.budget import METRES_PER_M2, rule_of, scene_caps, trial_budget
from caveat.eval.exploration import run_trial
from caveat.sim.registry import names, register_family
from tests.conftest import BUILDING_FAMILIES, FAMILIES, ROOT


def config(**over):
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), over))


def test_scene_caps_scale_with_the_floor_area_and_keep_the_fixed_floor():
    assert scene_caps(100.0) == (600, 200.0)  # a room cluster: the protocol's distance
    assert scene_caps(200.0 / METRES_PER_M2) == (600, 200.0)
    assert scene_caps(850.0) == (1530, 510.0)  # 0.6 m per m2, rounded up to 10 m; 1.5 x 2 steps per metre
    assert scene_caps(851.0) == (1560, 520.0)
    assert scene_caps(850.0, max_steps=100, max_distance=50.0) == (1530, 510.0)


def test_the_floor_area_counts_each_storey_once_whatever_its_height():
    from caveat.geometry.voxel import VoxelGrid
    from caveat.sim.coverage import CoverageReference

    grid = VoxelGrid.covering(np.zeros(3), np.array([2.0, 1.0, 6.0]), 0.5)  # 4 x 2 x 12 voxels
    mask = np.zeros(grid.shape, bool)
    mask[:, :, 1:4] = True  # the ground storey's band, 0.5-2.0 m: 8 cells of 0.25 m2
    mask[:2, :, 7:10] = True  # half of it again on a storey at 3.0 m
    ref = CoverageReference(grid, mask, mask, None)
    assert ref.floor_area([0.0], (0.5, 2.0)) == pytest.approx(2.0)
    assert ref.floor_area([0.0, 3.0], (0.5, 2.0)) == pytest.approx(3.0)
    mask[:2, :, 4:7] = True  # the air between the storeys adds volume, not floor
    assert ref.floor_area([0.0, 3.0], (0.5, 2.0)) == pytest.approx(3.0)
    assert ref.floor_area([0.0, 3.0], None) == pytest.approx(2.0)  # the whole box: one footprint


@pytest.mark.parametrize("family", FAMILIES + names("mesh"))
def test_room_families_and_meshes_keep_the_fixed_budget_by_default(family):
    env = {"family": family, **({"mesh": {"path": str(ROOT / "assets/meshes/office.obj")}} if family == "mesh" else {})}
    c = config(env=env)
    assert rule_of(c) == "fixed"
    b = trial_budget(c, 5000.0)  # however large the scene
    assert (b.max_steps, b.max_distance) == (400, 200.0)
    assert (b.stall_steps, b.stall_distance) == (100, 30.0)  # the protocol's stall window
    assert trial_budget(config(env=env, budget="scene"), 5000.0).max_distance == 3000.0


@pytest.mark.parametrize("family", BUILDING_FAMILIES)
def test_building_families_budget_from_their_scene_unless_fixed(family):
    assert rule_of(config(env={"family": family})) == "scene"
    assert trial_budget(config(env={"family": family}), 850.0).max_distance == 510.0
    b = trial_budget(config(env={"family": family}, budget="fixed"), 850.0)
    assert (b.max_steps, b.max_distance, b.rule) == (400, 200.0, "fixed")


def test_the_stall_window_scales_with_a_scene_budgets_caps():
    """docs/studies/surface-frontiers.md: a 30 m window cut a building tour that turned back once."""
    b = trial_budget(config(env={"family": "building_2f_test"}), 2082.0)
    assert (b.max_steps, b.max_distance) == (3750, 1250.0)
    assert b.stall_distance == pytest.approx(30.0 * 1250.0 / 200.0) and b.stall_steps == 938  # ceil(100 * 3750 / 400)
    room = trial_budget(config(env={"family": "building"}, budget="scene"), 100.0)  # the floor: 200 m
    assert (room.max_distance, room.stall_distance) == (200.0, 30.0) and room.stall_steps == 150  # 600 steps


def test_a_scene_trials_own_stall_window_decides_a_stall():
    from caveat.eval.exploration import stalled

    c = config()
    n = 60  # a 30 m round trip (15 m down a corridor and back) in 0.5 m steps, no coverage gained
    out_and_back = [[0.5 * k if k <= n // 2 else 0.5 * (n - k), 0.0, 1.2] for k in range(n + 1)]
    dist = [0.5 * k for k in range(n + 1)]
    assert stalled(dist, [50.0] * (n + 1), out_and_back, c)  # the protocol's 30 m window
    assert not stalled(dist, [50.0] * (n + 1), out_and_back, c, 207.0, 1035)  # a building's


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
    steps, distance = scene_caps(t["floor_m2"], 4, 200.0)
    assert t["floor_m2"] == pytest.approx(t["reference_m3"] / 1.5, rel=0.1)  # one storey: about volume / band
    assert (t["max_steps"], t["max_distance"]) == (steps, distance) and distance > 200.0
    assert t["steps"] == steps and t["reason"] == "step_cap"
    assert (t["stall_steps"], t["stall_distance"]) == (math.ceil(100 * steps / 4), 30.0 * distance / 200.0)
    fixed = run_trial(config(env={"family": "building"}, max_steps=4, budget="fixed", **small), 0)
    assert fixed["steps"] == 4  # as before budgets: no caps or window in the record
    assert not {"max_steps", "max_distance", "stall_steps", "stall_distance"} & set(fixed)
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
    assert v["per_trial"][0]["stall_distance"] == t["stall_distance"]  # summary.json keeps the window
    assert "AUC to its own cap" in report.markdown(s, "building")
    assert "budget" not in report.summarize({"a": [fixed]}, 200.0, 1.0, 200.0)
