"""Spatial kernels shared by the simulator, the expert and the planner.

Nothing here imports MuJoCo or torch: the kernels take numpy arrays and return numpy arrays.
Hot loops are numba kernels (``cache=True``), with a plain reference implementation kept beside
each one for tests.
"""

from caveat.common.exports import lazy_exports

EXPORTS = {
    "TriangleBVH": "bvh",
    "PrimitiveSet": "distance",
    "farthest_point_sample": "fps",
    "farthest_point_sample_naive": "fps",
    "quat_to_yaw": "transforms",
    "rot_z": "transforms",
    "wrap_angle": "transforms",
    "yaw_to_quat": "transforms",
    "VoxelGrid": "voxel",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS)
