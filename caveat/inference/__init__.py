"""Receding-horizon inference: history, rolling initialisation, local SDF guidance, fallback."""

from caveat.common.exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "fallback": ("fallback_waypoint",),
    "receding_horizon": ("RecedingHorizonPlanner", "rolling_init"),
    "sdf": ("LocalSDF", "blocked_segments", "guide", "local_sdf"),
})
