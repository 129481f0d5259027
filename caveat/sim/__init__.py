"""MuJoCo world of the paper: scene families, sensors, flight layer, coverage, gymnasium env.

Headless rendering: see :mod:`caveat` (``MUJOCO_GL`` defaults to ``egl`` without a display).
"""

from caveat.common.exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "registry": ("FAMILIES", "load_scene", "make_scene"),
    "scene": ("Box", "Cylinder", "MeshGeom", "Scene"),
})
