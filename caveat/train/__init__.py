"""Training of the diffusion policy: ``python -m caveat.train`` (see :mod:`caveat.train.trainer`)."""

from caveat.common.exports import lazy_exports

EXPORTS = {
    "CheckpointError": "checkpoint",
    "load_checkpoint": "checkpoint",
    "load_policy": "sources",
}
__all__ = sorted(EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, EXPORTS)
