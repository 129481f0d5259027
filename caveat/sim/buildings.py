"""Building-scale families: floors of office-like buildings and two-storey buildings (docs/simulator.md).

``building`` (role ``building``) is one floor of 25-37 x 25-35 m: a grid of bands of rooms crossed by
corridors; ``building_test`` (``building_test``) draws from ranges disjoint from all of its own.
``building_2f`` / ``building_2f_test`` stack two such floors over one footprint, joined by an atrium (a
double-height hall under a mezzanine) or a stairwell; their ``levels`` are the storeys' floor heights.
Every generator is a pure function of its seed and verified as the room families are (one connected
free component from the start, through every storey).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from caveat.sim.clutter import ClutterPlacer, Item, Rect, scatter
from caveat.sim.families import (
    START_HEIGHT,
    START_MARGIN,
    CommonParams,
    _assemble,
    _finish,
    _pick,
    _repair,
    draw,
    draw_int,
    family_rng,
)
from caveat.sim.layout import Plan, WallRun, connect_grid, grid_edges, grid_plan
from caveat.sim.scene import Box, Cylinder, Opening, Scene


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


def _bands(rng: np.random.Generator, length: float, room_size: tuple[float, float],
           corridor_width: tuple[float, float], n_corridors: int) -> tuple[np.ndarray, list[int]]:
    """Widths of the bands that partition ``length``: ``n_corridors`` corridors at distinct interior
    positions, and rooms that fill the rest, each within ``room_size``: a room count that fits is drawn,
    then widths drawn and scaled to fill exactly, drawn again until each lies in the range (an equal
    split, which always does, after 50 tries). Returns the band widths and the corridors' indices."""
    corridors = [draw(rng, corridor_width) for _ in range(n_corridors)]
    rooms_length = length - sum(corridors)
    lo, hi = room_size
    fits = range(max(n_corridors + 1, math.ceil(rooms_length / hi - 1e-9)), math.floor(rooms_length / lo + 1e-9) + 1)
    if not len(fits):
        raise ValueError(f"{rooms_length:.2f} m of rooms beside {n_corridors} corridors cannot be split into "
                         f"at least {n_corridors + 1} rooms of {lo}-{hi} m: widen room_size or the floor")
    n = int(rng.choice(np.asarray(fits)))
    for _ in range(50):
        rooms = rng.uniform(lo, hi, n)
        rooms *= rooms_length / rooms.sum()
        if rooms.min() >= lo - 1e-9 and rooms.max() <= hi + 1e-9:
            break
    else:
        rooms = np.full(n, rooms_length / n)
    slots = sorted(rng.choice(np.arange(1, n), size=n_corridors, replace=False)) if n_corridors else []
    widths, where = [], []
    for k, w in enumerate(rooms):
        if k in slots:
            where.append(len(widths))
            widths.append(corridors[slots.index(k)])
        widths.append(float(w))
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
    _cut(ground, hole)  # a double-height hall, or the stair shaft: no ground walls inside it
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
    """Unseen two-storey buildings: larger, with ``building_test``'s rooms, corridors, doors, storey
    heights and walls, thicker slabs, a larger atrium or a wider stairwell (ranges disjoint from
    ``building_2f``'s)."""

    length: tuple[float, float] = (34.0, 40.0)
    width: tuple[float, float] = (33.0, 37.0)
    room_size: tuple[float, float] = BuildingTestParams.room_size
    corridor_width: tuple[float, float] = BuildingTestParams.corridor_width
    corridors: tuple[int, int] = BuildingTestParams.corridors
    door_width: tuple = BuildingTestParams.door_width
    height: tuple[float, float] = BuildingTestParams.height
    thickness: tuple[float, float] = BuildingTestParams.thickness
    slab: tuple[float, float] = (0.32, 0.4)
    atrium: tuple[float, float] = (9.5, 11.0)
    stairwell: tuple[float, float] = (3.4, 3.8)
    clutter_density: float = 0.06


def building_2f_test(seed: int, p: Building2fTestParams) -> Scene:
    return _building_2f("building_2f_test", seed, p)
