"""Ray casting through Intel Embree (``embreex``, the ``[embree]`` extra), with the interface of
:class:`caveat.geometry.raycast.RayCaster`.

Embree intersects triangles, so the scene is triangulated once: a triangle mesh as it is, a box
exactly (12 triangles), a cylinder as a prism whose polygon is fine enough that its flat sides lie
within ``tolerance`` of the true surface (0.2 mm by default), with both caps. Embree does not cull
back faces, so a beam that starts inside a closed solid reports its exit, as the exact caster does.
Misses, and hits beyond ``max_range``, are ``inf``; Embree computes in float32, so ranges agree with
the exact caster to about 1e-6 of the range (``tests/geometry/test_raycast.py`` checks 1 mm).

Which backend a scene uses is ``sensors.ray_backend`` (:func:`make_caster`): ``auto`` takes Embree
for scenes with a triangle mesh when embreex is installed, where it is several times faster
(``python -m caveat.bench sim``, docs/benchmarks.md), and the exact caster for scenes of boxes and
cylinders, where the exact caster is faster and needs no tessellation.
"""

from __future__ import annotations

import math

import numpy as np

from caveat.errors import ConfigError
from caveat.geometry.distance import PrimitiveSet

BACKENDS = ("auto", "caveat", "embree")

# a unit box's 12 triangles (corner indices of the cube [-1, 1]^3, bit k = axis k positive), outward
_CORNERS = np.array([[(i >> k & 1) * 2 - 1 for k in range(3)] for i in range(8)], float)
_BOX_FACES = np.array([[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                       [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]])


def available() -> bool:
    """Whether embreex imports here."""
    try:
        import embreex.rtcore_scene  # noqa: F401
    except ImportError:
        return False
    return True


def _segments(radius: float, tolerance: float) -> int:
    """Sides of the polygon whose flat sides stay within ``tolerance`` of a circle of ``radius``."""
    if radius <= tolerance:
        return 8
    return max(8, math.ceil(math.pi / math.acos(1.0 - tolerance / radius)))


def triangulate(ps: PrimitiveSet, tolerance: float = 2e-4) -> np.ndarray:
    """Every solid of ``ps`` as triangles (F, 3, 3), world frame."""
    parts = [ps.mesh.triangles.reshape(-1, 3, 3)]
    for c, r, h in zip(ps.box_center, ps.box_rot, ps.box_half, strict=True):
        corners = c + (_CORNERS * h) @ r.T
        parts.append(corners[_BOX_FACES])
    for c, r, rad, h in zip(ps.cyl_center, ps.cyl_rot, ps.cyl_radius, ps.cyl_half, strict=True):
        n = _segments(float(rad), tolerance)
        a = 2 * np.pi * np.arange(n) / n
        # circumscribe: the polygon's sides touch the circle at their middles, so no beam passes a side
        # that the true surface would stop; its corners stick out by at most the tolerance
        ring = np.stack([np.cos(a), np.sin(a)], 1) * (rad / math.cos(math.pi / n))
        lo = np.c_[ring, np.full(n, -h)] @ r.T + c
        hi = np.c_[ring, np.full(n, h)] @ r.T + c
        j = (np.arange(n) + 1) % n
        k = np.arange(n)
        parts += [np.stack([lo[k], lo[j], hi[j]], 1), np.stack([lo[k], hi[j], hi[k]], 1),
                  np.stack([np.broadcast_to(c - h * r[:, 2], (n, 3)), lo[j], lo[k]], 1),
                  np.stack([np.broadcast_to(c + h * r[:, 2], (n, 3)), hi[k], hi[j]], 1)]
    return np.ascontiguousarray(np.concatenate(parts).reshape(-1, 3, 3))


class EmbreeCaster:
    """Casts ray bundles that share an origin through an Embree scene of the triangulated solids."""

    def __init__(self, primitives: PrimitiveSet, tolerance: float = 2e-4) -> None:
        if not available():
            raise ConfigError("sensors.ray_backend=embree needs embreex: pip install -e .[embree]")
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.primitives = primitives
        self.triangles = triangulate(primitives, tolerance)
        self._scene = rtcore_scene.EmbreeScene()
        if len(self.triangles):
            TriangleMesh(self._scene, self.triangles.astype(np.float32))

    def cast(self, origin: np.ndarray, dirs: np.ndarray, max_range: float,
             groups: np.ndarray | None = None) -> np.ndarray:
        """Ranges (K,) along unit ``dirs`` (K, 3) from ``origin`` (3,); ``inf`` for no hit within
        ``max_range``. ``groups`` is accepted for the exact caster's interface and checked the same
        way; Embree does not need it."""
        d = np.ascontiguousarray(np.asarray(dirs, dtype=np.float32).reshape(-1, 3))
        if groups is not None and (len(groups) == 0 or groups[0] != 0 or groups[-1] != len(d)):
            raise ValueError("groups must start at 0 and end at the number of rays")
        if not len(self.triangles) or not len(d):
            return np.full(len(d), np.inf)
        o = np.broadcast_to(np.asarray(origin, np.float32), d.shape).copy()
        hit = self._scene.run(o, d, output=1)
        t = np.asarray(hit["tfar"], np.float64)
        return np.where((np.asarray(hit["primID"]) >= 0) & (t <= max_range), t, np.inf)


def resolve_backend(backend: str, has_mesh: bool) -> str:
    """The backend ``backend`` means for a scene with (``has_mesh``) or without a triangle mesh:
    ``caveat`` or ``embree`` (``auto``: Embree for meshes when embreex is installed). Collection
    identities and evaluation summaries record this, not ``auto``, so that installing the extra
    never mixes two casters under one name."""
    if backend not in BACKENDS:
        raise ConfigError(f"sensors.ray_backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "auto":
        return "embree" if has_mesh and available() else "caveat"
    return backend


def make_caster(primitives: PrimitiveSet, backend: str = "auto"):
    """The ray caster for a scene: ``caveat`` (exact, :class:`RayCaster`), ``embree``, or ``auto``
    (:func:`resolve_backend`)."""
    from caveat.geometry.raycast import RayCaster

    if resolve_backend(backend, bool(len(primitives.mesh.triangles))) == "embree":
        return EmbreeCaster(primitives)
    return RayCaster(primitives)
