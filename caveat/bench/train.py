"""Training throughput: shared-encoding segments against naive per-window encoding.

``windows_per_s`` counts training windows (33 observations + one 8-step plan) per second for a full
optimisation step (forward, backward, AdamW) at the same model and number of windows per step:
the shared trainer encodes each observation of a segment once (K windows per segment), the naive
one encodes all 33 observations of every window. Synthetic observations at the real sizes
(1024 points, 100 x 160 images); data loading excluded.
"""

from __future__ import annotations

import statistics
import time

import torch
from omegaconf import OmegaConf

from caveat.config import ModelConfig
from caveat.data.dataset import naive_windows
from caveat.models.policy import DiffusionPolicy


def _segments(policy: DiffusionPolicy, s: int, k: int, n: int = 1024, hw=(100, 160)) -> dict:
    g = torch.Generator().manual_seed(0)
    length = policy.cfg.window - 1 + k
    return {"points": torch.randn(s, length, n, 3, generator=g) * 3,
            "image": torch.randint(0, 255, (s, length, *hw), generator=g, dtype=torch.uint8),
            "pose": torch.randn(s, length, 7, generator=g), "obs_valid": torch.ones(s, length, dtype=torch.bool),
            "actions": torch.randn(s, k, policy.cfg.horizon, 4, generator=g),
            "window_valid": torch.ones(s, k, dtype=torch.bool)}


def _time(policy, opt, batch, repeat: int) -> float:
    times = []
    for i in range(repeat + 1):
        t0 = time.perf_counter()
        loss = policy.loss(batch, generator=torch.Generator().manual_seed(i))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def run(repeat: int = 5, seed: int = 0, model: str = "small", windows: int = 32, k: int = 16) -> dict:
    torch.manual_seed(seed)
    cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ModelConfig), {"name": model}))
    policy = DiffusionPolicy(cfg)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)
    shared = _segments(policy, windows // k, k)
    naive = naive_windows(shared, cfg.window)
    repeat = max(2, min(repeat, 5))
    t_shared = _time(policy, opt, shared, repeat)
    t_naive = _time(policy, opt, naive, max(2, repeat // 2))
    return {
        "model": f"{model} ({sum(p.numel() for p in policy.parameters()) / 1e6:.2f} M parameters)",
        "windows_per_step": windows, "segment_windows": k,
        "encoder_passes_shared": (windows // k) * (cfg.window - 1 + k), "encoder_passes_naive": windows * cfg.window,
        "windows_per_s": round(windows / t_shared, 1),
        "naive_windows_per_s": round(windows / t_naive, 1),
        "speedup": round(t_naive / t_shared, 1),
        "threads": torch.get_num_threads(),
    }
