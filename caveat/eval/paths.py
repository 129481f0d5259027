"""Where the coverage per metre goes: path statistics of stored exploration trials (docs/evaluation.md,
"Path statistics"); ``python -m caveat.eval.paths DIR[:VARIANT][,...] ...`` (:func:`main`).

Two planners can trail each other in coverage per metre for different reasons: one flies back over
ground it has already covered (a *revisit*), or it covers less per metre where it is on new ground
(its heading, its distance to what it has not seen). :func:`path_stats` splits a trial's first
``upto`` metres into the two kinds of step and measures each; :func:`split_gap` says how much of the
gap in coverage per metre between two planners each kind explains. A step is a revisit when the pose
it reaches lies within ``radius`` m (horizontally) of a pose the UAV held more than ``skip`` steps
earlier and had left since: ``skip`` = 33 is the policy's observation window, so a revisit is a return
to a place that has left the policy's memory.

The poses come from the evaluation's ``summary.json`` (``per_trial[i].poses``: x, y, z, yaw per step,
written since 2026-12-18; older folders have none and are refused with a message).
"""

from __future__ import annotations

import numpy as np

from caveat.errors import ConfigError, DataNotFoundError, user_errors

STILL_M = 0.01  # m: a step shorter than this (a hover, a turn in place) travels nowhere: neither new nor a revisit
HEADING_M = 0.05  # m: the direction of travel is measured between poses at least this far apart


def _from_sums(t: dict) -> dict:
    """The per-metre figures of (pooled) sums; None where their distance is 0."""
    m = t["m"]

    def per(x, metres):
        return x / metres if metres > 0 else None

    return {"length": m, "m_per_step": m / t["steps"] if t["steps"] else 0.0,
            "revisit_fraction": t["m_rev"] / m if m > 0 else 0.0, "gain_per_m": per(t["gain"], m),
            "gain_per_m_new": per(t["gain_new"], t["m_new"]), "gain_per_m_revisit": per(t["gain_rev"], t["m_rev"]),
            "gain_per_m_still": per(t["gain_still"], m), "turn_deg_per_m": per(t["turn_deg"], m), "_sums": t}


def path_stats(poses, distance, coverage, upto: float = 50.0, radius: float = 1.0, skip: int = 33) -> dict:
    """Statistics of one trial's first ``upto`` m (the steps that end within them; at least one step).
    ``poses``: per step (x, y, z, yaw, ...), ``distance``: cumulative metres flown, ``coverage``: %, all
    oldest first and of one length.

    Step k (pose k to k + 1) *revisits* when pose k + 1 lies within ``radius`` m (horizontally) of a pose
    j < k + 1 - ``skip`` that the UAV had left (some pose between j and k + 1 lies ``radius`` or more
    from pose j: hovering in one place is no revisit). A step shorter than :data:`STILL_M` is *still*:
    its gain (a turn in place) is neither kind's, its few millimetres count as new ground.

    Returns ``length`` (m flown), ``m_per_step``, ``revisit_fraction`` (the share of those metres flown on
    revisiting steps), ``gain_per_m`` (coverage points per metre), ``gain_per_m_new`` and
    ``gain_per_m_revisit`` (the gain of each kind of moving step per metre of that kind; None where a kind
    covers no distance), ``gain_per_m_still`` (the still steps' gain per metre of the whole length) and
    ``turn_deg_per_m`` (the absolute change of the direction of travel, degrees per metre). They add up:
    ``gain_per_m = (1 - r) gain_per_m_new + r gain_per_m_revisit + gain_per_m_still``, r the revisit
    fraction (a kind with no metres counts 0). A trial of no step has length 0 and None figures."""
    p = np.asarray(poses, float)
    d = np.asarray(distance, float)
    c = np.asarray(coverage, float)
    if p.ndim != 2 or p.shape[1] < 2 or not len(p) == len(d) == len(c):
        raise DataNotFoundError(f"a trial needs poses (x, y, ...), distance and coverage of one entry per step: "
                                f"got {p.shape}, {d.shape}, {c.shape}")
    if not (np.isfinite(p[:, :2]).all() and np.isfinite(d).all() and np.isfinite(c).all()):
        raise DataNotFoundError("a trial's poses, distance or coverage hold NaN or inf")
    if len(p) < 2:  # no step: every sum 0, every per-metre figure None
        return _from_sums(dict.fromkeys(("steps", "m", "m_new", "m_rev", "gain", "gain_new", "gain_rev", "gain_still",
                                         "turn_deg"), 0.0))
    n = max(int(np.searchsorted(d, d[0] + upto, side="right")), 2)  # poses 0..n-1: the steps within upto m
    xy, d, c = p[:n, :2], d[:n], c[:n]
    step_m, gain = np.diff(d), np.diff(c)
    idx = np.arange(n)
    gap = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)  # gap[i, j]: pose i to pose j
    away = (gap >= radius) & (idx[:, None] > idx[None, :])  # [i, j]: pose i is radius or more from earlier pose j
    left_at = np.where(away.any(axis=0), away.argmax(axis=0), n)  # the first pose that had left pose j
    older = idx[None, :] < idx[:, None] - skip
    revisit = ((gap < radius) & older & (left_at[None, :] < idx[:, None])).any(axis=1)[1:]
    still = step_m < STILL_M
    new, rev = ~revisit & ~still, revisit & ~still
    # the direction of travel between poses HEADING_M or more apart (a hover's jitter has none)
    keep = [0]
    for i in range(1, n):
        if np.linalg.norm(xy[i] - xy[keep[-1]]) >= HEADING_M:
            keep.append(i)
    move = np.diff(xy[keep], axis=0)
    heading = np.arctan2(move[:, 1], move[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading)))) if len(heading) > 1 else np.zeros(0)
    # a still step's few millimetres count as new ground, its gain as still: m_new + m_rev = m
    return _from_sums({"steps": n - 1, "m": float(step_m.sum()), "m_new": float(step_m[~rev].sum()),
                       "m_rev": float(step_m[rev].sum()), "gain": float(gain.sum()), "gain_new": float(gain[new].sum()),
                       "gain_rev": float(gain[rev].sum()), "gain_still": float(gain[still].sum()),
                       "turn_deg": float(np.degrees(turn.sum()))})


def pooled(stats: list[dict]) -> dict:
    """Trials' :func:`path_stats` pooled over the metres of all trials together (``length``: the mean per
    trial), so that the pooled figures add up as each trial's do."""
    if not stats:
        raise DataNotFoundError("no trial to pool")
    sums = {k: sum(s["_sums"][k] for s in stats) for k in stats[0]["_sums"]}
    out = _from_sums(sums)
    out.update(trials=len(stats), length=sums["m"] / len(stats))
    return out


def split_gap(a: dict, b: dict) -> dict:
    """How much of the gap in coverage per metre ``a - b`` (two :func:`pooled` results) comes from the share
    of revisits (``revisits``: ``a``'s revisit fraction with ``b``'s gains per metre of each kind, minus
    ``b``) and how much from the gains (``gains``: the rest). The two add up to ``gap``. Where ``b`` has no
    metres of a kind, ``a``'s gain of that kind stands in (``borrowed`` names it)."""
    if a["gain_per_m"] is None or b["gain_per_m"] is None:
        raise DataNotFoundError("both sides need flown distance to split a gap in coverage per metre")
    borrowed = []
    gains = {}
    for key in ("gain_per_m_new", "gain_per_m_revisit"):
        gains[key] = b[key]
        if gains[key] is None:
            borrowed.append(key)
            gains[key] = a[key] or 0.0
    r = a["revisit_fraction"]
    mixed = (1 - r) * gains["gain_per_m_new"] + r * gains["gain_per_m_revisit"] + (b["gain_per_m_still"] or 0.0)
    return {"gap": a["gain_per_m"] - b["gain_per_m"], "revisits": mixed - b["gain_per_m"],
            "gains": a["gain_per_m"] - mixed, "borrowed": borrowed}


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
    and the coverage per metre (:func:`caveat.eval.report.paired`, over the trials where both flew), and
    :func:`split_gap` of the pooled gap; ``unpaired``: the later groups that fly other trials."""
    from caveat.eval.report import paired

    if not groups or any(not g for g in groups):
        raise DataNotFoundError("no evaluation folder to measure: give at least one comma-separated list of them")
    if not (np.isfinite(upto) and upto > 0 and np.isfinite(radius) and radius > 0 and int(skip) == skip >= 0):
        raise ConfigError(f"path statistics need upto > 0 m, radius > 0 m and skip >= 0 steps, got upto={upto}, "
                          f"radius={radius}, skip={skip}")
    per = [group_stats(g, upto=upto, radius=radius, skip=int(skip)) for g in groups]
    out = {"upto": upto, "radius": radius, "skip": int(skip), "groups": [pooled(s) for _, s in per], "pairs": [],
           "unpaired": []}
    keys0, s0 = per[0]
    for j, (keys, s) in enumerate(per[1:], start=1):
        if keys != keys0:
            out["unpaired"].append(j)
            continue
        pair = {"groups": (0, j), "split": split_gap(out["groups"][0], out["groups"][j])}
        flown = [k for k, (x, y) in enumerate(zip(s0, s, strict=True)) if x["length"] > 0 and y["length"] > 0]
        for key in ("revisit_fraction", "gain_per_m"):
            pair[key] = paired([s0[k][key] for k in flown], [s[k][key] for k in flown])
        out["pairs"].append(pair)
    return out


def print_comparison(names: list[str], r: dict) -> None:
    print(f"the first {r['upto']:g} m of each trial; a revisit: within {r['radius']:g} m of a pose more than "
          f"{r['skip']} steps old, left since")
    print(f"{'group':<48} {'trials':>6} {'m':>6} {'m/step':>6} {'revisits':>8} {'cov/m':>6} {'new':>6} "
          f"{'on rev.':>7} {'still':>6} {'turn':>6}")
    for name, g in zip(names, r["groups"], strict=True):
        rev = 100 * g["revisit_fraction"]
        print(f"{name[-48:]:<48} {g['trials']:>6} {g['length']:>6.1f} {g['m_per_step']:>6.2f} {rev:>7.1f}% "
              f"{_fmt(g['gain_per_m'], '6.2f'):>6} {_fmt(g['gain_per_m_new'], '6.2f'):>6} "
              f"{_fmt(g['gain_per_m_revisit'], '7.2f'):>7} {_fmt(g['gain_per_m_still'], '6.2f'):>6} "
              f"{_fmt(g['turn_deg_per_m'], '6.1f'):>6}")
    print("(m: mean metres measured per trial; revisits: their share of the metres; cov/m: coverage points per "
          "metre, on new ground, on revisits, and while still (per metre of all); turn: degrees of change of "
          "the direction of travel per metre)")
    for j in r["unpaired"]:
        print(f"group {j + 1} flies other trials than group 1: not paired")
    for p in r["pairs"]:
        i, j = p["groups"]
        rv, g, s = p["revisit_fraction"], p["gain_per_m"], p["split"]
        note = f" ({', '.join(s['borrowed'])} of group {j + 1} unknown: group {i + 1}'s used)" if s["borrowed"] else ""
        print(f"groups {i + 1} - {j + 1}, paired over {g['n']} trials: revisit share "
              f"{100 * rv['mean_diff']:+.1f} points [{100 * rv['ci95'][0]:+.1f}, {100 * rv['ci95'][1]:+.1f}], "
              f"coverage per metre {g['mean_diff']:+.2f} [{g['ci95'][0]:+.2f}, {g['ci95'][1]:+.2f}]; "
              f"of the pooled gap {s['gap']:+.2f}, revisits {s['revisits']:+.2f} and gains {s['gains']:+.2f}{note}")


@user_errors
def main(argv: list[str] | None = None) -> int:
    """``python -m caveat.eval.paths DIR[:VARIANT][,...] [DIR[:VARIANT][,...] ...] [--upto M] [--radius M]
    [--skip STEPS]``: where each comma-separated list of evaluation folders' coverage per metre goes over
    the first M m (default 50) of its trials: the share of revisits, the coverage per metre on new
    ground, on revisits and while still, turning; and for each later list that flies the first list's
    trials, the paired differences and how much of the gap revisits explain (:func:`compare_groups`).
    Without arguments: the help."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m caveat.eval.paths",
        description="Where the coverage per metre goes: each comma-separated list of evaluation folders' share of "
                    "revisits over the first M m of its trials, its coverage per metre on new ground, on "
                    "revisits and while still, its turning; and for each later list that flies the first "
                    "list's trials, the paired differences and how much of the gap revisits explain "
                    "(docs/evaluation.md, \"Path statistics\").")
    p.add_argument("groups", nargs="*", metavar="DIR[:VARIANT][,...]", help="a list of evaluation folders")
    p.add_argument("--upto", type=float, default=50.0, metavar="M", help="metres of each trial (default 50)")
    p.add_argument("--radius", type=float, default=1.0, metavar="M",
                   help="a revisit: within this many metres, horizontally, of an earlier pose (default 1)")
    p.add_argument("--skip", type=int, default=33, metavar="STEPS",
                   help="... held more than this many steps earlier and left since (default 33, the policy's "
                        "observation window)")
    a = p.parse_intermixed_args(argv)
    if not a.groups:
        p.print_help()
        return 0
    r = compare_groups([g.split(",") for g in a.groups], upto=a.upto, radius=a.radius, skip=a.skip)
    print_comparison(a.groups, r)
    return 0


if __name__ == "__main__":
    main()
