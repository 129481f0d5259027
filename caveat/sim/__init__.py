"""MuJoCo world of the paper: scene families, sensors, flight layer, coverage, gymnasium env.

Headless rendering: see :mod:`caveat` (``MUJOCO_GL`` defaults to ``egl`` without a display).
"""

from caveat.sim.registry import FAMILIES, load_scene, make_scene
from caveat.sim.scene import Box, Cylinder, MeshGeom, Scene

__all__ = ["FAMILIES", "Box", "Cylinder", "MeshGeom", "Scene", "load_scene", "make_scene"]
