"""Where the coverage per metre goes: path statistics of stored exploration trials (docs/evaluation.md,
"Path statistics").

Two planners can trail each other in coverage per metre for different reasons: one flies back over
ground it has already covered (a *revisit*), or it covers less per metre where it is on new ground
(its heading, its distance to what it has not seen). :func:`path_stats` splits a trial's first
``upto`` metres into the two kinds of step and measures each; :func:`split_gap` says how much of the
gap in coverage per metre between two planners each kind explains. A step is a revisit when the pose
it reaches lies within ``radius`` m (horizontally) of a pose the UAV held more than ``skip`` steps
earlier: ``skip`` = 33 is the policy's observation window, so a revisit is a return to a place that
has left the policy's memory.

The poses come from the evaluation's ``summary.json`` (``per_trial[i].poses``: x, y, z, yaw per step,
written since 2026-12-18; older folders have none and are refused with a message).
"""

from __future__ import annotations

import numpy as np

from caveat.errors import DataNotFoundError

STATS = ("length", "m_per_step", "revisit_fraction", "gain_per_m", "gain_per_m_new", "gain_per_m_revisit",
         "turn_deg_per_m")


def path_stats(poses, distance, coverage, upto: float = 50.0, radius: float = 1.0, skip: int = 33) -> dict:
    """Statistics of one trial's first ``upto`` m (all of it if shorter). ``poses``: per step (x, y, z,
    yaw, ...), ``distance``: cumulative metres flown, ``coverage``: %, all oldest first and of one length.

    Returns ``length`` (m flown), ``m_per_step``, ``revisit_fraction`` (the share of those metres flown on
    revisiting steps), ``gain_per_m`` (coverage points per metre), ``gain_per_m_new`` and
    ``gain_per_m_revisit`` (the same on each kind of step; None where a kind covers no distance) and
    ``turn_deg_per_m`` (the absolute change of the direction of travel, degrees per metre). The gains
    add up: ``gain_per_m = (1 - r) gain_per_m_new + r gain_per_m_revisit`` with r the revisit fraction."""
    p = np.asarray(poses, float)
    d = np.asarray(distance, float)
    c = np.asarray(coverage, float)
    if p.ndim != 2 or p.shape[1] < 2 or not len(p) == len(d) == len(c):
        raise ValueError(f"poses, distance and coverage need one entry per step: {p.shape}, {d.shape}, {c.shape}")
    if len(p) < 2 or not np.isfinite(p[:, :2]).all() or not np.isfinite(d).all() or not np.isfinite(c).all():
        raise ValueError("a trial needs at least two finite steps")
    n = int(np.searchsorted(d, d[0] + upto, side="right"))  # steps 0..n-1 lie within the first upto m
    n = max(n, 2)
    xy, d, c = p[:n, :2], d[:n], c[:n]
    step_m = np.diff(d)
    gain = np.diff(c)
    # step k (from pose k to k+1) revisits when pose k+1 is within radius of a pose j <= k + 1 - skip - 1
    gap = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    older = np.arange(n)[None, :] < (np.arange(n)[:, None] - skip)
    revisit = ((gap < radius) & older).any(axis=1)[1:]
    length = float(step_m.sum())
    new_m, rev_m = float(step_m[~revisit].sum()), float(step_m[revisit].sum())
    move = np.diff(xy, axis=0)
    moving = np.linalg.norm(move, axis=1) > 1e-3  # a hover has no direction of travel
    heading = np.arctan2(move[moving, 1], move[moving, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading)))) if len(heading) > 1 else np.zeros(0)
    return {
        "length": length,
        "m_per_step": length / (n - 1),
        "revisit_fraction": rev_m / length if length > 0 else 0.0,
        "gain_per_m": float(gain.sum()) / length if length > 0 else None,
        "gain_per_m_new": float(gain[~revisit].sum()) / new_m if new_m > 0 else None,
        "gain_per_m_revisit": float(gain[revisit].sum()) / rev_m if rev_m > 0 else None,
        "turn_deg_per_m": float(np.degrees(turn.sum())) / length if length > 0 else None,
    }


def pooled(stats: list[dict]) -> dict:
    """Trials' :func:`path_stats` pooled distance-weighted (the metres of all trials together), so that the
    pooled gains still add up: ``gain_per_m = (1 - r) gain_per_m_new + r gain_per_m_revisit``."""
    if not stats:
        raise ValueError("no trial to pool")
    length = sum(s["length"] for s in stats)
    rev = sum(s["revisit_fraction"] * s["length"] for s in stats)
    new = length - rev

    def gain(key: str, weight) -> float:
        return sum((s[key] or 0.0) * weight(s) for s in stats)

    g_new = gain("gain_per_m_new", lambda s: (1 - s["revisit_fraction"]) * s["length"])
    g_rev = gain("gain_per_m_revisit", lambda s: s["revisit_fraction"] * s["length"])
    steps = sum(s["length"] / s["m_per_step"] for s in stats if s["m_per_step"] > 0)
    return {"trials": len(stats), "length": length / len(stats), "m_per_step": length / steps if steps else 0.0,
            "revisit_fraction": rev / length if length else 0.0,
            "gain_per_m": (g_new + g_rev) / length if length else None,
            "gain_per_m_new": g_new / new if new > 0 else None,
            "gain_per_m_revisit": g_rev / rev if rev > 0 else None,
            "turn_deg_per_m": gain("turn_deg_per_m", lambda s: s["length"]) / length if length else None}


def split_gap(a: dict, b: dict) -> dict:
    """How much of the gap in coverage per metre ``a - b`` (two :func:`pooled` results) comes from revisiting
    more or less (``revisits``: ``a``'s revisit fraction with ``b``'s gains, minus ``b``) and how much from
    the gains on each kind of ground (``gains``: the rest). The two add up to ``gap``."""
    if None in (a["gain_per_m"], b["gain_per_m"], b["gain_per_m_new"]):
        raise ValueError("both sides need flown distance to split a gap")
    g_new, g_rev = b["gain_per_m_new"], b["gain_per_m_revisit"]
    if g_rev is None:  # b never revisits: its revisit gain is unknown, use a's (then revisits explain via a's)
        g_rev = a["gain_per_m_revisit"] or 0.0
    r = a["revisit_fraction"]
    mixed = (1 - r) * g_new + r * g_rev
    gap = a["gain_per_m"] - b["gain_per_m"]
    return {"gap": gap, "revisits": mixed - b["gain_per_m"], "gains": a["gain_per_m"] - mixed}


def trial_paths(spec: str) -> list[tuple[tuple, dict]]:
    """The trials of one evaluation folder ``DIR[:VARIANT]`` as ((seed, scene seed, start), record)
    in index order; refuses a folder whose trials store no poses."""
    from caveat.eval.report import _load_one, _trial_key

    if "+" in spec:
        raise DataNotFoundError(f"{spec!r}: paths are a single run's, they cannot be averaged over folders (+)")
    by = _load_one(spec)
    out = []
    for i in sorted(by):
        t = by[i][1]
        if "poses" not in t:
            raise DataNotFoundError(f"{spec}: trial {i} stores no poses (an evaluation from before they were "
                                    "written to summary.json): rerun it to measure its paths")
        out.append((_trial_key(t), t))
    return out


def group_stats(specs: list[str], **kw) -> tuple[list[tuple], list[dict]]:
    """Every trial of a list of evaluation folders: their keys and :func:`path_stats`, sorted by key."""
    rows = sorted((row for spec in specs for row in trial_paths(spec)), key=lambda r: r[0])
    return [k for k, _ in rows], [path_stats(t["poses"], t["distance"], t["coverage"], **kw) for _, t in rows]


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def compare_groups(groups: list[list[str]], upto: float = 50.0, radius: float = 1.0, skip: int = 33) -> dict:
    """Each group of evaluation folders' :func:`pooled` path statistics; for every later group that flies
    the first group's trials, the paired per-trial differences (first minus it) of the revisit fraction
    and the coverage per metre (:func:`caveat.eval.report.paired`), and :func:`split_gap` of the pooled
    gap."""
    from caveat.eval.report import paired

    if not groups or any(not g for g in groups):
        raise DataNotFoundError("no evaluation folder to measure: give at least one comma-separated list of them")
    per = [group_stats(g, upto=upto, radius=radius, skip=skip) for g in groups]
    out = {"upto": upto, "radius": radius, "skip": skip, "groups": [pooled(s) for _, s in per], "pairs": []}
    keys0, s0 = per[0]
    for j, (keys, s) in enumerate(per[1:], start=1):
        if keys != keys0:
            continue  # different trials: pooled figures only
        pair = {"groups": (0, j), "split": split_gap(out["groups"][0], out["groups"][j])}
        for key in ("revisit_fraction", "gain_per_m"):
            a = [x[key] or 0.0 for x in s0]
            b = [x[key] or 0.0 for x in s]
            pair[key] = paired(a, b)
        out["pairs"].append(pair)
    return out


def print_comparison(names: list[str], r: dict) -> None:
    print(f"the first {r['upto']:g} m of each trial; a revisit: within {r['radius']:g} m of a pose more than "
          f"{r['skip']} steps old")
    print(f"{'group':<48} {'trials':>6} {'m':>6} {'m/step':>6} {'revisit':>7} {'cov/m':>6} {'new':>6} "
          f"{'revisit':>7} {'turn':>6}")
    for name, g in zip(names, r["groups"], strict=True):
        rev = 100 * g["revisit_fraction"]
        print(f"{name[-48:]:<48} {g['trials']:>6} {g['length']:>6.1f} {g['m_per_step']:>6.2f} {rev:>6.1f}% "
              f"{_fmt(g['gain_per_m'], '6.2f'):>6} {_fmt(g['gain_per_m_new'], '6.2f'):>6} "
              f"{_fmt(g['gain_per_m_revisit'], '7.2f'):>7} {_fmt(g['turn_deg_per_m'], '6.1f'):>6}")
    print("(m: mean metres measured per trial; cov/m: coverage points per metre, on new ground and on revisits; "
          "turn: degrees of change of the direction of travel per metre)")
    for p in r["pairs"]:
        i, j = p["groups"]
        rv, g, s = p["revisit_fraction"], p["gain_per_m"], p["split"]
        print(f"groups {i + 1} - {j + 1}, paired over {g['n']} trials: revisit fraction "
              f"{100 * rv['mean_diff']:+.1f} points [{100 * rv['ci95'][0]:+.1f}, {100 * rv['ci95'][1]:+.1f}], "
              f"coverage per metre {g['mean_diff']:+.2f} [{g['ci95'][0]:+.2f}, {g['ci95'][1]:+.2f}]; "
              f"of the pooled gap {s['gap']:+.2f}, revisits {s['revisits']:+.2f} and gains {s['gains']:+.2f}")
