"""Training of the diffusion policy: ``python -m caveat.train`` (see :mod:`caveat.train.trainer`)."""

from caveat.common.exports import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "checkpoint": ("CheckpointError", "load_checkpoint"),
    "sources": ("load_policy",),
})
