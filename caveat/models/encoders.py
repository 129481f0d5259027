"""Observation encoders, fusion and the recurrent state (paper Sec. II-A).

Shapes: points (B, N, 3) in the sensor frame, divided by ``points_scale`` (m); image (B, 1, H, W)
in [-1, 1]; pose (B, 7). Each encoder maps one observation to a feature; the fusion MLP maps the
concatenated features to z (B, n_z); the GRU runs over a window of z from a zero state and its
last hidden state h (B, n_h) conditions the diffusion model.
"""

from __future__ import annotations

import torch
from torch import nn


class PointEncoder(nn.Module):
    """DP3-style: a shared per-point MLP (Linear + LayerNorm + ReLU), symmetric max pooling, then a
    Linear + LayerNorm projection. Permutation invariant by construction."""

    def __init__(self, hidden: list[int], out_dim: int) -> None:
        super().__init__()
        layers, d = [], 3
        for h in hidden:
            layers += [nn.Linear(d, h), nn.LayerNorm(h), nn.ReLU()]
            d = h
        self.mlp = nn.Sequential(*layers)
        self.proj = nn.Sequential(nn.Linear(d, out_dim), nn.LayerNorm(out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:  # (B, N, 3) -> (B, out_dim)
        return self.proj(self.mlp(points).max(dim=1).values)


class ResidualBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, groups: int = 8) -> None:
        super().__init__()
        g = max(1, min(groups, c_out))
        while c_out % g:
            g -= 1
        self.body = nn.Sequential(
            nn.Conv2d(c_in, c_out, 3, padding=1), nn.GroupNorm(g, c_out), nn.ELU(),
            nn.Conv2d(c_out, c_out, 3, padding=1), nn.GroupNorm(g, c_out))
        self.skip = nn.Conv2d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.act = nn.ELU()

    def forward(self, x):
        return self.act(self.body(x) + self.skip(x))


class ImageEncoder(nn.Module):
    """Three stages of max-pool downsampling + residual block (GroupNorm), adaptive average pooling
    to ``pool x pool``, then Linear + ELU (the paper's compact ResNet-style encoder)."""

    def __init__(self, channels: list[int], out_dim: int, pool: int = 8) -> None:
        super().__init__()
        stages, c = [], 1  # no stem at full resolution: each stage pools first, as in the paper
        for ch in channels:
            stages += [nn.MaxPool2d(2), ResidualBlock(c, ch)]
            c = ch
        self.stages = nn.Sequential(*stages)
        self.pool = nn.AdaptiveAvgPool2d(pool)
        self.proj = nn.Sequential(nn.Flatten(), nn.Linear(c * pool * pool, out_dim), nn.ELU())

    def forward(self, image: torch.Tensor) -> torch.Tensor:  # (B, 1, H, W) -> (B, out_dim)
        return self.proj(self.pool(self.stages(image)))


class ObservationEncoder(nn.Module):
    """Point, image and pose encoders plus the fusion MLP: one observation -> z (n_z)."""

    def __init__(self, point_hidden, point_dim, image_channels, image_dim, image_pool, pose_dim, z_dim) -> None:
        super().__init__()
        self.points = PointEncoder(point_hidden, point_dim)
        self.image = ImageEncoder(image_channels, image_dim, image_pool)
        self.pose = nn.Sequential(nn.Linear(7, pose_dim), nn.ELU(), nn.Linear(pose_dim, pose_dim), nn.ELU())
        self.fusion = nn.Sequential(nn.Linear(point_dim + image_dim + pose_dim, z_dim), nn.ELU(),
                                    nn.Linear(z_dim, z_dim))

    def forward(self, points, image, pose) -> torch.Tensor:
        feats = torch.cat([self.points(points), self.image(image), self.pose(pose)], dim=-1)
        return self.fusion(feats)


class TrailEncoder(nn.Module):
    """The trail (B, M, 4) of past positions with its mask (B, M) -> a correction (B, out_dim) added to
    the GRU's state (caveat/geometry/trail.py). A shared per-point MLP (Linear + LayerNorm + ReLU), max
    pooling over the valid points, and a projection that starts at zero: a policy that gains a trail
    when fine-tuned from one without starts out planning exactly as that policy. Positions arrive in
    metres and are divided by ``position_scale`` (the points' scale); the age is used as it is."""

    def __init__(self, hidden: list[int], out_dim: int, position_scale: float, in_dim: int = 4) -> None:
        super().__init__()
        self.register_buffer("scale", torch.tensor([position_scale] * 3 + [1.0] * (in_dim - 3)), persistent=False)
        layers, d = [], in_dim
        for h in hidden:
            layers += [nn.Linear(d, h), nn.LayerNorm(h), nn.ReLU()]
            d = h
        self.mlp = nn.Sequential(*layers)
        self.proj = nn.Linear(d, out_dim)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, trail: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        f = self.mlp(trail / self.scale)  # >= 0 after the ReLU, so a zero at invalid points never wins the max
        f = f * valid[..., None].to(f.dtype)
        return self.proj(f.max(dim=1).values)  # no valid point (the first step): the bias alone
