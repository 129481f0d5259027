"""The main job, end to end on small defaults: ``python -m caveat.demo`` (``make demo``).

Today (simulator milestone) it builds a scene, flies a scripted tour through the gymnasium
environment with all sensors running, prints a results table and writes pictures to ``out``
(default ``demo_out/``): the top-down path over the observed coverage, coverage against distance,
and a strip of camera frames. Its final form (collect -> train -> eval) arrives with the
evaluation milestone. Any scene key works: ``python -m caveat.demo env=complex_topology_test seed=4``.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import numpy as np

from caveat.sim.tools import CONFIG_DIR, load_tool_config, register_configs


def _coverage_plot(log, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(log.distance, log.coverage, color="#1f3fbf", lw=2, label="scripted tour")
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("coverage [%]")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_demo(c) -> dict:
    from PIL import Image

    from caveat.sim.env import CaveatEnv
    from caveat.sim.episode import fly_tour
    from caveat.sim.topdown import save_figure, scene_figure

    out = Path(c.out or "demo_out")
    out.mkdir(parents=True, exist_ok=True)
    env = CaveatEnv(c)
    seed = c.seed if c.env.scene_seed is None else c.env.scene_seed
    env.reset(seed=c.seed, options={"scene_seed": seed})
    frames = []

    def keep(env_, obs, info):
        if info["step"] % max(1, c.steps // 6) == 0 and len(frames) < 6:
            frames.append(obs["image"])

    log = fly_tour(env, c.steps, on_step=keep)
    title = f"{env.scene.family} seed {env.scene.seed}: {log.coverage[-1]:.1f}% in {log.distance[-1]:.1f} m"
    save_figure(scene_figure(env.scene, reference=env.coverage.reference, observed=env.coverage.observed,
                             trajectory=np.array(log.poses), start=env.start, title=title), out / "topdown.png")
    _coverage_plot(log, out / "coverage_vs_distance.png")
    if frames:
        Image.fromarray(np.concatenate(frames, axis=1)).save(out / "camera_frames.png")
    env.close()
    return {"scene": f"{env.scene.family} seed {env.scene.seed}", **log.row(), "out": str(out)}


def print_table(row: dict) -> None:
    keys = list(row)
    widths = [max(len(k), len(str(row[k]))) for k in keys]
    print(" | ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True)))
    print("-+-".join("-" * w for w in widths))
    print(" | ".join(str(row[k]).ljust(w) for k, w in zip(keys, widths, strict=True)))


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="demo")
def main(cfg) -> None:
    row = run_demo(load_tool_config(cfg))
    print_table(row)
    print(f"\nwrote {row['out']}/topdown.png, coverage_vs_distance.png, camera_frames.png")


register_configs()

if __name__ == "__main__":
    main()
