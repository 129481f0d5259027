"""The evaluation's ablation presets (``configs/ablation/``, docs/evaluation.md).

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class AblationConfig:
    """Variants evaluated on the same trials: name -> dotted overrides of the eval config."""

    name: str = ""
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)
