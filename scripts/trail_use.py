"""How much a run with a trail (``model.trail``) reads it: its validation loss with the trail, with the
trail masked out (as at an episode's first step), and with trails swapped between windows.

    python scripts/trail_use.py runs/v13_trail32 [--seed 0] [--segments 8]

The loss is the training loss (noise-prediction MSE) of the run's EMA weights on its own validation
episodes (the trainer's split), with the same noise and diffusion timesteps for the three variants,
so their differences are the trail's alone. A policy that ignores its trail scores the same on all
three. Used in docs/studies/v13-trail.md, v14-trail-scratch.md and v15-v16-trail-dropout.md.
"""

from __future__ import annotations

import argparse

import torch

from caveat.data.dataset import SegmentDataset, collate, find_demo_files, list_episodes, split_episodes
from caveat.errors import CaveatError
from caveat.train.checkpoint import load_checkpoint
from caveat.train.sources import load_policy

VARIANTS = ("trail", "masked", "swapped")


def trail_use(run: str, seed: int = 0, segments: int = 8) -> dict[str, float]:
    """Validation losses of ``run`` per variant, and the trail projection's mean absolute weight."""
    ckpt = load_checkpoint(run)
    policy = load_policy(run).eval()
    m, t = policy.cfg, ckpt["config"]["train"]
    if not m.trail:
        raise SystemExit(f"error: {run} reads no trail (model.trail=0)")
    eps = list_episodes(find_demo_files(ckpt["config"]["data"]), t.get("end_at_coverage"))
    _, val = split_episodes(eps, t["val_fraction"], t["split_seed"])
    ds = SegmentDataset(val, m.window, m.horizon, t["segment_windows"], m.trail, m.trail_stride)
    if len(ds) == 0:
        raise SystemExit(f"error: {run} has no validation window (train.val_fraction={t['val_fraction']})")
    gen = torch.Generator().manual_seed(seed)
    sums, n = dict.fromkeys(VARIANTS, 0.0), 0
    with torch.no_grad():
        for i in range(0, len(ds), segments):
            b = collate([ds[j] for j in range(i, min(i + segments, len(ds)))])
            k = int(b["window_valid"].sum())
            if k == 0:
                continue
            noise = torch.randn((k, m.horizon, 4), generator=gen)
            steps = torch.randint(0, m.diffusion_steps, (k,), generator=gen)
            perm = torch.randperm(b["trail"].shape[0], generator=gen)
            batches = {"trail": b, "masked": {**b, "trail_valid": torch.zeros_like(b["trail_valid"])},
                       "swapped": {**b, "trail": b["trail"][perm], "trail_valid": b["trail_valid"][perm]}}
            for name, batch in batches.items():
                sums[name] += policy.loss(batch, noise=noise, timesteps=steps).item() * k
            n += k
    out = {name: v / n for name, v in sums.items()}
    out["proj_abs_weight"] = policy.trail_encoder.proj.weight.abs().mean().item()
    out["windows"] = n
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a training run folder (or checkpoint) of a policy with model.trail > 0")
    ap.add_argument("--seed", type=int, default=0, help="seed of the noise and timesteps (default 0)")
    ap.add_argument("--segments", type=int, default=8, help="segments per batch (default 8)")
    args = ap.parse_args(argv)
    try:
        r = trail_use(args.run, args.seed, args.segments)
    except CaveatError as e:
        raise SystemExit(f"error: {e}") from None
    print(f"{args.run}: {r['windows']} validation windows; trail projection mean |W| {r['proj_abs_weight']:.2e}")
    for name in VARIANTS:
        change = 100 * (r[name] / r["trail"] - 1)
        print(f"  {name:8s} loss {r[name]:.5f}" + ("" if name == "trail" else f"  ({change:+.2f} %)"))


if __name__ == "__main__":
    main()
