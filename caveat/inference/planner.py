"""Receding-horizon planner (paper Sec. II-B): history, recurrent state, rolling init, SDF guidance.

Per decision step: the new observation is encoded once and appended to a cache of the last 33
features (left-padded with zeros at the episode start, as in training); the GRU runs over the cached
window from a zero state (``history=episode``: once the window is full, its state is carried from step
to step instead); a policy with a trail (``model.trail``) adds the poses of the episode so far, every
``trail_stride`` steps back (caveat/geometry/trail.py, the same function as in training); an 8-waypoint
plan is sampled (DDIM-10 or DDPM-100), starting from the rolled previous plan (Eq. 2) and corrected
by the local SDF during the final denoising steps (Eq. 3). Only the first waypoint is meant to be
executed; the next call replans.

API (docs/design.md, contracts): ``reset()``, ``act(observation) -> plan (H, 4)`` in the odometry
frame.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Mapping

import numpy as np
import torch

from caveat.config import GuidanceConfig, PlannerConfig, RollingConfig
from caveat.errors import ConfigError, ObservationError, PlanError
from caveat.geometry.trail import trail_at
from caveat.geometry.transforms import quat_to_yaw, wrap_angle
from caveat.inference.sdf import LocalSDF, blocked_segments, guide, local_sdf
from caveat.models.policy import DiffusionPolicy


def pace_plan(plan: np.ndarray, current: np.ndarray, pace: float) -> np.ndarray:
    """``plan`` (H, 4) ``[x, y, z, yaw]`` moved along its own path so that waypoint k lies at least
    ``k * pace`` m along it, never past the path's end. The path is the polyline from ``current``
    (``[x, y, z, yaw]``) through the waypoints; waypoint k moves to arc length ``max(s_k, min(k *
    pace, s_H))``, where ``s_k`` is its own (so the straight line between two moved waypoints can be
    shorter than ``pace`` where it cuts a corner). Headings are interpolated along the same arc
    (unwrapped). A plan whose waypoints already lie that far along is returned unchanged; one that
    ends within ``pace`` of the current position keeps its end."""
    plan = np.asarray(plan, float)
    pts = np.vstack([np.asarray(current, float)[None, :4], plan])
    pts[:, 3] = np.unwrap(pts[:, 3])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts[:, :3], axis=0), axis=1))]
    k = np.arange(1, len(plan) + 1)
    target = np.maximum(s[1:], np.minimum(k * pace, s[-1]))
    out = np.stack([np.interp(target, s, pts[:, j]) for j in range(4)], axis=1)
    if s[-1] <= 0:  # the path has no length (a turn on the spot): nothing to stretch
        out = plan.copy()
    out[:, 3] = wrap_angle(out[:, 3])
    return out


def novelty_score(plans_xy: np.ndarray, visited_xy: np.ndarray, radius: float,
                  free: np.ndarray | None = None) -> np.ndarray:
    """Scores (B,) of plans (B, H, 2): the mean over waypoints of the horizontal distance (m) to the
    nearest visited position (M, 2), capped at ``radius`` (``radius`` when nothing has been visited);
    waypoints where ``free`` (B, H) is false count 0."""
    plans_xy = np.asarray(plans_xy, float)
    if len(visited_xy) == 0:
        d = np.full(plans_xy.shape[:2], float(radius))
    else:
        d = np.linalg.norm(plans_xy[:, :, None, :] - np.asarray(visited_xy, float)[None, None], axis=-1).min(axis=-1)
    d = np.minimum(d, radius)
    return (d if free is None else np.where(free, d, 0.0)).mean(axis=1)


def free_waypoints(plans_xy: np.ndarray, sdf: LocalSDF, start: np.ndarray, cfg: GuidanceConfig) -> np.ndarray:
    """(B, H) whether each waypoint lies inside the SDF's grid, at least ``cfg.d_min`` from the scan's
    obstacles, and on an unblocked segment from ``start``."""
    out = np.zeros(np.shape(plans_xy)[:2], bool)
    for b, p in enumerate(np.asarray(plans_xy, float)):
        v, _, inside = sdf(p)
        blocked, _ = blocked_segments(sdf, start, p, cfg)
        out[b] = inside & (v >= cfg.d_min) & ~blocked
    return out


def own_stream(seed: int, offset: int) -> torch.Generator:
    """A generator of its own for a planner's alternative samples, seeded from the trial's ``seed`` and an
    ``offset``, so that the usual samples stay as they were."""
    return torch.Generator().manual_seed((int(seed) * 7919 + offset) % 2 ** 63)


def rolling_init(prev: torch.Tensor, cfg: RollingConfig, generator: torch.Generator) -> torch.Tensor:
    """Eq. 2 on normalized plans (B, H, 4): shift the previous plan by the executed waypoint, keep the
    first ``n_fixed``, add noise of the given amplitudes to the next ones, fresh noise for the rest."""
    b, h, a = prev.shape
    shifted = torch.cat([prev[:, 1:], torch.zeros(b, 1, a, dtype=prev.dtype)], dim=1)
    noise = torch.randn(shifted.shape, generator=generator, dtype=prev.dtype)
    amp = torch.ones(h, dtype=prev.dtype)
    amp[: cfg.n_fixed] = 0.0
    k = min(len(cfg.amplitudes), max(h - cfg.n_fixed, 0))
    amp[cfg.n_fixed:cfg.n_fixed + k] = torch.tensor(cfg.amplitudes[:k], dtype=prev.dtype)
    fresh = torch.zeros(h, dtype=torch.bool)
    fresh[cfg.n_fixed + k:] = True  # the final waypoint(s): independently sampled Gaussian noise
    out = shifted + amp[None, :, None] * noise
    out[:, fresh] = noise[:, fresh]
    return out


class RecedingHorizonPlanner:
    """Plans with a trained :class:`DiffusionPolicy` from raw observations (``points`` (N, 3), sensor
    frame; ``image`` (H, W) uint8; ``pose`` (7,), odometry frame). ``mount`` is the OS-2's position on
    the body (m), to place its points for the SDF."""

    def __init__(self, policy: DiffusionPolicy, cfg: PlannerConfig | None = None,
                 mount: tuple[float, float, float] = (0.0, 0.0, 0.12)) -> None:
        self.cfg = cfg or PlannerConfig()
        self.device = torch.device(self.cfg.device)
        if self.cfg.trail_masked and not policy.cfg.trail:
            raise ConfigError("inference.trail_masked=true needs a policy with a trail (model.trail > 0); "
                              "this one reads none")
        if self.cfg.backend == "onnx":
            from caveat.inference.onnx import onnx_policy

            policy = onnx_policy(policy, self.cfg.onnx_dir)
        self.policy = policy.to(self.device).optimize_for_inference()
        self.mount = np.asarray(mount, float)
        self.keep_unguided = False  # true: also sample each plan without SDF guidance (last_unguided), for viewers
        norm = self.policy.normalizer  # constant: the guidance's conversions to normalized units
        self._scale, self._low = norm.scale.cpu().numpy().astype(float), norm.low.cpu().numpy().astype(float)
        data = getattr(policy, "checkpoint", {}).get("data", {})  # what the policy was trained on, if known
        self.expected = {k: tuple(data[f"{k}_shape"]) for k in ("points", "image") if f"{k}_shape" in data}
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        m = self.policy.cfg
        self.cache = torch.zeros(1, m.window, m.z_dim, device=self.device)
        self.poses: deque[np.ndarray] = deque(maxlen=m.trail * m.trail_stride + 1)  # what the trail reaches
        self.carried: torch.Tensor | None = None  # history=episode: the GRU's state over every step so far
        self.prev: torch.Tensor | None = None  # previous plan (1, H, 4), odometry frame
        self.generator = torch.Generator().manual_seed(self.cfg.seed if seed is None else int(seed))
        self.latency_ms: list[float] = []
        self.steps = 0
        self.invalid_plans = 0  # non-finite plans replaced by a hover (on_invalid_plan=hover)
        self.last_unguided: np.ndarray | None = None  # with keep_unguided: the last plan sampled without guidance
        nov = self.cfg.novelty
        self.visited: deque[np.ndarray] = deque(maxlen=nov.memory)  # novelty: odometry x, y of past steps
        base = self.cfg.seed if seed is None else int(seed)
        self.novelty_generator = own_stream(base, nov.seed) if nov.enabled else None
        self.novelty_triggers = 0  # steps at which alternatives were sampled
        self.novelty_switches = 0  # steps at which one of them replaced the usual sample
        esc = self.cfg.escape
        self.recent: deque[np.ndarray] = deque(maxlen=esc.memory)  # escape: odometry x, y of past steps
        self.stretch: list[np.ndarray] = []  # escape: positions since the current stretch began
        self.stretch_m: list[float] = []  # and the path flown to each of them (m)
        self.escape_left = 0  # decision steps still flown by selection
        self.escape_generator = own_stream(base, esc.seed) if esc.enabled else None
        self.escape_triggers = 0  # loops found
        self.escape_switches = 0  # steps at which an alternative replaced the usual sample

    @torch.inference_mode()
    def act(self, obs: dict) -> np.ndarray:
        """The plan (H, 4) ``[x, y, z, yaw]`` for this observation, odometry frame. Raises
        :class:`~caveat.errors.ObservationError` naming the field of a malformed observation, and
        :class:`~caveat.errors.PlanError` for a non-finite plan (unless ``on_invalid_plan=hover``)."""
        t0 = time.perf_counter()
        self._check(obs)
        pol, c = self.policy, self.cfg
        pts = torch.as_tensor(np.asarray(obs["points"], np.float32), device=self.device)[None]
        img = torch.as_tensor(np.array(obs["image"]), device=self.device)[None]  # a copy: env images are read-only
        pose = torch.as_tensor(np.asarray(obs["pose"], np.float32), device=self.device)[None]
        h = self._state(pts, img, pose)
        rolled = None  # the previous plan, seen from the current pose (normalized model units)
        if c.rolling.enabled and self.prev is not None:
            rolled = pol.normalizer.normalize(pol.plan_to_model(self.prev, pose))
        init = None if rolled is None else rolling_init(rolled, c.rolling, self.generator)
        sdf = None  # the scan's SDF, built once for guidance and for novelty's free_only
        if c.guidance.enabled or (c.novelty.enabled and c.novelty.free_only) or c.escape.enabled:
            sdf = local_sdf(np.asarray(obs["points"], float), np.asarray(obs["pose"], float), self.mount,
                            c.guidance)
        callback = self._guidance(obs, sdf) if c.guidance.enabled else None
        state = self.generator.get_state() if self.keep_unguided and callback is not None else None
        plan = pol.sample_from_state(h, init=None if init is None else init.clone(), guidance=callback,
                                     sampler=c.sampler, steps=c.steps, generator=self.generator, pose=pose)
        spent = 0.0  # the unguided twin is for viewers: not part of the planner's latency
        if state is not None:  # the same sample without the SDF's corrections
            t1 = time.perf_counter()
            again = torch.Generator().manual_seed(0)
            again.set_state(state)
            twin = pol.sample_from_state(h, init=init, guidance=None, sampler=c.sampler, steps=c.steps,
                                         generator=again, pose=pose)[0].cpu().numpy()
            spent = time.perf_counter() - t1
        current = np.r_[np.asarray(obs["pose"], float)[:3], quat_to_yaw(np.asarray(obs["pose"], float)[3:7])]
        if c.escape.enabled:
            self.recent.append(current[:2].copy())
            if self._looping(current[:2]):
                self.escape_triggers += 1
                self.escape_left = c.escape.steps
        if self.escape_left > 0:
            self.escape_left -= 1
            if bool(torch.isfinite(plan).all()):
                chosen = self._select_away(plan, h, pose, callback, obs, sdf)
                if chosen is not plan:
                    plan, state = chosen, None
            if c.novelty.enabled:
                self.visited.append(current[:2].copy())
        elif c.novelty.enabled:
            if bool(torch.isfinite(plan).all()):
                chosen = self._select_novel(plan, h, pose, callback, obs, sdf, rolled)
                if chosen is not plan:
                    plan, state = chosen, None  # the unguided twin belongs to the usual sample
            self.visited.append(current[:2].copy())  # every decision step, a hover's too
        if not bool(torch.isfinite(plan).all()):
            plan = self._invalid_plan(plan, obs)
            state = None  # a hover replaced the plan: no twin to compare with
        elif c.pace_m > 0:  # the path the UAV will fly: the next rolling initialisation shifts this one
            paced = pace_plan(plan[0].cpu().numpy(), current, c.pace_m)
            plan = torch.as_tensor(paced[None], dtype=plan.dtype, device=plan.device)
        self.last_unguided = None if state is None else (pace_plan(twin, current, c.pace_m) if c.pace_m > 0
                                                         else twin)
        self.prev = plan  # odometry frame; None after an invalid plan
        self.steps += 1
        self.latency_ms.append(1e3 * (time.perf_counter() - t0 - spent))
        return (plan if plan is not None else self._hover(obs))[0].cpu().numpy()

    def _select_novel(self, plan: torch.Tensor, h: torch.Tensor, pose: torch.Tensor, callback, obs: dict,
                      sdf: LocalSDF | None, rolled: torch.Tensor | None) -> torch.Tensor:
        """``plan`` (1, H, 4), or the alternative that leads farther from the visited positions
        (:class:`~caveat.config.NoveltyConfig`). Plans are scored as sampled (before ``pace_m``);
        ``rolled`` is the normalized previous plan the usual sample was rolled from (None: none)."""
        nov, c = self.cfg.novelty, self.cfg
        old = list(self.visited)[:len(self.visited) - nov.skip_recent]
        if not old:
            return plan
        old = np.asarray(old)
        start = np.asarray(obs["pose"], float)[:2]

        def score(xy: np.ndarray) -> np.ndarray:
            free = free_waypoints(xy, sdf, start, c.guidance) if nov.free_only else None
            return novelty_score(xy, old, nov.radius, free)

        first = float(score(plan[:, :, :2].cpu().numpy())[0])
        if first >= nov.radius - nov.margin:
            return plan
        self.novelty_triggers += 1
        found = self._alternatives(h, pose, callback, nov.candidates - 1, self.novelty_generator, score,
                                   rolled if nov.rolled else None)
        if found is None:
            return plan
        alts, scores = found
        best = int(np.argmax(scores))
        if scores[best] < first + nov.margin:
            return plan
        self.novelty_switches += 1
        return alts[best:best + 1]

    def _looping(self, xy: np.ndarray) -> bool:
        """Adds ``xy`` to the current stretch; true (and the stretch restarts at ``xy``) when the stretch
        holds at least ``escape.distance`` m of path and ends within ``escape.move`` m of the latest of
        its positions with that much path behind it (:class:`~caveat.config.EscapeConfig`)."""
        esc = self.cfg.escape
        last = self.stretch_m[-1] + float(np.linalg.norm(xy - self.stretch[-1])) if self.stretch else 0.0
        self.stretch.append(np.asarray(xy, float).copy())
        self.stretch_m.append(last)
        behind = np.flatnonzero(last - np.asarray(self.stretch_m) >= esc.distance)
        if len(behind) == 0:
            return False
        a = int(behind[-1])
        del self.stretch[:a], self.stretch_m[:a]  # older positions can never be the latest with enough path behind
        if float(np.linalg.norm(xy - self.stretch[0])) >= esc.move:
            return False
        self.stretch, self.stretch_m = [self.stretch[-1]], [0.0]
        return True

    def _select_away(self, plan: torch.Tensor, h: torch.Tensor, pose: torch.Tensor, callback, obs: dict,
                     sdf: LocalSDF) -> torch.Tensor:
        """``plan`` (1, H, 4), or the fresh-noise alternative whose free waypoints lie farthest from the
        remembered positions, if it scores higher (:class:`~caveat.config.EscapeConfig`)."""
        esc, c = self.cfg.escape, self.cfg
        start, old = np.asarray(obs["pose"], float)[:2], np.asarray(self.recent)

        def score(xy: np.ndarray) -> np.ndarray:
            return novelty_score(xy, old, esc.radius, free_waypoints(xy, sdf, start, c.guidance))

        found = self._alternatives(h, pose, callback, esc.candidates - 1, self.escape_generator, score)
        if found is None:
            return plan
        alts, scores = found
        best = int(np.argmax(scores))
        if scores[best] <= float(score(plan[:, :, :2].cpu().numpy())[0]):
            return plan
        self.escape_switches += 1
        return alts[best:best + 1]

    def _alternatives(self, h: torch.Tensor, pose: torch.Tensor, callback, k: int, generator: torch.Generator,
                      score, prev: torch.Tensor | None = None) -> tuple[torch.Tensor, np.ndarray] | None:
        """``k`` alternative plans (k, H, 4) for state ``h`` from ``generator``: from fresh noise, or each
        rolled from ``prev`` (the normalized previous plan) with its own noise; with ``score`` (x, y (B, H,
        2) -> (B,)) of each, -inf for a non-finite plan. None when no alternative is finite."""
        c = self.cfg

        def sample(n: int) -> torch.Tensor:
            init = None if prev is None else rolling_init(prev.expand(n, -1, -1), c.rolling, generator)
            return self.policy.sample_from_state(h.expand(n, -1), init=init, guidance=callback, sampler=c.sampler,
                                                 steps=c.steps, generator=generator, pose=pose.expand(n, -1))

        # the ONNX graphs plan one state at a time
        alts = torch.cat([sample(1) for _ in range(k)]) if c.backend == "onnx" else sample(k)
        finite = torch.isfinite(alts).flatten(1).all(dim=1).cpu().numpy()
        if not finite.any():
            return None
        xy = np.where(finite[:, None, None], alts[:, :, :2].cpu().numpy(), 0.0)
        return alts, np.where(finite, score(xy), -np.inf)

    def _invalid_plan(self, plan: torch.Tensor, obs: dict) -> None:
        n = int((~torch.isfinite(plan)).sum())
        msg = (f"the policy produced a non-finite plan ({n} of {plan.numel()} values NaN/inf) at step {self.steps}: "
               "its weights are corrupt, or the observation lies far outside its training data")
        if self.cfg.on_invalid_plan == "error":
            raise PlanError(msg + " (inference.on_invalid_plan=hover holds the pose instead)")
        self.invalid_plans += 1
        return None

    def _hover(self, obs: dict) -> torch.Tensor:
        """A plan that holds the current pose: H copies of [x, y, z, yaw]."""
        pose = np.asarray(obs["pose"], float)
        wp = np.r_[pose[:3], quat_to_yaw(pose[3:7])]
        return torch.as_tensor(np.tile(wp, (1, self.policy.cfg.horizon, 1)), dtype=torch.float32)

    def _state(self, pts: torch.Tensor, img: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """h_t (1, h_dim). ``history=window``: the GRU over the cached window from a zero state. ``episode``:
        the GRU's state over every observation of the episode from a zero state at its first, which is
        the window's state until the window is full (step ``window - 1``, no padding left) and carried
        from there on."""
        window = self._window_features(pts, img, pose)
        trail = self._trail(pose)
        if self.cfg.history == "window":
            return self.policy.state(window, *trail)
        self.carried = self.policy.gru(window[:, -1:], self.carried)[1]  # one GRU step: (layers, 1, h_dim)
        if self.steps < self.policy.cfg.window - 1:  # the window still holds padding: as in training
            return self.policy.state(window, *trail)
        return self.policy.with_trail(self.carried[-1], *trail) if trail else self.carried[-1]

    def _trail(self, pose: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """``(trail (1, M, 4), trail_valid (1, M))`` from the poses of this episode's steps so far, for a
        policy with a trail; ``()`` for one without."""
        m = self.policy.cfg
        if not m.trail:
            return ()
        self.poses.append(pose[0].cpu().numpy().astype(np.float64))
        trail, valid = trail_at(np.stack(self.poses), [len(self.poses) - 1], m.trail, m.trail_stride)
        if self.cfg.trail_masked:  # the diagnostic: as at an episode's first step, every step
            trail, valid = np.zeros_like(trail), np.zeros_like(valid)
        return torch.as_tensor(trail, device=self.device), torch.as_tensor(valid, device=self.device)

    def _window_features(self, pts: torch.Tensor, img: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """Features (1, window, z) of the last ``window`` observations: the new one is encoded once and
        appended to the cache (older features are reused, never recomputed)."""
        z = self.policy.encode(pts, img, pose)
        self.cache = torch.cat([self.cache[:, 1:], z[:, None]], dim=1)
        return self.cache

    def _check(self, obs: dict) -> None:
        """Reject what the policy cannot have been trained on, naming the field (docs/design.md,
        contracts: points (N, 3) float, sensor frame; image (H, W) uint8; pose (7,) position + unit
        quaternion w, x, y, z)."""
        if not isinstance(obs, Mapping):
            raise ObservationError(f"an observation is a dict with points, image and pose, got {type(obs).__name__}")
        arrays = {}
        for k in ("points", "image", "pose"):
            if k not in obs:
                raise ObservationError(f"observation has no {k!r} (has {sorted(map(str, obs))})")
            a = np.asarray(obs[k])
            if a.dtype.kind not in "iuf":
                raise ObservationError(f"observation {k!r} has dtype {a.dtype}: expected numbers")
            if not np.all(np.isfinite(a)):
                raise ObservationError(f"observation {k!r} contains NaN or inf values")
            arrays[k] = a
        pts, img, pose = arrays["points"], arrays["image"], arrays["pose"]
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise ObservationError(f"observation 'points' has shape {pts.shape}: expected (N, 3), N > 0")
        if img.dtype != np.uint8 or img.ndim != 2:
            raise ObservationError(f"observation 'image' is {img.dtype} of shape {img.shape}: expected a (H, W) uint8 "
                                   "mono image (0..255)")
        smallest = 2 ** len(self.policy.cfg.image_channels)  # each encoder stage halves the image
        if min(img.shape) < smallest:
            raise ObservationError(f"observation 'image' of shape {img.shape} is too small for the image encoder "
                                   f"(at least {smallest} x {smallest} pixels)")
        if pose.shape != (7,):
            raise ObservationError(f"observation 'pose' has shape {pose.shape}: expected (7,) "
                                   "[x, y, z, qw, qx, qy, qz]")
        bound = self.cfg.world_bound
        if np.abs(pose[:3]).max() > bound or np.abs(pts).max() > bound:
            what = "'pose' position" if np.abs(pose[:3]).max() > bound else "'points'"
            raise ObservationError(f"observation {what} lies beyond {bound:g} m (inference.world_bound): not a "
                                   "position in this odometry frame")
        norm = float(np.linalg.norm(pose[3:7].astype(float)))
        if abs(norm - 1.0) > self.cfg.quat_tol:
            raise ObservationError(f"observation 'pose' quaternion {pose[3:7].tolist()} has norm {norm:.4f}: "
                                   f"expected a unit quaternion (w, x, y, z), within {self.cfg.quat_tol:g}")
        for k, shape in self.expected.items():
            if tuple(np.shape(obs[k])) != shape:
                raise ObservationError(f"observation {k!r} has shape {tuple(np.shape(obs[k]))} but the policy was "
                                       f"trained on {shape}: use the sensor settings of its demonstrations")

    def _guidance(self, obs: dict, sdf: LocalSDF):
        g = self.cfg.guidance
        pose = np.asarray(obs["pose"], float)
        local = self.policy.cfg.action_frame == "local"
        origin = pose[:2] if local else np.zeros(2)  # the model frame's origin and heading in odometry
        yaw = quat_to_yaw(pose[3:7]) if local else 0.0

        def callback(x: torch.Tensor, i: int, n: int) -> torch.Tensor:
            if i < n - g.last_steps:
                return x
            out = guide(x.cpu().numpy(), sdf, pose[:2], self._scale, self._low, g, origin, yaw)
            return torch.as_tensor(out, dtype=x.dtype, device=x.device)

        return callback
