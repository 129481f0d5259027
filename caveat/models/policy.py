"""The CAVEAT policy: encoders -> fusion -> GRU -> FiLM U-Net diffusion over 8-waypoint plans.

Interface (docs/design.md, contracts): ``loss(batch) -> scalar`` and
``sample(obs_window, init=None, guidance=None, sampler="ddim", steps=10) -> plan (B, H, 4)``.

Batches are *segments*: ``L = W - 1 + K`` consecutive observations of one episode (W = 33) and the
expert plans of the K windows that end at its last K steps. Each observation is encoded once and
the K overlapping windows are formed from the shared features; the GRU still runs over each window
from a zero state, so this is the same computation as encoding every window on its own (``K = 1``),
with about ``K * W / L`` times fewer encoder passes. Observations before the episode start are
left-padded with zeros in feature space (z = 0), in training and inference alike.

Keys of a batch (tensors): ``points`` (S, L, N, 3) float (sensor frame, m), ``image`` (S, L, H, W)
uint8, ``pose`` (S, L, 7), ``obs_valid`` (S, L) bool, ``actions`` (S, K, H, 4) (odometry frame),
``window_valid`` (S, K) bool. A policy with a trail (``model.trail`` M > 0, caveat/geometry/trail.py)
also reads ``trail`` (S, K, M, 4) float (m) and ``trail_valid`` (S, K, M) bool: each window's past
positions, added to the GRU's state through :class:`~caveat.models.encoders.TrailEncoder`.

Action frame (``model.action_frame``). Plans enter and leave the policy in the odometry frame (the
contract in docs/design.md; interpretation 8 there). Inside, ``odometry`` (the paper;
``model=paper``) diffuses them as they are; ``local`` (``model=small``) diffuses them relative to the
current pose: position offsets rotated into the current heading, altitude offset, yaw offset. In the
odometry frame one normalized unit spans half the scene (about 14 m on the small dataset), so a
waypoint 0.5 m away is a 0.04-unit detail; in the local frame it spans about 0.5 m, which is what
makes a useful policy trainable on a CPU budget.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from caveat.geometry.trail import TRAIL_FEATURES
from caveat.models.configuration import ModelConfig
from caveat.models.diffusion import DDIM, DDPM
from caveat.models.encoders import ObservationEncoder, TrailEncoder
from caveat.models.unet import ConditionalUnet1D

ACTION_DIM = 4


class ActionNormalizer(nn.Module):
    """Per-dimension min/max of the training actions, mapped to [-1, 1] (part of the checkpoint)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("low", torch.full((ACTION_DIM,), -1.0))
        self.register_buffer("high", torch.full((ACTION_DIM,), 1.0))

    def fit(self, actions: torch.Tensor) -> None:
        a = actions.reshape(-1, ACTION_DIM).double()
        lo, hi = a.min(0).values, a.max(0).values
        pad = torch.clamp(1e-4 - (hi - lo), min=0) / 2  # a constant dimension gets a tiny range
        self.low.copy_((lo - pad).float())
        self.high.copy_((hi + pad).float())

    def normalize(self, a: torch.Tensor) -> torch.Tensor:
        return 2 * (a - self.low) / (self.high - self.low) - 1

    def unnormalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x + 1) / 2 * (self.high - self.low) + self.low

    @property
    def scale(self) -> torch.Tensor:
        """Metres (radians) per normalized unit, per dimension."""
        return (self.high - self.low) / 2


def make_schedulers(cfg: ModelConfig) -> tuple[DDPM, DDIM]:
    """The paper's diffusion: 100 steps, squared-cosine schedule, fixed-small variance, epsilon
    prediction, clipped samples; DDIM shares the training schedule (caveat.models.diffusion)."""
    return DDPM(cfg.diffusion_steps, cfg.beta_schedule), DDIM(cfg.diffusion_steps, cfg.beta_schedule)


def preprocess(points: torch.Tensor, image: torch.Tensor, pose: torch.Tensor, points_scale: float):
    """Raw observations -> encoder inputs: points / points_scale, image uint8 -> [-1, 1] with a
    channel axis, pose as float."""
    img = image.float().div(127.5).sub(1.0).unsqueeze(-3)
    return points.float() / points_scale, img, pose.float()


Guidance = Callable[[torch.Tensor, int, int], torch.Tensor]  # (x normalized, step index, steps) -> x


def pose_yaw(pose: torch.Tensor) -> torch.Tensor:
    """Yaw (...,) of poses (..., 7) [x, y, z, qw, qx, qy, qz]."""
    w, x, y, z = pose[..., 3], pose[..., 4], pose[..., 5], pose[..., 6]
    return torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.atan2(torch.sin(a), torch.cos(a))


def to_local(plan: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """Odometry-frame plans (B, H, 4) -> relative to poses (B, 7): [forward, left, up, yaw offset]."""
    yaw = pose_yaw(pose)[:, None]
    c, s = torch.cos(yaw), torch.sin(yaw)
    dx, dy = plan[..., 0] - pose[:, None, 0], plan[..., 1] - pose[:, None, 1]
    return torch.stack([c * dx + s * dy, -s * dx + c * dy, plan[..., 2] - pose[:, None, 2],
                        _wrap(plan[..., 3] - yaw)], dim=-1)


def to_odometry(local: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`to_local`."""
    yaw = pose_yaw(pose)[:, None]
    c, s = torch.cos(yaw), torch.sin(yaw)
    fx, fy = local[..., 0], local[..., 1]
    return torch.stack([pose[:, None, 0] + c * fx - s * fy, pose[:, None, 1] + s * fx + c * fy,
                        pose[:, None, 2] + local[..., 2], _wrap(local[..., 3] + yaw)], dim=-1)


class DiffusionPolicy(nn.Module):
    """The paper's policy (Sec. II-A): per-step encoders of the OS-2 points, the camera image and the
    pose, a GRU over the last ``cfg.window`` steps' features whose state h_t conditions (FiLM) a 1-D
    U-Net that denoises an 8-waypoint plan (DDPM training, DDPM or DDIM sampling), with an action
    normaliser fitted on the training plans. ``loss(batch)`` trains it, ``sample(...)`` plans from raw
    observation windows, ``encode`` / ``state`` / ``sample_from_state`` are the pieces the
    receding-horizon planner caches (caveat/inference/receding_horizon.py)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = ObservationEncoder(cfg.point_hidden, cfg.point_dim, cfg.image_channels, cfg.image_dim,
                                          cfg.image_pool, cfg.pose_dim, cfg.z_dim)
        self.gru = nn.GRU(cfg.z_dim, cfg.h_dim, batch_first=True)
        self.unet = ConditionalUnet1D(ACTION_DIM, cfg.h_dim, cfg.unet_dims, cfg.unet_kernel, cfg.unet_groups,
                                      cfg.step_dim)
        self.trail_encoder = (TrailEncoder(cfg.trail_hidden, cfg.h_dim, cfg.points_scale, TRAIL_FEATURES)
                              if cfg.trail else None)
        self.normalizer = ActionNormalizer()
        self.ddpm, self.ddim = make_schedulers(cfg)
        self._traced: dict[object, torch.jit.ScriptModule] | None = None  # see optimize_for_inference

    def optimize_for_inference(self) -> DiffusionPolicy:
        """Trace and freeze the U-Net's denoising step (per batch size, on first use) and the encoder of
        :meth:`encode_one` (per input shapes): the same numbers to the last bit, with a fraction of the
        per-step overhead on CPU. The trace holds the weights of
        this moment; call it after loading them (``load_state_dict`` and ``train()`` drop the traces)."""
        self.eval()
        self._traced = {}
        return self

    def train(self, mode: bool = True):
        if mode:
            self._traced = None
        return super().train(mode)

    def load_state_dict(self, *args, **kwargs):
        self._traced = None
        return super().load_state_dict(*args, **kwargs)

    def _denoiser(self, x: torch.Tensor, film: torch.Tensor) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """``run(x, film)`` -> eps: the U-Net at one step's FiLM parameters (B, F). Traced and frozen per
        batch size after :meth:`optimize_for_inference`. Its convolutions stay convolutions: as matrix
        products (:func:`~caveat.models.unet.dense_convolutions`, what the ONNX export uses) a step is about
        3x faster at batch 1, but its sums round differently, and closed-loop trials amplify that into
        other trajectories, so stored evaluations would no longer reproduce (docs/benchmarks.md)."""
        if self._traced is None or self.training:
            return lambda xx, ff: self.unet(xx, None, None, films=ff)
        b = x.shape[0]
        if b not in self._traced:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # tracing warns about Python-level shape checks
                step = _FilmStep(self.unet)
                traced = torch.jit.trace(step, (x, film), check_trace=False)
                self._traced[b] = torch.jit.freeze(traced.eval())
        return self._traced[b]

    def encode_one(self, points: torch.Tensor, image: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """:meth:`encode` of one batch of observations (B, N, 3), (B, H, W), (B, 7) without a validity mask,
        through a traced and frozen copy of the encoder (per input shapes) after
        :meth:`optimize_for_inference`: the same numbers, about a millisecond less at batch 1 on a CPU."""
        if self._traced is None or self.training:
            return self.encode(points, image, pose)
        key = ("encode", tuple(points.shape), tuple(image.shape), tuple(pose.shape))
        if key not in self._traced:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # tracing warns about Python-level shape checks
                traced = torch.jit.trace(ObservationStep(self).eval(), (points, image, pose), check_trace=False)
                self._traced[key] = torch.jit.freeze(traced)
        return self._traced[key](points, image, pose)

    def denoiser(self, h: torch.Tensor, timesteps: torch.Tensor) -> Callable[[torch.Tensor, int], torch.Tensor]:
        """The noise prediction of one sampling run for states h (B, h_dim) over ``timesteps``:
        ``step(x, i)`` -> eps at timesteps[i]. The FiLM parameters of every step are computed once
        (:meth:`ConditionalUnet1D.prepare`); another backend (``caveat.inference.onnx``) overrides this."""
        films = self.unet.prepare(h, timesteps)
        run = self._denoiser(torch.zeros(h.shape[0], self.cfg.horizon, ACTION_DIM, device=h.device), films[0])
        return lambda x, i: run(x, films[i])

    # -- conditioning ------------------------------------------------------------------------------
    def encode(self, points, image, pose, valid: torch.Tensor | None = None) -> torch.Tensor:
        """Observations (..., N, 3), (..., H, W), (..., 7) -> z (..., z_dim); invalid ones -> 0."""
        lead = pose.shape[:-1]
        p, i, q = preprocess(points.reshape(-1, *points.shape[-2:]), image.reshape(-1, *image.shape[-2:]),
                             pose.reshape(-1, 7), self.cfg.points_scale)
        if valid is None:
            z = self.encoder(p, i, q)
        else:
            v = valid.reshape(-1)
            z = torch.zeros(v.shape[0], self.cfg.z_dim, device=pose.device, dtype=torch.float32)
            if v.any():
                z[v] = self.encoder(p[v], i[v], q[v]).float()  # float32 also under bf16 autocast
        return z.reshape(*lead, self.cfg.z_dim)

    def state(self, z_window: torch.Tensor, trail: torch.Tensor | None = None,
              trail_valid: torch.Tensor | None = None) -> torch.Tensor:
        """GRU over a window (B, W, z_dim) from a zero state -> h (B, h_dim), plus the trail's
        correction for a policy with one (``trail`` (B, M, 4), ``trail_valid`` (B, M))."""
        return self.with_trail(self.gru(z_window)[1][-1], trail, trail_valid)

    def with_trail(self, h: torch.Tensor, trail: torch.Tensor | None, trail_valid: torch.Tensor | None
                   ) -> torch.Tensor:
        """h (B, h_dim) plus the trail encoder's output; h itself for a policy without a trail."""
        if self.trail_encoder is None:
            return h
        self.check_trail(trail, trail_valid)
        return h + self.trail_encoder(trail.to(h.device).float(), trail_valid.to(h.device)).float()

    def check_trail(self, trail: torch.Tensor | None, trail_valid: torch.Tensor | None) -> None:
        """Refuse a missing or misshapen trail by name (a policy with ``model.trail`` M > 0)."""
        m = self.cfg.trail
        if trail is None or trail_valid is None:
            raise ValueError(f"this policy reads a trail of {m} past positions (model.trail): pass trail and "
                             "trail_valid (caveat.geometry.trail.trail_at)")
        if trail.shape[-2:] != (m, TRAIL_FEATURES) or trail_valid.shape != trail.shape[:-1]:
            raise ValueError(f"trail must have shape (B, {m}, {TRAIL_FEATURES}) with trail_valid (B, {m}), got "
                             f"{tuple(trail.shape)} and {tuple(trail_valid.shape)}")

    def windows(self, z: torch.Tensor, k: int) -> torch.Tensor:
        """Segment features (S, L, z) -> the K windows ending at its last K steps (S * K, W, z)."""
        w = self.cfg.window
        return z.unfold(1, w, 1)[:, -k:].permute(0, 1, 3, 2).reshape(-1, w, z.shape[-1])

    def condition(self, batch: dict) -> torch.Tensor:
        """h (S * K, h_dim) for every window of a segment batch."""
        z = self.encode(batch["points"], batch["image"], batch["pose"], batch["obs_valid"])
        trail = valid = None
        if self.trail_encoder is not None:
            if "trail" not in batch:
                raise ValueError(f"this policy reads a trail (model.trail={self.cfg.trail}): build its batches "
                                 "with SegmentDataset(trail=..., trail_stride=...)")
            trail, valid = batch["trail"].flatten(0, 1), batch["trail_valid"].flatten(0, 1)
        return self.state(self.windows(z, batch["actions"].shape[1]), trail, valid)

    # -- action frame ------------------------------------------------------------------------------
    def plan_to_model(self, plan: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """Odometry-frame plans (B, H, 4) -> the frame the model diffuses in, for current poses (B, 7)."""
        return to_local(plan, pose.float()) if self.cfg.action_frame == "local" else plan

    def plan_from_model(self, plan: torch.Tensor, pose: torch.Tensor | None) -> torch.Tensor:
        if self.cfg.action_frame != "local":
            return plan
        if pose is None:
            raise ValueError("a model with action_frame=local needs the current pose to return odometry plans")
        return to_odometry(plan, pose.to(plan.device).float())

    @staticmethod
    def current_poses(batch: dict) -> torch.Tensor:
        """The current pose (S * K, 7) of every window of a segment batch: window j ends at step L - K + j."""
        return batch["pose"][:, -batch["actions"].shape[1]:].reshape(-1, 7)

    def fit_normalizer(self, plans: torch.Tensor, poses: torch.Tensor) -> None:
        """Min/max of the training plans (M, H, 4) (odometry frame, current poses (M, 7)) in the model's frame."""
        self.normalizer.fit(self.plan_to_model(plans.double(), poses.double()))

    # -- training ----------------------------------------------------------------------------------
    def loss(self, batch: dict, generator: torch.Generator | None = None, noise: torch.Tensor | None = None,
             timesteps: torch.Tensor | None = None) -> torch.Tensor:
        """Denoising loss (MSE on the predicted noise) over the valid windows of a segment batch."""
        h = self.condition(batch)
        plans = batch["actions"].reshape(-1, self.cfg.horizon, ACTION_DIM).float()
        x0 = self.normalizer.normalize(self.plan_to_model(plans, self.current_poses(batch)))
        mask = batch["window_valid"].reshape(-1)
        h, x0 = h[mask], x0[mask]
        if noise is None:
            noise = torch.randn(x0.shape, generator=generator, device=x0.device)
        if timesteps is None:
            timesteps = torch.randint(0, self.cfg.diffusion_steps, (x0.shape[0],), generator=generator,
                                      device=x0.device)
        xk = self.ddpm.add_noise(x0, noise, timesteps)
        return nn.functional.mse_loss(self.unet(xk, timesteps, h), noise)

    # -- sampling ----------------------------------------------------------------------------------
    @torch.inference_mode()
    def sample_from_state(self, h: torch.Tensor, init: torch.Tensor | None = None, guidance: Guidance | None = None,
                          sampler: str = "ddim", steps: int = 10, generator: torch.Generator | None = None,
                          pose: torch.Tensor | None = None) -> torch.Tensor:
        """Denoise plans for states h (B, h_dim). ``init`` (B, H, 4), normalized model-frame units,
        replaces the initial Gaussian noise (rolling initialization); ``guidance(x, i, n)`` may adjust
        the sample after denoising step i of n (same units). ``pose`` (B, 7): the current poses (needed
        by ``action_frame=local``). Returns plans (B, H, 4) in the odometry frame."""
        if sampler not in ("ddim", "ddpm"):
            raise ValueError(f"sampler must be ddim or ddpm, got {sampler!r}")
        sched = self.ddim if sampler == "ddim" else self.ddpm
        n = steps if sampler == "ddim" else self.cfg.diffusion_steps
        if not 1 <= n <= self.cfg.diffusion_steps:
            raise ValueError(f"steps must be in [1, {self.cfg.diffusion_steps}], got {n}")
        sched.set_timesteps(n)
        shape = (h.shape[0], self.cfg.horizon, ACTION_DIM)
        x = init.to(h.device).float().clone() if init is not None else torch.randn(shape, generator=generator,
                                                                                   device=h.device)
        if x.shape != shape:
            raise ValueError(f"init must have shape {tuple(shape)}, got {tuple(x.shape)}")
        step = self.denoiser(h, sched.timesteps.to(h.device))
        for i, t in enumerate(sched.timesteps):
            eps = step(x, i)
            kw = {"generator": generator} if sampler == "ddpm" else {}
            x = sched.step(eps, t, x, **kw).prev_sample
            if guidance is not None:
                x = guidance(x, i, n)
        return self.plan_from_model(self.normalizer.unnormalize(x), pose)

    @torch.inference_mode()
    def sample(self, obs_window: dict, init: torch.Tensor | None = None, guidance: Guidance | None = None,
               sampler: str = "ddim", steps: int = 10, generator: torch.Generator | None = None) -> torch.Tensor:
        """Plans (B, H, 4) for observation windows: ``points`` (B, W, N, 3), ``image`` (B, W, height, width),
        ``pose`` (B, W, 7), optional ``obs_valid`` (B, W); ``trail`` (B, M, 4) and ``trail_valid`` (B, M)
        for a policy with a trail."""
        z = self.encode(obs_window["points"], obs_window["image"], obs_window["pose"], obs_window.get("obs_valid"))
        h = self.state(z, obs_window.get("trail"), obs_window.get("trail_valid"))
        return self.sample_from_state(h, init, guidance, sampler, steps, generator,
                                      pose=obs_window["pose"][:, -1])


class ObservationStep(nn.Module):
    """Raw observations (B, N, 3), (B, H, W) uint8, (B, 7) -> z (B, z_dim): the input scaling and the
    encoder (what :meth:`DiffusionPolicy.encode_one` traces and ``caveat.inference.onnx`` exports)."""

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.encoder, self.scale = policy.encoder, policy.cfg.points_scale

    def forward(self, points: torch.Tensor, image: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        return self.encoder(*preprocess(points, image, pose, self.scale))


class _FilmStep(nn.Module):
    """U-Net call with precomputed FiLM parameters (what gets traced)."""

    def __init__(self, unet: ConditionalUnet1D) -> None:
        super().__init__()
        self.unet = unet

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        return self.unet(x, None, None, films=film)


def parameter_counts(policy: DiffusionPolicy) -> dict[str, int]:
    def n(m):
        return sum(p.numel() for p in m.parameters())

    e = policy.encoder
    return {"points": n(e.points), "image": n(e.image), "pose": n(e.pose), "fusion": n(e.fusion),
            "gru": n(policy.gru), **({"trail": n(policy.trail_encoder)} if policy.trail_encoder is not None else {}),
            "unet": n(policy.unet), "total": n(policy)}
