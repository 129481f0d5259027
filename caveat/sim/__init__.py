"""MuJoCo world of the paper: scene families, sensors, flight layer, coverage, gymnasium env.

Headless rendering: see :mod:`caveat` (``MUJOCO_GL`` defaults to ``egl`` without a display).
"""

from caveat.sim.scene import FAMILIES, Box, Cylinder, MeshGeom, Scene, make_scene

__all__ = ["FAMILIES", "Box", "Cylinder", "MeshGeom", "Scene", "make_scene"]
