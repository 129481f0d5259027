"""Servoing evaluation (``python -m caveat.eval task=servoing``): trials, camera degradation, report.

A trial resets a servoing scene from a seeded start (the tag in view) and flies the planner until the
camera reaches the close view (:func:`caveat.sim.servoing.close_view`: ``reason`` ``success``), the
planner declares itself done, the UAV stalls (moved less than ``stall_move`` m over ``stall_steps``
steps without success), or ``servoing.max_steps`` steps pass. Per trial: success, time and distance
flown to success, target-loss events (the tag was in view and left it), collisions, fallbacks.

``degrade`` (``op -> strength``, operations of :mod:`caveat.data.augment`) is applied to every image
the planner sees at exactly that strength, seeded per trial: the held-out camera degradations of the
sweep (``ablation=degradation``) are stronger than anything the augmented policy saw in training.

The report has the summary table (``summary.md``, ``summary.json``), success rates per variant
(``success.png``, grouped by degradation level when the variants form a policy x level grid) and
top-down approach trajectories with headings in the tag's frame (``approaches.png``, paper Fig. 7),
the first trial's start image under each degradation level (``degradations.png``), and per-trial
top-down pictures of the scene.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from caveat.config import EvalConfig
from caveat.eval.evaluations import EvalTask
from caveat.eval.metrics import fmt
from caveat.eval.trial import TrialHooks, fly


def degrade(image: np.ndarray, levels: dict[str, float], generator) -> np.ndarray:
    """``image`` (H, W) uint8 with each operation of ``levels`` applied at exactly its strength (in
    :data:`caveat.data.augment.ORDER`; barrel distortion, horizontal motion, fresh noise per call)."""
    if not levels or not any(levels.values()):
        return image
    import torch

    from caveat.data.augment import ORDER, apply

    x = torch.from_numpy(np.asarray(image, np.float32))[None]
    one = torch.ones(1)
    for name in ORDER:
        s = float(levels.get(name, 0.0))
        if s > 0:
            sign = -one if name == "distortion" else one
            x = apply(name, x, s * one, sign, 0 * one, generator).clamp(0, 255)
    return x[0].round().to(torch.uint8).numpy()


def level_name(levels: dict[str, float]) -> str:
    on = {k: v for k, v in (levels or {}).items() if v}
    return "clean" if not on else " + ".join(f"{k} {v:g}" for k, v in sorted(on.items()))


class ServoHooks(TrialHooks):
    """Servoing's part of a trial: degraded images, the tag's view per step, success and stall rules."""

    def __init__(self, cfg: EvalConfig) -> None:
        self.cfg = cfg

    def begin(self, env, obs, info, seed) -> None:
        import torch

        self.generator = torch.Generator().manual_seed(seed)
        self.views = [info["target"].as_dict()]

    def observe(self, obs: dict) -> dict:
        obs["image"] = degrade(obs["image"], self.cfg.degrade, self.generator)
        return obs

    def stop_before_act(self, info: dict) -> str | None:
        from caveat.sim.servoing import close_view

        return "success" if close_view(self.views[-1], self.cfg.servoing) else None

    def stop_after_step(self, step: int, info: dict, trial: dict) -> str | None:
        from caveat.sim.servoing import close_view

        c, poses = self.cfg, trial["poses"]
        self.views.append(info["target"].as_dict())
        if len(poses) > c.stall_steps and not close_view(self.views[-1], c.servoing):
            moved = np.linalg.norm(np.asarray(poses[-1][:3]) - np.asarray(poses[-1 - c.stall_steps][:3]))
            if moved < c.stall_move:
                return "stalled"
        return None

    def result(self, reason: str, trial: dict, env) -> dict:
        from caveat.sim.servoing import close_view, servo_outcome

        c = self.cfg
        if reason != "success" and close_view(self.views[-1], c.servoing):
            reason = "success"
        m = env.scene.markers[0]
        return {"marker": {"center": list(m.center), "yaw": m.yaw, "size": m.size}, "views": self.views,
                "reason": reason, **servo_outcome(self.views, trial["distance"], c.servoing, c.flight.decision_dt)}


def run_servo_trial(cfg: EvalConfig, index: int, policy=None, env=None) -> dict:
    """One servoing trial (see the module docstring)."""
    return fly(cfg, index, policy if cfg.planner == "caveat" else None, ServoHooks(cfg), env)


# ---------------------------------------------------------------------------------------------
# report


def _mean(xs) -> float | None:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def wilson(k: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate ``k / n``."""
    if n == 0:
        return 0.0, 1.0
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(0.95, method="wilson")
    return float(ci.low), float(ci.high)


def mcnemar(a: list[bool], b: list[bool]) -> dict:
    """Paired comparison of two variants on the same trials: ``a_only`` / ``b_only`` successes and the
    exact two-sided McNemar p-value (binomial test on the discordant pairs)."""
    a_only = sum(x and not y for x, y in zip(a, b, strict=True))
    b_only = sum(y and not x for x, y in zip(a, b, strict=True))
    from scipy.stats import binomtest

    p = 1.0 if a_only + b_only == 0 else float(binomtest(a_only, a_only + b_only, 0.5).pvalue)
    return {"a_only": a_only, "b_only": b_only, "p": p}


def summarize(results: dict[str, list[dict]], cfgs: dict[str, EvalConfig]) -> dict:
    variants = {}
    for name, trials in results.items():
        n, k = len(trials), sum(bool(t["success"]) for t in trials)
        lo, hi = wilson(k, n)
        c = cfgs[name]
        variants[name] = {
            "trials": n, "successes": k, "success_rate": k / max(n, 1), "success_ci95": [lo, hi],
            "time_to_success_s": _mean(t["time_to_success"] for t in trials),
            "distance_to_success_m": _mean(t["distance_to_success"] for t in trials),
            "target_losses": float(np.mean([t["target_losses"] for t in trials])),
            "trials_with_loss": int(sum(t["target_losses"] > 0 for t in trials)),
            "visible_fraction": float(np.mean([t["visible_fraction"] for t in trials])),
            "final_distance_m": float(np.mean([t["final_distance"] for t in trials])),
            "collisions": int(sum(t["collisions"] for t in trials)),
            "fallbacks": int(sum(t["fallbacks"] for t in trials)),
            "plan_ms": float(np.mean([t["plan_ms_mean"] for t in trials])),
            "reasons": {r: sum(t["reason"] == r for t in trials) for r in sorted({t["reason"] for t in trials})},
            "planner": c.planner, "policy": c.policy, "degradation": level_name(c.degrade),
            "per_trial": trials,
        }
    return {"task": "servoing", "variants": variants}


def markdown(summary: dict, title: str) -> str:
    rows = [f"## {title}", "",
            "| variant | degradation | success | 95% CI | time to success (s) | distance to success (m) | "
            "target losses / trial | trials with a loss | tag in view | collisions | fallbacks | plan ms |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, v in summary["variants"].items():
        lo, hi = v["success_ci95"]
        rows.append(f"| {name} | {v['degradation']} | {v['successes']}/{v['trials']} ({100 * v['success_rate']:.0f}%) "
                    f"| {100 * lo:.0f}-{100 * hi:.0f}% | {fmt(v['time_to_success_s'])} "
                    f"| {fmt(v['distance_to_success_m'], 2)} | {v['target_losses']:.2f} | {v['trials_with_loss']} "
                    f"| {100 * v['visible_fraction']:.0f}% | {v['collisions']} | {v['fallbacks']} "
                    f"| {v['plan_ms']:.0f} |")
    grid = _grid(summary)
    if grid:
        levels, policies, table = grid
        full = [p for p in policies if all((lv, p) in table for lv in levels)]
        pair = full[-2:] if len(full) >= 2 else []
        head = f" | {pair[1]} vs {pair[0]}: paired (McNemar p)" if pair else ""
        rows += ["", "Success rate by camera degradation (rows) and policy (columns), same starts in every cell:", "",
                 "| degradation | " + " | ".join(policies) + head + " |",
                 "|---|" + "---|" * (len(policies) + bool(pair))]
        for lv in levels:
            cells = []
            for p in policies:
                v = table.get((lv, p))
                cells.append("-" if v is None else f"{v['successes']}/{v['trials']} ({100 * v['success_rate']:.0f}%)")
            if pair:
                a, b = ([bool(t["success"]) for t in table[(lv, p)]["per_trial"]] for p in pair)
                m = mcnemar(b, a)
                cells.append(f"{m['a_only']} won, {m['b_only']} lost (p = {m['p']:.2f})")
            rows.append(f"| {lv} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _grid(summary: dict):
    """(levels, policies, {(level, policy): variant}) when the variants cover several policies and levels."""
    vs = summary["variants"].values()
    policies = list(dict.fromkeys(v["policy"] or v["planner"] for v in vs))
    levels = list(dict.fromkeys(v["degradation"] for v in vs))
    if len(policies) < 2 or len(levels) < 2:
        return None
    return levels, policies, {(v["degradation"], v["policy"] or v["planner"]): v for v in vs}


def plot_success(summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = _grid(summary)
    fig, ax = plt.subplots(figsize=(8, 4))
    if grid:
        levels, policies, table = grid
        width = 0.8 / len(policies)
        for j, p in enumerate(policies):
            xs, ys, err = [], [], [[], []]
            for i, lv in enumerate(levels):
                v = table.get((lv, p))
                if v is None:
                    continue
                xs.append(i + (j - (len(policies) - 1) / 2) * width)
                ys.append(100 * v["success_rate"])
                err[0].append(100 * (v["success_rate"] - v["success_ci95"][0]))
                err[1].append(100 * (v["success_ci95"][1] - v["success_rate"]))
            ax.bar(xs, ys, width, yerr=err, capsize=3, label=p)
        ax.set_xticks(range(len(levels)), levels, fontsize=8)
        ax.legend(fontsize=8)
    else:
        names = list(summary["variants"])
        vs = [summary["variants"][n] for n in names]
        ax.bar(range(len(names)), [100 * v["success_rate"] for v in vs],
               yerr=[[100 * (v["success_rate"] - v["success_ci95"][0]) for v in vs],
                     [100 * (v["success_ci95"][1] - v["success_rate"]) for v in vs]], capsize=3)
        ax.set_xticks(range(len(names)), names, fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate [%] (95% Wilson CI)")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def heading_marker(yaw: float) -> np.ndarray:
    """Vertices of a narrow triangle pointing along ``yaw`` (rad): a matplotlib marker for headings."""
    tri = np.array([[1.0, 0.0], [-0.6, 0.45], [-0.6, -0.45], [1.0, 0.0]])
    c, s = math.cos(yaw), math.sin(yaw)
    return tri @ np.array([[c, s], [-s, c]])


def _tag_frame(t: dict) -> np.ndarray:
    """Trial poses (T, 4) in the tag's frame: tag centre at the origin, its normal along +y."""
    m = t["marker"]
    p = np.asarray(t["poses"], float)
    c, yaw = np.asarray(m["center"][:2]), float(m["yaw"])
    rel = p[:, :2] - c
    # rotate so that the normal (cos yaw, sin yaw) maps to +y
    a = math.pi / 2 - yaw
    r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return np.column_stack([rel @ r.T, p[:, 3] + a])


def plot_approaches(summary: dict, path: Path, title: str, servo_cfg, per_variant: int = 6) -> None:
    """Top-down approach trajectories in the tag's frame, triangles for the UAV's heading (Fig. 7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    names = list(summary["variants"])
    cols = min(4, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(max(6.0, 3.6 * cols), 0.6 + 3.9 * rows), squeeze=False)
    cmap = plt.get_cmap("tab10")
    for ax, name in zip(axes.ravel(), names, strict=False):
        v = summary["variants"][name]
        for k, t in enumerate(v["per_trial"][:per_variant]):
            q = _tag_frame(t)
            col = cmap(k % 10)
            ax.plot(q[:, 0], q[:, 1], "-", color=col, lw=1.2, alpha=0.9)
            for x, y, h in q[:: max(1, len(q) // 8)]:
                ax.plot([x], [y], marker=heading_marker(h), ms=9, color=col, ls="none")
            ax.plot([q[-1, 0]], [q[-1, 1]], "o" if t["success"] else "x", color=col, ms=6)
        size = t["marker"]["size"] if v["per_trial"] else 0.8
        ax.plot([-size / 2, size / 2], [0, 0], "-", color="k", lw=5, solid_capstyle="butt")
        ax.axhline(0, color="#666", lw=1)
        ax.add_patch(Circle((0, 0), servo_cfg.success_distance, fill=False, ls="--", color="#2ca02c", lw=1))
        ax.set_aspect("equal")
        ax.set_xlim(-4.5, 4.5)
        ax.set_ylim(-0.5, 6.5)
        ax.grid(alpha=0.2)
        ax.set_title(f"{name}: {v['successes']}/{v['trials']} ({v['degradation']})", fontsize=8)
        ax.set_xlabel("along the wall [m]", fontsize=8)
        ax.set_ylabel("from the wall [m]", fontsize=8)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.suptitle(f"{title}\ntag (black) at the origin, close view (dashed),\ntriangles: heading; "
                 "o success, x failure", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(out_dir: Path, summary: dict) -> None:
    """``summary.json``, ``summary.md``, ``success.png`` and ``approaches.png`` of a servoing summary."""
    from caveat.sim.configuration import ServoingConfig

    out_dir = Path(out_dir)
    title, servo_cfg = summary["title"], ServoingConfig(**summary.get("servoing", {}))
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(summary))
    (out_dir / "summary.md").write_text(markdown(summary, title) + "\n")
    plot_success(summary, out_dir / "success.png", title)
    plot_approaches(summary, out_dir / "approaches.png", title, servo_cfg)


def degradation_strip(cfgs: dict, path: Path) -> None:
    """The first trial's start image under each distinct degradation level of the variants: what the
    policies saw."""
    import torch
    from PIL import Image, ImageDraw

    from caveat.common.runtime import episode_seed
    from caveat.sim.env import CaveatEnv

    levels = {}
    for c in cfgs.values():
        levels.setdefault(level_name(c.degrade), c)
    first = next(iter(cfgs.values()))
    env = CaveatEnv(first)
    seed = episode_seed(first.seed, 0)
    image = env.reset(seed=seed)[0]["image"]
    env.close()
    h, w = image.shape
    scale, label = 2, 16
    canvas = Image.new("L", (len(levels) * (scale * w + 4), scale * h + label), 255)
    draw = ImageDraw.Draw(canvas)
    for j, (name, c) in enumerate(levels.items()):
        img = degrade(image, c.degrade, torch.Generator().manual_seed(seed))
        canvas.paste(Image.fromarray(img).resize((scale * w, scale * h), Image.NEAREST), (j * (scale * w + 4), label))
        draw.text((j * (scale * w + 4) + 2, 2), name, fill=0)
    canvas.save(path)


def trial_pictures(cfgs: dict, results: dict, out: Path, count: int) -> None:
    """Per-trial top-down pictures: the scene, the tag, the trajectory with headings."""
    from caveat.sim.registry import load_scene
    from caveat.sim.topdown import save_figure, scene_figure

    pics = out / "trajectories"
    pics.mkdir(exist_ok=True)
    for name, trials in results.items():
        for t in trials[:count]:
            scene = load_scene(cfgs[name], t["scene_seed"])
            verdict = (f"success in {t['time_to_success']:.0f} s, {t['distance_to_success']:.1f} m" if t["success"]
                       else f"no success ({t['reason']})")
            fig = scene_figure(scene, trajectory=np.asarray(t["poses"]), start=t["start"],
                               title=f"{name}, trial {t['index']}: {verdict}, {t['target_losses']} target losses")
            ax = fig.axes[0]
            m = scene.markers[0]
            half = 0.5 * m.size * m.right[:2]
            a, b = np.asarray(m.center[:2]) - half, np.asarray(m.center[:2]) + half
            ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="#d4a017", lw=6, zorder=7, label="tag")
            p = np.asarray(t["poses"])
            for x, y, _, h in p:
                ax.plot([x], [y], marker=heading_marker(h), ms=8, color="#1f3fbf", zorder=6)
            ax.legend(loc="upper right", fontsize=8)
            save_figure(fig, pics / f"{name}_{t['index']:02d}.png", dpi=70)


def summarize_task(results: dict[str, list[dict]], cfgs: dict[str, EvalConfig], c: EvalConfig) -> dict:
    summary = summarize(results, cfgs)
    summary["servoing"] = dataclasses.asdict(c.servoing)
    return summary


def pictures(c: EvalConfig, cfgs: dict[str, EvalConfig], results: dict[str, list[dict]], out: Path) -> None:
    degradation_strip(cfgs, Path(out) / "degradations.png")
    if c.trial_plots:
        trial_pictures(cfgs, results, Path(out), c.trial_plots)


SERVOING = EvalTask("servoing", run_servo_trial, summarize_task, write, lambda s: markdown(s, s["env"]), pictures,
                    ("summary.json", "summary.md", "success.png", "approaches.png"))
