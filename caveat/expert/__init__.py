"""Map-based exploration experts (FUEL-style and nearest-frontier) and demonstration collection."""

from caveat.common.exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "explorers": ("EXPERTS", "FrontierExpert", "NearestFrontierExpert", "make_expert"),
})
