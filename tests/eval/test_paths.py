import json

import numpy as np
import pytest

from caveat.errors import DataNotFoundError
from caveat.eval import report
from caveat.eval.paths import compare_groups, path_stats, pooled, split_gap


def line(xs, ys=None):
    """Poses along a polyline (x, y, z=1, yaw=0), its cumulative distance."""
    xs = np.asarray(xs, float)
    ys = np.zeros_like(xs) if ys is None else np.asarray(ys, float)
    poses = np.stack([xs, ys, np.ones_like(xs), np.zeros_like(xs)], 1)
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    return poses, d


def revisits_by_loops(poses, radius, skip):
    """An independent reference: step k revisits when pose k + 1 lies within radius of a pose j < k + 1 - skip."""
    out = []
    for k in range(len(poses) - 1):
        here = poses[k + 1][:2]
        out.append(any(np.hypot(*(here - poses[j][:2])) < radius for j in range(0, k + 1 - skip)))
    return np.array(out)


def test_a_straight_flight_never_revisits_and_an_out_and_back_matches_a_loop_reference():
    poses, d = line(np.arange(0, 20.01, 0.5))
    cov = np.linspace(0, 60, len(d))
    s = path_stats(poses, d, cov, upto=100)
    assert s["revisit_fraction"] == 0 and s["gain_per_m_revisit"] is None
    assert s["length"] == pytest.approx(20.0) and s["m_per_step"] == pytest.approx(0.5)
    assert s["gain_per_m"] == pytest.approx(3.0) and s["turn_deg_per_m"] == pytest.approx(0.0)

    xs = np.concatenate([np.arange(0, 10.01, 0.5), np.arange(9.5, -0.01, -0.5)])  # out 10 m and back
    poses, d = line(xs)
    cov = np.concatenate([np.linspace(0, 50, 21), np.full(20, 50.0)])  # nothing new on the way back
    cov[25:] += 1.0  # one point gained while revisiting
    for skip in (3, 10):
        rev = revisits_by_loops(poses, 1.0, skip)
        s = path_stats(poses, d, cov, upto=100, radius=1.0, skip=skip)
        step = np.diff(d)
        assert s["revisit_fraction"] == pytest.approx(step[rev].sum() / step.sum())
        assert 0 < s["revisit_fraction"] < 0.5  # only the way back, and not its first steps
        gains = np.diff(cov)
        assert s["gain_per_m_revisit"] == pytest.approx(gains[rev].sum() / step[rev].sum())
        assert s["gain_per_m_new"] == pytest.approx(gains[~rev].sum() / step[~rev].sum())
    assert s["turn_deg_per_m"] == pytest.approx(180.0 / 20.0)  # one reversal in 20 m


def test_the_gains_add_up_per_trial_and_pooled_and_the_split_adds_up_to_the_gap():
    rng = np.random.default_rng(0)
    stats = []
    for _ in range(4):
        xy = np.cumsum(rng.normal(0, 0.4, (120, 2)), axis=0)
        poses, d = line(xy[:, 0], xy[:, 1])
        cov = np.cumsum(rng.uniform(0, 0.5, len(d)))
        s = path_stats(poses, d, cov, upto=30.0, skip=10)
        assert s["length"] <= 30.0 + 2.0  # the first 30 m (to the step that crosses them)
        r = s["revisit_fraction"]
        assert 0 < r < 1
        assert s["gain_per_m"] == pytest.approx((1 - r) * s["gain_per_m_new"] + r * s["gain_per_m_revisit"])
        stats.append(s)
    a, b = pooled(stats[:2]), pooled(stats[2:])
    for p in (a, b):
        r = p["revisit_fraction"]
        assert p["gain_per_m"] == pytest.approx((1 - r) * p["gain_per_m_new"] + r * p["gain_per_m_revisit"])
    total = sum(s["gain_per_m"] * s["length"] for s in stats[:2]) / sum(s["length"] for s in stats[:2])
    assert a["gain_per_m"] == pytest.approx(total)
    split = split_gap(a, b)
    assert split["gap"] == pytest.approx(a["gain_per_m"] - b["gain_per_m"])
    assert split["revisits"] + split["gains"] == pytest.approx(split["gap"])
    assert split_gap(a, a) == pytest.approx({"gap": 0.0, "revisits": 0.0, "gains": 0.0})


def test_bad_paths_are_refused():
    poses, d = line([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="one entry per step"):
        path_stats(poses, d, [0.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        path_stats(poses, d, [0.0, np.nan, 1.0])


def trial(i, xs, cov):
    poses, d = line(xs)
    return {"index": i, "seed": i, "layout": 0, "start_index": i, "scene_seed": 0, "start": [0, 0, 1, 0],
            "distance": d.tolist(), "coverage": list(cov), "poses": poses.tolist(), "collisions": 0,
            "fallbacks": 0, "steps": len(xs) - 1, "reason": "step_cap", "plan_ms_mean": 1.0, "plan_ms_median": 1.0}


def test_evaluation_folders_store_poses_and_compare_paths_paired(tmp_path, capsys):
    out_and_back = np.concatenate([np.arange(0, 10.01, 0.5), np.arange(9.5, -0.01, -0.5)])
    straight = np.arange(0, 20.01, 0.5)
    cov = np.linspace(0, 80, 41)
    flown = {"straight": [trial(i, straight + 0.0001 * i, cov) for i in range(3)],
             "back": [trial(i, out_and_back, cov * 0.5) for i in range(3)]}
    s = report.summarize(flown, 40.0, 1.0, 40.0)
    stored = s["variants"]["straight"]["per_trial"][1]["poses"]
    assert len(stored) == 41 and stored[1] == [0.5, 0.0, 1.0, 0.0]  # to the millimetre: 0.5001 -> 0.5
    (tmp_path / "ev").mkdir()
    (tmp_path / "ev" / "summary.json").write_text(json.dumps(s))
    A, B = str(tmp_path / "ev:straight"), str(tmp_path / "ev:back")
    r = compare_groups([[A], [B]], upto=50, skip=5)
    assert r["groups"][0]["revisit_fraction"] == 0 and r["groups"][1]["revisit_fraction"] > 0.3
    pair = r["pairs"][0]
    assert pair["gain_per_m"]["mean_diff"] == pytest.approx(4.0 - 2.0)
    assert pair["revisit_fraction"]["mean_diff"] == pytest.approx(-r["groups"][1]["revisit_fraction"])
    assert report.main(["--paths", A, B, "--skip", "5"]) == 0
    printed = capsys.readouterr().out
    assert "paired over 3 trials" in printed and "revisits" in printed
    with pytest.raises(SystemExit):  # a user error: its message, no traceback
        report.main(["--paths", A, "--upto", "far"])
    assert "error: --upto takes a number, got 'far'" in capsys.readouterr().err
    old = json.loads(json.dumps(s))  # an evaluation from before poses were stored
    for t in old["variants"]["back"]["per_trial"]:
        del t["poses"]
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "summary.json").write_text(json.dumps(old))
    with pytest.raises(DataNotFoundError, match="stores no poses"):
        compare_groups([[str(tmp_path / "old:back")]])
    with pytest.raises(DataNotFoundError, match="cannot be averaged"):
        compare_groups([[f"{A}+{B}"]])
