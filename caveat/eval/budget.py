"""A trial's caps (decision steps and distance), fixed or derived from its scene (``budget=``).

``fixed`` is the protocol's 400 steps / 200 m (``max_steps`` / ``max_distance``), sized for the room
clusters: every family of the paper and every mesh keeps it, so earlier results stay comparable.
``scene`` scales both with the scene's coverage reference (the free volume a trial must observe):
the distance cap is ``metres_per_m3`` m per m3 of reference, never below ``max_distance``, and the
step cap keeps the fixed budget's steps per metre. ``auto`` (the default) takes the family's own
(``Family.budget`` in caveat/sim/registry.py: ``scene`` for the building families). The expert
finished buildings of 1,188-1,399 m3 in 261-383 m (docs/expert.md), about 0.2-0.3 m per m3: the cap
of 0.4 m per m3 leaves it room, and the room families stay at 200 m (under 500 m3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from caveat.config import EvalConfig
from caveat.sim.registry import family

METRES_PER_M3 = 0.4  # scene budgets: metres of flight per m3 of coverage reference


@dataclass(frozen=True)
class Budget:
    """The caps of one trial and the rule that set them."""

    max_steps: int
    max_distance: float
    rule: str  # fixed | scene


def rule_of(c: EvalConfig) -> str:
    """The budget rule evaluation ``c`` uses: ``c.budget``, or the family's own for ``auto``."""
    return family(c.env.family).budget if c.budget == "auto" else c.budget


def scene_caps(reference_m3: float, max_steps: int = 400, max_distance: float = 200.0) -> tuple[int, float]:
    """Step and distance caps for a scene whose coverage reference holds ``reference_m3`` m3: the
    distance at ``METRES_PER_M3`` (rounded up to 10 m, at least ``max_distance``), and the steps at
    ``max_steps / max_distance`` per metre."""
    distance = max(float(max_distance), 10.0 * math.ceil(METRES_PER_M3 * reference_m3 / 10.0))
    return int(math.ceil(max_steps * distance / max_distance)), distance


def trial_budget(c: EvalConfig, reference_m3: float) -> Budget:
    """The caps of a trial of evaluation ``c`` in a scene whose coverage reference holds
    ``reference_m3`` m3 of free volume."""
    rule = rule_of(c)
    if rule == "fixed":
        return Budget(c.max_steps, float(c.max_distance), rule)
    return Budget(*scene_caps(reference_m3, c.max_steps, c.max_distance), rule)
