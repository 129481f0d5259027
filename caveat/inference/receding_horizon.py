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

from caveat.errors import ConfigError, ObservationError, PlanError
from caveat.geometry.trail import trail_at
from caveat.geometry.transforms import quat_to_yaw
from caveat.inference.configuration import PlannerConfig, RollingConfig
from caveat.inference.sdf import LocalSDF, guide, local_sdf
from caveat.models.policy import DiffusionPolicy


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


def check_image_size(shape: tuple[int, ...], model_cfg) -> None:
    """An :class:`~caveat.errors.ObservationError` for an image too small for the policy's image encoder
    (each of its ``model.image_channels`` stages halves the image): what the planner and the ROS 2 node
    refuse, before any resizing."""
    smallest = 2 ** len(model_cfg.image_channels)
    if min(shape) < smallest:
        raise ObservationError(f"observation 'image' of shape {tuple(shape)} is too small for the image encoder "
                               f"(at least {smallest} x {smallest} pixels)")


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
        init = None  # Eq. 2: the previous plan, seen from the current pose (normalized model units), rolled
        if c.rolling.enabled and self.prev is not None:
            init = rolling_init(pol.normalizer.normalize(pol.plan_to_model(self.prev, pose)), c.rolling,
                                self.generator)
        callback = None  # Eq. 3: the scan's SDF corrects the final denoising steps
        if c.guidance.enabled:
            sdf = local_sdf(np.asarray(obs["points"], float), np.asarray(obs["pose"], float), self.mount,
                            c.guidance)
            callback = self._guidance(obs, sdf)
        state = self.generator.get_state() if self.keep_unguided and callback is not None else None
        plan = pol.sample_from_state(h, init=None if init is None else init.clone(), guidance=callback,
                                     sampler=c.sampler, steps=c.steps, generator=self.generator, pose=pose)
        spent = 0.0  # the unguided twin is for viewers: not part of the planner's latency
        self.last_unguided = None
        if not bool(torch.isfinite(plan).all()):
            self._invalid_plan(plan)
            plan = None  # this step hovers (on_invalid_plan=hover)
        elif state is not None:
            t1 = time.perf_counter()
            self.last_unguided = self._unguided_twin(h, init, pose, state)
            spent = time.perf_counter() - t1
        self.prev = plan  # odometry frame; None after an invalid plan
        self.steps += 1
        self.latency_ms.append(1e3 * (time.perf_counter() - t0 - spent))
        return (plan if plan is not None else self._hover(obs))[0].cpu().numpy()

    def _unguided_twin(self, h: torch.Tensor, init: torch.Tensor | None, pose: torch.Tensor,
                       state: torch.Tensor) -> np.ndarray:
        """The plan (H, 4) this step's sample would have been without the SDF's corrections: the same
        state, initialisation and noise (the generator's ``state`` before sampling), for viewers
        (``keep_unguided``; caveat/viz/recording.py draws it where guidance moved the plan)."""
        c = self.cfg
        again = torch.Generator().manual_seed(0)
        again.set_state(state)
        return self.policy.sample_from_state(h, init=init, guidance=None, sampler=c.sampler, steps=c.steps,
                                             generator=again, pose=pose)[0].cpu().numpy()

    def _invalid_plan(self, plan: torch.Tensor) -> None:
        """Count a non-finite plan (the step then hovers), or raise under ``on_invalid_plan=error``."""
        n = int((~torch.isfinite(plan)).sum())
        msg = (f"the policy produced a non-finite plan ({n} of {plan.numel()} values NaN/inf) at step {self.steps}: "
               "its weights are corrupt, or the observation lies far outside its training data")
        if self.cfg.on_invalid_plan == "error":
            raise PlanError(msg + " (inference.on_invalid_plan=hover holds the pose instead)")
        self.invalid_plans += 1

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
        z = self.policy.encode_one(pts, img, pose)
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
        check_image_size(img.shape, self.policy.cfg)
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
