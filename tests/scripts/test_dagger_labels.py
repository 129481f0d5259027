"""docs/studies/v8-second-round/dagger_labels.py: the label measures of docs/studies/v8-second-round.md."""

import importlib.util
from pathlib import Path

import h5py
import numpy as np

from tests.train.fixtures import write_synthetic

ROOT = Path(__file__).resolve().parents[2]  # the repository, wherever pytest runs from
SPEC = importlib.util.spec_from_file_location("dagger_labels", ROOT / "docs/studies/v8-second-round/dagger_labels.py")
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
    """The shift disagreement against numbers derived by hand from the construction.

    Mutation caught: an off-by-one in the script's plan alignment (waypoints 0-6 of a step against 0-6
    of the next, instead of 1-7 against 0-6, loses the 0.5 m along x)."""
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
    # by construction, waypoint j + 1 of step k's plan is pose_k + (0.5 (j + 1), side_k) and waypoint j of
    # step k + 1's is pose_(k+1) + (0.5 j, side_(k+1)), side 2 m on odd steps: every one of the 7 pairs
    # differs by pose_k - pose_(k+1) + (0.5, side_k - side_(k+1)), so that is the mean's value too
    expected = []
    for k in range(9):
        side_k, side_next = 2.0 * (k % 2), 2.0 * ((k + 1) % 2)
        dx = float(pose[k, 0]) - float(pose[k + 1, 0]) + 0.5
        dy = float(pose[k, 1]) - float(pose[k + 1, 1]) + side_k - side_next
        expected.append((dx * dx + dy * dy) ** 0.5)
    assert len(m["shift"]) == 9  # one per consecutive pair of the 10 steps
    np.testing.assert_allclose(m["shift"], expected, rtol=1e-5)
    assert np.all(m["shift"] > 1.0)  # 2 m to the side, give or take a step
    np.testing.assert_allclose(m["first"], [0.0, 2.0] * 5, atol=1e-6)  # the even steps' plans start at the pose
    text = dagger_labels.line(m)
    assert "10 steps" in text and "> 1 m on 100 %; " in text
    assert "; hover 50 % | learner-flown: " in text and text.endswith("hover 0 %")  # the learner flew the odd ones
