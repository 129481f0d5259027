"""MuJoCo world of the paper: scene families, sensors, flight layer, coverage, gymnasium env.

Headless rendering: ``MUJOCO_GL`` defaults to ``egl`` here when it is unset (software GL works
with it on machines without a display); it only selects a backend and creates no GL context.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from caveat.sim.scene import FAMILIES, Box, Cylinder, MeshGeom, Scene, make_scene  # noqa: E402

__all__ = ["FAMILIES", "Box", "Cylinder", "MeshGeom", "Scene", "make_scene"]
