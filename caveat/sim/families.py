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

import dataclasses
import zlib
from dataclasses import dataclass

import numpy as np

from caveat.sim.clutter import ClutterPlacer, Item, Rect, scatter
from caveat.sim.freespace import FreeSpace
from caveat.sim.layout import OPEN, Plan, WallRun, connect_grid, grid_edges, grid_plan
from caveat.sim.scene import Box, Cylinder, Opening, Scene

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


# ---------------------------------------------------------------------------------------------
# building floors (building, building_test): the building scale of a UAV explorer's real work


@dataclass(frozen=True)
class BuildingParams(CommonParams):
    """One floor of an office-like building: a grid of room bands crossed by corridors. Corridor rows
    and columns are open along their length; a random spanning tree of doors joins every room,
    preferring doors onto a corridor (rooms off a corridor, some reached only through another room:
    dead ends), extra doors close loops and open edges merge rooms into larger ones."""

    length: tuple[float, float] = (25.0, 37.0)  # floor extent along x (m)
    width: tuple[float, float] = (25.0, 35.0)  # along y (m)
    room_size: tuple[float, float] = (3.8, 6.5)  # width of one band of rooms (m)
    corridor_width: tuple[float, float] = (1.6, 2.4)
    corridors: tuple[int, int] = (1, 2)  # corridor bands along each axis
    p_loop: float = 0.15
    p_open: float = 0.1
    door_width: tuple[float, float] = (0.9, 1.3)
    clutter_density: float = 0.05


def _bands(rng: np.random.Generator, length: float, room_size, corridor_width, n_corridors: int):
    """Widths of the bands that partition ``length``: rooms of ``room_size`` (scaled so they fill the
    length exactly) and ``n_corridors`` corridors at distinct interior positions. Returns the band
    widths and the indices of the corridors."""
    corridors = [draw(rng, corridor_width) for _ in range(n_corridors)]
    rooms_length = length - sum(corridors)
    rooms = []
    while sum(rooms) < rooms_length or len(rooms) < n_corridors + 1:
        rooms.append(draw(rng, room_size))
    rooms = list(np.asarray(rooms) * rooms_length / sum(rooms))
    slots = sorted(rng.choice(np.arange(1, len(rooms)), size=n_corridors, replace=False)) if n_corridors else []
    widths, where = [], []
    for k, w in enumerate(rooms):
        if k in slots:
            where.append(len(widths))
            widths.append(corridors[slots.index(k)])
        widths.append(w)
    return np.asarray(widths), where


def _building(family: str, seed: int, p: BuildingParams) -> Scene:
    rng = family_rng(family, seed)
    length, width, h, t = draw(rng, p.length), draw(rng, p.width), draw(rng, p.height), draw(rng, p.thickness)
    plan, _ = _floor_plan(rng, p, length, width, h, t)
    return _finish(family, seed, rng, plan, p)


def _floor_plan(rng: np.random.Generator, p: BuildingParams, length: float, width: float, h: float,
                t: float) -> tuple[Plan, list[tuple[float, float]]]:
    """The rooms, corridors and doors of one floor of ``length`` x ``width`` m, and the centres of its
    corridor crossings (or of its corridors' middles, when they run one way only)."""
    wx, cols = _bands(rng, length, p.room_size, p.corridor_width, draw_int(rng, p.corridors))
    wy, rows = _bands(rng, width, p.room_size, p.corridor_width, draw_int(rng, p.corridors))
    nx, ny = len(wx), len(wy)
    forced = {(i, j, 1, 0) for j in rows for i in range(nx - 1)} | {(i, j, 0, 1) for i in cols for j in range(ny - 1)}
    onto_corridor = {e for e in grid_edges(nx, ny) if e[0] in cols or e[1] in rows
                     or e[0] + e[2] in cols or e[1] + e[3] in rows}
    xs, ys = np.concatenate([[0.0], np.cumsum(wx)]), np.concatenate([[0.0], np.cumsum(wy)])
    state = connect_grid(rng, nx, ny, p.p_loop, p.p_open, forced_open=forced, first=onto_corridor)
    door_width = _pick(rng, p.door_width, lambda a, b: max(b - a, 1e-9))  # one interval per layout
    plan = grid_plan(rng, xs, ys, state, h, t, door_width, p.door_height)
    mid_x, mid_y = [0.5 * (xs[i] + xs[i + 1]) for i in cols], [0.5 * (ys[j] + ys[j + 1]) for j in rows]
    crossings = [(x, y) for x in mid_x for y in mid_y] or [(x, 0.5 * width) for x in mid_x] \
        or [(0.5 * length, y) for y in mid_y]
    return plan, crossings


def building(seed: int, p: BuildingParams) -> Scene:
    return _building("building", seed, p)


@dataclass(frozen=True)
class BuildingTestParams(BuildingParams):
    """Unseen building floors: larger, with larger rooms, more and narrower corridors, doors narrower
    or wider than any in training, taller and thicker walls, more clutter (every range disjoint from
    ``building``'s, as the other test families)."""

    length: tuple[float, float] = (38.0, 45.0)
    width: tuple[float, float] = (36.0, 42.0)
    room_size: tuple[float, float] = (6.8, 8.5)
    corridor_width: tuple[float, float] = (1.2, 1.5)
    corridors: tuple[int, int] = (3, 3)
    door_width: tuple = ((0.8, 0.88), (1.35, 1.5))
    height: tuple[float, float] = (3.3, 3.8)
    thickness: tuple[float, float] = (0.22, 0.3)
    clutter_density: float = 0.07


def building_test(seed: int, p: BuildingTestParams) -> Scene:
    return _building("building_test", seed, p)


# ---------------------------------------------------------------------------------------------
# two-storey buildings (building_2f, building_2f_test): two floors joined by an atrium or a stairwell


@dataclass(frozen=True)
class Building2fParams(BuildingParams):
    """Two storeys of rooms and corridors over one footprint, joined by an opening in the slab between
    them: an atrium (a double-height hall with the upper storey as a mezzanine around it, its ground
    walls removed) or a stairwell (a flight of stairs in a shaft). The opening is centred on a corridor
    crossing of the ground floor. ``height`` is each storey's clear height."""

    length: tuple[float, float] = (25.0, 32.0)
    width: tuple[float, float] = (25.0, 29.0)
    slab: tuple[float, float] = (0.2, 0.3)  # thickness of the floor between the storeys (m)
    p_atrium: float = 0.5  # the opening is an atrium with this probability, a stairwell otherwise
    atrium: tuple[float, float] = (6.0, 9.0)  # side of the atrium (m)
    stairwell: tuple[float, float] = (2.8, 3.3)  # width of the stair shaft (m); its length is 1.7 x that
    clutter_density: float = 0.04


def _cut(plan: Plan, r: Rect) -> None:
    """Remove the parts of ``plan``'s interior walls inside ``r`` (their doors inside go with them)."""
    kept = []
    for w in plan.walls:
        lo_, hi_ = (r.y0, r.y1) if w.axis == "x" else (r.x0, r.x1)  # across the wall
        a_, b_ = (r.x0, r.x1) if w.axis == "x" else (r.y0, r.y1)  # along it
        if not (lo_ - 0.5 * plan.thickness < w.at < hi_ + 0.5 * plan.thickness) or w.b <= a_ or w.a >= b_:
            kept.append(w)
            continue
        for a, b in ((w.a, a_), (b_, w.b)):
            if b - a > 0.3:  # stubs shorter than this are dropped
                doors = [(c, dw) for c, dw in w.doors if a + 0.5 * dw <= c <= b - 0.5 * dw]
                kept.append(WallRun(w.axis, w.at, a, b, doors, w.kind, w.material, w.top))
    plan.walls[:] = kept


def _lift(boxes: list[Box], dz: float) -> list[Box]:
    return [Box((b.center[0], b.center[1], b.center[2] + dz), b.half, b.yaw, b.kind, b.material) for b in boxes]


def _lift_item(it: Item, dz: float) -> Item:
    cyls = [Cylinder((c.center[0], c.center[1], c.center[2] + dz), c.radius, c.half_length, c.axis, c.kind,
                     c.material) for c in it.cylinders]
    return Item(it.kind, _lift(it.boxes, dz), cyls, Rect(it.rect.x0, it.rect.y0, it.rect.x1, it.rect.y1,
                                                          it.rect.z0 + dz, it.rect.z1 + dz))


def _slab(lo, hi, hole: Rect, z0: float, z1: float) -> list[Box]:
    """The floor between two storeys over [lo, hi] (x, y) with a rectangular ``hole``: four boxes."""
    zc, zh = 0.5 * (z0 + z1), 0.5 * (z1 - z0)
    parts = [(lo[0], lo[1], hi[0], hole.y0), (lo[0], hole.y1, hi[0], hi[1]),
             (lo[0], hole.y0, hole.x0, hole.y1), (hole.x1, hole.y0, hi[0], hole.y1)]
    return [Box((0.5 * (x0 + x1), 0.5 * (y0 + y1), zc), (0.5 * (x1 - x0), 0.5 * (y1 - y0), zh), kind="floor",
                material="floor") for x0, y0, x1, y1 in parts if x1 - x0 > 1e-3 and y1 - y0 > 1e-3]


def _stairs(hole: Rect, top: float, along_x: bool, steps: int = 16) -> list[Box]:
    """A straight flight of ``steps`` solid steps up the long side of the shaft ``hole``, from the
    ground to ``top`` (the upper floor), each step a block from the floor to its tread."""
    out = []
    length = (hole.x1 - hole.x0) if along_x else (hole.y1 - hole.y0)
    width = (hole.y1 - hole.y0) if along_x else (hole.x1 - hole.x0)
    run, rise = 0.8 * length / steps, top / (steps + 1)
    for k in range(steps):
        s0 = 0.1 * length + k * run
        zc, zh = 0.5 * (k + 1) * rise, 0.5 * (k + 1) * rise
        if along_x:
            out.append(Box((hole.x0 + s0 + 0.5 * run, hole.y0 + 0.25 * width, zc), (0.5 * run, 0.25 * width, zh),
                           kind="column", material="concrete"))
        else:
            out.append(Box((hole.x0 + 0.25 * width, hole.y0 + s0 + 0.5 * run, zc), (0.25 * width, 0.5 * run, zh),
                           kind="column", material="concrete"))
    return out


def _building_2f(family: str, seed: int, p: Building2fParams) -> Scene:
    rng = family_rng(family, seed)
    length, width, t = draw(rng, p.length), draw(rng, p.width), draw(rng, p.thickness)
    h1, h2, slab = draw(rng, p.height), draw(rng, p.height), draw(rng, p.slab)
    ground, crossings = _floor_plan(rng, p, length, width, h1, t)
    upper, _ = _floor_plan(rng, p, length, width, h2, t)
    cx, cy = crossings[int(rng.integers(len(crossings)))]
    atrium = rng.random() < p.p_atrium
    if atrium:
        sx = sy = draw(rng, p.atrium)
    else:
        along_x = bool(rng.random() < 0.5)
        w = draw(rng, p.stairwell)
        sx, sy = (1.7 * w, w) if along_x else (w, 1.7 * w)
    cx = float(np.clip(cx, 1.0 + 0.5 * sx, length - 1.0 - 0.5 * sx))
    cy = float(np.clip(cy, 1.0 + 0.5 * sy, width - 1.0 - 0.5 * sy))
    hole = Rect(cx - 0.5 * sx, cy - 0.5 * sy, cx + 0.5 * sx, cy + 0.5 * sy)
    if atrium:
        _cut(ground, hole)  # a double-height hall: no ground walls inside it
    _cut(upper, hole)
    z_up = h1 + slab  # the upper storey's floor
    g_boxes, g_open = ground.boxes(rng)
    u_boxes, u_open = upper.boxes(rng)
    g_boxes = [b for b in g_boxes if b.kind != "ceiling"]
    u_boxes = [b for b in u_boxes if b.kind != "floor"]
    stairs = [] if atrium else _stairs(hole, z_up, along_x)
    area = length * width
    placer = ClutterPlacer(rng, g_boxes, g_open, ground.lo, ground.hi, h1, keepouts=[hole])
    items = scatter(placer, int(rng.poisson(p.clutter_density * area)))
    placer = ClutterPlacer(rng, u_boxes, u_open, upper.lo, upper.hi, h2, keepouts=[hole])
    items += [_lift_item(it, z_up) for it in scatter(placer, int(rng.poisson(p.clutter_density * area)))]
    boxes = g_boxes + _slab(ground.lo, ground.hi, hole, h1, z_up) + stairs + _lift(u_boxes, z_up)
    openings = g_open + [Opening(o.center, o.width, o.axis, z_up) for o in u_open]
    whole = Plan(ground.lo, ground.hi, z_up + h2, t)  # the exploration box: both storeys
    levels = [0.0, z_up]
    scene = _assemble(family, seed, whole, boxes, items, openings, levels)
    free = _repair(scene, whole, boxes, items, openings)
    scene = _assemble(family, seed, whole, boxes, items, openings, levels)
    scene.start = free.sample_start(rng, START_HEIGHT, START_MARGIN, region=free.largest_component())
    scene.params = {**dataclasses.asdict(p), "opening": "atrium" if atrium else "stairwell",
                    "opening_rect": [hole.x0, hole.y0, hole.x1, hole.y1]}
    return scene


def building_2f(seed: int, p: Building2fParams) -> Scene:
    return _building_2f("building_2f", seed, p)


@dataclass(frozen=True)
class Building2fTestParams(Building2fParams):
    """Unseen two-storey buildings: larger, with larger rooms, more and narrower corridors, doors
    narrower or wider than in training, taller storeys, thicker walls and slabs, a larger atrium or a
    wider stairwell (ranges disjoint from ``building_2f``'s)."""

    length: tuple[float, float] = (34.0, 40.0)
    width: tuple[float, float] = (30.0, 34.0)
    room_size: tuple[float, float] = (6.8, 8.5)
    corridor_width: tuple[float, float] = (1.2, 1.5)
    corridors: tuple[int, int] = (3, 3)
    door_width: tuple = ((0.8, 0.88), (1.35, 1.5))
    height: tuple[float, float] = (3.3, 3.8)
    thickness: tuple[float, float] = (0.22, 0.3)
    slab: tuple[float, float] = (0.32, 0.4)
    atrium: tuple[float, float] = (9.5, 11.0)
    stairwell: tuple[float, float] = (3.4, 3.8)
    clutter_density: float = 0.06


def building_2f_test(seed: int, p: Building2fTestParams) -> Scene:
    return _building_2f("building_2f_test", seed, p)
