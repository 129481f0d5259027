"""Map-based explorers: the FUEL-style expert and the nearest-frontier baseline.

Both share the map (:class:`ExplorationMap`), the frontier clusters (:class:`FrontierManager`) and
the way a target becomes a command: an A* path on the fine planning grid, shortened by line of
sight, and a waypoint at most ``v_max * decision_dt`` along it, with yaw along the motion (or the
viewpoint's yaw near the end). Before it is sent, the motion the flight layer will make toward the
waypoint is predicted with the flight layer's own interpolation and checked against the map
(:meth:`MapExplorer._motion_ok`), so the expert never commands a waypoint whose flight would touch a
known surface or enter unknown space. They differ only in the choice of target:

* :class:`FrontierExpert` (FUEL, Zhou et al. 2021): a global tour over the clusters' best
  viewpoints, an open asymmetric TSP from the current state with FUEL's cost
  ``max(L / v_max + w_dir * acos(v . d), |dyaw| / yaw_rate)``, then a local refinement over up to
  15 viewpoints of each of the next clusters by graph search (``refine``).
* :class:`NearestFrontierExpert` (Yamauchi 1997): the frontier cell closest by path length.

Frames: world (the expert consumes the forward scan, which is in the world frame); the caller
converts the waypoint to the odometry frame. API (docs/design.md, contracts):
``reset(lo, hi, floor_z, pose)``, ``act(scan, pose) -> [x, y, z, yaw]``, ``done``.
"""

from __future__ import annotations

import copy
import math
from collections import deque

import numpy as np
from scipy import ndimage

from caveat.errors import ConfigError
from caveat.expert.configuration import ExpertConfig
from caveat.expert.frontiers import Cluster, FrontierManager
from caveat.expert.map import ExplorationMap
from caveat.expert.tag_approach import ServoExpert
from caveat.expert.tsp import solve_open_atsp
from caveat.geometry.occupancy import FREE, UNKNOWN
from caveat.geometry.search import PathSearch, distance_field, line_of_sight
from caveat.geometry.transforms import wrap_angle
from caveat.sim.configuration import FlightConfig, ForwardLidarConfig
from caveat.sim.flight import FlightState, interpolate

COARSE = 2  # cost fields use cells of COARSE x COARSE voxels in the plane (one layer per storey)
SURFACE_MARGIN = 0.03  # m of the cage's clearance to known surfaces kept in flight (returns are ~3 cm apart at 2 m)
UNKNOWN_MARGIN = 0.005  # m between the cage and unknown space in flight (planning keeps expert.unknown_margin)
APPROACH = 0.7  # m: the nearest-frontier baseline flies to a free voxel this close to its frontier cell


class MapExplorer:
    """Shared machinery; subclasses implement :meth:`choose_target`."""

    name = "base"
    planar_frontiers = False

    def __init__(self, cfg: ExpertConfig, flight: FlightConfig, forward: ForwardLidarConfig) -> None:
        self.cfg, self.flight, self.forward = cfg, flight, forward
        self.search = PathSearch()  # its workspace lives as long as the expert
        self.done = False

    # -- episode ---------------------------------------------------------------------------------
    def reset(self, lo: np.ndarray, hi: np.ndarray, floor_z: float, pose: np.ndarray,
              start_clearance: float | None = None, top_floor_z: float | None = None) -> None:
        """New episode in the exploration box [lo, hi] (world, m); ``pose`` = [x, y, z, yaw];
        ``start_clearance`` (m): the free radius the environment guarantees around the start
        (default: the cage radius); ``top_floor_z``: the highest storey's floor in a building of several
        (the box and the flight band reach its band; default: one storey, at ``floor_z``)."""
        self.map = ExplorationMap(np.asarray(lo), np.asarray(hi), floor_z, self.cfg, top_floor_z)
        self.frontiers = FrontierManager(self.map, self.cfg, self.forward, planar=self.planar_frontiers)
        self.done = False
        self.steps = 0
        self.target: tuple[np.ndarray, float, int] | None = None  # (position, yaw, cluster id)
        self.path: np.ndarray | None = None
        self.failures: dict[int, int] = {}
        self.skip: set[int] = set()  # clusters given up on (unreachable)
        self.spun = 0.0  # rad turned on the spot since the last target
        self.predicted: FlightState | None = None  # where the last command should leave the UAV
        self.unsafe = 0  # brakings that the motion check could not clear either
        self.stalls = 0  # consecutive steps the current target allowed only braking
        self.known: list[int] = []  # known voxels of the map after each observation (no-progress bans) ...
        self.trace: list[np.ndarray] = []  # ... and the UAV's position then
        self.banned: list[tuple[np.ndarray, int]] = []  # (target position, banned until this decision step)
        self.adopted: tuple[np.ndarray, int] | None = None  # the current target's position, observations then
        self.bans = 0  # no-progress bans in the episode
        self._carve_self(np.asarray(pose, dtype=float), start_clearance or self.flight.radius)
        self.info: dict = {}
        if self.cfg.window:  # the information bound: the map remembers the last ``window`` observations
            self._box = (np.asarray(lo), np.asarray(hi), floor_z, top_floor_z)
            self._start = (np.asarray(pose, dtype=float).copy(), start_clearance or self.flight.radius)
            self._window: deque[dict] = deque(maxlen=self.cfg.window)
            self._events: list[tuple] = []  # this step's decide-time changes of the frontier manager
            self._rejected: dict[int, list[np.ndarray]] = {}  # cluster id -> its viewpoints given up on

    def _carve_self(self, pose: np.ndarray, r: float) -> None:
        """Space the UAV's cage occupies (or, at the start, the guaranteed clear neighbourhood) is free:
        mark the unknown voxels within ``r`` of it FREE."""
        m = self.map
        lo, hi = m.cell(pose[:3] - r), m.cell(pose[:3] + r)
        sl = tuple(slice(a, b + 1) for a, b in zip(lo, hi, strict=True))
        axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
        centres = m.center(np.stack(np.meshgrid(*axes, indexing="ij"), -1))
        inside = np.linalg.norm(centres - pose[:3], axis=-1) <= r
        sub = m.state[sl]
        newly = inside & (sub == UNKNOWN)
        if newly.any():
            sub[newly] = FREE
            m._update_blocked(lo, hi)
            self.frontiers.update((lo, hi))

    def observe(self, scan, pose: np.ndarray) -> None:
        if self.cfg.window:
            self._observe_windowed(scan, np.asarray(pose, dtype=float))
            return
        box = self.map.integrate(scan.origin, scan.endpoints, scan.hit)
        self.frontiers.update(box)
        self._carve_self(pose, self.flight.radius)
        self.grid = self.map.blocked
        self._remember(pose)

    def _remember(self, pose: np.ndarray) -> None:
        """What the no-progress bans look back on, one entry per observation: the map's known voxels and
        the UAV's position."""
        if self.cfg.progress_steps:
            self.known.append(int(np.count_nonzero(self.map.state)))
            self.trace.append(np.asarray(pose[:3], dtype=float).copy())

    # -- the windowed map (expert.window > 0, docs/expert.md) -------------------------------------
    def _observe_windowed(self, scan, pose: np.ndarray) -> None:
        """Remember this observation, forget the one ``window`` steps old, and rebuild the map and the
        frontier manager from scratch by replaying the remembered ones exactly as :meth:`observe` took
        them in (integrate, frontier update, cage carve), each followed by the frontier changes its
        step's decision made (spent viewpoints, rescued fragments). The start's guaranteed clearance
        is part of the first observation and leaves the window with it. With a window as long as the
        episode the rebuilt map and clusters (ids included) equal the incremental ones."""
        rec = {"start": self._start, "scan": (np.array(scan.origin, float), np.array(scan.endpoints, float),
                                              np.array(scan.hit, bool)), "pose": pose.copy(), "events": []}
        self._start = None
        self._window.append(rec)
        old = self.frontiers
        lo, hi, floor_z, top_floor_z = self._box
        self.map = ExplorationMap(lo, hi, floor_z, self.cfg, top_floor_z)
        self.frontiers = FrontierManager(self.map, self.cfg, self.forward, planar=self.planar_frontiers)
        for r in self._window:
            if r["start"] is not None:
                self._carve_self(*r["start"])
            self.frontiers.update(self.map.integrate(*r["scan"]))
            self._carve_self(r["pose"], self.flight.radius)
            for ev in r["events"]:
                if ev[0] == "spend":
                    self.frontiers.spend(ev[1])
                elif ev[0] == "revive":
                    self.frontiers.revive()
                else:
                    self.frontiers.rescue()
        self._events = rec["events"]
        self.grid = self.map.blocked
        self._remap(old)
        self._remember(pose)

    def _remap(self, old: FrontierManager) -> None:
        """Cluster ids restart with every rebuild, so the state that names clusters (the target's
        cluster, ``failures``, ``skip``, the viewpoints given up on, the tour's cached cost fields)
        follows a cluster to the rebuilt cluster with exactly the same cells and is dropped otherwise.
        That is the incremental map's own rule: there a cluster whose cells change is deleted and
        regrown under a new id, which has no failures, is not skipped and is no target. Positions-only
        state (the target's position, the nearest-frontier baseline's visited cells) is kept."""

        def key(cells: np.ndarray) -> bytes:
            return np.ascontiguousarray(cells[np.lexsort(cells.T[::-1])]).tobytes()

        fields = getattr(self, "_fields", None)
        named = set(self.failures) | self.skip | set(self._rejected) | set(fields or ())
        if self.target is not None:
            named.add(self.target[2])
        new = {key(c.cells): cid for cid, c in self.frontiers.clusters.items()}
        ids = {cid: new[k] for cid in named if cid in old.clusters and (k := key(old.clusters[cid].cells)) in new}
        self.failures = {ids[c]: n for c, n in self.failures.items() if c in ids}
        self.skip = {ids[c] for c in self.skip if c in ids}
        self._rejected = {ids[c]: v for c, v in self._rejected.items() if c in ids}
        for cid, gone in self._rejected.items():
            cl = self.frontiers.clusters[cid]
            for pos in gone:
                if len(cl.viewpoints):
                    keep = np.linalg.norm(cl.viewpoints[:, :3] - pos, axis=1) > 1e-6
                    cl.viewpoints, cl.coverage = cl.viewpoints[keep], cl.coverage[keep]
        if fields is not None:
            self._fields = {ids[c]: f for c, f in fields.items() if c in ids}
        if self.target is not None:
            if self.target[2] in ids:
                t = list(self.target)
                t[2] = ids[t[2]]
                self.target = tuple(t)
            else:
                self.target, self.path = None, None

    def _spend(self, pose: np.ndarray) -> None:
        self.frontiers.spend(pose)
        if self.cfg.window:
            self._events.append(("spend", np.asarray(pose, dtype=float).copy()))

    def _rescue(self) -> int:
        if self.cfg.window:
            self._events.append(("rescue",))
        return self.frontiers.rescue()

    def _revive(self) -> int:
        if self.cfg.window:
            self._events.append(("revive",))
        return self.frontiers.revive()

    def act(self, scan, pose: np.ndarray) -> np.ndarray:
        """Integrate ``scan`` (a :class:`ForwardScan`), then the next waypoint [x, y, z, yaw] (world)."""
        pose = np.asarray(pose, dtype=float)
        self.observe(scan, pose)
        return self.decide(pose)

    def plan_ahead(self, first: np.ndarray, n: int) -> np.ndarray:
        """The expert's ``n``-waypoint look-ahead (n, 4) (world) from the state of this step: ``first``
        (the waypoint :meth:`act` just returned) and the n - 1 waypoints it would command next if the UAV
        flew each one, decided on the map as it is now (no further observation; the flight layer's
        deterministic interpolation predicts where each leaves the UAV). A copy plans: this expert is
        unchanged. Once the copy runs out of targets it holds its last waypoint.

        DAgger labels every state the learner reached with this plan (docs/policy.md): the next recorded
        labels of an episode trace the path the learner flew, not the expert's."""
        ghost = copy.deepcopy(self)
        out = [np.asarray(first, dtype=float).reshape(4)]
        for _ in range(n - 1):
            if ghost.done or ghost.predicted is None:
                out.append(out[-1].copy())
                continue
            p = ghost.predicted
            out.append(ghost.decide(np.array([*p.pos, p.yaw])))
        return np.stack(out)

    def decide(self, pose: np.ndarray) -> np.ndarray:
        """The next waypoint [x, y, z, yaw] (world) from ``pose`` on the map as it is (:meth:`act` without
        the observation)."""
        pose = np.asarray(pose, dtype=float)
        self.steps += 1
        self.now = self._state(pose)
        if self.steps > self.cfg.max_steps:
            self.done = True
        self._ban_without_progress()
        for _ in range(4):  # a target whose path fails (or that is banned) is dropped and another chosen
            if self.done:
                break
            tgt = self.choose_target(pose)
            if tgt is None and self._rescue():
                tgt = self.choose_target(pose)
            if tgt is None and self.cfg.revive_dormant and self._revive():
                tgt = self.choose_target(pose)
            if tgt is None:
                break
            if self._is_banned(tgt[0]):
                self.reject(tgt)
                continue
            cmd = self.command(pose, *tgt)
            if cmd is not None:
                self.spun = 0.0
                return cmd
            self.reject(tgt)
            self.stalls = 0
        if not self.done and self.spun < 2 * math.pi:
            # nothing to go to from here: turn on the spot (what the sensor cannot see, it may be facing
            # away from); done only after a full turn still shows no target
            step = min(self.flight.yaw_rate_max * self.flight.decision_dt, 2 * math.pi - self.spun + 0.1)
            self.spun += step
            return self._checked([pose[:3]], wrap_angle(pose[3] + step))[0]
        self.done = True
        return self._checked([pose[:3]], pose[3])[0]  # hold

    def perturb(self, waypoint: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """The waypoint the UAV executes instead of ``waypoint`` during collection (noise injection,
        ``expert.demo_noise_*``), or None to fly ``waypoint`` itself: no perturbation drawn this step, the
        expert is done, or the moved waypoint fails the expert's own motion check on its map."""
        c = self.cfg
        if c.demo_noise_p <= 0 or self.done or rng.random() >= c.demo_noise_p:
            return None
        moved = np.asarray(waypoint, dtype=float).copy()
        moved[:2] += rng.normal(0.0, c.demo_noise_pos, 2)
        moved[3] = wrap_angle(moved[3] + math.radians(rng.normal(0.0, c.demo_noise_yaw_deg)))
        return self.divert(moved)

    def follow(self, waypoint: np.ndarray) -> None:
        """Another pilot (a DAgger learner) flies ``waypoint`` [x, y, z, yaw] (world) this step: the next
        step's velocity estimate follows it."""
        _, _, self.predicted = interpolate(self.flight, self.now, np.asarray(waypoint[:3], float), float(waypoint[3]))

    def divert(self, waypoint: np.ndarray) -> np.ndarray | None:
        """Fly ``waypoint`` instead of this step's command if the expert's motion check passes it (then
        the next step's velocity estimate follows it); None otherwise."""
        samples, _, end = interpolate(self.flight, self.now, waypoint[:3], waypoint[3])
        if not self._motion_ok(samples):
            return None
        self.predicted = end
        return waypoint

    # -- motion model and safety filter ----------------------------------------------------------
    def _state(self, pose: np.ndarray) -> FlightState:
        """The UAV's state: the measured pose with the velocity the flight model predicted for it
        (the expert knows its own dynamics); after a collision or clipping, at rest."""
        p = self.predicted
        if p is not None and np.linalg.norm(p.pos - pose[:3]) < 0.02 and abs(wrap_angle(p.yaw - pose[3])) < 0.02:
            return FlightState(pose[:3].copy(), float(pose[3]), p.vel.copy(), p.yaw_rate)
        return FlightState(pose[:3].copy(), float(pose[3]))

    def _motion_ok(self, samples: np.ndarray) -> bool:
        """The predicted flight (the flight layer's own interpolation, corner cutting and overshoot
        included) keeps the cage ``SURFACE_MARGIN`` clear of every known surface (sub-voxel: the
        returns' bounding boxes) and ``UNKNOWN_MARGIN`` clear of unknown space. A UAV already closer
        (e.g. after a contact) may only move so that the clearance never shrinks."""
        surf, unk = self.map.clearance(samples, reach=0.5)
        r = self.flight.radius
        ok = (surf >= r + SURFACE_MARGIN) & (unk >= r + UNKNOWN_MARGIN)
        if ok.all():
            return True
        if ok[0]:
            return False
        # escaping: clearances must not decrease along the motion
        return bool(np.all(np.diff(surf) >= -1e-9) and np.all(np.diff(np.minimum(unk, 0.5)) >= -1e-9))

    def _checked(self, candidates: list[np.ndarray], yaw: float) -> tuple[np.ndarray, bool]:
        """The first candidate waypoint whose predicted motion passes :meth:`_motion_ok`, and True;
        else braking on the spot, and False (braking that fails the check too is counted in
        ``unsafe``)."""
        for wp in candidates:
            wp = np.asarray(wp, dtype=float).reshape(3)
            samples, _, end = interpolate(self.flight, self.now, wp, yaw)
            if self._motion_ok(samples):
                self.predicted = end
                return np.array([*wp, wrap_angle(yaw)]), True
        wp = self.now.pos
        samples, _, self.predicted = interpolate(self.flight, self.now, wp, yaw)
        self.unsafe += int(not self._motion_ok(samples))
        return np.array([*wp, wrap_angle(yaw)]), False

    # -- targets ---------------------------------------------------------------------------------
    def choose_target(self, pose: np.ndarray) -> tuple[np.ndarray, float, int] | None:
        raise NotImplementedError

    def _ban_without_progress(self) -> None:
        """No-progress bans (``expert.progress_steps`` > 0): a target pursued for ``progress_steps``
        observations (it counts as the same while it stays within ``ban_radius`` of where it was adopted)
        over which the map gained fewer than ``progress_voxels`` known voxels and the UAV ended less than
        ``progress_move`` m from where it was is banned: it is rejected as a target whose path failed
        (its viewpoint dropped; a cluster rejected three times is given up until its cells change), and
        for ``ban_steps`` decisions any target within ``ban_radius`` of it is rejected too, as a cluster
        regrown there proposes it again."""
        c = self.cfg
        n = c.progress_steps
        if not n:
            return
        self.banned = [(p, until) for p, until in self.banned if until > self.steps]
        if self.target is None:
            self.adopted = None
            return
        pos = np.asarray(self.target[0], dtype=float)
        if self.adopted is None or np.linalg.norm(pos - self.adopted[0]) > c.ban_radius:
            self.adopted = (pos.copy(), len(self.known))
            return
        if len(self.known) - self.adopted[1] < n:
            return
        moved = float(np.linalg.norm(self.trace[-1] - self.trace[-1 - n]))
        if self.known[-1] - self.known[-1 - n] < c.progress_voxels and moved < c.progress_move:
            self.banned.append((pos.copy(), self.steps + c.ban_steps))
            self.bans += 1
            self.reject(self.target)
            self.adopted = None

    def _is_banned(self, pos: np.ndarray) -> bool:
        r = self.cfg.ban_radius
        return any(np.linalg.norm(np.asarray(pos, float) - p) <= r for p, _ in self.banned)

    def reject(self, target) -> None:
        """The target could not be reached: drop its viewpoint (or its cluster after repeated failures)."""
        pos, _, cid = target
        cl = self.frontiers.clusters.get(cid)
        self.failures[cid] = self.failures.get(cid, 0) + 1
        if cl is not None and len(cl.viewpoints):
            keep = np.linalg.norm(cl.viewpoints[:, :3] - pos, axis=1) > 1e-6
            cl.viewpoints, cl.coverage = cl.viewpoints[keep], cl.coverage[keep]
        if self.failures[cid] >= 3:
            self.skip.add(cid)
        if self.cfg.window:  # re-applied to the same cluster after each rebuild (_remap)
            self._rejected.setdefault(cid, []).append(np.asarray(pos, dtype=float).copy())
        self.target, self.path = None, None

    # -- cost fields -----------------------------------------------------------------------------
    def coarse_free(self) -> np.ndarray:
        """Cost grid (X, Y, L) of COARSE x COARSE-voxel columns, one layer per storey's flight band:
        a cell is free if any voxel of its band in it is (optimistic: costs only; real paths use the
        fine grid). One storey: one layer, the plane of the band. Two storeys (the map's lowest and
        highest floor): the lower band, a layer between the bands that is free where a column of free
        voxels joins them (a stairwell, an atrium), and the upper band, so that a slab between two
        free cells one above the other is not a short cut (docs/expert.md, "Tour costs"). The grid is
        kept for :meth:`coarse_cell` until the next call."""
        m = self.map
        z0, z1 = m.plan_layers
        if not m.storey_layers:
            self._cost_free = self._coarse(~self.grid[:, :, z0:z1 + 1]).any(axis=2, keepdims=True)
            return self._cost_free
        a, b = m.layer(m.band_gap[0]), m.layer(m.band_gap[1])  # the lower band's last layer, the upper's first
        lower = self._coarse(~self.grid[:, :, z0:a + 1]).any(axis=2)
        shaft = self._coarse((~self.grid[:, :, a + 1:b]).all(axis=2, keepdims=True))[..., 0]
        upper = self._coarse(~self.grid[:, :, b:z1 + 1]).any(axis=2)
        self._cost_free = np.stack([lower, shaft, upper], axis=2)
        return self._cost_free

    @staticmethod
    def _coarse(free: np.ndarray) -> np.ndarray:
        """(X, Y, Z) voxel mask -> (X / COARSE, Y / COARSE, Z): free if any of its columns is."""
        nx, ny, nz = free.shape
        free = np.pad(free, ((0, (-nx) % COARSE), (0, (-ny) % COARSE), (0, 0)))
        return free.reshape(free.shape[0] // COARSE, COARSE, free.shape[1] // COARSE, COARSE, nz).any(axis=(1, 3))

    def _layers(self, i: np.ndarray, j: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The cost grid's layer of points at coarse cells (i, j) and heights ``z`` (m): the upper band's
        (2) from the upper storey's floor up, the lower band's (0) up to the lower band's top; between
        the two (under a ceiling, or over the upper steps of a stair flight) the first of the lower
        band, the connector and the upper band that is free there (0 where none is)."""
        if not self.map.storey_layers:
            return np.zeros(np.shape(z), np.int64)
        free = getattr(self, "_cost_free", None)
        if free is None or free.shape[:2] != tuple(-(-n // COARSE) for n in self.map.grid.shape[:2]):
            free = self.coarse_free()
        between = np.where(free[i, j, 0], 0, np.where(free[i, j, 1], 1, np.where(free[i, j, 2], 2, 0)))
        return np.where(z >= self.map.top_floor_z, 2, np.where(z <= self.map.band_gap[0], 0, between))

    def coarse_cell(self, p: np.ndarray) -> tuple[int, int, int]:
        """The cost grid's cell of a finite world point ``p``: ``map.cell(p)[:2] // COARSE`` in the plane,
        in scalar arithmetic (the tour costs call it per viewpoint pair), and its layer (:meth:`_layers`)."""
        g = self.map.grid
        v, (nx, ny) = g.voxel, g.shape[:2]
        i = min(max(math.floor((float(p[0]) - float(g.origin[0])) / v), 0), nx - 1) // COARSE
        j = min(max(math.floor((float(p[1]) - float(g.origin[1])) / v), 0), ny - 1) // COARSE
        return i, j, (int(self._layers(i, j, float(p[2]))) if self.map.storey_layers else 0)

    def coarse_cells(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`coarse_cell` of world points (P, 3), as index arrays."""
        c = self.map.cell(pts) // COARSE
        return c[:, 0], c[:, 1], self._layers(c[:, 0], c[:, 1], pts[:, 2])

    def field_from(self, free: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Path-length field (m) from ``p`` over the cost grid: 8-connected in a layer, and between
        layers at the cost of half the storeys' height (to the layer between the bands and on)."""
        step = COARSE * self.map.grid.voxel
        rise = 0.5 * (self.map.top_floor_z - self.map.floor_z) / step
        return distance_field(~free, self.coarse_cell(p), rise=rise) * step

    # -- commands --------------------------------------------------------------------------------
    def plan_path(self, pose: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """World points (P, 3) of a free path from the UAV to ``goal`` on the fine grid, shortened."""
        m = self.map
        start = m.cell(pose[:3])
        gcell = m.cell(goal)
        blocked = self.grid
        if blocked[tuple(start)]:  # start inside the inflation (e.g. after a contact): leave via the clearest cell
            start = self._escape_cell(start)
            if start is None:
                return None
        cells = self.search(blocked, start, gcell)
        if len(cells) == 0:
            return None
        pts = m.center(cells)
        pts[-1] = goal
        pts = np.concatenate([pose[None, :3], pts])
        return self._shortcut(pts)

    def _escape_cell(self, start: np.ndarray) -> np.ndarray | None:
        m = self.map
        k = 4
        lo = np.maximum(start - k, 0)
        hi = np.minimum(start + k, np.asarray(m.grid.shape) - 1)
        sl = tuple(slice(a, b + 1) for a, b in zip(lo, hi, strict=True))
        free = ~self.grid[sl]
        if not free.any():
            return None
        clear = ndimage.distance_transform_edt(m.state[sl] != 2)
        score = np.where(free, clear, -1.0)
        best = np.unravel_index(int(np.argmax(score)), score.shape)
        return lo + np.array(best)

    def _los(self, a: np.ndarray, b: np.ndarray) -> bool:
        m = self.map
        return bool(line_of_sight(self.grid, m.to_grid(a), m.to_grid(b), 0.3))

    def _shortcut(self, pts: np.ndarray) -> np.ndarray:
        """Drop path points while the straight line stays free. The UAV's own position (``pts[0]``)
        may lie inside the inflation, so the first A* cell is always kept and shortcuts start there."""
        if len(pts) <= 2:
            return pts
        out = [pts[0], pts[1]]
        i = 1
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1 and not self._los(pts[i], pts[j]):
                j -= 1
            out.append(pts[j])
            i = j
        return np.array(out)

    def command(self, pose: np.ndarray, goal: np.ndarray, goal_yaw: float, cid: int) -> np.ndarray | None:
        """Waypoint toward ``goal`` (None if no free path)."""
        path = self.plan_path(pose, goal)
        if path is None:
            return None
        self.target, self.path = (goal, goal_yaw, cid), path
        step = self.flight.v_max * self.flight.decision_dt
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(s[-1])

        def along(d: float) -> np.ndarray:
            return np.array([np.interp(d, s, path[:, a]) for a in range(3)])

        if total < 1.0:
            yaw = goal_yaw
        else:
            ahead = along(min(1.0, total)) - pose[:3]
            yaw = math.atan2(ahead[1], ahead[0]) if np.linalg.norm(ahead[:2]) > 1e-3 else pose[3]
        if np.linalg.norm(pose[:3] - goal) <= self.cfg.reach_tol and abs(wrap_angle(pose[3] - goal_yaw)) < 0.3:
            self._spend(np.array([*pose[:3], pose[3]]))
        self.info = {"target": goal.tolist(), "cluster": cid, "path_length": total,
                     "clusters": len(self.frontiers.active), "dormant": len(self.frontiers.clusters)
                     - len(self.frontiers.active), "unsafe": self.unsafe}
        # the full step along the path, shorter ones, then the path's first corner, each checked
        # against the flight model; a target that only allows braking three times running is dropped
        cands = [along(min(f * step, total)) for f in (1.0, 0.6, 0.3)]
        if len(path) > 1 and np.linalg.norm(path[1] - pose[:3]) <= step:
            cands += [path[1], 0.5 * (pose[:3] + path[1])]
        cmd, moving = self._checked(cands, yaw)
        self.stalls = 0 if moving else self.stalls + 1
        if self.stalls >= 3:
            return None
        return cmd


class FrontierExpert(MapExplorer):
    """FUEL-style explorer: global tour (open ATSP) + local viewpoint refinement."""

    name = "fuel"

    def reset(self, lo, hi, floor_z, pose, start_clearance=None, top_floor_z=None) -> None:
        super().reset(lo, hi, floor_z, pose, start_clearance, top_floor_z)
        self._fields: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # cluster id -> (top viewpoint, field)

    def _cost(self, length: float, yaw_a: float, yaw_b: float, vel: np.ndarray | None = None,
              d: np.ndarray | None = None) -> float:
        f = self.flight
        c = length / f.v_max
        if vel is not None and np.linalg.norm(vel) > 1e-3 and d is not None and np.linalg.norm(d) > 1e-6:
            cosang = float(np.dot(vel, d) / (np.linalg.norm(vel) * np.linalg.norm(d)))
            c += self.cfg.w_dir * math.acos(max(-1.0, min(1.0, cosang)))
        return max(c, abs(wrap_angle(yaw_b - yaw_a)) / f.yaw_rate_max)

    def _target_valid(self) -> bool:
        """FUEL replans when the target's cluster changed (clusters are rebuilt when any of their cells
        changes) or its viewpoint was used up; until then the expert keeps flying to it."""
        if self.target is None:
            return False
        goal, _, cid = self.target[:3]
        cl = self.frontiers.clusters.get(cid)
        return (cl is not None and cid not in self.skip and len(cl.viewpoints) > 0
                and bool(np.any(np.linalg.norm(cl.viewpoints[:, :3] - goal, axis=1) < 1e-6)))

    def choose_target(self, pose: np.ndarray):
        if self._target_valid():
            return self.target
        clusters = [c for c in self.frontiers.active if c.id not in self.skip]
        if not clusters:
            return None
        free = self.coarse_free()
        here = self.field_from(free, pose[:3])
        vel = self.now.vel  # FUEL's motion-consistency term uses the current velocity
        # reachable clusters, with their best reachable viewpoint
        nodes: list[tuple[Cluster, np.ndarray]] = []
        for cl in clusters:
            reach = [v for v in cl.viewpoints if np.isfinite(here[self.coarse_cell(v[:3])])
                     and np.linalg.norm(v[:3] - pose[:3]) >= self.cfg.vp_min_dist]
            if not reach:
                reach = [v for v in cl.viewpoints if np.isfinite(here[self.coarse_cell(v[:3])])]
            if reach:
                nodes.append((cl, np.asarray(reach[0])))
        if not nodes:
            return None
        n = len(nodes)
        cost = np.zeros((n + 1, n + 1))
        # each viewpoint's cost cell once, not once per pair (n^2 scalar lookups at building scale)
        cells = tuple(np.array(k) for k in zip(*(self.coarse_cell(v[:3]) for _, v in nodes), strict=True))
        for j, (_, v) in enumerate(nodes):
            cost[0, j + 1] = self._cost(here[cells[0][j], cells[1][j], cells[2][j]], pose[3], v[3], vel,
                                        v[:3] - pose[:3])
        for i, (cl, vi) in enumerate(nodes):
            lengths = self._field(cl.id, vi, free)[cells]
            for j, (_, vj) in enumerate(nodes):
                if i != j:
                    cost[i + 1, j + 1] = self._cost(lengths[j], vi[3], vj[3])
        order = solve_open_atsp(cost, self.cfg.exact_tsp, self.cfg.tsp_time_limit, self.cfg.tsp_solutions)
        tour = [nodes[k - 1] for k in order]
        goal = self.refine(pose, tour, here, vel, free)
        self.info["tour"] = [cl.id for cl, _ in tour]
        return goal[:3], float(goal[3]), tour[0][0].id

    def _field(self, cid: int, vp: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Cost field from a cluster's top viewpoint, cached while that viewpoint stays its top one."""
        cached = self._fields.get(cid)
        if cached is None or not np.allclose(cached[0], vp) or cached[1].shape != free.shape:
            cached = (vp.copy(), self.field_from(free, vp[:3]))
            self._fields[cid] = cached
        return cached[1]

    def refine(self, pose, tour, here, vel, free) -> np.ndarray:
        """Dijkstra over the layered graph of the next clusters' good viewpoints (FUEL's local refinement)."""
        c = self.cfg
        layers: list[np.ndarray] = []
        for k, (cl, top) in enumerate(tour[: c.refine_clusters]):
            if k >= 2 and np.linalg.norm(top[:3] - pose[:3]) > c.refine_dist:
                break
            good = cl.viewpoints[cl.coverage >= c.refine_ratio * cl.coverage.max()][:15]
            good = np.array([v for v in good if np.isfinite(here[self.coarse_cell(v[:3])])]) if k == 0 else good
            layers.append(good if (len(good) and k < len(tour[: c.refine_clusters]) - 1) else top[None])
        if len(layers) == 1:
            first = layers[0]
            costs = [self._cost(here[self.coarse_cell(v[:3])], pose[3], v[3], vel, v[:3] - pose[:3]) for v in first]
            return first[int(np.argmin(costs))]
        best = np.array([self._cost(here[self.coarse_cell(v[:3])], pose[3], v[3], vel, v[:3] - pose[:3])
                         for v in layers[0]])
        back = []
        for k in range(1, len(layers)):
            prev, cur = layers[k - 1], layers[k]
            top = tour[k - 1][1]
            field = self._field(tour[k - 1][0].id, top, free)
            step = np.full((len(prev), len(cur)), np.inf)
            # grid coordinates, cost cells and distances to the top viewpoint once per viewpoint, not per
            # pair (the same floats: elementwise arithmetic, and the same norms)
            grid_a, grid_b = self.map.to_grid(prev[:, :3]), self.map.to_grid(cur[:, :3])
            around = [field[self.coarse_cell(vb[:3])] for vb in cur]
            for a, va in enumerate(prev):
                via_top = np.linalg.norm(va[:3] - top[:3])
                for b, vb in enumerate(cur):
                    if line_of_sight(self.grid, grid_a[a], grid_b[b], 0.3):
                        length = np.linalg.norm(vb[:3] - va[:3])
                    else:
                        length = around[b] + via_top
                    step[a, b] = self._cost(length, va[3], vb[3])
            total = best[:, None] + step
            back.append(np.argmin(total, axis=0))
            best = total.min(axis=0)
        j = int(np.argmin(best))
        for k in range(len(back) - 1, -1, -1):
            j = int(back[k][j])
        return layers[0][j]


class NearestFrontierExpert(MapExplorer):
    """Classic frontier exploration (Yamauchi 1997): fly to the frontier cell closest by path length,
    looking where it flies, then pick the next. Frontiers are planar (an unknown voxel beside a free
    one, on any layer of the box: the classic 2-D definition, layer by layer), since a forward
    sensor cannot look straight up or down at a frontier it stands on. A reached frontier cell is not
    chosen again. ``standoff`` (m, default 0: fly to the cell) stops short of it and turns to it."""

    name = "nearest_frontier"
    planar_frontiers = True
    standoff = 0.0

    def reset(self, lo, hi, floor_z, pose, start_clearance=None, top_floor_z=None) -> None:
        super().reset(lo, hi, floor_z, pose, start_clearance, top_floor_z)
        self.visited_cells: list[np.ndarray] = []

    def choose_target(self, pose: np.ndarray):
        clusters = [c for c in self.frontiers.clusters.values() if c.id not in self.skip]
        if not clusters:
            return None
        if self.target is not None and self.target[2] in self.frontiers.clusters:
            goal, yaw, cid, cell = self.target
            if np.linalg.norm(pose[:3] - goal) > self.cfg.reach_tol or abs(wrap_angle(pose[3] - yaw)) > 0.3:
                return self.target  # committed until reached (and looked at) or its cluster is gone
            self.visited_cells.append(cell)
        free = self.coarse_free()
        here = self.field_from(free, pose[:3])
        # frontier cells border unknown space, so they are blocked themselves: rate each by the best
        # free approach within APPROACH m (path length there + the straight rest)
        k = max(1, round(APPROACH / (COARSE * self.map.grid.voxel)))
        near = ndimage.minimum_filter(here, size=(2 * k + 1, 2 * k + 1, 1), mode="constant", cval=np.inf)
        cands = []
        for cl in clusters:
            pts = self.map.center(cl.cells)
            for v in self.visited_cells:
                pts = pts[np.linalg.norm(pts - v, axis=1) > 0.5]
            if len(pts) == 0:
                continue
            d = near[self.coarse_cells(pts)]
            j = int(np.argmin(d))
            if np.isfinite(d[j]):
                cands.append((float(d[j]), cl, pts[j]))
        for _, cl, cell in sorted(cands, key=lambda c: c[0]):
            goal = self._approach(cell, here)
            if goal is None:
                self.visited_cells.append(cell)  # no free voxel near it: do not pick it again
                continue
            if self.standoff > 0:
                path = self.plan_path(pose, goal)
                if path is not None:
                    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
                    s = np.concatenate([[0.0], np.cumsum(seg)])
                    d = max(0.0, float(s[-1]) - self.standoff)
                    goal = np.array([np.interp(d, s, path[:, a]) for a in range(3)])
            return goal, math.atan2(cell[1] - goal[1], cell[0] - goal[0]), cl.id, cell  # arrive facing it
        return None

    def _approach(self, cell: np.ndarray, here: np.ndarray) -> np.ndarray | None:
        """The free (unblocked) voxel within APPROACH of a frontier cell that is quickest to reach."""
        m = self.map
        c = m.cell(cell)
        k = max(1, round(APPROACH / m.grid.voxel))
        lo = np.maximum(c - k, 0)
        hi = np.minimum(c + k, np.asarray(m.grid.shape) - 1)
        idx = np.argwhere(~self.grid[tuple(slice(a, b + 1) for a, b in zip(lo, hi, strict=True))]) + lo
        if len(idx) == 0:
            return None
        pts = m.center(idx)
        rest = np.linalg.norm(pts - cell, axis=1)
        ok = rest <= APPROACH
        idx, pts, rest = idx[ok], pts[ok], rest[ok]
        cost = here[self.coarse_cells(pts)] + rest
        if len(cost) == 0 or not np.isfinite(cost.min()):
            return None
        return pts[int(np.argmin(cost))]

    def command(self, pose, goal, goal_yaw, cid, cell=None):
        cmd = super().command(pose, goal, goal_yaw, cid)
        if cmd is not None:
            self.target = (goal, goal_yaw, cid, cell)
        return cmd

    def reject(self, target) -> None:
        super().reject(target[:3])


EXPERTS = {"fuel": FrontierExpert, "nearest_frontier": NearestFrontierExpert, "servoing": ServoExpert}


def make_expert(cfg: ExpertConfig, flight: FlightConfig, forward: ForwardLidarConfig) -> MapExplorer:
    """The expert registered as ``cfg.kind`` (``expert=``)."""
    if cfg.kind not in EXPERTS:
        raise ConfigError(f"expert.kind must be one of {sorted(EXPERTS)}, got {cfg.kind!r}")
    return EXPERTS[cfg.kind](cfg, flight, forward)
