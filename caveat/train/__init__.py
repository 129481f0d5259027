"""Training of the diffusion policy: ``python -m caveat.train`` (see :mod:`caveat.train.trainer`)."""

from caveat.train.checkpoint import CheckpointError, load_checkpoint
from caveat.train.sources import load_policy

__all__ = ["CheckpointError", "load_checkpoint", "load_policy"]
