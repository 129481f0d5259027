"""Spatial kernels shared by the simulator, the expert and the planner.

Nothing here imports MuJoCo or torch: the kernels take numpy arrays and return numpy arrays.
Hot loops are numba kernels (``cache=True``), with a plain reference implementation kept beside
each one for tests.
"""

from caveat.common.exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "bvh": ("TriangleBVH",),
    "distance": ("PrimitiveSet",),
    "fps": ("farthest_point_sample", "farthest_point_sample_naive"),
    "transforms": ("quat_to_yaw", "rot_z", "wrap_angle", "yaw_to_quat"),
    "voxel": ("VoxelGrid",),
})
