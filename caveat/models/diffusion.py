"""The noise schedule of the action denoiser, and its two samplers: DDPM (Ho et al. 2020) and DDIM
(Song et al. 2021, deterministic).

The paper's diffusion (Sec. II-A): K training steps on a beta schedule (squared cosine by default),
epsilon prediction, predicted clean samples clipped to [-1, 1], DDPM with the fixed-small posterior
variance, DDIM with eta 0 and the last step taken to alpha-bar 1. Sampling steps are spaced as
``k * (K // n)`` for k = n-1 .. 0.

The arithmetic is the one diffusers' ``DDPMScheduler`` and ``DDIMScheduler`` perform for this
configuration, in the same float32 operations and order, so plans equal theirs to the last bit
(``tests/models/test_diffusion.py`` checks against diffusers on the CPU in float32, where sampling
runs): checkpoints, stored evaluations and the shipped policy's reference plan from before this
module stay valid. Importing diffusers costs a process about 3.7 s of CPU (it imports
``torch._dynamo``), and every process that loaded a policy paid it (docs/benchmarks.md, "Start-up").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from caveat.models.configuration import BETA_SCHEDULES


def make_betas(schedule: str, steps: int, beta_start: float = 1e-4, beta_end: float = 0.02) -> torch.Tensor:
    """Betas (steps,) float32. ``squaredcos_cap_v2``: Nichol & Dhariwal's cosine alpha-bar, each beta
    capped at 0.999; ``linear`` and ``scaled_linear`` (linear in sqrt(beta)) run from beta_start to
    beta_end."""
    if schedule == "squaredcos_cap_v2":
        def alpha_bar(t: float) -> float:
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

        return torch.tensor([min(1 - alpha_bar((i + 1) / steps) / alpha_bar(i / steps), 0.999)
                             for i in range(steps)], dtype=torch.float32)
    if schedule == "linear":
        return torch.linspace(beta_start, beta_end, steps, dtype=torch.float32)
    if schedule == "scaled_linear":
        return torch.linspace(beta_start ** 0.5, beta_end ** 0.5, steps, dtype=torch.float32) ** 2
    raise ValueError(f"beta schedule must be one of {', '.join(BETA_SCHEDULES)}, got {schedule!r}")


@dataclass
class StepOutput:
    prev_sample: torch.Tensor  # the sample one sampling step less noisy


class NoiseSchedule:
    """The forward process (``add_noise``) and the sampling timesteps; subclasses take the steps."""

    def __init__(self, train_steps: int, beta_schedule: str = "squaredcos_cap_v2") -> None:
        self.train_steps = train_steps
        self.betas = make_betas(beta_schedule, train_steps)
        self.alphas_cumprod = torch.cumprod(1.0 - self.betas, dim=0)
        self.one = torch.tensor(1.0)  # alpha-bar before the first step
        self.num_inference_steps: int | None = None
        self.timesteps = torch.arange(train_steps - 1, -1, -1, dtype=torch.int64)

    def set_timesteps(self, n: int) -> None:
        """Sample in n steps: timesteps (n,) int64, k * (K // n) for k = n-1 .. 0."""
        if not 1 <= n <= self.train_steps:
            raise ValueError(f"sampling steps must be in [1, {self.train_steps}], got {n}")
        self.num_inference_steps = n
        self.timesteps = torch.arange(n - 1, -1, -1, dtype=torch.int64) * (self.train_steps // n)

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor) -> torch.Tensor:
        """x_t = sqrt(alpha-bar_t) x0 + sqrt(1 - alpha-bar_t) noise, one t per sample of the batch."""
        a = self.alphas_cumprod.to(device=x0.device, dtype=x0.dtype)[timesteps.to(x0.device)]
        shape = (-1,) + (1,) * (x0.ndim - 1)
        return (a ** 0.5).reshape(shape) * x0 + ((1 - a) ** 0.5).reshape(shape) * noise

    def _clean(self, eps: torch.Tensor, x: torch.Tensor, a_t: torch.Tensor) -> torch.Tensor:
        """The clean sample the predicted noise implies, clipped to [-1, 1]."""
        return ((x - (1 - a_t) ** 0.5 * eps) / a_t ** 0.5).clamp(-1.0, 1.0)

    def _started(self) -> int:
        if self.num_inference_steps is None:
            raise RuntimeError("call set_timesteps(n) before step()")
        return self.num_inference_steps


class DDPM(NoiseSchedule):
    """Ancestral sampling with the fixed-small posterior variance; draws noise from ``generator``."""

    def step(self, eps: torch.Tensor, t: int | torch.Tensor, x: torch.Tensor,
             generator: torch.Generator | None = None) -> StepOutput:
        self._started()
        i = int((self.timesteps == t).nonzero(as_tuple=True)[0][0])
        prev = int(self.timesteps[i + 1]) if i + 1 < len(self.timesteps) else -1
        a_t = self.alphas_cumprod[t]
        a_prev = self.alphas_cumprod[prev] if prev >= 0 else self.one
        b_t, b_prev = 1 - a_t, 1 - a_prev
        alpha_t = a_t / a_prev
        beta_t = 1 - alpha_t
        x_prev = (a_prev ** 0.5 * beta_t) / b_t * self._clean(eps, x, a_t) + alpha_t ** 0.5 * b_prev / b_t * x
        if int(t) > 0:
            # a CPU generator draws on the CPU whatever the device (so plans match across devices)
            on = "cpu" if generator is not None and generator.device.type == "cpu" else eps.device
            noise = torch.randn(eps.shape, generator=generator, device=on, dtype=eps.dtype).to(eps.device)
            variance = torch.clamp((1 - a_prev) / (1 - a_t) * (1 - a_t / a_prev), min=1e-20)
            x_prev = x_prev + variance ** 0.5 * noise
        return StepOutput(x_prev)


class DDIM(NoiseSchedule):
    """Deterministic DDIM (eta 0); the last step goes to alpha-bar 1."""

    def step(self, eps: torch.Tensor, t: int | torch.Tensor, x: torch.Tensor) -> StepOutput:
        prev = t - self.train_steps // self._started()
        a_t = self.alphas_cumprod[t]
        a_prev = self.alphas_cumprod[prev] if prev >= 0 else self.one
        return StepOutput(a_prev ** 0.5 * self._clean(eps, x, a_t) + (1 - a_prev) ** 0.5 * eps)
