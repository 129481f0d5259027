"""Map-based exploration experts (FUEL-style and nearest-frontier) and demonstration collection."""

from caveat.expert.planner import EXPERTS, FrontierExpert, NearestFrontierExpert, make_expert

__all__ = ["EXPERTS", "FrontierExpert", "NearestFrontierExpert", "make_expert"]
