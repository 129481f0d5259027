"""Writes the small meshes in ``assets/meshes`` (run from the repository root).

``office.obj``: a single-storey office floor, 30 m x 14 m, with floor and ceiling: a 2 m corridor
along x, five offices on each side with 1 m doors, a lobby at the west end, and a sealed 1.4 m x
1.4 m closet in the corner of one office (a closed pocket of free space, as real scans have: the
automatic start must not land there). Z-up, walls as zero-thickness double-sided quads.

``l_building.obj``: an L-shaped two-room building, walls as zero-thickness double-sided quads, a
doorway between the rooms and one to the outside, a floor, no roof, Y-up (as many CAD exports):
non-convex and open, like a real building mesh.

``office_2f.obj``: a two-storey office, 24 m x 16 m, storeys at 0 and 3.0 m (``env.mesh.levels=[0,3]``),
6.0 m high. The ground floor: a corridor along x with three rooms on each side; the upper floor: a
mezzanine slab over all of it but a 6 m x 5 m atrium above the corridor's east end, two rooms along its
north side and an open gallery around the atrium. Z-up.

``lab_building.obj``: a building-scale floor (36 m x 28 m, 3.2 m high) that no selection result
flies: the sealed test split's mesh (caveat/eval/splits.py). A ring corridor around a block of
labs, offices off its outer side, a diagonal wall across the north-east hall, dead-end rooms. Z-up.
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


def _mesh(parts) -> trimesh.Trimesh:
    verts, faces = [], []
    for v, f in parts:
        faces.extend((np.asarray(f) + len(verts)).tolist())
        verts.extend(v)
    return trimesh.Trimesh(np.asarray(verts, float), np.asarray(faces), process=False)


def _lift(parts, dz: float):
    return [([[x, y, z + dz] for x, y, z in v], f) for v, f in parts]


def _slab_with_hole(L, W, z, x0, y0, x1, y1):
    """A horizontal slab over [0, L] x [0, W] at height z, open over [x0, x1] x [y0, y1] (four quads)."""
    return [quad([0, 0, z], [L, 0, z], [L, y0, z], [0, y0, z]),
            quad([0, y1, z], [L, y1, z], [L, W, z], [0, W, z]),
            quad([0, y0, z], [x0, y0, z], [x0, y1, z], [0, y1, z]),
            quad([x1, y0, z], [L, y0, z], [L, y1, z], [x1, y1, z])]


def office_2f(storey: float = 3.0, h: float = 6.0) -> trimesh.Trimesh:
    L, W, cy0, cy1 = 24.0, 16.0, 6.5, 9.0  # ground corridor between y = 6.5 and y = 9
    ax0, ax1, ay0, ay1 = 16.0, 22.0, 5.5, 10.5  # the atrium, over the corridor's east end
    parts = [quad([0, 0, 0], [L, 0, 0], [L, W, 0], [0, W, 0]), quad([0, 0, h], [0, W, h], [L, W, h], [L, 0, h])]
    parts += [wall(0, 0, L, 0, h), wall(L, 0, L, W, h), wall(L, W, 0, W, h), wall(0, W, 0, 0, h)]
    parts += _slab_with_hole(L, W, storey, ax0, ay0, ax1, ay1)
    rooms = [0.0, 8.0, 16.0]  # three rooms per side on the ground floor, doors onto the corridor
    frac = [(r + 4.0) / L for r in rooms]
    parts += _wall_with_doors(0, cy0, ax0, cy0, storey, [f * L / ax0 for f in frac[:2]])
    parts += _wall_with_doors(0, cy1, ax0, cy1, storey, [f * L / ax0 for f in frac[:2]])
    parts += [wall(ax0, 0, ax0, ay0, storey), wall(ax0, ay1, ax0, W, storey)]  # the east rooms open into the atrium
    for x in rooms[1:2]:
        parts += [wall(x, 0, x, cy0, storey), wall(x, cy1, x, W, storey)]
    # upper floor: two rooms along the north side (doors onto the gallery), the rest an open gallery
    up = storey
    parts += _lift(_wall_with_doors(0, 11.0, L, 11.0, h - up, [0.25, 0.75], width=1.2), up)
    parts += _lift([wall(12.0, 11.0, 12.0, W, h - up)], up)
    parts += _lift([wall(ax0, ay0, ax1, ay0, 1.0), wall(ax1, ay0, ax1, ay1, 1.0), wall(ax0, ay0, ax0, ay1, 1.0)],
                   up)  # a 1 m railing round the atrium, open on its north side
    return _mesh(parts)


def lab_building(h: float = 3.2) -> trimesh.Trimesh:
    L, W = 36.0, 28.0
    parts = [quad([0, 0, 0], [L, 0, 0], [L, W, 0], [0, W, 0]), quad([0, 0, h], [0, W, h], [L, W, h], [L, 0, h])]
    parts += [wall(0, 0, L, 0, h), wall(L, 0, L, W, h), wall(L, W, 0, W, h), wall(0, W, 0, 0, h)]
    # the ring corridor: 2 m wide, between the outer offices (6 m deep) and the inner block
    o, c = 6.0, 2.0
    x0, y0, x1, y1 = o, o, L - o, W - o  # the ring's outer edge
    parts += _wall_with_doors(x0, y0, x1, y0, h, [0.1, 0.35, 0.6, 0.85])  # south offices' doors
    parts += _wall_with_doors(x0, y1, x1, y1, h, [0.15, 0.5])  # north: two offices, then the hall
    parts += _wall_with_doors(x0, y0, x0, y1, h, [0.3, 0.7])
    parts += _wall_with_doors(x1, y0, x1, y1, h, [0.5])
    ix0, iy0, ix1, iy1 = x0 + c, y0 + c, x1 - c, y1 - c  # the inner block of labs, doors onto the ring
    parts += _wall_with_doors(ix0, iy0, ix1, iy0, h, [0.2, 0.8], width=1.2)
    parts += _wall_with_doors(ix0, iy1, ix1, iy1, h, [0.5], width=1.2)
    parts += [wall(ix0, iy0, ix0, iy1, h), wall(ix1, iy0, ix1, iy1, h), wall(L / 2, iy0, L / 2, iy1, h)]
    # offices: partitions of the outer band (south and west; the north-east is a hall)
    for x in (12.0, 18.0, 24.0):
        parts.append(wall(x, 0, x, y0, h))
    parts.append(wall(0, 14.0, x0, 14.0, h))
    parts += [wall(12.0, y1, 12.0, W, h), wall(20.0, y1, 20.0, W, h)]
    parts.append(wall(26.0, W - 1.0, L - 1.5, y1 + 1.5, h))  # the diagonal wall across the north-east hall
    return _mesh(parts)


if __name__ == "__main__":
    out = Path("assets/meshes")
    out.mkdir(parents=True, exist_ok=True)
    written = {"l_building.obj": l_building(), "office.obj": office(), "office_2f.obj": office_2f(),
               "lab_building.obj": lab_building()}
    for name, mesh in written.items():
        mesh.export(out / name)
    print("wrote", ", ".join(str(out / n) for n in written))
