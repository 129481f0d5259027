"""Procedural, seeded generators of the paper's environment families (Sec. III-A, Fig. 2-3).

Training families (A_train..D_train): ``two_rooms``, ``four_rooms``, ``complex_topology``,
``occluded_long_room``. Unseen test variants: ``complex_topology_test`` (A_test) and
``occluded_long_room_test`` (B_test), whose parameter ranges do not overlap those of training
(grid size, cell size, corridor and door widths, loop density, ceiling height, wall thickness,
hall size, number and reach of partitions). ``docs/simulator.md`` tabulates the ranges.

Every generator is a pure function of its seed. Each scene is *verified*: its free space for a
0.2 m-radius UAV in the flight band is a single 6-connected component (clutter that breaks this
is removed), and its start pose has at least 0.5 m of margin around the cage.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from caveat.sim.clutter import ClutterPlacer, Item, Rect, scatter
from caveat.sim.freespace import FreeSpace
from caveat.sim.layout import OPEN, Plan, WallRun, connect_grid, grid_plan
from caveat.sim.scene import Scene

CHECK_RADIUS = 0.2  # m, UAV cage radius the connectivity guarantee is made for
CHECK_BAND = (0.5, 2.0)  # m above the floor
CHECK_VOXEL = 0.1  # m
START_HEIGHT = 1.2  # m above the floor
START_MARGIN = 0.5  # m of clearance beyond the cage radius (the environment's default start margin)


def family_rng(family: str, seed: int) -> np.random.Generator:
    """The random stream of scene ``seed`` of ``family``: the family name enters the seed, so seed k of
    two families gives unrelated draws."""
    return np.random.default_rng([zlib.crc32(family.encode()), int(seed)])


def _pick(rng: np.random.Generator, r, size) -> tuple:
    """One interval of a union of ranges ``r`` = ((lo, hi), (lo, hi), ...), drawn with probability
    proportional to ``size(lo, hi)``; a plain (lo, hi) is returned as it is, with no draw."""
    if not isinstance(r[0], (tuple, list)):
        return tuple(r)
    w = np.array([size(a, b) for a, b in r], float)
    return tuple(r[int(rng.choice(len(r), p=w / w.sum()))])


def draw(rng: np.random.Generator, r) -> float:
    """A float drawn uniformly from the parameter range ``r`` = (low, high), or from a union of
    ranges ((low, high), ...) (uniform over their total length: the gaps between them are never drawn)."""
    lo, hi = _pick(rng, r, lambda a, b: max(b - a, 1e-9))
    return float(rng.uniform(lo, hi))


def draw_int(rng: np.random.Generator, r) -> int:
    """An int drawn uniformly from the inclusive parameter range ``r`` = (low, high), or from a union
    of such ranges."""
    lo, hi = _pick(rng, r, lambda a, b: b - a + 1)
    return int(rng.integers(lo, hi + 1))


@dataclass(frozen=True)
class CommonParams:
    height: tuple[float, float] = (2.6, 3.2)  # ceiling height range (m)
    thickness: tuple[float, float] = (0.1, 0.2)  # wall thickness range (m)
    door_width: tuple[float, float] = (0.9, 1.4)  # door width range (m)
    door_height: float = 2.1  # lintel height (m); >= ceiling means no lintel
    clutter_density: float = 0.1  # expected clutter items per m^2 of floor
    panels: tuple[int, int] = (0, 0)  # free-standing panels placed among the clutter (connectivity-repaired)
    panel_length: tuple[float, float] = (1.5, 2.5)  # m


def _finish(family: str, seed: int, rng: np.random.Generator, plan: Plan, p: CommonParams,
            extra_walls: list | None = None) -> Scene:
    """Plan -> boxes, clutter, connectivity repair, start pose."""
    boxes, openings = plan.boxes(rng)
    return furnish(family, seed, rng, plan, p, boxes + (extra_walls or []), openings)


def furnish(family: str, seed: int, rng: np.random.Generator, plan: Plan, p: CommonParams, boxes, openings,
             keepouts: list[Rect] | None = None) -> Scene:
    """Boxes -> clutter (outside ``keepouts``), connectivity repair, start pose."""
    lo, hi = plan.lo, plan.hi
    area = (hi[0] - lo[0]) * (hi[1] - lo[1])
    placer = ClutterPlacer(rng, boxes, openings, lo, hi, plan.height, keepouts=keepouts)
    if tuple(p.panels) != (0, 0):  # no draw at all otherwise: the families without panels keep their scenes
        for _ in range(draw_int(rng, p.panels)):
            placer.place_panel(draw(rng, p.panel_length))
    items = scatter(placer, int(rng.poisson(p.clutter_density * area)))
    scene = _assemble(family, seed, plan, boxes, items, openings)
    free = _repair(scene, plan, boxes, items, openings)
    scene = _assemble(family, seed, plan, boxes, items, openings)
    scene.start = free.sample_start(rng, START_HEIGHT, START_MARGIN, region=free.largest_component())
    return scene


def _assemble(family, seed, plan: Plan, boxes, items: list[Item], openings, levels=()) -> Scene:
    lo = np.array([plan.lo[0], plan.lo[1], 0.0])
    hi = np.array([plan.hi[0], plan.hi[1], plan.height])
    return Scene(
        family=family, seed=seed, bounds=(lo, hi), floor_z=0.0, start=(0.0, 0.0, START_HEIGHT, 0.0),
        boxes=list(boxes) + [b for it in items for b in it.boxes],
        cylinders=[c for it in items for c in it.cylinders], openings=list(openings), levels=list(levels),
    )


def check_space(scene: Scene, radius: float = CHECK_RADIUS) -> FreeSpace:
    """Free space of ``scene`` in the verification band (what the connectivity guarantee is about)."""
    lo, hi = scene.bounds
    z0, z1 = scene.span(CHECK_BAND)
    return FreeSpace.compute(scene, np.array([lo[0], lo[1], z0]), np.array([hi[0], hi[1], z1]),
                             CHECK_VOXEL, radius, cap=radius + START_MARGIN + CHECK_VOXEL)


def _repair(scene: Scene, plan: Plan, boxes, items: list[Item], openings) -> FreeSpace:
    """Drop the clutter items nearest to stray free components until one component remains."""
    while True:
        free = check_space(scene)
        labels, n = free.components()
        if n == 1:
            return free
        if n == 0 or not items:
            raise RuntimeError(f"{scene.family} seed {scene.seed}: layout itself is not connected ({n} parts)")
        sizes = np.bincount(labels.ravel())[1:]
        main = 1 + int(np.argmax(sizes))
        stray = [k for k in range(1, n + 1) if k != main]
        pts = free.grid.centers()[labels == stray[0]][:, :2]
        cx, cy = pts.mean(axis=0)
        probe = Rect(cx, cy, cx, cy)
        items.remove(min(items, key=lambda it: it.rect.gap(probe)))
        scene = _assemble(scene.family, scene.seed, plan, boxes, items, openings, scene.levels)


# ---------------------------------------------------------------------------------------------
# two rooms (A_train)


@dataclass(frozen=True)
class TwoRoomsParams(CommonParams):
    length: tuple[float, float] = (8.0, 12.0)
    width: tuple[float, float] = (4.5, 7.0)
    split: tuple[float, float] = (0.35, 0.65)  # position of the dividing wall (fraction of length)
    doors: tuple[int, int] = (1, 2)


def two_rooms(seed: int, p: TwoRoomsParams) -> Scene:
    return _two_rooms("two_rooms", seed, p)


def _two_rooms(family: str, seed: int, p: TwoRoomsParams) -> Scene:
    rng = family_rng(family, seed)
    length, width, h, t = draw(rng, p.length), draw(rng, p.width), draw(rng, p.height), draw(rng, p.thickness)
    plan = Plan((0.0, 0.0), (length, width), h, t, door_height=p.door_height)
    wall = WallRun("y", draw(rng, p.split) * length, 0.0, width)
    widths = [draw(rng, p.door_width) for _ in range(draw_int(rng, p.doors))]
    while widths:  # one door per slot of the wall, so doors never overlap; fewer doors if they do not fit
        slots = np.linspace(0.0, width, len(widths) + 1)
        spans = [(slots[k] + 0.5 * t + 0.35 + 0.5 * w, slots[k + 1] - 0.5 * t - 0.35 - 0.5 * w)
                 for k, w in enumerate(widths)]
        if all(b > a for a, b in spans):
            wall.doors = [(float(rng.uniform(a, b)), w) for (a, b), w in zip(spans, widths, strict=True)]
            break
        widths.pop()
    if not wall.doors:
        raise ValueError(f"{family}: width {width:.2f} m is too narrow for a door")
    plan.walls.append(wall)
    return _finish(family, seed, rng, plan, p)


# ---------------------------------------------------------------------------------------------
# four rooms (B_train)


@dataclass(frozen=True)
class FourRoomsParams(CommonParams):
    length: tuple[float, float] = (8.0, 12.0)
    width: tuple[float, float] = (8.0, 12.0)
    split: tuple[float, float] = (0.35, 0.65)
    p_loop: float = 0.5  # probability of the fourth door (a loop through all rooms)


def four_rooms(seed: int, p: FourRoomsParams) -> Scene:
    return _four_rooms("four_rooms", seed, p)


def _four_rooms(family: str, seed: int, p: FourRoomsParams) -> Scene:
    rng = family_rng(family, seed)
    length, width, h, t = draw(rng, p.length), draw(rng, p.width), draw(rng, p.height), draw(rng, p.thickness)
    xs = np.array([0.0, draw(rng, p.split) * length, length])
    ys = np.array([0.0, draw(rng, p.split) * width, width])
    state = connect_grid(rng, 2, 2, p_loop=p.p_loop, p_open=0.0)
    plan = grid_plan(rng, xs, ys, state, h, t, p.door_width, p.door_height)
    return _finish(family, seed, rng, plan, p)


# ---------------------------------------------------------------------------------------------
# complex topology (C_train) and its test variant (A_test)


@dataclass(frozen=True)
class ComplexParams(CommonParams):
    cells: tuple[int, int] = (3, 4)  # rooms per axis
    cell_size: tuple[float, float] = (2.8, 4.0)
    corridor_width: tuple[float, float] = (1.3, 1.8)
    corridors: tuple[int, int] = (1, 2)  # number of corridor rows/columns
    p_loop: float = 0.25  # chance that a non-tree edge gets a door (loops)
    p_open: float = 0.12  # chance that an edge is removed (merged rooms)
    door_width: tuple[float, float] = (0.9, 1.3)


def _complex(family: str, seed: int, p: ComplexParams) -> Scene:
    rng = family_rng(family, seed)
    nx, ny = draw_int(rng, p.cells), draw_int(rng, p.cells)
    h, t = draw(rng, p.height), draw(rng, p.thickness)
    # a union of ranges picks one interval per layout for the cells and, independently, one for the doors
    # (no draw for a plain range: the other families keep their scenes); every cell, or door, of the
    # layout is then drawn from its interval
    cell_size = _pick(rng, p.cell_size, lambda a, b: max(b - a, 1e-9))
    door_width = _pick(rng, p.door_width, lambda a, b: max(b - a, 1e-9))
    wx = rng.uniform(*cell_size, size=nx)
    wy = rng.uniform(*cell_size, size=ny)
    forced: set = set()
    for _ in range(draw_int(rng, p.corridors)):
        if rng.random() < 0.5:  # a corridor row: narrow, open along x
            j = int(rng.integers(ny))
            wy[j] = draw(rng, p.corridor_width)
            forced |= {(i, j, 1, 0) for i in range(nx - 1)}
        else:
            i = int(rng.integers(nx))
            wx[i] = draw(rng, p.corridor_width)
            forced |= {(i, j, 0, 1) for j in range(ny - 1)}
    xs, ys = np.concatenate([[0.0], np.cumsum(wx)]), np.concatenate([[0.0], np.cumsum(wy)])
    state = connect_grid(rng, nx, ny, p.p_loop, p.p_open, forced_open=forced)
    plan = grid_plan(rng, xs, ys, state, h, t, door_width, p.door_height)
    assert all(state[e] == OPEN for e in forced)
    return _finish(family, seed, rng, plan, p)


def complex_topology(seed: int, p: ComplexParams) -> Scene:
    return _complex("complex_topology", seed, p)


@dataclass(frozen=True)
class ComplexTestParams(ComplexParams):
    cells: tuple[int, int] = (5, 5)
    cell_size: tuple[float, float] = (2.1, 2.6)
    corridor_width: tuple[float, float] = (1.0, 1.25)
    corridors: tuple[int, int] = (3, 4)
    p_loop: float = 0.4
    p_open: float = 0.05
    door_width: tuple[float, float] = (0.8, 0.88)
    height: tuple[float, float] = (3.3, 3.8)
    thickness: tuple[float, float] = (0.22, 0.3)
    clutter_density: float = 0.13


def complex_topology_test(seed: int, p: ComplexTestParams) -> Scene:
    return _complex("complex_topology_test", seed, p)


# ---------------------------------------------------------------------------------------------
# occluded long room (D_train) and its test variant (B_test)


@dataclass(frozen=True)
class LongRoomParams(CommonParams):
    length: tuple[float, float] = (14.0, 20.0)
    width: tuple[float, float] = (4.5, 6.0)
    partitions: tuple[int, int] = (2, 4)
    reach: tuple[float, float] = (0.5, 0.72)  # partition length as a fraction of the hall width
    islands: tuple[int, int] = (0, 0)  # free-standing partition panels
    island_length: tuple[float, float] = (1.5, 2.5)


def _long_room(family: str, seed: int, p: LongRoomParams) -> Scene:
    rng = family_rng(family, seed)
    length, width, h, t = draw(rng, p.length), draw(rng, p.width), draw(rng, p.height), draw(rng, p.thickness)
    plan = Plan((0.0, 0.0), (length, width), h, t, door_height=p.door_height)
    n = draw_int(rng, p.partitions)
    pitch = length / (n + 1)
    side = int(rng.integers(2))
    for k in range(n):
        x = pitch * (k + 1) + rng.uniform(-0.2, 0.2) * pitch
        reach = draw(rng, p.reach) * width
        a, b = (0.0, reach) if side == 0 else (width - reach, width)
        plan.walls.append(WallRun("y", float(x), a, b, kind="partition", material="panel"))
        side = 1 - side if rng.random() < 0.8 else side
    for _ in range(draw_int(rng, p.islands)):  # panels standing free between partitions
        k = int(rng.integers(n + 1))
        x = pitch * (k + 0.5) + rng.uniform(-0.1, 0.1) * pitch
        half = 0.5 * draw(rng, p.island_length)
        y = rng.uniform(1.2 + half, width - 1.2 - half) if width > 2.4 + 2 * half else 0.5 * width
        plan.walls.append(WallRun("y", float(x), y - half, y + half, kind="partition", material="panel"))
    return _finish(family, seed, rng, plan, p)


def occluded_long_room(seed: int, p: LongRoomParams) -> Scene:
    return _long_room("occluded_long_room", seed, p)


@dataclass(frozen=True)
class LongRoomTestParams(LongRoomParams):
    length: tuple[float, float] = (22.0, 28.0)
    width: tuple[float, float] = (6.5, 8.0)
    partitions: tuple[int, int] = (5, 7)
    reach: tuple[float, float] = (0.75, 0.82)
    islands: tuple[int, int] = (1, 3)
    height: tuple[float, float] = (3.3, 3.8)
    thickness: tuple[float, float] = (0.22, 0.3)
    clutter_density: float = 0.13


def occluded_long_room_test(seed: int, p: LongRoomTestParams) -> Scene:
    return _long_room("occluded_long_room_test", seed, p)


# ---------------------------------------------------------------------------------------------
# wide training families (the layout-diversity lever, docs/simulator.md): the four training families
# with wider and richer parameter ranges, on both sides of the test ranges but never inside them
# (unions of ranges skip them), and free-standing panels in every family. The test families and the
# paper's four training families are unchanged.

WIDE_HEIGHT = ((2.4, 3.25), (3.85, 4.3))  # around the test families' (3.3, 3.8)
WIDE_THICKNESS = ((0.08, 0.21), (0.31, 0.36))  # around (0.22, 0.3)
WIDE_PANEL_LENGTH = ((0.8, 1.4), (2.6, 3.4))  # around B_test's island length (1.5, 2.5)


@dataclass(frozen=True)
class TwoRoomsWideParams(TwoRoomsParams):
    length: tuple[float, float] = (6.0, 16.0)
    width: tuple[float, float] = (4.0, 9.0)
    split: tuple[float, float] = (0.25, 0.75)
    doors: tuple[int, int] = (1, 3)
    height: tuple = WIDE_HEIGHT
    thickness: tuple = WIDE_THICKNESS
    door_width: tuple[float, float] = (0.9, 1.5)
    panels: tuple[int, int] = (0, 2)
    panel_length: tuple = WIDE_PANEL_LENGTH


def two_rooms_wide(seed: int, p: TwoRoomsWideParams) -> Scene:
    return _two_rooms("two_rooms_wide", seed, p)


@dataclass(frozen=True)
class FourRoomsWideParams(FourRoomsParams):
    length: tuple[float, float] = (7.0, 16.0)
    width: tuple[float, float] = (7.0, 16.0)
    split: tuple[float, float] = (0.25, 0.75)
    height: tuple = WIDE_HEIGHT
    thickness: tuple = WIDE_THICKNESS
    door_width: tuple[float, float] = (0.9, 1.5)
    panels: tuple[int, int] = (0, 3)
    panel_length: tuple = WIDE_PANEL_LENGTH


def four_rooms_wide(seed: int, p: FourRoomsWideParams) -> Scene:
    return _four_rooms("four_rooms_wide", seed, p)


@dataclass(frozen=True)
class ComplexWideParams(ComplexParams):
    cells: tuple = ((2, 4), (6, 6))  # around A_test's 5 x 5
    cell_size: tuple[float, float] = (2.7, 4.5)  # above A_test's (2.1, 2.6)
    corridor_width: tuple[float, float] = (1.3, 2.0)  # above (1.0, 1.25)
    corridors: tuple[int, int] = (1, 2)
    p_loop: float = 0.3
    p_open: float = 0.1
    door_width: tuple[float, float] = (0.9, 1.4)  # above (0.8, 0.88)
    height: tuple = WIDE_HEIGHT
    thickness: tuple = WIDE_THICKNESS
    panels: tuple[int, int] = (0, 2)
    panel_length: tuple = WIDE_PANEL_LENGTH


def complex_topology_wide(seed: int, p: ComplexWideParams) -> Scene:
    return _complex("complex_topology_wide", seed, p)


@dataclass(frozen=True)
class LongRoomWideParams(LongRoomParams):
    length: tuple = ((10.0, 21.5), (28.5, 34.0))  # around B_test's (22, 28)
    width: tuple = ((4.0, 6.3), (8.3, 9.5))  # around (6.5, 8)
    # fewer and shorter partitions than B_test's 5-7 of reach (0.75, 0.82) only: more or longer ones leave
    # passages or slots narrower than the UAV needs in the narrow or short halls of this family
    partitions: tuple[int, int] = (1, 4)
    reach: tuple[float, float] = (0.35, 0.74)
    height: tuple = WIDE_HEIGHT
    thickness: tuple = WIDE_THICKNESS
    panels: tuple[int, int] = (1, 4)  # free-standing, like B_test's islands (placed as clutter here)
    panel_length: tuple = WIDE_PANEL_LENGTH


def occluded_long_room_wide(seed: int, p: LongRoomWideParams) -> Scene:
    return _long_room("occluded_long_room_wide", seed, p)


@dataclass(frozen=True)
class ComplexDenseParams(ComplexParams):
    """Dense building-like grids: smaller rooms, narrower corridors and doors than any other training
    family reaches, on both sides of A_test's ranges but never inside them (docs/simulator.md). Room
    size and door width each pick one interval per layout, independently (weighted by length)."""

    cells: tuple = ((4, 4), (6, 6))  # around A_test's 5 x 5
    cell_size: tuple = ((1.8, 2.05), (2.65, 3.0))  # around (2.1, 2.6); one interval per layout
    corridor_width: tuple = ((0.92, 0.98), (1.3, 1.5))  # around (1.0, 1.25)
    corridors: tuple = ((1, 2), (5, 5))  # around (3, 4)
    p_loop: float = 0.4
    p_open: float = 0.05
    door_width: tuple = ((0.76, 0.79), (0.89, 1.0))  # around (0.8, 0.88); one interval per layout
    height: tuple = WIDE_HEIGHT
    thickness: tuple = WIDE_THICKNESS
    clutter_density: float = 0.13
    # no free-standing panels (the default (0, 0)): this family varies room and door sizes only


def complex_topology_dense(seed: int, p: ComplexDenseParams) -> Scene:
    return _complex("complex_topology_dense", seed, p)
