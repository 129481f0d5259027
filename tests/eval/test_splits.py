"""The sealed test split (caveat/eval/splits.py): refused without final=true, recorded with it, and never
flown by a result folder that is not marked final."""

from __future__ import annotations

import json

import pytest

from caveat.config import EvalConfig, compose
from caveat.errors import ConfigError
from caveat.eval.splits import SEALED_FAMILIES, SEALED_LAYOUTS, SEALED_MESHES, check_sealed, sealed_layouts
from tests.conftest import ROOT

SMALL = {"sensors": {"os2": {"columns": 256, "num_points": 64}, "camera": {"width": 32, "height": 24},
                     "forward": {"columns": 48, "rows": 32}}, "workers": 1, "progress": False, "trial_plots": 0}


def test_the_split_is_layouts_100_to_109_of_each_test_family():
    assert list(SEALED_LAYOUTS) == list(range(100, 110))
    assert set(SEALED_FAMILIES) == {"complex_topology_test", "occluded_long_room_test", "building_test"}
    c = compose(EvalConfig, SMALL, {"env": {"family": "complex_topology_test"}, "first_layout": 98, "layouts": 4})
    assert sealed_layouts(c) == [100, 101]  # a range that reaches into the split counts
    assert sealed_layouts(compose(EvalConfig, SMALL, {"env": {"family": "complex_topology_test"}})) == []
    train_family = compose(EvalConfig, SMALL, {"env": {"family": "complex_topology", "scene_seed": 105}, "layouts": 1})
    assert sealed_layouts(train_family) == []  # the split is the test families' only
    one = compose(EvalConfig, SMALL, {"env": {"family": "occluded_long_room_test", "scene_seed": 105}, "layouts": 1})
    assert sealed_layouts(one) == [105]
    with pytest.raises(ConfigError, match="sealed test split"):
        check_sealed(c)
    check_sealed(compose(EvalConfig, SMALL, {"env": {"family": "complex_topology_test"}, "first_layout": 98,
                                             "layouts": 4, "final": True}))


def test_the_sealed_building_mesh_flies_only_when_final():
    assert SEALED_MESHES == ("lab_building.obj",) and (ROOT / "assets/meshes/lab_building.obj").is_file()
    sealed = {"env": {"family": "mesh", "mesh": {"path": str(ROOT / "assets/meshes/lab_building.obj")}}}
    with pytest.raises(ConfigError, match="lab_building.obj is the sealed test split's building"):
        check_sealed(compose(EvalConfig, SMALL, sealed))
    check_sealed(compose(EvalConfig, SMALL, {**sealed, "final": True}))
    check_sealed(compose(EvalConfig, SMALL, {"env": {"family": "mesh", "mesh": {"path": str(
        ROOT / "assets/meshes/office.obj")}}}))  # the office is a selection mesh


def test_an_evaluation_of_the_split_is_refused_unless_final_and_then_recorded(tmp_path):
    from caveat.eval.run import evaluate

    over = {"env": {"family": "complex_topology_test", "max_steps": 5}, "planner": "random_walk", "layouts": 1,
            "starts": 1, "first_layout": 104, "max_steps": 3, "out_dir": str(tmp_path / "sealed")}
    with pytest.raises(ConfigError, match="sealed test split"):
        evaluate(compose(EvalConfig, SMALL, over))
    assert not (tmp_path / "sealed").exists()  # refused before anything was written
    out, summary = evaluate(compose(EvalConfig, SMALL, {**over, "final": True}))
    assert summary["final"] is True and json.loads((out / "summary.json").read_text())["final"] is True
    assert summary["variants"]["random_walk"]["per_trial"][0]["scene_seed"] == 104


def test_no_result_folder_flew_the_sealed_split_without_being_marked_final():
    """Mutation caught: a folder of docs/results whose trials fly a sealed layout without "final": true."""
    checked = 0
    for path in sorted((ROOT / "docs" / "results").glob("*/summary.json")):
        s = json.loads(path.read_text())
        assert s.get("mesh") not in SEALED_MESHES or s.get("final") is True, path.parent.name
        if s.get("env") not in SEALED_FAMILIES:
            continue
        seeds = {t["scene_seed"] for v in s["variants"].values() for t in v.get("per_trial", [])}
        checked += 1
        assert not (seeds & set(SEALED_LAYOUTS)) or s.get("final") is True, path.parent.name
    assert checked >= 20  # the test families' folders were read
