"""Spatial kernels shared by the simulator, the expert and the planner.

Nothing here imports MuJoCo or torch: the kernels take numpy arrays and return numpy arrays.
Hot loops are numba kernels (``cache=True``), with a plain reference implementation kept beside
each one for tests.
"""

from caveat.geometry.bvh import TriangleBVH
from caveat.geometry.distance import PrimitiveSet
from caveat.geometry.fps import farthest_point_sample, farthest_point_sample_naive
from caveat.geometry.transforms import quat_to_yaw, rot_z, wrap_angle, yaw_to_quat
from caveat.geometry.voxel import VoxelGrid

__all__ = [
    "PrimitiveSet",
    "TriangleBVH",
    "VoxelGrid",
    "farthest_point_sample",
    "farthest_point_sample_naive",
    "quat_to_yaw",
    "rot_z",
    "wrap_angle",
    "yaw_to_quat",
]
