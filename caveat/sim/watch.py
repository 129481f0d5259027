"""Watch an episode: ``python -m caveat.sim.watch env=four_rooms seed=3 steps=60 [out=frames/]``.

With a display (and ``viewer=auto|viewer``) the MuJoCo viewer follows the UAV along a scripted
tour. Without one (or ``viewer=frames``) every step's camera frame is saved as a PNG in ``out``
(default ``watch_<family>_<seed>/``), with a top-down picture of the flown path and the observed
coverage at the end.
"""

from __future__ import annotations

import os
from pathlib import Path

import hydra
import numpy as np

from caveat.config.help import quick_help
from caveat.errors import user_errors
from caveat.sim.tools import CONFIG_DIR, load_tool_config, register_configs


def watch(c) -> Path | None:
    from PIL import Image

    from caveat.sim.env import CaveatEnv
    from caveat.sim.episode import fly_tour
    from caveat.sim.topdown import save_figure, scene_figure

    use_viewer = c.viewer == "viewer" or (c.viewer == "auto" and bool(os.environ.get("DISPLAY")))
    env = CaveatEnv(c, render_mode="rgb_array")
    env.reset(seed=c.seed, options={"scene_seed": c.seed if c.env.scene_seed is None else c.env.scene_seed})
    if use_viewer:
        import mujoco.viewer

        with mujoco.viewer.launch_passive(env.world.model, env.world.data) as viewer:
            def sync(env_, obs, info):
                viewer.sync()

            log = fly_tour(env, c.steps, on_step=sync)
        print(log.row())
        return None
    out = Path(c.out or f"watch_{env.scene.family}_{c.seed}")
    out.mkdir(parents=True, exist_ok=True)

    def save(env_, obs, info):
        Image.fromarray(env_.render()).save(out / f"camera_{info['step']:04d}.png")

    log = fly_tour(env, c.steps, on_step=save)
    title = f"{env.scene.family} seed {env.scene.seed}: {log.coverage[-1]:.1f}% after {log.steps} steps"
    fig = scene_figure(env.scene, reference=env.coverage.reference, observed=env.coverage.observed,
                       trajectory=np.array(log.poses), start=env.start, title=title)
    save_figure(fig, out / "topdown.png")
    env.close()
    print(f"{log.row()}\nframes and topdown.png in {out}/")
    return out


@quick_help("scene", example="env=four_rooms seed=3 steps=60 out=frames/")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="scene")
@user_errors
def main(cfg) -> None:
    watch(load_tool_config(cfg))


register_configs()

if __name__ == "__main__":
    main()
