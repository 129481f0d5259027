"""Top-down picture of a scene: ``python -m caveat.sim.render env=four_rooms seed=3 out=scene.png``.

Draws the solids that reach into the coverage band, the coverage reference set (blue), doors
and the start pose; prints the scene summary. A building of several storeys gets one picture per
storey (``scene_storey0.png``, ``scene_storey1.png``, ...).
"""

from __future__ import annotations

from pathlib import Path

import hydra
import numpy as np

from caveat.config.help import quick_help
from caveat.errors import user_errors
from caveat.sim.tools import CONFIG_DIR, load_tool_config, register_configs, tool_scene


def render_scene(c, out: str) -> dict:
    from caveat.sim.coverage import CoverageReference
    from caveat.sim.topdown import save_figure, scene_figure

    scene = tool_scene(c)
    band = c.coverage.z_band
    ref = CoverageReference.build(scene, np.array(scene.start[:3]), c.coverage.voxel, c.flight.radius,
                                  tuple(band) if band else None)
    storeys = scene.storeys
    paths = []
    for k, floor in enumerate(storeys):  # one picture per storey of a building (one storey: ``out``)
        zb = (floor + band[0], floor + band[1]) if band else None
        title = f"{scene.family} (seed {scene.seed}): {ref.count} reference voxels"
        path = Path(out)
        if len(storeys) > 1:
            title += f", storey {k} (floor at {floor:.2f} m)"
            path = path.with_name(f"{path.stem}_storey{k}{path.suffix}")
        paths.append(str(save_figure(scene_figure(scene, band=zb, reference=ref, title=title), path)))
    summary = scene.summary() | {"reference_voxels": ref.count, "png": ", ".join(paths)}
    return summary


@quick_help("scene", example="env=four_rooms seed=3 out=scene.png")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="scene")
@user_errors
def main(cfg) -> None:
    c = load_tool_config(cfg)
    out = c.out or f"{c.env.family}_{c.seed}.png"
    for k, v in render_scene(c, out).items():
        print(f"{k:>18}: {v}")


register_configs()

if __name__ == "__main__":
    main()
