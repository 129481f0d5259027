"""python -m caveat.deploy.trajectory: a recorded episode's waypoints flown by the tracker, by min-snap per
decision period and by one min-snap trajectory through them all; the whole-path trajectory passes every
waypoint within the limits, and the command writes its table and plot."""

import numpy as np

from caveat.config import FlightConfig
from caveat.deploy.trajectory import compare, main
from caveat.geometry.transforms import yaw_to_quat
from tests.train.fixtures import synthetic_episode


def test_the_three_flights_of_a_waypoint_sequence(tmp_path, capsys):
    c = FlightConfig()
    rng = np.random.default_rng(0)
    steps = rng.uniform(-0.35, 0.35, (12, 2))
    way = np.c_[np.cumsum(steps, axis=0), np.full(12, 1.2), rng.uniform(-1, 1, 12)]
    res = compare(c, np.array([0.0, 0.0, 1.2, 0.0]), way)
    whole = res["min_snap (whole path)"]
    assert whole["row"]["max_miss_m"] <= c.v_max * c.control_dt / 2 + 1e-3  # through every waypoint (50 Hz samples)
    assert whole["speed"].max() <= c.v_max + 1e-6 and whole["acc"].max() <= c.a_max + 1e-3
    for name in ("tracker", "min_snap (per step)"):  # one decision period per waypoint
        assert res[name]["t"][-1] == len(way) * c.decision_dt and res[name]["speed"].max() <= c.v_max + 1e-6
    assert res["min_snap (per step)"]["row"]["rms_jerk_m_s3"] < res["tracker"]["row"]["rms_jerk_m_s3"]

    from caveat.data.format import write_file

    ep = synthetic_episode(15, 0)
    ep.executed = ep.actions.copy()
    ep.pose[0, 3:7] = yaw_to_quat(0.3)
    write_file(tmp_path / "d.h5", {0: lambda: ep}, {"env_family": "synthetic", "config": ""})
    main([str(tmp_path / "d.h5"), "--steps", "10", "--out", str(tmp_path / "t.png")])
    out = capsys.readouterr().out
    assert "min_snap (whole path)" in out and (tmp_path / "t.png").stat().st_size > 10_000
