"""Writes the small meshes in ``assets/meshes`` (run from the repository root).

``l_building.obj``: an L-shaped two-room building, walls as zero-thickness double-sided quads, a
doorway between the rooms and one to the outside, a floor, no roof, Y-up (as many CAD exports):
non-convex and open, like a real building mesh.
"""

from pathlib import Path

import numpy as np
import trimesh


def quad(a, b, c, d):
    return [a, b, c, d], [[0, 1, 2], [0, 2, 3]]


def wall(x0, y0, x1, y1, h):
    return quad([x0, y0, 0], [x1, y1, 0], [x1, y1, h], [x0, y0, h])


def l_building(h: float = 2.8) -> trimesh.Trimesh:
    parts = [
        quad([0, 0, 0], [8, 0, 0], [8, 4, 0], [0, 4, 0]),  # floor, room A
        quad([0, 4, 0], [4, 4, 0], [4, 9, 0], [0, 9, 0]),  # floor, room B
        wall(0, 0, 8, 0, h), wall(8, 0, 8, 4, h), wall(8, 4, 4, 4, h),
        wall(4, 4, 4, 9, h), wall(4, 9, 0, 9, h), wall(0, 9, 0, 4, h),
        wall(0, 4, 0, 2.2, h), wall(0, 1.2, 0, 0, h),  # outside door at y in [1.2, 2.2]
        wall(0, 4, 1.2, 4, h), wall(2.3, 4, 4, 4, h),  # inner doorway at x in [1.2, 2.3]
    ]
    verts, faces = [], []
    for v, f in parts:
        faces.extend((np.asarray(f) + len(verts)).tolist())
        verts.extend(v)
    m = trimesh.Trimesh(np.asarray(verts, float), np.asarray(faces), process=False)
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # z-up -> y-up
    return m


if __name__ == "__main__":
    out = Path("assets/meshes")
    out.mkdir(parents=True, exist_ok=True)
    l_building().export(out / "l_building.obj")
    print("wrote", out / "l_building.obj")
