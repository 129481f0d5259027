"""Writes the small meshes in ``assets/meshes`` (run from the repository root).

``office.obj``: a single-storey office floor, 30 m x 14 m, with floor and ceiling: a 2 m corridor
along x, five offices on each side with 1 m doors, a lobby at the west end, and a sealed 1.4 m x
1.4 m closet in the corner of one office (a closed pocket of free space, as real scans have: the
automatic start must not land there). Z-up, walls as zero-thickness double-sided quads.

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


def _wall_with_doors(x0, y0, x1, y1, h, doors, width=1.0):
    """Quads of a straight wall from (x0, y0) to (x1, y1) with door gaps centred at fractions ``doors``."""
    length = float(np.hypot(x1 - x0, y1 - y0))
    cuts, t = [], 0.0
    for f in sorted(doors):
        a, b = f * length - width / 2, f * length + width / 2
        cuts.append((t, a))
        t = b
    cuts.append((t, length))
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    return [wall(x0 + ux * a, y0 + uy * a, x0 + ux * b, y0 + uy * b, h) for a, b in cuts if b - a > 1e-6]


def office(h: float = 3.0) -> trimesh.Trimesh:
    L, W, cy0, cy1 = 30.0, 14.0, 6.0, 8.0  # corridor between y = 6 and y = 8
    parts = [quad([0, 0, 0], [L, 0, 0], [L, W, 0], [0, W, 0]), quad([0, 0, h], [0, W, h], [L, W, h], [L, 0, h])]
    parts += [wall(0, 0, L, 0, h), wall(L, 0, L, W, h), wall(L, W, 0, W, h), wall(0, W, 0, 0, h)]
    lobby = 5.0  # open area at the west end, x in [0, 5]
    offices = np.linspace(lobby, L, 6)  # five offices per side
    doors = [(offices[i] + offices[i + 1]) / 2 for i in range(5)]
    frac = [(d - lobby) / (L - lobby) for d in doors]
    parts += _wall_with_doors(lobby, cy0, L, cy0, h, frac) + _wall_with_doors(lobby, cy1, L, cy1, h, frac)
    for x in offices[:-1]:
        parts += [wall(x, 0, x, cy0, h), wall(x, cy1, x, W, h)]
    c0 = offices[3]  # the sealed closet: the south-west corner of the fourth south office
    parts += [wall(c0, 1.4, c0 + 1.4, 1.4, h), wall(c0 + 1.4, 1.4, c0 + 1.4, 0, h)]
    verts, faces = [], []
    for v, f in parts:
        faces.extend((np.asarray(f) + len(verts)).tolist())
        verts.extend(v)
    return trimesh.Trimesh(np.asarray(verts, float), np.asarray(faces), process=False)


if __name__ == "__main__":
    out = Path("assets/meshes")
    out.mkdir(parents=True, exist_ok=True)
    l_building().export(out / "l_building.obj")
    office().export(out / "office.obj")
    print("wrote", out / "l_building.obj", out / "office.obj")
