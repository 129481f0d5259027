"""Export a scene as a triangle mesh: ``python -m caveat.sim.export env=four_rooms seed=3 out=scene.stl``.

Any format trimesh writes (STL, OBJ, PLY, GLB) by the file suffix. Cylinders are tessellated with
``64`` sides. The mesh is what independent checks (e.g. the LiDAR test against trimesh) use.
"""

from __future__ import annotations

from pathlib import Path

import hydra

from caveat.config.help import quick_help
from caveat.errors import user_errors
from caveat.sim.tools import CONFIG_DIR, load_tool_config, register_configs, tool_scene


def export_scene(c, out: str, sections: int = 64) -> Path:
    scene = tool_scene(c)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh = scene.to_trimesh(sections=sections)
    mesh.export(path)
    print(f"{scene.family} seed {scene.seed}: {len(mesh.faces)} triangles -> {path}")
    return path


@quick_help("scene", example="env=four_rooms seed=3 out=scene.stl")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="scene")
@user_errors
def main(cfg) -> None:
    c = load_tool_config(cfg)
    export_scene(c, c.out or f"{c.env.family}_{c.seed}.stl")


register_configs()

if __name__ == "__main__":
    main()
