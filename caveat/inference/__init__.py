"""Receding-horizon inference: history, rolling initialisation, local SDF guidance, fallback."""

from caveat.common.exports import lazy_exports

EXPORTS = {
    "fallback_waypoint": "fallback",
    "RecedingHorizonPlanner": "receding_horizon",
    "rolling_init": "receding_horizon",
    "LocalSDF": "sdf",
    "blocked_segments": "sdf",
    "guide": "sdf",
    "local_sdf": "sdf",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS)
