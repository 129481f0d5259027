import json

import numpy as np
import pytest

from caveat.errors import DataNotFoundError
from caveat.eval import report
from caveat.eval.paths import compare_groups, main, path_stats, pooled, split_gap


def line(xs, ys=None):
    """Poses along a polyline (x, y, z=1, yaw=0), its cumulative distance."""
    xs = np.asarray(xs, float)
    ys = np.zeros_like(xs) if ys is None else np.asarray(ys, float)
    poses = np.stack([xs, ys, np.ones_like(xs), np.zeros_like(xs)], 1)
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    return poses, d


def revisits_by_loops(poses, radius, skip):
    """An independent reference: step k revisits when pose k + 1 lies within radius of a pose j < k + 1 - skip
    that some pose between them had left by radius or more."""
    def dist(i, j):
        return np.hypot(*(poses[i][:2] - poses[j][:2]))

    out = []
    for k in range(len(poses) - 1):
        out.append(any(dist(k + 1, j) < radius and any(dist(i, j) >= radius for i in range(j + 1, k + 1))
                       for j in range(0, k + 1 - skip)))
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
        assert 29.0 < s["length"] <= 30.0  # the steps that end within the first 30 m
        rev = revisits_by_loops(poses[:s["_sums"]["steps"] + 1], 1.0, 10)
        step = np.diff(d)[:len(rev)]
        assert s["revisit_fraction"] == pytest.approx(step[rev].sum() / step.sum())
        r = s["revisit_fraction"]
        assert 0 < r < 1
        assert s["gain_per_m"] == pytest.approx((cov[len(rev)] - cov[0]) / step.sum())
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
    assert b["revisit_fraction"] != a["revisit_fraction"]
    expected = (1 - a["revisit_fraction"]) * b["gain_per_m_new"] + a["revisit_fraction"] * b["gain_per_m_revisit"]
    assert split["revisits"] == pytest.approx(expected - b["gain_per_m"]) and split["borrowed"] == []


def test_hovering_is_neither_a_revisit_nor_a_turn_and_its_gain_still_counts():
    xs = np.concatenate([np.arange(0, 5.01, 0.5), np.full(60, 5.0), np.arange(5.5, 10.01, 0.5)])
    poses, d = line(xs)
    poses[11:71, :2] += np.random.default_rng(0).uniform(-0.002, 0.002, (60, 2))  # millimetre jitter
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1))])
    cov = np.concatenate([np.linspace(0, 20, 11), np.linspace(20, 30, 61)[1:], np.linspace(30, 50, 10)])
    s = path_stats(poses, d, cov, upto=100)
    assert s["revisit_fraction"] == 0  # sixty steps in one place: no return to a place left
    assert s["turn_deg_per_m"] < 5  # a straight flight, whatever the jitter did
    assert s["gain_per_m_still"] * s["length"] == pytest.approx(10.0, abs=0.5)  # turning in place, say
    r = s["revisit_fraction"]
    assert s["gain_per_m"] == pytest.approx((1 - r) * s["gain_per_m_new"] + s["gain_per_m_still"])
    p = pooled([s, path_stats(*line([0.0, 1.0]), [0.0, 2.0])])
    assert p["gain_per_m"] == pytest.approx((50.0 + 2.0) / (p["length"] * 2))


def test_a_trial_of_no_step_has_no_figures_and_a_split_borrows_what_a_side_lacks():
    one = path_stats([[0.0, 0.0, 1.0, 0.0]], [0.0], [5.0])
    assert one["length"] == 0 and one["gain_per_m"] is None
    straight = path_stats(*line(np.arange(0, 10.01, 0.5)), np.linspace(0, 40, 21), upto=100)
    assert pooled([one, straight])["gain_per_m"] == pytest.approx(4.0)
    back = path_stats(*line(np.r_[np.arange(0, 10.01, 0.5), np.arange(9.5, -0.01, -0.5)]),
                      np.r_[np.linspace(0, 20, 21), np.linspace(20, 25, 21)[1:]], upto=100, skip=3)
    split = split_gap(pooled([back]), pooled([straight]))  # the straight flight never revisits
    assert split["borrowed"] == ["gain_per_m_revisit"]
    assert split["revisits"] + split["gains"] == pytest.approx(split["gap"])
    with pytest.raises(DataNotFoundError, match="flown distance"):
        split_gap(pooled([one]), pooled([straight]))


def test_bad_paths_are_refused():
    poses, d = line([0.0, 1.0, 2.0])
    with pytest.raises(DataNotFoundError, match="one entry per step"):
        path_stats(poses, d, [0.0, 1.0])
    with pytest.raises(DataNotFoundError, match="NaN or inf"):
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
    assert main([A, B, "--skip", "5"]) == 0
    printed = capsys.readouterr().out
    assert "paired over 3 trials" in printed and "revisits" in printed
    with pytest.raises(SystemExit):  # a bad argument: argparse's message, no traceback
        main([A, "--upto", "far"])
    assert "error: argument --upto: invalid float value: 'far'" in capsys.readouterr().err
    for bad in (["--skip", "-1"], ["--radius", "0"], ["--upto", "-5"]):
        with pytest.raises(SystemExit):
            main([A, *bad])
        assert "path statistics need upto > 0 m, radius > 0 m and skip >= 0" in capsys.readouterr().err
    other = {"x": [trial(i, straight, cov) for i in range(2)]}  # two trials only: not the same trials
    (tmp_path / "two").mkdir()
    (tmp_path / "two" / "summary.json").write_text(json.dumps(report.summarize(other, 40.0, 1.0, 40.0)))
    assert main([A, str(tmp_path / "two:x")]) == 0
    assert "group 2 flies other trials than group 1: not paired" in capsys.readouterr().out
    old = json.loads(json.dumps(s))  # an evaluation from before poses were stored
    for t in old["variants"]["back"]["per_trial"]:
        del t["poses"]
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "summary.json").write_text(json.dumps(old))
    with pytest.raises(DataNotFoundError, match="stores no poses"):
        compare_groups([[str(tmp_path / "old:back")]])
    with pytest.raises(DataNotFoundError, match="cannot be averaged"):
        compare_groups([[f"{A}+{B}"]])
