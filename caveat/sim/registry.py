"""The scene family registry: every built-in family in one explicit table, built at import.

A family is a pure function ``build(seed, params) -> Scene`` with its parameter dataclass (the keys
``env.params`` may override) and a role: ``train`` (A_train..D_train), ``test`` (A_test, B_test,
ranges disjoint from training), ``building`` and ``building_test`` (building floors of 25-45 m, for
training and unseen), ``servoing`` (scenes with a tag) or ``mesh`` (a triangle mesh file,
its parameters being ``env.mesh`` and the cage radius). ``wide`` families are training families with
widened parameter ranges that still avoid the test ranges (the layout-diversity lever). Look families
up with :func:`family`, build scenes with :func:`make_scene` (from parameter overrides) or
:func:`load_scene` (from a config). A family's ``budget`` is its evaluations' default caps
(``budget=auto``, caveat/eval/budget.py): ``fixed`` (400 steps / 200 m, the room families and the
meshes, so earlier results stay comparable) or ``scene`` (scaled to the free floor area of the scene's
coverage reference).

A project of your own adds a family with :func:`register_family`::

    @register_family("warehouse", WarehouseParams, role="train")
    def warehouse(seed: int, p: WarehouseParams) -> Scene: ...
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from caveat.config import SimConfig
from caveat.errors import ConfigError
from caveat.sim import buildings as bld
from caveat.sim import families as fam
from caveat.sim import mesh_scene, servoing
from caveat.sim.scene import Scene

ROLES = ("train", "wide", "test", "building", "building_test", "servoing", "mesh")
BUDGETS = ("fixed", "scene")  # an evaluation's caps: eval's max_steps / max_distance, or scaled to the scene


def _env_params(cfg: SimConfig) -> dict[str, Any]:
    return dict(cfg.env.params)


def _mesh_params(cfg: SimConfig) -> dict[str, Any]:
    return {**dataclasses.asdict(cfg.env.mesh), "radius": cfg.flight.radius}


@dataclass(frozen=True)
class Family:
    """One scene family: ``build(seed, params)``, its parameter dataclass, its role, and how a config
    supplies its parameter overrides (``overrides(cfg)``: ``env.params`` for the procedural families)."""

    name: str
    build: Callable[[int, Any], Scene]
    params: type
    role: str = "train"
    overrides: Callable[[SimConfig], dict[str, Any]] = _env_params
    budget: str = "fixed"  # an evaluation's default caps (budget=auto): fixed, or derived from the scene


FAMILIES: dict[str, Family] = {
    "two_rooms": Family("two_rooms", fam.two_rooms, fam.TwoRoomsParams, "train"),
    "four_rooms": Family("four_rooms", fam.four_rooms, fam.FourRoomsParams, "train"),
    "complex_topology": Family("complex_topology", fam.complex_topology, fam.ComplexParams, "train"),
    "occluded_long_room": Family("occluded_long_room", fam.occluded_long_room, fam.LongRoomParams, "train"),
    "complex_topology_test": Family("complex_topology_test", fam.complex_topology_test, fam.ComplexTestParams,
                                    "test"),
    "occluded_long_room_test": Family("occluded_long_room_test", fam.occluded_long_room_test,
                                      fam.LongRoomTestParams, "test"),
    "two_rooms_wide": Family("two_rooms_wide", fam.two_rooms_wide, fam.TwoRoomsWideParams, "wide"),
    "four_rooms_wide": Family("four_rooms_wide", fam.four_rooms_wide, fam.FourRoomsWideParams, "wide"),
    "complex_topology_wide": Family("complex_topology_wide", fam.complex_topology_wide, fam.ComplexWideParams,
                                    "wide"),
    "occluded_long_room_wide": Family("occluded_long_room_wide", fam.occluded_long_room_wide,
                                      fam.LongRoomWideParams, "wide"),
    "complex_topology_dense": Family("complex_topology_dense", fam.complex_topology_dense,
                                     fam.ComplexDenseParams, "wide"),
    "building": Family("building", bld.building, bld.BuildingParams, "building", budget="scene"),
    "building_test": Family("building_test", bld.building_test, bld.BuildingTestParams, "building_test",
                            budget="scene"),
    "building_2f": Family("building_2f", bld.building_2f, bld.Building2fParams, "building", budget="scene"),
    "building_2f_test": Family("building_2f_test", bld.building_2f_test, bld.Building2fTestParams,
                               "building_test", budget="scene"),
    "servoing": Family("servoing", servoing.servoing, servoing.ServoingParams, "servoing"),
    "servoing_test": Family("servoing_test", servoing.servoing_test, servoing.ServoingTestParams, "servoing"),
    "mesh": Family("mesh", mesh_scene.mesh_family, mesh_scene.MeshParams, "mesh", _mesh_params),
}


def register_family(name: str, params: type, role: str = "train",
                    overrides: Callable[[SimConfig], dict[str, Any]] = _env_params, budget: str = "fixed"):
    """Decorator: add ``build(seed, params) -> Scene`` to :data:`FAMILIES` under ``name``."""
    if role not in ROLES:
        raise ConfigError(f"family role must be one of {ROLES}, got {role!r}")
    if budget not in BUDGETS:
        raise ConfigError(f"family budget must be one of {BUDGETS}, got {budget!r}")

    def deco(build: Callable[[int, Any], Scene]):
        if name in FAMILIES:
            raise ConfigError(f"scene family {name!r} is already registered")
        FAMILIES[name] = Family(name, build, params, role, overrides, budget)
        return build

    return deco


def family(name: str) -> Family:
    if name not in FAMILIES:
        raise ConfigError(f"unknown scene family {name!r} (env.family); known: {sorted(FAMILIES)}")
    return FAMILIES[name]


def names(*roles: str) -> list[str]:
    """Registered family names with one of ``roles`` (all when none), in registration order."""
    return [n for n, f in FAMILIES.items() if not roles or f.role in roles]


def family_params(name: str, overrides: dict[str, Any] | None = None):
    """The parameter dataclass of family ``name`` with ``overrides`` applied (unknown keys refused)."""
    cls = family(name).params
    overrides = dict(overrides or {})
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ConfigError(f"unknown parameter(s) {unknown} for scene family {name!r}; known: {sorted(known)}")
    return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items()})


def make_scene(name: str, seed: int, params: dict[str, Any] | None = None) -> Scene:
    """Build scene family ``name`` for ``seed`` (deterministic), with parameter ``params`` overrides."""
    p = family_params(name, params)
    scene = family(name).build(int(seed), p)
    if not scene.params:
        scene.params = dataclasses.asdict(p)
    return scene


def load_scene(cfg: SimConfig, scene_seed: int) -> Scene:
    """The scene an environment config asks for: family ``cfg.env.family``, its overrides from ``cfg``."""
    f = family(cfg.env.family)
    return make_scene(f.name, scene_seed, f.overrides(cfg))
