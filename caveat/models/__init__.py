"""Policy models (torch): encoders, GRU state, FiLM U-Net, diffusion. Knows nothing of MuJoCo."""

from caveat.common.exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "policy": ("ActionNormalizer", "DiffusionPolicy", "parameter_counts"),
})
