"""Map-based exploration experts (FUEL-style and nearest-frontier) and demonstration collection."""

from caveat.common.exports import lazy_exports

EXPORTS = {
    "EXPERTS": "explorers",
    "FrontierExpert": "explorers",
    "NearestFrontierExpert": "explorers",
    "make_expert": "explorers",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS)
