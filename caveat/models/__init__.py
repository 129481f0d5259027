"""Policy models (torch): encoders, GRU state, FiLM U-Net, diffusion. Knows nothing of MuJoCo."""

from caveat.common.exports import lazy_exports

EXPORTS = {
    "ActionNormalizer": "policy",
    "DiffusionPolicy": "policy",
    "parameter_counts": "policy",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS)
