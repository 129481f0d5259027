"""Camera augmentations on batches of mono images, vectorised on tensors and seeded.

``augment(images, cfg, generator)`` takes images (..., H, W) as uint8 (or float in [0, 255]) and
returns the same shape and dtype. Each operation of :class:`~caveat.config.AugmentConfig` draws a
strength per image, uniformly in [0, strength], and applies with probability ``p``; images it skips
are returned bit for bit, and at strength 0 every operation is the identity. Per-image kernels are
applied at once with grouped convolutions, the lens distortion with one ``grid_sample``: no Python
loop over images.

``python -m caveat.data.augment [DEMO_FILE] --out augment_grid.png`` saves a grid of one camera
frame under each augmentation at increasing strengths.
"""

from __future__ import annotations

import argparse
import math
import sys

import torch
import torch.nn.functional as F

from caveat.train.configuration import AUG_OPS, AugmentConfig, AugOp

ORDER = AUG_OPS


def _draw(op: AugOp, b: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-image strengths (B,) and whether each image is changed (B,)."""
    s = torch.rand(b, generator=g, dtype=torch.float64).float() * op.strength
    on = torch.rand(b, generator=g, dtype=torch.float64).float() < op.p
    return s, on & (s > 0)


def _conv(x: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    """Each image (B, H, W) with its own kernel (B, kh, kw), reflect-padded."""
    b, h, w = x.shape
    kh, kw = kernels.shape[-2:]
    pad = F.pad(x[None], (kw // 2, kw // 2, kh // 2, kh // 2), mode="reflect")
    return F.conv2d(pad, kernels[:, None], groups=b)[0]


def gaussian_blur(x: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Separable Gaussian blur of (B, H, W) with per-image sigma (B,) in pixels."""
    r = max(1, math.ceil(3 * float(sigma.max())))
    t = torch.arange(-r, r + 1, dtype=x.dtype)
    k = torch.exp(-0.5 * (t[None] / sigma.clamp_min(1e-3)[:, None]) ** 2)
    k = k / k.sum(1, keepdim=True)
    return _conv(_conv(x, k[:, None, :]), k[:, :, None])


def motion_blur(x: torch.Tensor, length: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Linear motion blur: the average along a streak of ``length`` px (B,) at ``angle`` (B,) rad."""
    r = max(1, math.ceil(float(length.max()) / 2))
    t = torch.arange(-r, r + 1, dtype=x.dtype)
    yy, xx = torch.meshgrid(t, t, indexing="ij")
    d = torch.stack([torch.cos(angle), torch.sin(angle)], -1)  # streak direction (B, 2)
    along = xx[None] * d[:, 0, None, None] + yy[None] * d[:, 1, None, None]
    across = (-xx[None] * d[:, 1, None, None] + yy[None] * d[:, 0, None, None]).abs()
    half = (length / 2)[:, None, None]
    k = (1 - across).clamp_min(0) * ((half + 0.5 - along.abs()).clamp(0, 1))  # anti-aliased segment
    k = k / k.sum((1, 2), keepdim=True)
    return _conv(x, k)


def radial_distortion(x: torch.Tensor, k1: torch.Tensor) -> torch.Tensor:
    """Radial lens distortion r_src = r (1 + k1 r^2), r normalized to 1 at the image corner; k1 > 0
    pincushion, < 0 barrel. Bilinear, border-clamped."""
    b, h, w = x.shape
    ys = torch.linspace(-1, 1, h, dtype=x.dtype)
    xs = torch.linspace(-1, 1, w, dtype=x.dtype)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    aspect = w / h
    r2 = ((gx * aspect) ** 2 + gy ** 2) / (aspect ** 2 + 1)  # 1 at the corners
    f = 1 + k1[:, None, None] * r2[None]
    grid = torch.stack([gx[None] * f, gy[None] * f], -1)
    return F.grid_sample(x[:, None], grid, mode="bilinear", padding_mode="border", align_corners=True)[:, 0]


def augment(images: torch.Tensor, cfg: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    """Augmented copy of ``images`` (..., H, W) (see the module docstring)."""
    if not cfg.enabled:
        return images
    shape, dtype = images.shape, images.dtype
    x = images.reshape(-1, *shape[-2:]).float()
    b = x.shape[0]
    for name in ORDER:
        op: AugOp = getattr(cfg, name)
        s, on = _draw(op, b, generator)
        extra = torch.rand(b, generator=generator, dtype=torch.float64).float()  # a sign or an angle
        if not on.any():
            continue
        idx = on.nonzero()[:, 0]
        ei = extra[idx]
        yi = apply(name, x[idx], s[idx], torch.where(ei < 0.5, -1.0, 1.0), ei * math.pi, generator)
        x = x.index_copy(0, idx, yi.clamp(0, 255))
    if dtype == torch.uint8:
        x = x.round()
    return x.to(dtype).reshape(shape)


def strength_grid(image: torch.Tensor, cfg: AugmentConfig, levels: int = 4) -> torch.Tensor:
    """(len(ORDER), levels + 1, H, W): row i is operation i alone (:func:`fixed`), at strength 0 and
    then at exactly 1/levels .. 1 times its configured maximum."""
    return torch.stack([torch.stack([fixed(image, name, getattr(cfg, name).strength * j / levels)
                                     for j in range(levels + 1)]) for name in ORDER])


def fixed(image: torch.Tensor, name: str, s: float) -> torch.Tensor:
    """Operation ``name`` at exactly strength ``s`` on one image (H, W), as float in [0, 255]
    (positive sign, barrel distortion, motion along x, noise seeded with 0)."""
    x = image.float()[None]
    if s == 0:
        return x[0]
    one = torch.ones(1)
    sign = -one if name == "distortion" else one
    return apply(name, x, s * one, sign, 0 * one, torch.Generator().manual_seed(0)).clamp(0, 255)[0]


def apply(name: str, x: torch.Tensor, s: torch.Tensor, sign: torch.Tensor, angle: torch.Tensor,
          generator: torch.Generator) -> torch.Tensor:
    """Operation ``name`` on images (B, H, W) (float, 0-255) with per-image strength, sign and angle
    (B,); unclamped."""
    if name == "brightness":
        return x + (sign * s)[:, None, None] * 255.0
    if name == "contrast":
        mean = x.mean((1, 2), keepdim=True)
        return (x - mean) * (1 + sign * s)[:, None, None] + mean
    if name == "gaussian_blur":
        return gaussian_blur(x, s)
    if name == "motion_blur":
        return motion_blur(x, s, angle)
    if name == "distortion":
        return radial_distortion(x, sign * s)
    return x + torch.randn(x.shape, generator=generator) * s[:, None, None] * 255.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m caveat.data.augment", description=__doc__.split("\n\n")[0])
    ap.add_argument("demo", nargs="?", help="a demo file to take the frame from (default: render one)")
    ap.add_argument("--out", default="augment_grid.png")
    ap.add_argument("--levels", type=int, default=4)
    args = ap.parse_args(argv)
    import numpy as np
    from PIL import Image, ImageDraw

    if args.demo:
        import h5py

        with h5py.File(args.demo, "r") as f:
            name = sorted(f["data"], key=lambda n: int(n.split("_")[1]))[0]
            frame = f["data"][name]["obs/image"][len(f["data"][name]["obs/image"]) // 2]
    else:
        from caveat.config import sim_config
        from caveat.sim.env import CaveatEnv

        env = CaveatEnv(sim_config(env={"family": "four_rooms"}))
        frame = env.reset(seed=0)[0]["image"]
        env.close()
    grid = strength_grid(torch.from_numpy(np.asarray(frame)), AugmentConfig(), args.levels).round().byte().numpy()
    n_op, n_lv, h, w = grid.shape
    label = 90
    canvas = Image.new("L", (label + n_lv * (w + 4), n_op * (h + 4)), 255)
    draw = ImageDraw.Draw(canvas)
    for i, name in enumerate(ORDER):
        draw.text((4, i * (h + 4) + h // 2 - 6), name, fill=0)
        for j in range(n_lv):
            canvas.paste(Image.fromarray(grid[i, j]), (label + j * (w + 4), i * (h + 4)))
    canvas.save(args.out)
    print(f"wrote {args.out}: rows {', '.join(ORDER)}; columns strength 0 .. the configured maximum")
    return 0


if __name__ == "__main__":
    sys.exit(main())
