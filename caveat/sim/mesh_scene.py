"""``env=mesh``: any triangle mesh file (STL, OBJ, PLY, GLB, ...) as an environment.

Real building scans and CAD exports are non-convex and open (missing faces, zero-thickness
walls, no roof). Nothing here relies on MuJoCo contacts or on a closed volume: collisions use the
unsigned distance to the triangles, LiDAR beams hit either side of a triangle, and the coverage
reference is the free space reachable from the start (``caveat.sim.coverage``).

Without an explicit start, one is chosen automatically: among free voxels with enough clearance in
the largest free component of the box (``mesh.start_in_largest``: never a closet or a sealed corner
cell, which would report "100 % explored" after a few metres), the one that looks most *indoors*
(most of 34 probe beams hit something within 15 m, and a floor lies 0.5-3 m below), drawn with the
scene seed among the best. The floor height is the first
surface below the start.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from caveat.errors import ConfigError, DataNotFoundError
from caveat.geometry.bvh import degenerate
from caveat.geometry.raycast import RayCaster
from caveat.sim.configuration import MeshEnvConfig
from caveat.sim.freespace import FreeSpace
from caveat.sim.scene import MeshGeom, Scene

_UP = {  # rotation taking the file's up axis to +z
    "z": np.eye(3),
    "-z": np.diag([1.0, -1.0, -1.0]),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
    "x": np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]),
    "-x": np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]]),
}


def read_mesh(path: str | Path):
    """Load a mesh file as one ``trimesh.Trimesh`` (scenes are flattened); clear errors if not."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"mesh file not found: {path}")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise ConfigError(f"cannot read mesh {path}: {e}") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ConfigError(f"mesh {path} has no triangles")
    if not np.all(np.isfinite(loaded.vertices)):
        raise ConfigError(f"mesh {path} has non-finite vertex coordinates")
    return loaded


def auto_up_axis(vertices: np.ndarray) -> str:
    """``mesh.up_axis=auto``: the axis along which the mesh is thinnest (a building floor is wider and
    longer than it is tall), pointing from its floor to its ceiling (+)."""
    extent = np.ptp(np.asarray(vertices, dtype=float), axis=0)
    return "xyz"[int(np.argmin(extent))]


def transform_vertices(vertices: np.ndarray, up_axis: str, scale: float) -> np.ndarray:
    key = up_axis if up_axis.startswith("-") else up_axis.lstrip("+")
    if key not in _UP:
        raise ConfigError(f"up_axis must be one of {sorted(_UP)}, got {up_axis!r}")
    return (np.asarray(vertices, dtype=float) * scale) @ _UP[key].T


@nb.njit(cache=True)
def _clip_kernel(tris, lo, hi):
    """Sutherland-Hodgman clipping of each triangle to the box; fan-triangulated output."""
    out = np.empty((tris.shape[0] * 7, 3, 3))
    n_out = 0
    poly = np.empty((12, 3))
    nxt = np.empty((12, 3))
    for t in range(tris.shape[0]):
        n = 3
        poly[:3] = tris[t]
        for plane in range(6):
            a = plane // 2
            sign = 1.0 if plane % 2 == 0 else -1.0
            bound = lo[a] if plane % 2 == 0 else hi[a]
            m = 0
            for i in range(n):
                p, q = poly[i], poly[(i + 1) % n]
                dp, dq = sign * (p[a] - bound), sign * (q[a] - bound)
                if dp >= 0.0:
                    nxt[m] = p
                    m += 1
                if (dp >= 0.0) != (dq >= 0.0):
                    nxt[m] = p + (q - p) * (dp / (dp - dq))
                    m += 1
            n = m
            poly[:n] = nxt[:n]
            if n < 3:
                break
        for i in range(1, n - 1):
            out[n_out, 0], out[n_out, 1], out[n_out, 2] = poly[0], poly[i], poly[i + 1]
            n_out += 1
    return out[:n_out]


def crop(vertices: np.ndarray, faces: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Triangles clipped exactly to the box [lo, hi]; returns (vertices, faces) of a triangle soup."""
    tris = np.ascontiguousarray(np.asarray(vertices, dtype=float)[np.asarray(faces)])
    clipped = _clip_kernel(tris, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
    clipped = clipped[~degenerate(clipped)]
    if len(clipped) == 0:
        raise ConfigError(f"the bbox {np.r_[lo, hi].tolist()} contains no part of the mesh")
    return clipped.reshape(-1, 3), np.arange(3 * len(clipped)).reshape(-1, 3)


def _probe_dirs() -> np.ndarray:
    az = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    dirs = [np.stack([np.cos(az) * np.cos(e), np.sin(az) * np.cos(e), np.full(16, np.sin(e))], -1)
            for e in (0.0, np.radians(30.0))]
    return np.concatenate(dirs + [np.array([[0, 0, 1.0], [0, 0, -1.0]])])


def choose_start(scene: Scene, radius: float, margin: float, seed: int, voxel: float,
                 height: float = 1.2, largest: bool = True) -> tuple[tuple[float, float, float, float], float]:
    """An indoor-looking feasible start ``(x, y, z, yaw)`` and the floor height below it, in the largest
    free component of the mesh box (``largest``) or anywhere."""
    lo, hi = scene.bounds
    free = FreeSpace.compute(scene, lo, hi, voxel, radius, cap=radius + margin + voxel)
    roomy = free.clearance >= radius + margin
    if largest:  # not a closet or a sealed corner cell: the start's free component is the biggest one
        roomy &= free.largest_component()
    cand = np.argwhere(roomy)
    if len(cand) == 0:
        raise ConfigError(f"no point of the mesh box has {radius + margin:.2f} m of clearance; "
                         "check mesh.scale (units) and mesh.bbox")
    rng = np.random.default_rng(seed)
    pick = cand[rng.choice(len(cand), size=min(400, len(cand)), replace=False)]
    pts = free.grid.center_of(pick)
    caster = RayCaster(scene.primitives)
    dirs = _probe_dirs()
    score = np.empty(len(pts))
    below = np.empty(len(pts))
    for i, p in enumerate(pts):
        r = caster.cast(p, dirs, 15.0)
        below[i] = r[-1]
        score[i] = np.isfinite(r[:-1]).mean() + (0.5 if 0.5 <= r[-1] <= 3.0 else 0.0)
        score[i] -= 0.3 * abs(r[-1] - height) if np.isfinite(r[-1]) else 0.5
    best = np.flatnonzero(score >= score.max() - 0.05)
    i = int(rng.choice(best))
    p = pts[i]
    floor = float(p[2] - below[i]) if np.isfinite(below[i]) else float(lo[2])
    return (float(p[0]), float(p[1]), float(p[2]), float(rng.uniform(-np.pi, np.pi))), floor


def load_mesh_scene(cfg: MeshEnvConfig, radius: float = 0.2, seed: int = 0, margin: float = 0.5) -> Scene:
    """Scene from ``cfg.path``: up-axis fix, scaling, optional crop, start and floor height."""
    m = read_mesh(cfg.path)
    up = auto_up_axis(m.vertices) if cfg.up_axis == "auto" else cfg.up_axis
    verts = transform_vertices(m.vertices, up, cfg.scale)
    faces = np.asarray(m.faces, dtype=np.int64)
    faces = faces[~degenerate(verts[faces])]
    if len(faces) == 0:  # checked after the drop: a mesh of zero-area triangles is no world, not an empty one
        at = "" if cfg.scale == 1 else f" at env.mesh.scale={cfg.scale}"
        raise ConfigError(f"mesh {cfg.path}: all {len(m.faces)} triangles are degenerate (zero area{at}); "
                          "it has no surface to fly in")
    if cfg.bbox is not None:
        lo, hi = np.asarray(cfg.bbox[:3], float), np.asarray(cfg.bbox[3:], float)
        verts, faces = crop(verts, faces, lo, hi)
    else:
        lo, hi = verts.min(axis=0), verts.max(axis=0)
    if np.any(hi - lo < 2 * radius):
        raise ConfigError(f"mesh box {np.round(lo, 3).tolist()}..{np.round(hi, 3).tolist()} is smaller than the "
                         f"UAV; check mesh.scale={cfg.scale} (the file's units) and mesh.up_axis")
    scene = Scene(family="mesh", seed=int(seed), bounds=(lo, hi), floor_z=float(lo[2]),
                  start=(0.0, 0.0, 0.0, 0.0), meshes=[MeshGeom(verts, faces)],
                  params={"path": str(cfg.path), "up_axis": up, "scale": cfg.scale, "bbox": cfg.bbox})
    if cfg.start is not None:
        start = tuple(float(v) for v in cfg.start)
        clearance = float(scene.clearance(np.array(start[:3])[None], cap=10.0)[0])
        if clearance < radius:
            raise ConfigError(f"mesh.start {list(start)} is {clearance:.3f} m from the mesh, closer than "
                             f"the cage radius {radius} m")
        below = RayCaster(scene.primitives).cast(np.array(start[:3]), np.array([[0, 0, -1.0]]), 1e3)[0]
        floor = float(start[2] - below) if np.isfinite(below) else float(lo[2])
    else:
        voxel = float(np.clip(max(hi - lo) / 150.0, 0.1, 0.5))
        start, floor = choose_start(scene, radius, margin, seed, voxel, largest=cfg.start_in_largest)
    scene.start = start
    scene.floor_z = floor if cfg.floor_z is None else float(cfg.floor_z)
    if cfg.levels:  # the storeys of a building: the lowest is the floor
        if cfg.floor_z is not None and abs(cfg.floor_z - cfg.levels[0]) > 1e-6:
            raise ConfigError(f"mesh.floor_z={cfg.floor_z} and mesh.levels={list(cfg.levels)} disagree: the lowest "
                              "storey is the floor; give one of them")
        if not (lo[2] - 1e-6 <= cfg.levels[0] and cfg.levels[-1] < hi[2]):
            raise ConfigError(f"mesh.levels {list(cfg.levels)} lie outside the mesh box's heights "
                              f"{lo[2]:.2f}..{hi[2]:.2f} m")
        scene.levels = [float(z) for z in cfg.levels]
        scene.floor_z = scene.levels[0]
    return scene


@dataclass
class MeshParams(MeshEnvConfig):
    """The ``mesh`` family's parameters: ``env.mesh`` and the UAV's cage radius (``flight.radius``)."""

    radius: float = 0.2


def mesh_family(seed: int, p: MeshParams) -> Scene:
    """The registry's builder of ``env=mesh`` (:func:`load_mesh_scene` with the cage radius of ``p``)."""
    if not p.path:
        raise ConfigError("env=mesh needs env.mesh.path=<file> (STL, OBJ, PLY, ...)")
    return load_mesh_scene(p, radius=p.radius, seed=seed)
