"""A trial's caps (decision steps and distance), fixed or derived from its scene (``budget=``).

``fixed`` is the protocol's 400 steps / 200 m (``max_steps`` / ``max_distance``), sized for the room
clusters: every family of the paper and every mesh keeps it, so earlier results stay comparable.
``scene`` scales both with the free floor area of the scene's coverage reference (its footprint in
the coverage band, summed over the storeys: what a trial must fly over, whatever the storey
heights): the distance cap is :data:`METRES_PER_M2` m per m2, never below ``max_distance``, and the
step cap allows :data:`STEP_SLACK` times the fixed budget's steps per metre: in a building the
expert's turns at doors and corners shorten its steps (0.39 m per step on average over a whole
``building`` layout against the 0.5 m of 400 steps / 200 m), and the distance should be the cap
that binds. ``auto`` (the default) takes the family's own
(``Family.budget`` in caveat/sim/registry.py: ``scene`` for the building families). The expert
finished buildings of about 790 and 930 m2 (1,188 and 1,399 m3 in the band) in 261 and 383 m, 0.33
and 0.41 m per m2 (docs/expert.md): a cap of 0.6 m per m2 leaves it room, and the room families,
all under 333 m2, stay at 200 m. The stall rule's window (caveat/eval/exploration.py) scales with
the caps: ``stall_distance`` and ``stall_steps`` by the trial's caps over the fixed ones, so that a
FUEL-style tour turning back once down a building's corridor is not a stall
(docs/studies/surface-frontiers.md); a fixed budget keeps them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from caveat.config import EvalConfig
from caveat.sim.registry import family

METRES_PER_M2 = 0.6  # scene budgets: metres of flight per m2 of the reference's free floor area
STEP_SLACK = 1.5  # scene budgets: steps per metre, relative to the fixed budget's


@dataclass(frozen=True)
class Budget:
    """The caps of one trial and the rule that set them."""

    max_steps: int
    max_distance: float
    rule: str  # fixed | scene
    stall_steps: int  # the stall rule's window (caveat/eval/exploration.py), in steps ...
    stall_distance: float  # ... and in metres flown


def rule_of(c: EvalConfig) -> str:
    """The budget rule evaluation ``c`` uses: ``c.budget``, or the family's own for ``auto``."""
    return family(c.env.family).budget if c.budget == "auto" else c.budget


def scene_caps(floor_m2: float, max_steps: int = 400, max_distance: float = 200.0) -> tuple[int, float]:
    """Step and distance caps for a scene whose coverage reference spans ``floor_m2`` m2 of free floor:
    the distance at :data:`METRES_PER_M2` (rounded up to 10 m, at least ``max_distance``), and the
    steps at :data:`STEP_SLACK` ``* max_steps / max_distance`` per metre."""
    distance = max(float(max_distance), 10.0 * math.ceil(METRES_PER_M2 * floor_m2 / 10.0 - 1e-9))
    return int(math.ceil(STEP_SLACK * max_steps * distance / max_distance - 1e-9)), distance


def trial_budget(c: EvalConfig, floor_m2: float) -> Budget:
    """The caps of a trial of evaluation ``c`` in a scene whose coverage reference spans ``floor_m2``
    m2 of free floor (:meth:`caveat.sim.coverage.CoverageReference.floor_area`)."""
    rule = rule_of(c)
    if rule == "fixed":
        return Budget(c.max_steps, float(c.max_distance), rule, c.stall_steps, float(c.stall_distance))
    steps, distance = scene_caps(floor_m2, c.max_steps, c.max_distance)
    return Budget(steps, distance, rule, int(math.ceil(c.stall_steps * steps / c.max_steps - 1e-9)),
                  c.stall_distance * distance / c.max_distance)
