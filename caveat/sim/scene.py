"""Scene description: the solid geometry of one environment, independent of MuJoCo.

A :class:`Scene` is plain data (boxes, cylinders, triangle meshes, the exploration box, a start
pose). The MuJoCo model (:mod:`caveat.sim.builder`), the exact distance field used for collision
and coverage (:class:`caveat.geometry.PrimitiveSet`) and the exported triangle mesh
(:meth:`Scene.to_trimesh`) are all derived from it, so the three always agree.

Scene families live in :mod:`caveat.sim.registry` (``make_scene``, ``load_scene``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from caveat.geometry.bvh import TriangleBVH
from caveat.geometry.distance import PrimitiveSet
from caveat.geometry.transforms import axis_rotation, rot_z

KINDS = ("floor", "ceiling", "wall", "partition", "column", "crate", "pipe", "duct", "tray", "mesh")


@dataclass
class Box:
    """An oriented box: ``center`` (m), ``half`` extents (m), rotation ``yaw`` (rad) about +z."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float = 0.0
    kind: str = "wall"
    material: str = "concrete"

    @property
    def rot(self) -> np.ndarray:
        return rot_z(self.yaw)


@dataclass
class Cylinder:
    """A finite cylinder along world ``axis`` ('x', 'y' or 'z'): ``radius`` and ``half_length`` (m)."""

    center: tuple[float, float, float]
    radius: float
    half_length: float
    axis: str = "z"
    kind: str = "pipe"
    material: str = "metal"

    @property
    def rot(self) -> np.ndarray:
        return axis_rotation(self.axis)


@dataclass
class MeshGeom:
    """A triangle mesh in world coordinates: ``vertices`` (V, 3) m, ``faces`` (F, 3) int."""

    vertices: np.ndarray
    faces: np.ndarray
    kind: str = "mesh"
    material: str = "mesh"

    @property
    def triangles(self) -> np.ndarray:
        return np.asarray(self.vertices, dtype=float)[np.asarray(self.faces, dtype=np.int64)]


@dataclass
class Opening:
    """A door or gap in a wall, kept for plots and for clutter keep-out zones (m)."""

    center: tuple[float, float]
    width: float
    axis: str  # 'x' if the wall runs along x, else 'y'
    z: float = 0.0  # the floor height of its storey (m)


@dataclass
class Scene:
    """One environment.

    ``bounds`` is the exploration box ``(lo, hi)`` (m, world frame): the UAV flies and coverage is
    measured inside it. ``floor_z`` is the floor height under the start (the odometry origin's
    z). ``start`` is a default feasible start ``(x, y, z, yaw)``; environments may sample others.
    ``levels`` holds the floor heights of a building's storeys, lowest first (empty: one storey, at
    ``floor_z``): the flight band, the expert's box and the coverage reference span from the lowest
    storey's band to the highest's (:meth:`span`).
    """

    family: str
    seed: int
    bounds: tuple[np.ndarray, np.ndarray]
    floor_z: float
    start: tuple[float, float, float, float]
    boxes: list[Box] = field(default_factory=list)
    cylinders: list[Cylinder] = field(default_factory=list)
    meshes: list[MeshGeom] = field(default_factory=list)
    openings: list[Opening] = field(default_factory=list)
    markers: list = field(default_factory=list)  # caveat.sim.marker.Marker: visual only, on a wall's face
    params: dict[str, Any] = field(default_factory=dict)
    levels: list[float] = field(default_factory=list)  # storeys' floor heights (m); empty: [floor_z]

    @property
    def storeys(self) -> list[float]:
        """The floor heights of the storeys, lowest first."""
        return [float(z) for z in self.levels] or [float(self.floor_z)]

    def span(self, band) -> tuple[float, float]:
        """Absolute heights of a band given above the floor, ``(low, high)``, stretched over every
        storey: from ``low`` above the lowest floor to ``high`` above the highest."""
        return self.storeys[0] + float(band[0]), self.storeys[-1] + float(band[1])

    @cached_property
    def primitives(self) -> PrimitiveSet:
        """Exact distance field of every solid in the scene (see :mod:`caveat.geometry.distance`)."""
        tris = (np.concatenate([m.triangles for m in self.meshes]) if self.meshes
                else np.zeros((0, 3, 3)))
        return PrimitiveSet(
            box_center=[b.center for b in self.boxes] or np.zeros((0, 3)),
            box_rot=[b.rot for b in self.boxes] or np.zeros((0, 3, 3)),
            box_half=[b.half for b in self.boxes] or np.zeros((0, 3)),
            cyl_center=[c.center for c in self.cylinders] or np.zeros((0, 3)),
            cyl_rot=[c.rot for c in self.cylinders] or np.zeros((0, 3, 3)),
            cyl_radius=[c.radius for c in self.cylinders] or np.zeros(0),
            cyl_half=[c.half_length for c in self.cylinders] or np.zeros(0),
            mesh=TriangleBVH.build(tris) if len(tris) else TriangleBVH.empty(),
        )

    def clearance(self, points: np.ndarray, cap: float = 1.0) -> np.ndarray:
        """Distance (m) from points (..., 3) to the nearest surface, clipped at ``cap``."""
        return self.primitives.distance(points, cap)

    @property
    def extent(self) -> np.ndarray:
        lo, hi = self.bounds
        return np.asarray(hi) - np.asarray(lo)

    def to_trimesh(self, sections: int = 64):
        """The scene as one ``trimesh.Trimesh`` (cylinders tessellated with ``sections`` sides)."""
        import trimesh

        parts = []
        for b in self.boxes:
            t = np.eye(4)
            t[:3, :3] = b.rot
            t[:3, 3] = b.center
            parts.append(trimesh.creation.box(extents=2.0 * np.asarray(b.half), transform=t))
        for c in self.cylinders:
            t = np.eye(4)
            t[:3, :3] = c.rot
            t[:3, 3] = c.center
            parts.append(trimesh.creation.cylinder(radius=c.radius, height=2.0 * c.half_length,
                                                   sections=sections, transform=t))
        for m in self.meshes:
            parts.append(trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.faces), process=False))
        return trimesh.util.concatenate(parts)

    def summary(self) -> dict[str, Any]:
        lo, hi = self.bounds
        return {
            "family": self.family,
            "seed": self.seed,
            "bounds": [np.round(lo, 3).tolist(), np.round(hi, 3).tolist()],
            "boxes": len(self.boxes),
            "cylinders": len(self.cylinders),
            "mesh_triangles": int(sum(len(m.faces) for m in self.meshes)),
            "openings": len(self.openings),
            "markers": len(self.markers),
            "start": [round(float(v), 3) for v in self.start],
            **({"levels": [round(z, 3) for z in self.storeys]} if self.levels else {}),
        }
