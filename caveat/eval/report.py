"""Aggregation and outputs: summary.json, summary.md, coverage_vs_distance.png, trajectory pictures."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
from scipy import stats

from caveat.errors import DataNotFoundError, user_errors
from caveat.eval.metrics import THRESHOLDS, auc, distance_to, finite_or_none, fmt, on_grid
from caveat.inference.configuration import PlannerConfig

# counters of planner options since removed (novelty selection, loop escape: docs/studies/novelty-selection.md,
# docs/studies/v17-escape.md), summed where every trial recorded them, so that their folders re-render as written
PLANNER_COUNTS = ("novelty_switches", "escape_triggers", "escape_switches")
PER_TRIAL = ("index", "seed", "layout", "start_index", "scene_seed", "start", "collisions", "fallbacks",
             "invalid_plans", *PLANNER_COUNTS, "steps", "reason", "plan_ms_median", "distance", "coverage",
             "reference_m3", "floor_m2", "max_steps", "max_distance",  # a scene budget's (caveat/eval/budget.py) ...
             "stall_steps", "stall_distance",  # ... and its stall window (since 2026-12-24)
             "poses")  # poses: x, y, z, yaw per step, to the millimetre (caveat.eval.paths)


def _record(t: dict) -> dict:
    """A trial's record as summary.json stores it (:data:`PER_TRIAL`)."""
    out = {k: t[k] for k in PER_TRIAL if k in t}
    if "poses" in out:
        out["poses"] = np.round(np.asarray(out["poses"], float)[:, :4], 3).tolist()
    return out


def _std(x) -> float:
    """Sample standard deviation (ddof 1); 0 for a single value."""
    x = np.asarray(x, float)
    return float(x.std(ddof=1)) if x.size > 1 else 0.0


def ci95_halfwidth(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Half-width of the 95 % confidence interval of the mean (Student t, ddof 1) along ``axis``."""
    x = np.asarray(x, float)
    n = x.shape[axis]
    if n < 2:
        return np.zeros(np.delete(x.shape, axis))
    return stats.t.ppf(0.975, n - 1) * x.std(axis=axis, ddof=1) / math.sqrt(n)


def curve_distance_to(curve: np.ndarray, grid: np.ndarray, pct: float) -> float | None:
    """The first grid distance at which ``curve`` reaches ``pct`` % (None: never)."""
    hit = np.flatnonzero(np.asarray(curve) >= pct)
    return float(grid[hit[0]]) if len(hit) else None


def summarize(results: dict[str, list[dict]], max_distance: float, grid_step: float, cap: float) -> dict:
    """Per variant: mean curve with its 95 % CI, AUC, final coverage, distances to 80/90/95 % (the fraction
    of trials that got there, the distance at which the mean curve and the median trial get there),
    collisions, fallbacks, end reasons, a per-layout breakdown and the per-trial records; then the paired
    comparisons of the first variant against each other one (:func:`compare`).

    Trials whose caps came from their scene (``max_distance`` in the record, caveat/eval/budget.py) are
    scored to their own cap (``auc``, the grid reaching the largest) and to ``cap`` (``auc_to_cap``)."""
    own = [t["max_distance"] for ts in results.values() for t in ts if "max_distance" in t]
    grid = np.arange(0.0, max([max_distance, *own]) + 1e-9, grid_step)
    out = {"distance_grid": grid.tolist(), "auc_cap_m": cap, "variants": {}}
    if own:
        out["budget"] = "scene"
    for name, trials in results.items():
        curves = np.stack([on_grid(t["distance"], t["coverage"], grid) for t in trials])
        aucs = [auc(c, grid, t.get("max_distance", cap)) for c, t in zip(curves, trials, strict=True)]
        mean = curves.mean(0)
        v = {
            "trials": len(trials),
            "distance_grid": out["distance_grid"],
            "coverage_mean": mean.tolist(),
            "coverage_std": curves.std(0, ddof=1).tolist() if len(trials) > 1 else [0.0] * len(grid),
            "coverage_ci95": ci95_halfwidth(curves).tolist(),
            "auc": float(np.mean(aucs)), "auc_std": _std(aucs), "auc_per_trial": aucs,
            "final_coverage": float(np.mean([t["coverage"][-1] for t in trials])),
            "final_coverage_std": _std([t["coverage"][-1] for t in trials]),
            "distance": float(np.mean([t["distance"][-1] for t in trials])),
            "steps": int(sum(t["steps"] for t in trials)),
            "collisions": int(sum(t["collisions"] for t in trials)),
            "fallbacks": int(sum(t["fallbacks"] for t in trials)),
            "invalid_plans": int(sum(t.get("invalid_plans", 0) for t in trials)),
            "plan_ms": float(np.mean([t["plan_ms_median"] for t in trials])),
            "reasons": {r: sum(t["reason"] == r for t in trials) for r in sorted({t["reason"] for t in trials})},
        }
        for key in PLANNER_COUNTS:
            if all(key in t for t in trials):
                v[key] = int(sum(t[key] for t in trials))
        if all("reference_m3" in t for t in trials):
            v["reference_m3"] = float(np.mean([t["reference_m3"] for t in trials]))
        if own:  # the scene budgets and the AUC on the common scale
            v["auc_to_cap"] = float(np.mean([auc(c, grid, cap) for c in curves]))
            v["max_distance"] = float(np.mean([t.get("max_distance", max_distance) for t in trials]))
            v["max_steps"] = float(np.mean([t.get("max_steps", 0) for t in trials]))
        for pct in THRESHOLDS:
            d = np.array([distance_to(t["distance"], t["coverage"], pct) for t in trials])
            k = int(np.isfinite(d).sum())
            v[f"reached_{int(pct)}"] = k
            v[f"reached_{int(pct)}_fraction"] = k / len(trials)
            v[f"mean_curve_distance_to_{int(pct)}"] = curve_distance_to(mean, grid, pct)
            v[f"median_trial_distance_to_{int(pct)}"] = finite_or_none(float(np.median(d)))
        layouts = {}
        for t, a in zip(trials, aucs, strict=True):
            layouts.setdefault(str(t["scene_seed"]), []).append((a, t["coverage"][-1]))
        v["per_layout"] = {seed: {"trials": len(xs), "auc": float(np.mean([x[0] for x in xs])),
                                  "final_coverage": float(np.mean([x[1] for x in xs]))} for seed, xs in layouts.items()}
        v["per_trial"] = [_record(t) for t in trials]
        out["variants"][name] = v
    out["ci"] = "cluster"  # how its comparisons' CIs resample (compare); a summary without it: trials
    out["comparisons"] = compare(out["variants"], out["ci"])
    return out


def _mean_diff(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x - y, axis=axis)


RESAMPLES = 9999  # bootstrap resamples of every CI
CI_METHODS = ("cluster", "trials")  # resample layouts then their starts (the default), or trials alone


def cluster_bootstrap_ci(diff: np.ndarray, clusters: list, seed: int = 0, level: float = 0.95,
                         n_resamples: int = RESAMPLES) -> tuple[float, float]:
    """Percentile CI of the mean of ``diff`` by a two-stage (cluster) bootstrap: resample the clusters
    (layouts) with replacement, then the units (starts) of each drawn cluster with replacement, and
    take the mean over every drawn unit. The starts of one layout share its walls, so they are not
    independent trials: resampling trials alone understates the spread when layouts differ."""
    diff = np.asarray(diff, float)
    _, inverse = np.unique(np.asarray([str(c) for c in clusters]), return_inverse=True)
    groups = [diff[inverse == k] for k in range(inverse.max() + 1)]
    rng = np.random.default_rng(seed)
    sizes = {len(g) for g in groups}
    if len(sizes) == 1:  # every layout has as many starts: one vectorised draw
        m, table = sizes.pop(), np.stack(groups)
        pick = rng.integers(0, len(groups), (n_resamples, len(groups)))
        within = rng.integers(0, m, (n_resamples, len(groups), m))
        means = table[pick[..., None], within].mean(axis=(1, 2))
    else:
        means = np.empty(n_resamples)
        for r in range(n_resamples):
            drawn = [groups[k] for k in rng.integers(0, len(groups), len(groups))]
            means[r] = np.concatenate([g[rng.integers(0, len(g), len(g))] for g in drawn]).mean()
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def holm(pvalues: list[float | None]) -> list[float | None]:
    """Holm's step-down adjustment of the p values of k comparisons (None stays None): the i-th smallest
    of m becomes max over j <= i of min(1, (m - j + 1) p_(j)). Controls the family-wise error rate of k
    candidates compared with one reference."""
    known = [(p, i) for i, p in enumerate(pvalues) if p is not None]
    out: list[float | None] = [None] * len(pvalues)
    running = 0.0
    for rank, (p, i) in enumerate(sorted(known)):
        running = max(running, min(1.0, (len(known) - rank) * p))
        out[i] = running
    return out


def _add_holm(rows: list[dict]) -> None:
    """Each comparison row's Holm-adjusted p values over the rows (``t_p_holm``, ``wilcoxon_p_holm``)."""
    for key in ("t_p", "wilcoxon_p"):
        for row, adjusted in zip(rows, holm([r[key] for r in rows]), strict=True):
            row[f"{key}_holm"] = adjusted


def paired(a: list[float], b: list[float], seed: int = 0, clusters: list | None = None) -> dict:
    """Paired comparison of per-trial values ``a`` and ``b`` (the same trials): the mean difference
    a - b with its 95 % bootstrap CI, the paired t test and the Wilcoxon signed-rank test (two-sided p
    values), and the trials won, lost and tied by ``a``. With ``clusters`` (each trial's layout) the CI
    is :func:`cluster_bootstrap_ci`'s (``ci`` "cluster", with the number of layouts); without, the
    trials are resampled alone (``scipy.stats.bootstrap``, paired, BCa), as every figure before the
    cluster bootstrap was computed."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    diff = a - b
    out = {"n": int(len(diff)), "mean_diff": float(diff.mean()), "won": int((diff > 0).sum()),
           "lost": int((diff < 0).sum()), "tied": int((diff == 0).sum()),
           "ci95": [float(diff.mean())] * 2, "t": None, "t_p": None, "wilcoxon_p": None}
    if clusters is not None:
        if len(clusters) != len(diff):
            raise ValueError(f"{len(clusters)} cluster labels for {len(diff)} trials")
        out.update(ci="cluster", layouts=len({str(c) for c in clusters}))
    if len(diff) < 2:
        return out
    out["wilcoxon_p"] = float(stats.wilcoxon(a, b).pvalue) if np.any(diff != 0) else 1.0
    if np.all(diff == diff[0]):  # every trial differs by the same amount: no spread for a t test or a CI
        return out
    if clusters is not None:
        lo, hi = cluster_bootstrap_ci(diff, clusters, seed)
    else:
        res = stats.bootstrap((a, b), _mean_diff, paired=True, vectorized=True, n_resamples=RESAMPLES,
                              confidence_level=0.95, method="BCa", random_state=np.random.default_rng(seed))
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    t = stats.ttest_rel(a, b)
    out.update(ci95=[lo, hi], t=float(t.statistic), t_p=float(t.pvalue))
    return out


def _by_index(v: dict) -> dict[int, tuple[float, dict]]:
    """A variant's per-trial AUC and trial record, keyed by trial index."""
    return {t["index"]: (x, t) for t, x in zip(v["per_trial"], v["auc_per_trial"], strict=True)}


def compare(variants: dict, ci: str = "trials") -> list[dict]:
    """AUC of the first variant against each other one, paired over the trials they share (the same
    layouts and starts: trial index i of every variant): :func:`paired`. ``ci="cluster"`` (what an
    evaluation records now, :func:`summarize`) resamples layouts, then starts, and adds Holm-adjusted p
    values over the comparisons (``t_p_holm``, ``wilcoxon_p_holm``); ``trials`` (a summary that records
    no ``ci``: written before) resamples trials, as it was written."""
    if ci not in CI_METHODS:
        raise ValueError(f"ci must be one of {CI_METHODS}, got {ci!r}")
    names = list(variants)
    rows = []
    for other in names[1:]:
        ia, ib = _by_index(variants[names[0]]), _by_index(variants[other])
        common = sorted(set(ia) & set(ib))
        if not common:
            continue
        layouts = [ia[i][1]["scene_seed"] for i in common] if ci == "cluster" else None
        rows.append({"variant": names[0], "against": other,
                     **paired([ia[i][0] for i in common], [ib[i][0] for i in common], clusters=layouts)})
    if ci == "cluster":
        _add_holm(rows)
    return rows


def _split_spec(spec: str) -> tuple[str, str]:
    """``DIR[:VARIANT]`` as (DIR, VARIANT), the variant ``caveat`` by default."""
    d, _, name = spec.partition(":")
    return d, name or "caveat"


def _load_one(spec: str) -> dict[int, tuple[float, dict]]:
    """One variant of one evaluation folder ``DIR[:VARIANT]``: trial index -> (AUC, trial record)."""
    d, name = _split_spec(spec)
    path = Path(d) / "summary.json"
    if not path.is_file():
        raise DataNotFoundError(f"{d} holds no summary.json: not an evaluation folder")
    variants = json.loads(path.read_text())["variants"]
    if name not in variants:
        raise DataNotFoundError(f"{d} has no variant {name!r} (has {sorted(variants)})")
    return _by_index(variants[name])


def _trial_key(t: dict) -> tuple:
    return t["seed"], t["scene_seed"], tuple(t["start"])


def _load_variant(spec: str) -> dict[int, tuple[float, dict]]:
    """``DIR[:VARIANT]``: trial index -> (AUC, trial record). ``DIR1[:VARIANT]+DIR2[:VARIANT]+...`` (e.g. the
    training seeds of one recipe, flown on the same trials): each trial's AUC averaged over the folders,
    which must fly the same trials (the same indices, seeds, scenes and starts)."""
    parts = spec.split("+")
    loaded = [_load_one(part) for part in parts]
    if len(loaded) == 1:
        return loaded[0]
    first = loaded[0]
    for part, other in zip(parts[1:], loaded[1:], strict=True):
        if set(other) != set(first) or any(_trial_key(other[i][1]) != _trial_key(first[i][1]) for i in first):
            raise DataNotFoundError(f"{part} does not fly the trials of {parts[0]} (the same indices, seeds, "
                                    f"scenes and starts): {spec!r} cannot average them trial by trial")
    return {i: (float(np.mean([v[i][0] for v in loaded])), first[i][1]) for i in first}


def _shared_trials(a: str, b: str) -> tuple[list[float], list[float], list[int]]:
    """Per-trial AUCs of the trials that two evaluation folders ``DIR[:VARIANT]`` share, in index order,
    and each trial's layout (scene seed)."""
    ia, ib = _load_variant(a), _load_variant(b)
    common = sorted(i for i in set(ia) & set(ib) if _trial_key(ia[i][1]) == _trial_key(ib[i][1]))
    if not common:
        raise DataNotFoundError(f"{a} and {b} share no trial (same index, seed, scene and start): not the same "
                                "environment and protocol")
    return [ia[i][0] for i in common], [ib[i][0] for i in common], [ia[i][1]["scene_seed"] for i in common]


def _folder_key(spec: str) -> tuple:
    """A list entry ``DIR[:VARIANT][+...]`` as the sorted (resolved folder, variant) pairs it reads."""
    return tuple(sorted((str(Path(d).resolve()), name) for d, name in map(_split_spec, spec.split("+"))))


def _check_folder_list(specs: list[str]) -> None:
    """Refuse an empty folder name, or a folder listed twice, in one comma-separated list
    ``DIR[:VARIANT][+...],...``: its trials would count twice."""
    if any(not _split_spec(part)[0].strip() for spec in specs for part in spec.split("+")):
        raise DataNotFoundError(f"an empty evaluation folder name in {','.join(specs)!r} (a trailing or "
                                "doubled comma or plus?)")
    keys = [k for spec in specs for k in _folder_key(spec)]
    if len(set(keys)) != len(keys):
        raise DataNotFoundError(f"an evaluation folder is listed twice in {','.join(specs)!r}: its trials "
                                "would count twice")


def pair_runs(a: str | list[str], b: str | list[str], ci: str = "cluster") -> dict:
    """:func:`paired` AUC comparison of variants of two evaluation folders, ``DIR[:VARIANT]`` each (default
    variant ``caveat``), e.g. two policies evaluated with the same protocol; ``DIR1+DIR2+...`` on a side
    averages each trial's AUC over those folders first (e.g. several training seeds of one recipe, to
    compare recipes rather than runs). Only trials with the same
    index, seed, scene and start are paired; none in common is an error. Lists of folders pool the
    trials of each pair ``a[k]``, ``b[k]`` (e.g. one folder per environment) into one comparison; the
    pairs are pooled in the order of their folder names, so the bootstrap CI does not depend on the
    order they are listed in. A folder listed twice on one side is refused (its trials would count
    twice). ``ci="cluster"`` (the default) resamples layouts, then their starts (the layouts of each
    folder pair are their own clusters); ``ci="trials"`` resamples trials alone, as every figure
    computed before the cluster bootstrap (docs/evaluation.md, "Statistics")."""
    if ci not in CI_METHODS:
        raise DataNotFoundError(f"ci must be one of {CI_METHODS}, got {ci!r}")
    a = [a] if isinstance(a, str) else list(a)
    b = [b] if isinstance(b, str) else list(b)
    if not a or not b:
        raise DataNotFoundError("no evaluation folder to pair: give at least one on each side")
    if len(a) != len(b):
        raise DataNotFoundError(f"A lists {len(a)} evaluation folders and B lists {len(b)}: folder k of A is "
                                "paired with folder k of B, so both sides need as many")
    for side in (a, b):
        _check_folder_list(side)
    xa, xb, layouts = [], [], []
    pairs = sorted(zip(a, b, strict=True), key=lambda pair: (_folder_key(pair[0]), _folder_key(pair[1])))
    for k, (fa, fb) in enumerate(pairs):
        pa, pb, scenes = _shared_trials(fa, fb)
        xa += pa
        xb += pb
        layouts += [(k, scene) for scene in scenes]
    return paired(xa, xb, clusters=layouts if ci == "cluster" else None)


def against_reference(reference: str, candidates: list[str], ci: str = "cluster") -> list[dict]:
    """Each candidate ``DIR[:VARIANT][,DIR...]`` paired with one ``reference`` (:func:`pair_runs`), with
    Holm-adjusted p values over the k comparisons (``t_p_holm``, ``wilcoxon_p_holm``): k candidates
    against one reference, with the family-wise error rate controlled."""
    if not candidates:
        raise DataNotFoundError("no candidate to compare with the reference")
    rows = [{"candidate": c, **pair_runs(c.split(","), reference.split(","), ci)} for c in candidates]
    _add_holm(rows)
    return rows


def _trials(spec: str) -> list[tuple[tuple, float]]:
    """The trials of one evaluation folder ``DIR[:VARIANT][+...]``: ((seed, scene seed, start), AUC) in index order."""
    by = _load_variant(spec)
    return [(_trial_key(t), x) for x, t in (by[i] for i in sorted(by))]


def pool_runs(groups: list[list[str]]) -> dict:
    """Mean AUC of each group of evaluation folders ``DIR[:VARIANT]`` pooled over all their trials (e.g. one
    policy flown in several environments), and, over the groups (e.g. training seeds of one recipe), the
    mean, sample standard deviation and range of those means; and for each two groups, how far their
    trials agree (``agreement``: the mean and largest absolute AUC difference of one trial between the
    two, and the correlation of their trial AUCs, None for one trial or where a group's AUCs are all
    equal). Every group must fly the same trials (the same seeds, scenes and starts), each once, in
    folders listed in any order and named as they like."""
    if not groups or any(not g for g in groups):
        raise DataNotFoundError("no evaluation folder to pool: give at least one comma-separated list of them")
    per = []  # each group's trials sorted by their key, so that trial k of one group is trial k of another
    for g in groups:
        _check_folder_list(g)
        per.append(sorted((t for spec in g for t in _trials(spec)), key=lambda t: t[0]))
        keys = [k for k, _ in per[-1]]
        twice = next((a for a, b in zip(keys[:-1], keys[1:], strict=True) if a == b), None)
        if twice is not None:  # e.g. two variants of one folder: trials would pair by chance
            raise DataNotFoundError(f"{','.join(g)} flies the trial {twice} (seed, scene seed, start) more than once: "
                                    "its trials cannot be told apart")
    for g, trials in zip(groups[1:], per[1:], strict=True):
        if [k for k, _ in trials] != [k for k, _ in per[0]]:
            raise DataNotFoundError(f"{','.join(g)} does not fly the trials of {','.join(groups[0])} (the same "
                                    "seeds, scenes and starts): their means would not compare")
    means = [float(np.mean([x for _, x in trials])) for trials in per]
    auc = [np.array([x for _, x in trials]) for trials in per]
    agreement = []
    for i in range(len(per)):
        for j in range(i + 1, len(per)):
            d = np.abs(auc[i] - auc[j])
            corr = (float(np.corrcoef(auc[i], auc[j])[0, 1])
                    if len(d) > 1 and auc[i].std() > 0 and auc[j].std() > 0 else None)
            agreement.append({"groups": (i, j), "mean_abs_diff": float(d.mean()), "max_abs_diff": float(d.max()),
                              "corr": corr})
    return {"trials": len(per[0]), "means": means, "mean": float(np.mean(means)), "std": _std(means),
            "min": float(min(means)), "max": float(max(means)), "agreement": agreement}


def _p(x) -> str:
    return "-" if x is None else ("< 0.001" if x < 0.001 else f"{x:.3f}")


def _reach(v: dict, pct: int) -> str:
    if f"mean_curve_distance_to_{pct}" not in v:  # a protocol v1 summary: mean over the trials that got there
        return f"{fmt(v.get(f'distance_to_{pct}'))} ({v[f'reached_{pct}']})"
    return (f"{fmt(v[f'mean_curve_distance_to_{pct}'], 0)} / {fmt(v[f'median_trial_distance_to_{pct}'], 0)} "
            f"({v[f'reached_{pct}']}/{v['trials']})")


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


# the defaults of planner options since removed (pacing, novelty selection, loop escape; their studies in
# docs/studies/ link the commit that had them), so that a summary that recorded them renders as it did
REMOVED_PLANNER_DEFAULTS = {
    "pace_m": 0.0,
    **{f"novelty.{k}": v for k, v in {"enabled": False, "candidates": 8, "memory": 400, "skip_recent": 8,
                                       "radius": 2.0, "margin": 0.25, "seed": 1, "free_only": False,
                                       "rolled": False}.items()},
    **{f"escape.{k}": v for k, v in {"enabled": False, "distance": 15.0, "move": 2.0, "steps": 8,
                                      "candidates": 16, "memory": 400, "radius": 3.0, "seed": 2}.items()},
}


def planner_changes(summary: dict) -> dict[str, list[str]]:
    """Per variant, the planner settings of its summary (``inference``) that differ from the defaults
    (:class:`caveat.config.PlannerConfig`), as ``key=value`` overrides with dotted keys, so that e.g. a
    run with ``inference.trail_masked=true`` reads differently from one without. Keys a summary lacks
    (older summaries) or the defaults lack are left out."""
    default = {**REMOVED_PLANNER_DEFAULTS, **_flat(json.loads(json.dumps(asdict(PlannerConfig()))))}
    out = {}
    for name, cfg in (summary.get("inference") or {}).items():
        if not isinstance(cfg, dict):
            continue
        diff = [f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in _flat(cfg).items()
                if k in default and default[k] != v]
        if diff:
            out[name] = diff
    return out


def markdown(summary: dict, title: str) -> str:
    cap = summary["auc_cap_m"]
    v2 = any("mean_curve_distance_to_80" in v for v in summary["variants"].values())
    dxx = "mean curve / median trial (reached)" if v2 else "mean over reached (reached)"
    changes = planner_changes(summary)
    scene = summary.get("budget") == "scene"
    auc_head = f"AUC to {cap:.0f} m (%)"
    if scene:
        auc_head = f"AUC to its own cap (%) | {auc_head} | cap (m / steps)"
    lines = [f"# {title}", "",
             *(["Planner settings beyond the defaults (inference.*): "
                + "; ".join(f"{n}: {', '.join(d)}" for n, d in changes.items()), ""] if changes else []),
             *(["Budget: each trial's caps scale with its scene's coverage reference (budget=scene, "
                "caveat/eval/budget.py); the table gives the mean caps.", ""] if scene else []),
             f"| variant | trials | {auc_head} | final coverage (%) | distance (m) | d80 (m), {dxx} | "
             "d90 (m) | d95 (m) | collisions | fallbacks | plan (ms) | ended by |",
             "|" + "---|" * (14 if scene else 12)]
    for name, v in summary["variants"].items():
        reasons = ", ".join(f"{k} {n}" for k, n in v["reasons"].items())
        fb = str(v["fallbacks"])
        if "steps" in v:  # and their share of the decision steps
            fb += f" ({100 * v['fallbacks'] / max(v['steps'], 1):.1f} %)"
        auc_cells = f"{v['auc']:.1f} +- {v['auc_std']:.1f}"
        if scene:
            auc_cells += f" | {v['auc_to_cap']:.1f} | {v['max_distance']:.0f} / {v['max_steps']:.0f}"
        lines.append(
            f"| {name} | {v['trials']} | {auc_cells} | {v['final_coverage']:.1f} +- "
            f"{v['final_coverage_std']:.1f} | {v['distance']:.1f} | {_reach(v, 80)} | {_reach(v, 90)} | "
            f"{_reach(v, 95)} | {v['collisions']} | {fb} | {v['plan_ms']:.1f} | {reasons} |")
    comps = summary.get("comparisons") or []
    if comps and "ci95" in comps[0]:
        cluster = summary.get("ci") == "cluster"  # a summary without it: its trials resampled alone
        lines += ["", "| paired AUC difference | mean (points) | 95 % CI ("
                  + ("layouts, then starts, resampled" if cluster else "bootstrap") + ") | paired t (p) | Wilcoxon p | "
                  + ("Holm p (t / Wilcoxon) | " if cluster else "") + "won / lost / tied |",
                  "|" + "---|" * (7 if cluster else 6)]
        for c in comps:
            t = "-" if c["t"] is None else f"{c['t']:.2f} ({_p(c['t_p'])})"
            ci = f"[{c['ci95'][0]:+.1f}, {c['ci95'][1]:+.1f}]"
            ci += f" over {c.get('layouts')} layouts" if cluster else ""
            holm_p = f" {_p(c.get('t_p_holm'))} / {_p(c.get('wilcoxon_p_holm'))} |" if cluster else ""
            lines.append(f"| {c['variant']} - {c['against']} | {c['mean_diff']:+.1f} | {ci} | {t} | "
                         f"{_p(c['wilcoxon_p'])} |{holm_p} {c['won']} / {c['lost']} / {c['tied']} |")
    layouts = [v.get("per_layout") for v in summary["variants"].values()]
    if all(layouts) and len(layouts[0]) > 1:
        names = list(summary["variants"])
        lines += ["", "| layout (scene seed) | " + " | ".join(f"{n} AUC / final (%)" for n in names) + " |",
                  "|" + "---|" * (len(names) + 1)]
        for seed in layouts[0]:
            cells = [f"{lay[seed]['auc']:.1f} / {lay[seed]['final_coverage']:.1f}" if seed in lay else "-"
                     for lay in layouts]
            lines.append(f"| {seed} ({layouts[0][seed]['trials']} starts) | " + " | ".join(cells) + " |")
    lines += ["", "+-: sample standard deviation over trials. AUC: mean coverage over the distance grid up to the "
              "cap (a trial's final coverage held after it ends). dXX: the distance at which the mean curve and "
              "the median trial reach XX % coverage, and the number of trials that did."
              if v2 else "", ]
    return "\n".join(lines).rstrip() + "\n"


def plot_curves(summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.asarray(summary["distance_grid"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, v in summary["variants"].items():
        m = np.asarray(v["coverage_mean"])
        band = np.asarray(v["coverage_ci95"]) if "coverage_ci95" in v else np.asarray(v["coverage_std"])
        line, = ax.plot(grid, m, lw=2, label=f"{name} (n={v['trials']})")
        ax.fill_between(grid, np.clip(m - band, 0, 100), np.clip(m + band, 0, 100), color=line.get_color(), alpha=0.2)
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("coverage [%]")
    ax.set_ylim(0, 101)
    v2 = all("coverage_ci95" in v for v in summary["variants"].values())
    ax.set_title(title + ("\nmean and 95 % CI of the mean" if v2 else "\nmean +- std"), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write(out_dir: Path, summary: dict, title: str) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary))
    (out_dir / "summary.md").write_text(markdown(summary, title) + "\n")
    plot_curves(summary, out_dir / "coverage_vs_distance.png", title)


def rerender(out_dir: Path) -> None:
    """Rewrite ``summary.md`` and the figures of an evaluation from its ``summary.json`` (what the task
    derives from the trials, e.g. comparisons, recomputed), e.g. after changing the report."""
    from caveat.eval.evaluations import load

    summary = json.loads((Path(out_dir) / "summary.json").read_text())
    if not summary.get("title"):
        n = next(iter(summary["variants"].values()))["trials"]
        summary["title"] = f"{summary.get('env')}: {Path(out_dir).name} ({n} trials, seed {summary['seed']})"
    task = load(summary.get("task", "exploration"))
    task.write(Path(out_dir), task.refresh(summary))


def coverage_at(summary: dict, distances: list[float]) -> dict[str, list[tuple[float, float]]]:
    """Per variant, the mean coverage (%) at each of ``distances`` (m) with the half-width of its 95 %
    CI over trials (Student t): the paper's way of quoting its curves ("85-90 % within 40 m")."""
    out = {}
    for name, v in summary["variants"].items():
        trials = v.get("per_trial") or []
        if not trials:
            raise DataNotFoundError(f"variant {name!r} of the summary stores no trials: re-run the evaluation")
        grid = np.asarray([float(d) for d in distances])
        curves = np.stack([on_grid(t["distance"], t["coverage"], grid) for t in trials])
        out[name] = list(zip(curves.mean(0).tolist(), ci95_halfwidth(curves).tolist(), strict=True))
    return out


@user_errors
def main(argv: list[str] | None = None) -> int:
    """``python -m caveat.eval.report``: re-render evaluation folders, or compare (``--pair``) and pool
    (``--pool``) their trials (docs/evaluation.md); ``--help`` for the three forms."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m caveat.eval.report", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Re-render evaluation folders from their summary.json (summary.md and the figures, "
                    "comparisons\nrecomputed), or compare (--pair) and pool (--pool) their trials, where a "
                    "folder's variant is\nDIR:VARIANT (default: caveat).",
        epilog="Where the coverage per metre goes (revisits, new ground): python -m caveat.eval.paths.")
    p.add_argument("folders", nargs="*", metavar="DIR",
                   help="evaluation folders to re-render (default: the current folder)")
    p.add_argument("--pair", nargs=2, metavar=("A", "B"),
                   help="the paired AUC difference A - B over the trials the two share (e.g. two policies under "
                        "the same protocol); comma-separated lists of folders pool folder k of A with folder k "
                        "of B (one folder per environment), and DIR1+DIR2+... in place of a folder averages "
                        "each trial's AUC over those folders (training seeds of one recipe on the same trials)")
    p.add_argument("--against", nargs="+", metavar=("REF", "CANDIDATE"),
                   help="each CANDIDATE paired with REF (as --pair CANDIDATE REF), with Holm-adjusted p values "
                        "over the candidates (k candidates against one reference)")
    p.add_argument("--ci", choices=CI_METHODS, default="cluster",
                   help="how --pair and --against resample for the 95 %% CI: layouts, then their starts "
                        "(cluster, the default), or trials alone (trials: how figures before the cluster "
                        "bootstrap were computed)")
    p.add_argument("--at", metavar="D1,D2,...",
                   help="with folders: print each variant's mean coverage at these distances (m), with its 95 %% "
                        "CI over trials, instead of re-rendering (e.g. --at 40,45,70,75, the paper's figures)")
    p.add_argument("--pool", nargs="+", metavar="DIR[,DIR...]",
                   help="each comma-separated list's mean AUC over all its trials, and over several lists (e.g. "
                        "training seeds of one recipe on the same trials) the mean, standard deviation and range "
                        "of those means, and how far each two lists' trials agree (mean and largest absolute AUC "
                        "difference per trial, correlation)")
    a = p.parse_args(argv)
    if a.at and not a.folders:
        p.error("--at needs the evaluation folders to read")
    if a.at and (a.pair or a.pool or a.against):
        p.error("--at reads evaluation folders: give it folders, without --pair, --against or --pool")
    if a.at:
        try:
            distances = [float(d) for d in a.at.split(",")]
        except ValueError:
            p.error(f"--at takes distances in metres separated by commas, got {a.at!r}")
        for folder in a.folders:
            path = Path(folder) / "summary.json"
            if not path.is_file():
                raise DataNotFoundError(f"{folder} holds no summary.json: not an evaluation folder")
            s = json.loads(path.read_text())
            print(f"{folder}: mean coverage (%) at " + ", ".join(f"{d:g} m" for d in distances))
            for name, cells in coverage_at(s, distances).items():
                print(f"  {name}: " + ", ".join(f"{m:.1f} +- {h:.1f}" for m, h in cells))
        return 0
    if sum(map(bool, (a.folders, a.pair, a.pool, a.against))) > 1:
        p.error("give folders to re-render, --pair A B, --against REF CANDIDATE... or --pool LIST..., one of them")
    if a.against is not None and len(a.against) < 2:
        p.error("--against needs a reference and at least one candidate")
    if a.against:
        rows = against_reference(a.against[0], a.against[1:], a.ci)
        print(f"each candidate - {a.against[0]} ({'layouts, then starts' if a.ci == 'cluster' else 'trials'} "
              f"resampled; Holm over {len(rows)} candidates):")
        for r in rows:
            lo, hi = r["ci95"]
            print(f"{r['candidate']}: {r['mean_diff']:+.1f} AUC points over {r['n']} trials, 95 % CI [{lo:+.1f}, "
                  f"{hi:+.1f}], paired t p {_p(r['t_p'])} (Holm {_p(r['t_p_holm'])}), Wilcoxon p "
                  f"{_p(r['wilcoxon_p'])} (Holm {_p(r['wilcoxon_p_holm'])})")
        return 0
    if a.pool:
        groups = [g.split(",") for g in a.pool]
        r = pool_runs(groups)
        for g, m in zip(a.pool, r["means"], strict=True):
            print(f"{g}: mean AUC {m:.1f} over {r['trials']} trials")
        if len(groups) > 1:
            print(f"over the {len(groups)} groups: mean {r['mean']:.1f}, standard deviation {r['std']:.1f}, "
                  f"range {r['min']:.1f}-{r['max']:.1f} ({r['max'] - r['min']:.1f} points)")
            for ag in r["agreement"]:
                i, j = ag["groups"]
                corr = "-" if ag["corr"] is None else f"{ag['corr']:+.2f}"
                print(f"groups {i + 1} and {j + 1}, trial by trial: AUC differs by {ag['mean_abs_diff']:.1f} points "
                      f"on average, by {ag['max_abs_diff']:.1f} at most; correlation {corr}")
        return 0
    if a.pair:
        A, B = a.pair
        r = pair_runs(A.split(","), B.split(","), a.ci)
        lo, hi = r["ci95"]
        over = f" ({r['layouts']} layouts)" if a.ci == "cluster" else ""
        print(f"{A} - {B} over {r['n']} paired trials{over}: {r['mean_diff']:+.1f} AUC points, 95 % CI "
              f"[{lo:+.1f}, {hi:+.1f}], paired t p {_p(r['t_p'])}, Wilcoxon p {_p(r['wilcoxon_p'])}, "
              f"won / lost / tied {r['won']} / {r['lost']} / {r['tied']}")
        return 0
    for d in a.folders or ["."]:
        if not (Path(d) / "summary.json").is_file():
            raise DataNotFoundError(f"{d} holds no summary.json: not an evaluation folder")
        rerender(Path(d))
        print(f"rewrote {d}/summary.md and its figures")
    return 0


if __name__ == "__main__":
    main()
