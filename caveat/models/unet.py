"""Conditional 1-D temporal U-Net noise predictor with FiLM (Chi et al., diffusion_policy).

Convolutions run along the plan's time axis (H waypoints, 4 channels). Every residual block is
modulated by FiLM: a linear map of the condition (the GRU state h concatenated with the
diffusion-step embedding) gives a per-channel scale and bias, ``out = scale * out + bias``.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / max(half - 1, 1))
        arg = t.float()[:, None] * freqs[None]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


def _groups(c: int, g: int) -> int:
    g = max(1, min(g, c))
    while c % g:
        g -= 1
    return g


class ConvBlock(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int) -> None:
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2),
                         nn.GroupNorm(_groups(c_out, groups), c_out), nn.Mish())


class FiLMResidualBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.block1 = ConvBlock(c_in, c_out, kernel, groups)
        self.block2 = ConvBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.c_out = c_out

    def forward(self, x: torch.Tensor, cond: torch.Tensor | None, film: torch.Tensor | None = None) -> torch.Tensor:
        """``film`` (B, 2 C): precomputed FiLM parameters (see :meth:`ConditionalUnet1D.prepare`)."""
        out = self.block1(x)
        f = self.film(cond) if film is None else film
        scale, bias = f.view(-1, 2, self.c_out, 1).unbind(1)
        out = scale * out + bias
        return self.block2(out) + self.skip(x)

    def film_parts(self, h: torch.Tensor, e: torch.Tensor, h_dim: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The FiLM map is Linear(Mish([h, e])) and Mish acts elementwise, so it splits exactly into
        a state part (B, 2C) and a diffusion-step part (T, 2C)."""
        lin = self.film[1]
        w_h, w_e = lin.weight[:, :h_dim], lin.weight[:, h_dim:]
        fm = nn.functional.mish
        return fm(h) @ w_h.T + lin.bias, fm(e) @ w_e.T


class ConditionalUnet1D(nn.Module):
    """eps_theta(x_k, k, h): x (B, H, A), k (B,), h (B, cond_dim) -> (B, H, A).

    Levels ``dims`` (each: two FiLM residual blocks, then a stride-2 downsampling except the last);
    the horizon must be divisible by 2 ** (len(dims) - 1).
    """

    def __init__(self, action_dim: int, cond_dim: int, dims: list[int], kernel: int = 5, groups: int = 8,
                 step_dim: int = 128) -> None:
        super().__init__()
        self.step = nn.Sequential(SinusoidalEmbedding(step_dim), nn.Linear(step_dim, 4 * step_dim), nn.Mish(),
                                  nn.Linear(4 * step_dim, step_dim))
        cdim = cond_dim + step_dim
        chans = [action_dim, *dims]
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(zip(chans[:-1], chans[1:], strict=True)):
            last = i == len(dims) - 1
            self.down.append(nn.ModuleList([
                FiLMResidualBlock(a, b, cdim, kernel, groups), FiLMResidualBlock(b, b, cdim, kernel, groups),
                nn.Conv1d(b, b, 3, stride=2, padding=1) if not last else nn.Identity()]))
        mid = dims[-1]
        self.mid = nn.ModuleList([FiLMResidualBlock(mid, mid, cdim, kernel, groups),
                                  FiLMResidualBlock(mid, mid, cdim, kernel, groups)])
        self.up = nn.ModuleList()
        for a, b in reversed(list(zip(dims[:-1], dims[1:], strict=True))):
            self.up.append(nn.ModuleList([
                FiLMResidualBlock(2 * b, a, cdim, kernel, groups), FiLMResidualBlock(a, a, cdim, kernel, groups),
                nn.ConvTranspose1d(a, a, 4, stride=2, padding=1)]))
        self.final = nn.Sequential(ConvBlock(dims[0], dims[0], kernel, groups), nn.Conv1d(dims[0], action_dim, 1))
        self.levels = len(dims)

    def blocks(self) -> list[FiLMResidualBlock]:
        out = []
        for r1, r2, _ in self.down:
            out += [r1, r2]
        out += list(self.mid)
        for r1, r2, _ in self.up:
            out += [r1, r2]
        return out

    def forward(self, x: torch.Tensor, k: torch.Tensor, cond: torch.Tensor,
                films: list[torch.Tensor] | None = None) -> torch.Tensor:
        """``films``: per-block FiLM parameters from :meth:`prepare` (then ``k`` and ``cond`` are unused)."""
        if x.shape[1] % (2 ** (self.levels - 1)):
            raise ValueError(f"horizon {x.shape[1]} is not divisible by 2^{self.levels - 1} (U-Net levels)")
        c = torch.cat([cond, self.step(k)], dim=-1) if films is None else None
        f = iter(films) if films is not None else None

        def run(block, h):
            return block(h, c, next(f) if f is not None else None)

        h = x.transpose(1, 2)  # (B, A, H)
        skips = []
        for r1, r2, down in self.down:
            h = run(r2, run(r1, h))
            skips.append(h)
            h = down(h)
        for block in self.mid:
            h = run(block, h)
        for r1, r2, up in self.up:
            h = up(run(r2, run(r1, torch.cat([h, skips.pop()], dim=1))))
        h = self.final(h)
        return h.transpose(1, 2)

    def prepare(self, cond: torch.Tensor, timesteps: torch.Tensor) -> list[list[torch.Tensor]]:
        """FiLM parameters for every denoising step of one sampling run: ``out[i][b]`` (B, 2C) for step
        ``timesteps[i]`` and block b. The condition is constant over the run, so its share is computed
        once, and the step share once per timestep: exact, and it saves every FiLM matmul per step."""
        e = self.step(timesteps)  # (T, step_dim)
        parts = [blk.film_parts(cond, e, cond.shape[-1]) for blk in self.blocks()]
        return [[ph + pe[i][None] for ph, pe in parts] for i in range(len(timesteps))]
