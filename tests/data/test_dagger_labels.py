"""scripts/dagger_labels.py: the label measures of docs/results.md ("A second DAgger round")."""

import importlib.util
from pathlib import Path

import h5py
import numpy as np

from tests.train.fixtures import write_synthetic

SPEC = importlib.util.spec_from_file_location("dagger_labels", Path(__file__).parents[2] / "scripts/dagger_labels.py")
dagger_labels = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(dagger_labels)


def test_expert_labels_are_the_next_waypoints_and_shift_exactly(tmp_path):
    path = write_synthetic(tmp_path / "demo.h5", lengths=(12, 9))
    with h5py.File(path, "r") as f:
        actions, pose = f["data/demo_0/actions"][()], f["data/demo_0/obs/pose"][()]
    m = dagger_labels.measures([path])
    assert len(m["reach"]) == 5 + 2  # the steps with 8 commands ahead, as training labels them
    assert np.all(m["shift"] == 0)  # one plan followed step by step
    np.testing.assert_allclose(m["reach"][:5], np.linalg.norm(actions[7:12, :2] - pose[:5, :2], axis=-1))
    np.testing.assert_allclose(m["first"][:5], np.linalg.norm(actions[:5, :2] - pose[:5, :2], axis=-1))


def test_stored_plans_measure_their_disagreement_and_hover(tmp_path):
    path = write_synthetic(tmp_path / "demo.h5", lengths=(10,))
    with h5py.File(path, "a") as f:
        ep = f["data/demo_0"]
        pose = ep["obs/pose"][()]
        plans = np.zeros((10, 8, 4), np.float32)
        plans[:, :, :2] = pose[:, None, :2] + np.arange(8)[None, :, None] * [0.5, 0.0]  # 0.5 m apart along x
        plans[1::2, :, 1] += 2.0  # every other step's plan 2 m to the side: consecutive plans disagree
        ep["plans"] = plans
        del ep["source"]  # every demo file has one (0: the expert flew); here the learner flies every other step
        ep["source"] = np.array([0, 2] * 5, np.uint8)
    m = dagger_labels.measures([path])
    expected = np.linalg.norm(plans[:-1, 1:, :2] - plans[1:, :-1, :2], axis=-1).mean(-1)
    np.testing.assert_allclose(m["shift"], expected)
    assert np.all(m["shift"] > 1.0)  # 2 m to the side, give or take a step
    np.testing.assert_allclose(m["first"], [0.0, 2.0] * 5, atol=1e-6)  # the even steps' plans start at the pose
    text = dagger_labels.line(m)
    assert "10 steps" in text and "> 1 m on 100 %; " in text
    assert "; hover 50 % | learner-flown: " in text and text.endswith("hover 0 %")  # the learner flew the odd ones
