"""Trail memory: the UAV's own past positions, seen from its current pose (docs/policy.md, "Trail memory").

The GRU sees the last ``window`` observations; what lies further back is forgotten, and the policy
flies back into rooms it has left (docs/studies/revisits.md). A trail is
the cheapest memory that does not forget: with ``model.trail = M`` and ``model.trail_stride = s``, the
policy also reads the positions it held at steps ``t - s, t - 2 s, ..., t - M s``, relative to its
current position and rotated into its current heading. It holds no geometry: odometry only, no map.

This one function builds the trail in training (:class:`caveat.data.dataset.SegmentDataset`, from
the recorded poses) and in flight (:class:`caveat.inference.receding_horizon.RecedingHorizonPlanner`, from the
poses seen so far), so both read the same numbers.
"""

from __future__ import annotations

import numpy as np

from caveat.geometry.transforms import quats_to_yaws

TRAIL_FEATURES = 4  # forward, left, up offsets (m) and the age j / M of each trail point


def trail_at(poses: np.ndarray, steps: np.ndarray | list[int], count: int, stride: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """The trails of an episode's ``steps`` (K,) from its poses (T, 7), odometry frame.

    Returns ``trail`` (K, count, 4) float32 and ``valid`` (K, count) bool. Row j of step t is the
    position of step ``t - (j + 1) * stride`` in the frame of step t (x forward along its heading,
    y left, z up; metres) and its age ``(j + 1) / count``; rows before the episode's first step are
    zero and invalid.
    """
    if count < 1 or stride < 1:
        raise ValueError(f"a trail needs count >= 1 and stride >= 1, got {count} and {stride}")
    p = np.asarray(poses, np.float64)
    t = np.asarray(steps, np.int64).reshape(-1)
    if p.ndim != 2 or p.shape[1] != 7:
        raise ValueError(f"poses must have shape (T, 7), got {p.shape}")
    if t.size and (t.min() < 0 or t.max() >= len(p)):
        raise ValueError(f"steps must lie in [0, {len(p) - 1}], got {t.min()} .. {t.max()}")
    back = t[:, None] - stride * np.arange(1, count + 1)[None]  # (K, count) earlier steps
    valid = back >= 0
    src = p[np.clip(back, 0, None), :3]  # (K, count, 3)
    d = src - p[t, None, :3]
    yaw = quats_to_yaws(p[t, 3:7])[:, None]
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2],
                    np.broadcast_to(np.arange(1, count + 1) / count, back.shape)], axis=-1)
    out[~valid] = 0.0
    return out.astype(np.float32), valid
