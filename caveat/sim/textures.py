"""Procedural textures (deterministic numpy images) so that the camera sees structure.

Each material is an RGB uint8 image drawn from a fixed seed, plus how many times it repeats per
metre. Nothing is read from disk; ``python -m caveat.sim.textures assets/textures`` writes them as
PNGs for inspection.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np

SIZE = 256


def _noise(rng: np.random.Generator, size: int, octaves: tuple[int, ...] = (4, 8, 16, 32)) -> np.ndarray:
    """Smooth value noise in [0, 1]: sum of bilinearly upsampled random grids (tileable)."""
    out = np.zeros((size, size))
    for k, n in enumerate(octaves):
        g = rng.random((n, n))
        g = np.concatenate([g, g[:1]], axis=0)
        g = np.concatenate([g, g[:, :1]], axis=1)
        t = np.linspace(0, n, size, endpoint=False)
        i = np.floor(t).astype(int)
        f = t - i
        a = g[i][:, i] * (1 - f)[None, :] + g[i][:, i + 1] * f[None, :]
        b = g[i + 1][:, i] * (1 - f)[None, :] + g[i + 1][:, i + 1] * f[None, :]
        out += (a * (1 - f)[:, None] + b * f[:, None]) / (2 ** k)
    out -= out.min()
    return out / max(out.max(), 1e-9)


def _rgb(gray: np.ndarray, tint: tuple[float, float, float]) -> np.ndarray:
    img = np.clip(gray[..., None] * np.asarray(tint)[None, None, :], 0, 255)
    return img.astype(np.uint8)


def concrete(rng):
    n = _noise(rng, SIZE)
    spots = (_noise(rng, SIZE, (32, 64)) > 0.8) * 0.25
    return _rgb(120 + 90 * n - 60 * spots, (1.0, 1.0, 0.97))


def brick(rng):
    n = _noise(rng, SIZE, (16, 32, 64))
    img = 110 + 60 * n
    rows, cols = 8, 4
    h, w = SIZE // rows, SIZE // cols
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    shift = ((y // h) % 2) * (w // 2)
    mortar = ((y % h) < 3) | (((x + shift) % w) < 3)
    per_brick = rng.uniform(-25, 25, size=(rows, cols + 1))
    img = img + per_brick[(y // h) % rows, ((x + shift) // w) % (cols + 1)]
    img[mortar] = 200
    return _rgb(img, (1.0, 0.72, 0.6))


def panel(rng):
    n = _noise(rng, SIZE, (8, 16))
    img = 150 + 40 * n
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    seam = ((x % 128) < 3) | ((y % 256) < 3)
    img[seam] = 70
    rivets = (((x % 128) - 10) ** 2 + ((y % 64) - 10) ** 2) < 9
    img[rivets] = 90
    return _rgb(img, (0.85, 0.92, 1.0))


def plaster(rng):
    n = _noise(rng, SIZE, (8, 32, 64))
    img = 185 + 35 * n
    y = np.arange(SIZE)[:, None] * np.ones((1, SIZE))
    img[(y > 200) & (y < 212)] = 90  # a painted band
    return _rgb(img, (1.0, 0.97, 0.88))


def tiles(rng):
    n = _noise(rng, SIZE, (16, 32))
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    checker = ((x // 64 + y // 64) % 2) * 35
    img = 110 + checker + 30 * n
    img[((x % 64) < 2) | ((y % 64) < 2)] = 60
    return _rgb(img, (0.95, 0.95, 1.0))


def ceiling(rng):
    n = _noise(rng, SIZE, (32, 64))
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    img = 200 + 25 * n
    img[((x % 128) < 3) | ((y % 128) < 3)] = 120
    return _rgb(img, (1.0, 1.0, 1.0))


def wood(rng):
    y, x = np.mgrid[0:SIZE, 0:SIZE]
    n = _noise(rng, SIZE, (4, 8, 64))
    grain = np.sin(y * 0.25 + 6 * n) * 0.5 + 0.5
    img = 100 + 60 * grain + 30 * n
    img[((y % 64) < 4)] = 60  # slats
    return _rgb(img, (1.0, 0.78, 0.5))


def metal(rng):
    n = _noise(rng, SIZE, (2, 64))
    y = np.arange(SIZE)[:, None] * np.ones((1, SIZE))
    img = 140 + 60 * n + 25 * np.sin(y * 0.05)
    return _rgb(img, (0.9, 0.95, 1.0))


def duct(rng):
    n = _noise(rng, SIZE, (4, 16))
    x = np.arange(SIZE)[None, :] * np.ones((SIZE, 1))
    img = 170 + 40 * n
    img[(x % 64) < 4] = 100
    return _rgb(img, (1.0, 1.0, 1.0))


def mesh(rng):
    return _rgb(150 + 60 * _noise(rng, SIZE, (8, 32)), (1.0, 1.0, 1.0))


# name -> (generator, repeats per metre)
MATERIALS = {
    "concrete": (concrete, 0.5), "brick": (brick, 0.8), "panel": (panel, 0.6), "plaster": (plaster, 0.45),
    "floor": (tiles, 0.8), "ceiling": (ceiling, 0.5), "wood": (wood, 1.5), "metal": (metal, 1.0),
    "duct": (duct, 1.0), "mesh": (mesh, 0.5),
}


@cache
def texture(name: str) -> np.ndarray:
    """The (SIZE, SIZE, 3) uint8 texture of material ``name`` (cached, read-only)."""
    if name not in MATERIALS:
        raise KeyError(f"unknown material {name!r}; known: {sorted(MATERIALS)}")
    img = MATERIALS[name][0](np.random.default_rng(_seed(name)))
    img.setflags(write=False)
    return img


def _seed(name: str) -> int:
    return sum((i + 1) * ord(c) for i, c in enumerate(name))


def main(argv: list[str] | None = None) -> None:
    import argparse

    from PIL import Image

    p = argparse.ArgumentParser(prog="python -m caveat.sim.textures",
                                description="Write every material's procedural texture as a PNG, for inspection.")
    p.add_argument("out", nargs="?", default="assets/textures", help="the folder to write (default assets/textures)")
    out = Path(p.parse_args(argv).out)
    out.mkdir(parents=True, exist_ok=True)
    for name in MATERIALS:
        Image.fromarray(texture(name)).save(out / f"{name}.png")
    print(f"wrote {len(MATERIALS)} textures to {out}")


if __name__ == "__main__":
    main()
