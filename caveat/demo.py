"""The main job, end to end on small defaults: ``python -m caveat.demo`` (``make demo``).

Pipeline so far (simulator and expert milestones):

1. the FUEL-style expert and the nearest-frontier baseline explore the same scene from the same
   start (``env``, ``seed``), with every sensor running;
2. ``episodes`` expert demonstrations of that family are collected into
   ``out_dir/demos/<family>.h5`` (the HDF5 layout training will read), and their Table I is printed;
3. a results table is printed, and ``out_dir`` gets ``topdown.png`` (the expert's path over the
   coverage it observed), ``coverage_vs_distance.png`` (both explorers) and ``camera_frames.png``.

Training and evaluation of the policy join this job with their milestones. Any key works, e.g.
``python -m caveat.demo env=complex_topology_test seed=4 episodes=4 workers=2``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import hydra
import numpy as np
from omegaconf import OmegaConf

from caveat.config import CONFIG_DIR, CollectConfig, DemoConfig, register_configs, to_object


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

    from caveat.expert.planner import make_expert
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


def run_demo(c: DemoConfig) -> dict:
    from caveat.data.stats import dataset_stats, format_table
    from caveat.expert.collect import collect

    out = Path(c.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    print(f"1/2 exploring {c.env.family} (seed {c.seed}) with the FUEL-style expert and the nearest-frontier baseline")
    rows, _ = explore(c, out)
    print_table(rows)
    demo_file = out / "demos" / f"{c.env.family}.h5"
    print(f"\n2/2 collecting {c.episodes} expert demonstrations into {demo_file}")
    fields = {f.name for f in dataclasses.fields(CollectConfig)}
    plain = {k: v for k, v in OmegaConf.to_container(OmegaConf.structured(c)).items() if k in fields}
    collect(OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CollectConfig), plain,
                                                {"out": str(demo_file)})))
    print(format_table(dataset_stats([str(demo_file)])))
    print(f"\nwrote {out}/topdown.png, coverage_vs_distance.png, camera_frames.png and {demo_file}")
    return {"rows": rows, "demo_file": str(demo_file), "out": str(out)}


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="demo")
def main(cfg) -> None:
    run_demo(to_object(cfg))


register_configs()

if __name__ == "__main__":
    main()
