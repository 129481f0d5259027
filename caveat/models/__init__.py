"""Policy models (torch): encoders, GRU state, FiLM U-Net, diffusion. Knows nothing of MuJoCo."""

from caveat.models.policy import ActionNormalizer, DiffusionPolicy, parameter_counts

__all__ = ["ActionNormalizer", "DiffusionPolicy", "parameter_counts"]
