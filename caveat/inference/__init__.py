"""Receding-horizon inference: history, rolling initialisation, local SDF guidance, fallback."""

from caveat.inference.fallback import fallback_waypoint
from caveat.inference.planner import RecedingHorizonPlanner, rolling_init
from caveat.inference.sdf import LocalSDF, blocked_segments, guide, local_sdf

__all__ = ["LocalSDF", "RecedingHorizonPlanner", "blocked_segments", "fallback_waypoint", "guide", "local_sdf",
           "rolling_init"]
