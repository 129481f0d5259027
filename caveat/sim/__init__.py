"""MuJoCo world of the paper: scene families, sensors, flight layer, coverage, gymnasium env.

Headless rendering: see :mod:`caveat` (``MUJOCO_GL`` defaults to ``egl`` without a display).
"""

from caveat.common.exports import lazy_exports

EXPORTS = {
    "FAMILIES": "registry",
    "load_scene": "registry",
    "make_scene": "registry",
    "Box": "scene",
    "Cylinder": "scene",
    "MeshGeom": "scene",
    "Scene": "scene",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS)
