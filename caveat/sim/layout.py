"""Floor plans: axis-aligned walls with openings, turned into boxes.

A :class:`Plan` is a rectangular area (floor, ceiling, four outer walls) plus interior
:class:`WallRun` segments, each with door openings. :func:`grid_plan` builds the room-grid plans of
the two/four-room and complex-topology families: cells separated by walls, a random spanning tree
of doors (so every room is reachable), extra doors that close loops, and merged "open" edges that
make larger rooms and corridors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from caveat.sim.scene import Box, Opening

WALL_MATERIALS = ("concrete", "brick", "panel", "plaster")


@dataclass
class WallRun:
    """A straight wall along ``axis`` ('x' or 'y') at fixed coordinate ``at``, from ``a`` to ``b``.

    ``doors`` holds (centre, width) pairs along the run (m). ``top`` is the wall's top height
    (None: floor to ceiling).
    """

    axis: str
    at: float
    a: float
    b: float
    doors: list[tuple[float, float]] = field(default_factory=list)
    kind: str = "wall"
    material: str = "concrete"
    top: float | None = None


@dataclass
class Plan:
    lo: tuple[float, float]
    hi: tuple[float, float]
    height: float
    thickness: float
    walls: list[WallRun] = field(default_factory=list)
    door_height: float | None = None

    def boxes(self, rng: np.random.Generator) -> tuple[list[Box], list[Opening]]:
        """Floor, ceiling, outer walls and interior walls (with door gaps and lintels) as boxes."""
        (x0, y0), (x1, y1) = self.lo, self.hi
        h, t = self.height, self.thickness
        cx, cy, lx, ly = 0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0, y1 - y0
        boxes = [
            Box((cx, cy, -0.05), (0.5 * lx + t, 0.5 * ly + t, 0.05), kind="floor", material="floor"),
            Box((cx, cy, h + 0.05), (0.5 * lx + t, 0.5 * ly + t, 0.05), kind="ceiling", material="ceiling"),
        ]
        outer = [
            WallRun("x", y0 - 0.5 * t, x0 - t, x1 + t), WallRun("x", y1 + 0.5 * t, x0 - t, x1 + t),
            WallRun("y", x0 - 0.5 * t, y0, y1), WallRun("y", x1 + 0.5 * t, y0, y1),
        ]
        for w in outer:
            w.material = str(rng.choice(WALL_MATERIALS))
        openings: list[Opening] = []
        for w in outer + self.walls:
            boxes.extend(self._wall_boxes(w))
            for c, width in w.doors:
                xy = (c, w.at) if w.axis == "x" else (w.at, c)
                openings.append(Opening(xy, width, w.axis))
        return boxes, openings

    def _wall_boxes(self, w: WallRun) -> list[Box]:
        top = self.height if w.top is None else w.top
        t = self.thickness
        cuts = sorted(w.doors)
        solid, s = [], w.a
        for c, width in cuts:
            solid.append((s, c - 0.5 * width))
            s = c + 0.5 * width
        solid.append((s, w.b))
        out = []
        for a, b in solid:
            if b - a > 1e-3:
                out.append(_run_box(w, a, b, 0.0, top, t, w.kind, w.material))
        if self.door_height is not None and self.door_height < top:
            for c, width in cuts:
                out.append(_run_box(w, c - 0.5 * width, c + 0.5 * width, self.door_height, top, t,
                                    w.kind, w.material))
        return out


def _run_box(w: WallRun, a: float, b: float, z0: float, z1: float, t: float, kind: str, material: str) -> Box:
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    zc, zh = 0.5 * (z0 + z1), 0.5 * (z1 - z0)
    if w.axis == "x":
        return Box((mid, w.at, zc), (half, 0.5 * t, zh), kind=kind, material=material)
    return Box((w.at, mid, zc), (0.5 * t, half, zh), kind=kind, material=material)


# ---------------------------------------------------------------------------------------------
# room grids

WALL, DOOR, OPEN = 0, 1, 2


class _DisjointSet:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, i: int, j: int) -> bool:
        a, b = self.find(i), self.find(j)
        if a == b:
            return False
        self.parent[a] = b
        return True


def grid_edges(nx: int, ny: int) -> list[tuple[int, int, int, int]]:
    """Interior edges of an nx x ny cell grid as (i, j, di, dj): cell (i, j) to (i + di, j + dj)."""
    edges = [(i, j, 1, 0) for i in range(nx - 1) for j in range(ny)]
    edges += [(i, j, 0, 1) for i in range(nx) for j in range(ny - 1)]
    return edges


def connect_grid(rng: np.random.Generator, nx: int, ny: int, p_loop: float, p_open: float,
                 forced_open: set[tuple[int, int, int, int]] | None = None,
                 first: set[tuple[int, int, int, int]] | None = None) -> dict:
    """Edge states of a cell grid: a random spanning tree of DOORs (all cells reachable), extra
    DOORs with probability ``p_loop`` (loops), OPEN edges with probability ``p_open`` (merged
    rooms), and ``forced_open`` edges (corridors) that are always OPEN. The tree takes the edges in
    random order, those in ``first`` (e.g. the doors onto a corridor) before the others."""
    forced_open = forced_open or set()
    edges = grid_edges(nx, ny)
    state = {e: WALL for e in edges}
    ds = _DisjointSet(nx * ny)
    for e in forced_open:
        state[e] = OPEN
        i, j, di, dj = e
        ds.union(i * ny + j, (i + di) * ny + (j + dj))
    order = rng.permutation(len(edges))
    if first:  # a stable partition of the random order: no further draw, so callers without it keep their grids
        order = [k for k in order if edges[k] in first] + [k for k in order if edges[k] not in first]
    for k in order:
        e = edges[k]
        if e in forced_open:
            continue
        i, j, di, dj = e
        if ds.union(i * ny + j, (i + di) * ny + (j + dj)):
            state[e] = OPEN if rng.random() < p_open else DOOR
        elif rng.random() < p_loop:
            state[e] = DOOR
        elif rng.random() < p_open * 0.5:
            state[e] = OPEN
    return state


def grid_plan(rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray, state: dict, height: float,
              thickness: float, door_width: tuple[float, float], door_height: float | None,
              corner_clear: float = 0.35) -> Plan:
    """Walls of a cell grid with edges in ``state``; collinear WALL/DOOR edges merge into runs.

    A door needs ``width + 2 * corner_clear`` of edge; shorter DOOR edges become OPEN.
    """
    nx, ny = len(xs) - 1, len(ys) - 1
    plan = Plan((xs[0], ys[0]), (xs[-1], ys[-1]), height, thickness, door_height=door_height)
    # vertical lines x = xs[i] between cells (i-1, j) and (i, j); they run along y
    for i in range(1, nx):
        _runs_on_line(rng, plan, "y", xs[i], ys, [state[(i - 1, j, 1, 0)] for j in range(ny)],
                      door_width, corner_clear)
    for j in range(1, ny):
        _runs_on_line(rng, plan, "x", ys[j], xs, [state[(i, j - 1, 0, 1)] for i in range(nx)],
                      door_width, corner_clear)
    return plan


def _runs_on_line(rng, plan: Plan, axis: str, at: float, ticks: np.ndarray, states: list[int],
                  door_width: tuple[float, float], corner_clear: float) -> None:
    run: WallRun | None = None
    material = str(rng.choice(WALL_MATERIALS))
    for k, st in enumerate(states):
        a, b = float(ticks[k]), float(ticks[k + 1])
        if st == OPEN:
            run = None
            continue
        if run is None:
            run = WallRun(axis, float(at), a, b, material=material)
            plan.walls.append(run)
        run.b = b
        if st == DOOR:
            w = float(rng.uniform(*door_width))
            slack = (b - a) - w - 2 * corner_clear - plan.thickness
            if slack < 0:  # too short for a door: leave the edge open instead
                run.b = a
                run = None
                continue
            c = a + 0.5 * plan.thickness + corner_clear + 0.5 * w + rng.uniform(0, slack)
            run.doors.append((float(c), w))
    plan.walls[:] = [w for w in plan.walls if w.b - w.a > 1e-6]
