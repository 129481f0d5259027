"""Indoor technical clutter: crates, columns, pipes, ducts and cable trays.

Items are placed against wall faces (or free-standing, for columns) with rejection sampling on
axis-aligned footprints. Two footprints either touch (gap < ``touch``) or keep ``min_gap`` apart,
so clutter never leaves slots the UAV could enter but not leave; door zones stay clear. The
family generator still verifies connectivity on the voxel grid afterwards (``families.py``) and
drops items until the free space is one component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caveat.sim.scene import Box, Cylinder, Opening

TOUCH = 0.02
PANEL_GAP = 0.9  # m, a free-standing panel's clearance to walls and other items


@dataclass
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float
    z0: float = -np.inf
    z1: float = np.inf

    def gap(self, o: Rect) -> float:
        dx = max(o.x0 - self.x1, self.x0 - o.x1, 0.0)
        dy = max(o.y0 - self.y1, self.y0 - o.y1, 0.0)
        return float(np.hypot(dx, dy))

    def overlaps(self, o: Rect) -> bool:
        return (self.x0 < o.x1 - 1e-9 and o.x0 < self.x1 - 1e-9 and self.y0 < o.y1 - 1e-9
                and o.y0 < self.y1 - 1e-9)

    def z_overlaps(self, o: Rect) -> bool:
        return self.z0 < o.z1 and o.z0 < self.z1


@dataclass
class Face:
    """A vertical wall face: runs along ``axis`` at coordinate ``at`` over [a, b], normal sign ``n``."""

    axis: str
    at: float
    a: float
    b: float
    n: int


def _box_rect(b: Box) -> Rect:
    (cx, cy, cz), (hx, hy, hz) = b.center, b.half
    return Rect(cx - hx, cy - hy, cx + hx, cy + hy, cz - hz, cz + hz)


def wall_faces(boxes: list[Box], lo, hi) -> list[Face]:
    """Faces of wall/partition boxes that look into the area [lo, hi] (xy)."""
    faces = []
    for b in boxes:
        if b.kind not in ("wall", "partition"):
            continue
        (cx, cy, _), (hx, hy, _) = b.center, b.half
        if hx >= hy:  # runs along x
            a, c = max(cx - hx, lo[0]), min(cx + hx, hi[0])
            for n in (-1, 1):
                at = cy + n * hy
                if lo[1] + 0.1 < at < hi[1] - 0.1 and c - a > 0.3:
                    faces.append(Face("x", at, a, c, n))
        else:
            a, c = max(cy - hy, lo[1]), min(cy + hy, hi[1])
            for n in (-1, 1):
                at = cx + n * hx
                if lo[0] + 0.1 < at < hi[0] - 0.1 and c - a > 0.3:
                    faces.append(Face("y", at, a, c, n))
    return faces


def _face_rect(f: Face, s0: float, s1: float, off0: float, off1: float, z0: float, z1: float) -> Rect:
    """Footprint spanning [s0, s1] along the face and [off0, off1] away from it."""
    d0, d1 = sorted((f.at + f.n * off0, f.at + f.n * off1))
    if f.axis == "x":
        return Rect(s0, d0, s1, d1, z0, z1)
    return Rect(d0, s0, d1, s1, z0, z1)


def _rect_box(r: Rect, kind: str, material: str) -> Box:
    return Box((0.5 * (r.x0 + r.x1), 0.5 * (r.y0 + r.y1), 0.5 * (r.z0 + r.z1)),
               (0.5 * (r.x1 - r.x0), 0.5 * (r.y1 - r.y0), 0.5 * (r.z1 - r.z0)), kind=kind, material=material)


@dataclass
class Item:
    """One placed clutter item: its solids and its footprint (for spacing and later removal)."""

    kind: str
    boxes: list[Box]
    cylinders: list[Cylinder]
    rect: Rect


class ClutterPlacer:
    """Rejection sampler for clutter in an area with walls, openings and a ceiling height."""

    def __init__(self, rng: np.random.Generator, boxes: list[Box], openings: list[Opening],
                 lo, hi, height: float, min_gap: float = 0.6, door_clear: float = 1.0,
                 keepouts: list[Rect] | None = None) -> None:
        self.rng, self.lo, self.hi, self.height = rng, lo, hi, height
        self.min_gap = min_gap
        self.walls = [_box_rect(b) for b in boxes if b.kind in ("wall", "partition")]
        self.faces = wall_faces(boxes, lo, hi)
        self.keepouts = list(keepouts or [])
        for o in openings:
            (x, y), w = o.center, o.width
            half_w, d = 0.5 * w + 0.15, door_clear + 0.2
            self.keepouts.append(Rect(x - half_w, y - d, x + half_w, y + d) if o.axis == "x"
                                 else Rect(x - d, y - half_w, x + d, y + half_w))
        self.items: list[Item] = []

    # -- feasibility ---------------------------------------------------------------------------
    def _inside(self, r: Rect) -> bool:
        return (r.x0 >= self.lo[0] - 1e-9 and r.y0 >= self.lo[1] - 1e-9 and r.x1 <= self.hi[0] + 1e-9
                and r.y1 <= self.hi[1] + 1e-9)

    def _spaced(self, r: Rect, others: list[Rect], gap: float) -> bool:
        for o in others:
            if not r.z_overlaps(o):
                continue
            if r.overlaps(o):
                return False
            g = r.gap(o)
            if TOUCH < g < gap:
                return False
        return True

    def fits(self, r: Rect, gap: float | None = None, hugging: bool = False) -> bool:
        """Inside the area, clear of keep-outs, and touching or ``gap`` away from walls and items.

        ``hugging`` items (pipes, ducts, trays along a wall) only need to avoid overlaps.
        """
        gap = self.min_gap if gap is None else gap
        if not self._inside(r) or any(r.overlaps(k) for k in self.keepouts):
            return False
        items = [i.rect for i in self.items]
        if hugging:
            return not any(r.overlaps(o) and r.z_overlaps(o) for o in self.walls + items)
        return self._spaced(r, self.walls, gap) and self._spaced(r, items, gap)

    # -- items -----------------------------------------------------------------------------------
    def place(self, kind: str, attempts: int = 25) -> Item | None:
        make = getattr(self, f"_{kind}")
        for _ in range(attempts):
            item = make()
            if item is not None:
                self.items.append(item)
                return item
        return None

    def place_panel(self, length: float, attempts: int = 25) -> Item | None:
        """A free-standing partition panel of ``length`` m (0.06-0.1 m thick, floor to 2.2-2.6 m or the
        ceiling), along x or y, kept ``PANEL_GAP`` m from walls and items so the UAV can fly round it."""
        rng = self.rng
        for _ in range(attempts):
            thick, top = rng.uniform(0.06, 0.1), min(rng.uniform(2.2, 2.6), self.height)
            along_x = rng.random() < 0.5
            hx, hy = (0.5 * length, 0.5 * thick) if along_x else (0.5 * thick, 0.5 * length)
            if self.hi[0] - self.lo[0] <= 2 * (hx + PANEL_GAP) or self.hi[1] - self.lo[1] <= 2 * (hy + PANEL_GAP):
                continue  # the area is too small for this panel in this direction
            x = rng.uniform(self.lo[0] + hx + PANEL_GAP, self.hi[0] - hx - PANEL_GAP)
            y = rng.uniform(self.lo[1] + hy + PANEL_GAP, self.hi[1] - hy - PANEL_GAP)
            r = Rect(x - hx, y - hy, x + hx, y + hy, 0.0, top)
            free_standing = all(r.gap(w) >= PANEL_GAP for w in self.walls)
            if free_standing and self.fits(r, gap=PANEL_GAP):
                item = Item("panel", [_rect_box(r, "partition", "panel")], [], r)
                self.items.append(item)
                return item
        return None

    def _face(self) -> Face | None:
        return self.faces[self.rng.integers(len(self.faces))] if self.faces else None

    def _along(self, f: Face, length: float) -> tuple[float, float] | None:
        if f.b - f.a < length:
            return None
        s0 = self.rng.uniform(f.a, f.b - length)
        return s0, s0 + length

    def _crate(self) -> Item | None:
        f, rng = self._face(), self.rng
        if f is None:
            return None
        length, depth, h = rng.uniform(0.4, 1.4), rng.uniform(0.4, 1.0), rng.uniform(0.4, 1.6)
        span = self._along(f, length)
        if span is None:
            return None
        gap = rng.uniform(0.0, TOUCH)
        r = _face_rect(f, *span, gap, gap + depth, 0.0, h)
        if not self.fits(r):
            return None
        boxes = [_rect_box(r, "crate", "wood")]
        if rng.random() < 0.35 and h < 1.3:  # a smaller crate stacked on top
            inset = 0.1 * min(length, depth)
            top = Rect(r.x0 + inset, r.y0 + inset, r.x1 - inset, r.y1 - inset, h, h + rng.uniform(0.25, 0.6))
            boxes.append(_rect_box(top, "crate", "wood"))
            r = Rect(r.x0, r.y0, r.x1, r.y1, 0.0, top.z1)
        return Item("crate", boxes, [], r)

    def _column(self) -> Item | None:
        rng, h = self.rng, self.height
        if rng.random() < 0.4 and self.faces:  # a pilaster against a wall
            f = self._face()
            width, depth = rng.uniform(0.3, 0.6), rng.uniform(0.2, 0.4)
            span = self._along(f, width)
            if span is None:
                return None
            r = _face_rect(f, *span, 0.0, depth, 0.0, h)
            return Item("column", [_rect_box(r, "column", "concrete")], [], r) if self.fits(r) else None
        x = rng.uniform(self.lo[0] + 1.0, self.hi[0] - 1.0)
        y = rng.uniform(self.lo[1] + 1.0, self.hi[1] - 1.0)
        if rng.random() < 0.5:
            rad = rng.uniform(0.15, 0.25)
            r = Rect(x - rad, y - rad, x + rad, y + rad, 0.0, h)
            if not self.fits(r, gap=0.9):
                return None
            return Item("column", [], [Cylinder((x, y, 0.5 * h), rad, 0.5 * h, "z", "column", "concrete")], r)
        half = 0.5 * rng.uniform(0.3, 0.5)
        r = Rect(x - half, y - half, x + half, y + half, 0.0, h)
        return Item("column", [_rect_box(r, "column", "concrete")], [], r) if self.fits(r, gap=0.9) else None

    def _vpipe(self) -> Item | None:
        f, rng, h = self._face(), self.rng, self.height
        if f is None:
            return None
        n, rad = int(rng.integers(1, 4)), rng.uniform(0.04, 0.1)
        gap = rng.uniform(0.03, 0.08)
        pitch = 2 * rad + rng.uniform(0.03, 0.08)
        span = self._along(f, n * pitch)
        if span is None:
            return None
        r = _face_rect(f, *span, 0.0, gap + 2 * rad, 0.0, h)
        if not self.fits(r):
            return None
        cyls = []
        for k in range(n):
            s, off = span[0] + (k + 0.5) * pitch, f.at + f.n * (gap + rad)
            xy = (s, off) if f.axis == "x" else (off, s)
            cyls.append(Cylinder((xy[0], xy[1], 0.5 * h), rad, 0.5 * h, "z", "pipe", "metal"))
        return Item("vpipe", [], cyls, r)

    def _linear(self, z0: float, z1: float, depth: float, gap: float) -> tuple[Face, Rect] | None:
        f = self._face()
        if f is None or f.b - f.a < 1.0:
            return None
        r = _face_rect(f, f.a + 0.15, f.b - 0.15, gap, gap + depth, z0, z1)
        return (f, r) if self.fits(r, hugging=True) else None

    def _hpipe(self) -> Item | None:
        rng = self.rng
        rad, gap, n = rng.uniform(0.04, 0.12), rng.uniform(0.03, 0.1), int(rng.integers(1, 4))
        pitch = 2 * rad + rng.uniform(0.03, 0.1)
        z0 = rng.uniform(0.25, self.height - 0.2 - n * pitch)
        got = self._linear(z0, z0 + n * pitch, 2 * rad, gap)
        if got is None:
            return None
        f, r = got
        cyls = []
        for k in range(n):
            off, z = f.at + f.n * (gap + rad), z0 + (k + 0.5) * pitch
            mid, half = 0.5 * (f.a + f.b), 0.5 * (f.b - f.a) - 0.15
            c = (mid, off, z) if f.axis == "x" else (off, mid, z)
            cyls.append(Cylinder(c, rad, half, f.axis, "pipe", "metal"))
        return Item("hpipe", [], cyls, r)

    def _duct(self) -> Item | None:
        rng = self.rng
        hgt, depth = rng.uniform(0.25, 0.45), rng.uniform(0.3, 0.7)
        got = self._linear(self.height - hgt, self.height, depth, 0.0)
        return None if got is None else Item("duct", [_rect_box(got[1], "duct", "duct")], [], got[1])

    def _tray(self) -> Item | None:
        rng = self.rng
        z0 = rng.uniform(2.1, self.height - 0.2)
        got = self._linear(z0, z0 + 0.06, rng.uniform(0.2, 0.4), 0.05)
        return None if got is None else Item("tray", [_rect_box(got[1], "tray", "metal")], [], got[1])


CLUTTER_MIX = {"crate": 0.35, "column": 0.15, "vpipe": 0.17, "hpipe": 0.13, "duct": 0.1, "tray": 0.1}


def scatter(placer: ClutterPlacer, n_items: int) -> list[Item]:
    """Place up to ``n_items`` items drawn from :data:`CLUTTER_MIX`."""
    kinds, probs = list(CLUTTER_MIX), np.array(list(CLUTTER_MIX.values()))
    for _ in range(n_items):
        placer.place(str(placer.rng.choice(kinds, p=probs / probs.sum())))
    return placer.items
