"""The sealed final test split (docs/evaluation.md, "The sealed test split").

Layouts 100-109 of A_test, B_test and the building floors ``building_test`` (the two-storey
``building_2f_test`` is not sealed: the expert does not finish it yet, docs/expert.md), 4 starts
each, and the building mesh ``assets/meshes/lab_building.obj`` (12 starts) are flown only for a
policy about to ship and for the paper comparison, never to choose between candidates: every choice
is made on the selection layouts (0-99) and the office mesh. An evaluation that would fly a sealed
layout or the sealed mesh is refused unless it says ``final=true``, and its summary then records
``"final": true`` (``tests/eval/test_splits.py`` checks that no result folder without it flew
either).
"""

from __future__ import annotations

from pathlib import Path

from caveat.config import EvalConfig
from caveat.errors import ConfigError

SEALED_LAYOUTS = range(100, 110)  # scene seeds
SEALED_STARTS = 4
SEALED_FAMILIES = ("complex_topology_test", "occluded_long_room_test", "building_test")
SEALED_MESHES = ("lab_building.obj",)  # file names (assets/meshes/)
SEALED_MESH_STARTS = 12


def sealed_layouts(c: EvalConfig) -> list[int]:
    """The sealed scene seeds evaluation ``c`` would fly (none for a family outside the split, or for
    layouts drawn from each trial's seed)."""
    if c.env.family not in SEALED_FAMILIES or c.layout_seeds != "index":
        return []
    flown = {c.layout_of(i) for i in range(c.n_trials)}
    return sorted(s for s in flown if s in SEALED_LAYOUTS)


def sealed_mesh(c: EvalConfig) -> str | None:
    """The sealed mesh evaluation ``c`` would fly (its file name), or None."""
    name = Path(c.env.mesh.path).name if c.env.family == "mesh" and c.env.mesh.path else ""
    return name if name in SEALED_MESHES else None


def check_sealed(c: EvalConfig) -> None:
    """Refuse an evaluation of sealed layouts, or of the sealed mesh, that is not marked ``final=true``."""
    mesh = sealed_mesh(c)
    if mesh and not c.final:
        raise ConfigError(f"the mesh {mesh} is the sealed test split's building: it flies only for a policy about "
                          "to ship, with final=true (docs/evaluation.md, 'The sealed test split'); choose between "
                          "candidates on the office mesh")
    sealed = sealed_layouts(c)
    if sealed and not c.final:
        raise ConfigError(f"layouts {sealed[0]}-{sealed[-1]} of {c.env.family} are the sealed test split "
                          f"(scene seeds {SEALED_LAYOUTS.start}-{SEALED_LAYOUTS.stop - 1}): they fly only for a policy "
                          "about to ship, with final=true (docs/evaluation.md, 'The sealed test split'); choose "
                          "between candidates on layouts 0-99")
