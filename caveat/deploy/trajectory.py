"""Minimum-snap against the simulator's tracker on a recorded trial:
``python -m caveat.deploy.trajectory DEMO [--episode 0] [--steps 40] [--out trajectory.png]``
(docs/deployment.md, "Trajectories").

The waypoints an episode of a demo file flew (``executed``, odometry frame) are flown again, open
loop and without obstacles, three ways from rest at the episode's first pose:

- ``tracker``: the flight layer's braking tracker, one waypoint per decision period (the default,
  what every recorded demonstration flew);
- ``min_snap (per step)``: ``flight.trajectory=min_snap``, the minimum-snap polynomial to rest at each
  waypoint in turn, one decision period each;
- ``min_snap (whole path)``: one minimum-snap trajectory through all the waypoints, continuous to
  snap, as a UAV's trajectory generator would fly a known sequence.

It prints a table (duration, path length, mean speed, peak acceleration, RMS jerk, how far each
passes from the waypoints) and plots the top-down paths, speed and acceleration against time.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from caveat.errors import ConfigError, user_errors
from caveat.geometry.minsnap import min_snap
from caveat.geometry.transforms import quat_to_yaw
from caveat.sim.configuration import FlightConfig
from caveat.sim.flight import FlightState, interpolate


def fly_per_step(c: FlightConfig, start: np.ndarray, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times (K,) and positions (K, 3) of flying ``waypoints`` (M, 4) one decision period each."""
    s = FlightState(start[:3].astype(float), float(start[3]))
    pts = [s.pos.copy()]
    for w in waypoints:
        path, _, s = interpolate(c, s, w[:3].astype(float), float(w[3]))
        pts += list(path[1:])
    p = np.array(pts)
    return np.arange(len(p)) * (c.decision_dt / max(1, round(c.decision_dt / c.control_dt))), p


def fly_whole(c: FlightConfig, start: np.ndarray, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One minimum-snap trajectory of the position through the start and every waypoint, sampled at
    1 / control_dt (the heading is left out: the comparison is of the translation)."""
    pts = np.vstack([start[None], waypoints]).astype(float)
    pts[:, 3] = 0.0
    keep = np.r_[True, np.linalg.norm(np.diff(pts[:, :3], axis=0), axis=1) > 1e-3]  # hovering repeats
    traj = min_snap(pts[keep], c.v_max, c.a_max, c.yaw_rate_max, c.yaw_acc_max)
    sp = traj.sample(1.0 / c.control_dt)
    return sp.t, sp.pos


def profile(t: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    dt = np.diff(t)
    v = np.diff(p, axis=0) / dt[:, None]
    a = np.diff(v, axis=0) / dt[1:, None]
    j = np.diff(a, axis=0) / dt[2:, None]
    return {"speed": np.linalg.norm(v, axis=1), "acc": np.linalg.norm(a, axis=1), "jerk": np.linalg.norm(j, axis=1)}


def compare(c: FlightConfig, start: np.ndarray, waypoints: np.ndarray) -> dict[str, dict]:
    flights = {"tracker": fly_per_step(replace(c, trajectory="tracker"), start, waypoints),
               "min_snap (per step)": fly_per_step(replace(c, trajectory="min_snap"), start, waypoints),
               "min_snap (whole path)": fly_whole(c, start, waypoints)}
    out = {}
    for name, (t, p) in flights.items():
        pr = profile(t, p)
        miss = np.linalg.norm(waypoints[:, None, :3] - p[None], axis=-1).min(axis=1)
        out[name] = {"t": t, "p": p, **pr, "row": {
            "flight": name, "duration_s": round(float(t[-1]), 1),
            "length_m": round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 2),
            "mean_speed_m_s": round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() / t[-1]), 3),
            "peak_acc_m_s2": round(float(pr["acc"].max()), 2),
            "rms_jerk_m_s3": round(float(np.sqrt(np.mean(pr["jerk"] ** 2))), 2),
            "max_miss_m": round(float(miss.max()), 3)}}
    return out


def plot(res: dict[str, dict], waypoints: np.ndarray, out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    ax[0].plot(waypoints[:, 0], waypoints[:, 1], "k.", ms=6, label="waypoints")
    for name, r in res.items():
        ax[0].plot(r["p"][:, 0], r["p"][:, 1], lw=1.2, label=name)
        ax[1].plot(r["t"][1:], r["speed"], lw=1.0, label=name)
        ax[2].plot(r["t"][2:], r["acc"], lw=1.0, label=name)
    ax[0].set(xlabel="x (m, odometry)", ylabel="y (m)", title="top-down path", aspect="equal")
    ax[1].set(xlabel="time (s)", ylabel="speed (m/s)", title="speed")
    ax[2].set(xlabel="time (s)", ylabel="|acceleration| (m/s$^2$)", title="acceleration")
    ax[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


@user_errors
def main(argv: list[str] | None = None) -> None:
    from caveat.data.format import read_episodes
    from caveat.demo import print_table

    ap = argparse.ArgumentParser(prog="python -m caveat.deploy.trajectory",
                                 description="Fly a recorded episode's waypoints with the tracker and min-snap.")
    ap.add_argument("demo", help="a demo file (HDF5)")
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--steps", type=int, default=40, help="waypoints to fly (from the episode start)")
    ap.add_argument("--out", default="trajectory.png")
    a = ap.parse_args(argv)
    eps = read_episodes(a.demo)
    if a.episode not in eps:
        raise ConfigError(f"{a.demo} has no episode {a.episode} (it has {sorted(eps)})")
    ep = eps[a.episode]
    if a.steps < 2:
        raise ConfigError(f"--steps must be at least 2, got {a.steps}")
    waypoints = np.asarray(ep.executed[: a.steps], float)
    start = np.r_[ep.pose[0, :3], quat_to_yaw(ep.pose[0, 3:7])]
    res = compare(FlightConfig(), start, waypoints)
    print_table([r["row"] for r in res.values()])
    plot(res, waypoints, Path(a.out), f"{Path(a.demo).name} episode {a.episode}: {len(waypoints)} waypoints")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
