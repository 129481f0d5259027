"""The main job, end to end on small defaults: ``python -m caveat.demo`` (``make demo``).

Five stages (``stages=`` runs a subset), everything under ``out_dir``:

1. ``explore``: the FUEL-style expert and the nearest-frontier baseline explore the same scene from
   the same start (``env``, ``seed``), with every sensor running; a table and ``topdown.png``,
   ``coverage_vs_distance.png``, ``camera_frames.png``;
2. ``pretrained``: the shipped policy (``pretrained``, default ``caveat-small``) against the expert
   and a random walk: ``python -m caveat.eval checkpoint=<pretrained> env=<eval_env>
   ablation=<eval_ablation> layouts=<layouts> starts=<starts>`` plus ``eval_args``, with its own
   sensor settings, into ``pretrained/``; the results table and the paired comparisons;
3. ``collect``: expert demonstrations of ``dataset`` (default ``dataset=demo``: six episodes of each
   training family) into ``demos/`` (resumable), and their Table I;
4. ``train``: a ``model=small`` policy on them: ``python -m caveat.train train=<train_preset>``
   (default ``train=demo``) plus ``train_args``, into ``runs/``;
5. ``eval``: the same evaluation of the policy just trained, with the demonstrations' sensor and
   flight settings, into ``eval/``; prints the results table and the plot's path.

Stages 3-5 are the "train your own" part: a small budget (24 demonstrations, 600 steps), so expect
it to trail the shipped policy. Any key works, e.g. ``python -m caveat.demo train_preset=cpu
eval_ablation=rolling layouts=5 starts=4 'eval_args=["max_distance=100"]'``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import hydra
import numpy as np
from omegaconf import OmegaConf

from caveat.config import CONFIG_DIR, DemoConfig, compose_entry, register_configs, to_object
from caveat.config.help import quick_help
from caveat.errors import user_errors


def _coverage_plot(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    colors = {"fuel": "#1f3fbf", "nearest_frontier": "#d95f02"}
    for name, ro in runs.items():
        ax.plot(ro.distance, ro.coverage, lw=2, color=colors.get(name), label=name.replace("_", "-"))
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("coverage [%]")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def explore(c: DemoConfig, out: Path) -> tuple[list[dict], dict]:
    """Both explorers on the scene of ``c.env`` / ``c.seed``; pictures into ``out``."""
    from PIL import Image

    from caveat.expert.explorers import make_expert
    from caveat.expert.rollout import run_expert
    from caveat.sim.env import CaveatEnv
    from caveat.sim.topdown import save_figure, scene_figure

    env = CaveatEnv(c)
    runs, rows = {}, []
    for kind in ("fuel", "nearest_frontier"):
        ec = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(c.expert), {"kind": kind}))
        expert = make_expert(ec, c.flight, c.sensors.forward)
        ro = run_expert(env, expert, seed=c.seed)
        runs[kind] = ro
        d90 = ro.distance_to(90.0)
        rows.append({"explorer": kind, "scene": f"{env.scene.family} {env.scene.seed}", "steps": ro.steps,
                     "distance_m": round(ro.distance[-1], 1), "coverage_pct": round(ro.coverage[-1], 1),
                     "d90_m": round(d90, 1) if math.isfinite(d90) else "never", "collisions": ro.collisions,
                     "finished": ro.done, "steps_per_s": round(ro.steps / max(ro.seconds, 1e-9), 1)})
        if kind == "fuel":
            traj = np.array(ro.world + [np.r_[env.world.state.pos, env.world.state.yaw]])
            title = f"FUEL-style expert, {env.scene.family} seed {env.scene.seed}: {ro.coverage[-1]:.1f}% in " \
                    f"{ro.distance[-1]:.1f} m"
            save_figure(scene_figure(env.scene, reference=env.coverage.reference, observed=env.coverage.observed,
                                     trajectory=traj, start=env.start, title=title), out / "topdown.png")
            picks = np.linspace(0, max(len(ro.images) - 1, 0), 6).astype(int) if ro.images else []
            if len(picks):
                Image.fromarray(np.concatenate([ro.images[i] for i in picks], axis=1)).save(out / "camera_frames.png")
    env.close()
    _coverage_plot(runs, out / "coverage_vs_distance.png")
    return rows, runs


def print_table(rows: list[dict]) -> None:
    keys = list(rows[0])
    widths = [max(len(k), *(len(str(r[k])) for r in rows)) for k in keys]
    print(" | ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True)))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(" | ".join(str(r[k]).ljust(w) for k, w in zip(keys, widths, strict=True)))


def _stage(k: int, n: int, text: str) -> None:
    print(f"\n[{k}/{n}] {text}", flush=True)


def _evaluate(c: DemoConfig, out: Path, which: list[str], same_sensors: bool) -> tuple[Path, dict]:
    """``python -m caveat.eval`` of the demo's comparison into ``out``: ``which`` policy, the sensors and
    flight of the demonstrations (``same_sensors``, a policy trained here) or the eval defaults (a shipped
    policy, trained with them). Prints the tables and the plot's path."""
    from caveat.eval.report import markdown
    from caveat.eval.run import evaluate

    args = [f"env={c.eval_env}", f"ablation={c.eval_ablation}", f"layouts={c.layouts}", f"starts={c.starts}",
            f"workers={c.workers}", f"progress={c.progress}", f"out_dir={out}", *which, *c.eval_args]
    ec = compose_entry("eval", args)
    if same_sensors:
        ec = OmegaConf.merge(ec, {"sensors": OmegaConf.structured(c.sensors), "flight": OmegaConf.structured(c.flight)})
    ev_dir, summary = evaluate(to_object(ec))
    print(markdown(summary, summary["env"]).split("\n", 2)[2])
    print(f"\nplot: {ev_dir / 'coverage_vs_distance.png'} (table: {ev_dir / 'summary.md'}, "
          f"trajectories: {ev_dir / 'trajectories'}/)")
    return ev_dir, summary


def run_demo(c: DemoConfig) -> dict:
    from caveat.data.stats import dataset_stats, format_table
    from caveat.expert.collect import collect, collect_config

    out = Path(c.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demos, runs = out / "demos", out / "runs"
    stages = [s for s in ("explore", "pretrained", "collect", "train", "eval") if s in c.stages]
    result: dict = {"out": str(out), "seconds": {}}
    for k, name in enumerate(stages, 1):
        t0 = time.perf_counter()
        if name == "explore":
            _stage(k, len(stages), f"exploring {c.env.family} (seed {c.seed}) with the FUEL-style expert and the "
                   "nearest-frontier baseline")
            rows, _ = explore(c, out)
            print_table(rows)
            print(f"wrote {out}/topdown.png, coverage_vs_distance.png, camera_frames.png")
            result["rows"] = rows
        elif name == "collect":
            what = (f"dataset={c.dataset.name} ({sum(c.dataset.families.values())} episodes)" if c.dataset.families
                    else f"{c.episodes} episodes of {c.env.family}")
            _stage(k, len(stages), f"collecting expert demonstrations, {what}, into {demos}/")
            target = str(demos) if c.dataset.families else str(demos / f"{c.env.family}.h5")
            results = collect(collect_config(c, {"out": target}))
            files = [str(r.out) for r in results]
            print(format_table(dataset_stats(files)))
            result["demo_files"] = files
        elif name == "train":
            from caveat.train.trainer import train

            args = [f"train={c.train_preset}", *c.train_args]
            _stage(k, len(stages), f"training a policy on {demos}/ ({' '.join(args)}) into {runs}/")
            tc = compose_entry("train", [f"data=[{demos}]", f"runs_dir={runs}", f"progress={c.progress}", *args])
            result["run"] = str(train(to_object(tc)))
        elif name == "pretrained":
            _stage(k, len(stages), f"evaluating the shipped policy {c.pretrained} on the unseen {c.eval_env} "
                   f"against the expert and a random walk ({c.layouts} layouts x {c.starts} starts)")
            ev_dir, summary = _evaluate(c, out / "pretrained", [f"checkpoint={c.pretrained}"], same_sensors=False)
            result["pretrained"] = str(ev_dir)
            result["pretrained_summary"] = summary
        else:
            _stage(k, len(stages), f"evaluating the policy just trained, the latest run in {runs}/, the same way")
            ev_dir, summary = _evaluate(c, out / "eval", [f"runs_dir={runs}"], same_sensors=True)
            result["eval"] = str(ev_dir)
            result["summary"] = summary
        result["seconds"][name] = round(time.perf_counter() - t0, 1)
    total = sum(result["seconds"].values())
    print("\ndemo finished in " + f"{total / 60:.1f} min (" +
          ", ".join(f"{k} {v / 60:.1f}" for k, v in result["seconds"].items()) + f"); outputs in {out}/")
    return result


@quick_help("demo", example="train_preset=cpu layouts=5 starts=4")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="demo")
@user_errors
def main(cfg) -> None:
    run_demo(to_object(cfg))


register_configs()

if __name__ == "__main__":
    main()
