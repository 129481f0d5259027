"""Training throughput: shared-encoding segments against naive per-window encoding, and bf16 autocast
against float32.

``windows_per_s`` counts training windows (33 observations + one 8-step plan) per second for a full
optimisation step (forward, backward, AdamW) at the same model and number of windows per step:
the shared trainer encodes each observation of a segment once (K windows per segment), the naive
one encodes all 33 observations of every window. ``bf16_windows_per_s``: the shared trainer under
``train.precision=bf16`` (autocast; weights and optimiser in float32), timed interleaved with the
float32 steps so both see the same machine load; ``bf16_loss_rel_diff``: relative difference of the
two losses on the same batch, noise and timesteps from the same initial weights. Synthetic
observations at the real sizes (1024 points, 100 x 160 images); data loading excluded.

Every step uses the trainer's optimiser (fused AdamW) in a process that reuses freed memory, as the
trainer does (``train.reuse_memory``). ``before_*`` is the baseline for both, measured in the same
run: fresh processes with the per-parameter AdamW loop and glibc's default allocator, alternated
with fresh processes in the trainer's settings (``after_*``) so both see the same machine load.
"""

from __future__ import annotations

import multiprocessing as mp
import statistics
import time
from types import SimpleNamespace

import torch
from omegaconf import OmegaConf

from caveat.common.runtime import native_bf16, reuse_freed_memory
from caveat.data.dataset import naive_windows
from caveat.models.configuration import ModelConfig
from caveat.models.policy import DiffusionPolicy
from caveat.train.trainer import make_optimizer

_OPT = SimpleNamespace(lr=1e-4, betas=(0.9, 0.999), eps=1e-8, weight_decay=1e-6)


def _optimizer(policy: DiffusionPolicy, fused: bool = True) -> torch.optim.AdamW:
    if fused:
        return make_optimizer(policy.parameters(), _OPT, "cpu")
    return torch.optim.AdamW(policy.parameters(), lr=_OPT.lr, betas=_OPT.betas, eps=_OPT.eps,
                             weight_decay=_OPT.weight_decay, foreach=False, fused=False)


def _segments(policy: DiffusionPolicy, s: int, k: int, n: int = 1024, hw=(100, 160)) -> dict:
    g = torch.Generator().manual_seed(0)
    length = policy.cfg.window - 1 + k
    return {"points": torch.randn(s, length, n, 3, generator=g) * 3,
            "image": torch.randint(0, 255, (s, length, *hw), generator=g, dtype=torch.uint8),
            "pose": torch.randn(s, length, 7, generator=g), "obs_valid": torch.ones(s, length, dtype=torch.bool),
            "actions": torch.randn(s, k, policy.cfg.horizon, 4, generator=g),
            "window_valid": torch.ones(s, k, dtype=torch.bool)}


def _step(policy, opt, batch, i: int, dtype=None) -> tuple[float, float]:
    """One optimisation step; (seconds, loss)."""
    t0 = time.perf_counter()
    with torch.autocast("cpu", dtype=dtype or torch.float32, enabled=dtype is not None):
        loss = policy.loss(batch, generator=torch.Generator().manual_seed(i))
    opt.zero_grad()
    loss.backward()
    opt.step()
    return time.perf_counter() - t0, float(loss.detach())


def _time(policy, opt, batch, repeat: int) -> float:
    return statistics.median([_step(policy, opt, batch, i)[0] for i in range(repeat + 1)][1:])


def _fp32_vs_bf16(cfg, batch, repeat: int, fused: bool = True) -> tuple[float, float, float]:
    """Median step seconds of float32 and bf16 autocast, interleaved, and the relative loss difference
    of their first step (same weights, batch, noise and timesteps)."""
    pair = []
    for _ in range(2):
        torch.manual_seed(0)
        policy = DiffusionPolicy(cfg)
        pair.append((policy, _optimizer(policy, fused)))
    t32, t16, first = [], [], None
    for i in range(repeat + 1):
        if i % 2:  # alternate which goes first, so neither always runs on a warmer cache
            b, l16 = _step(*pair[1], batch, i, torch.bfloat16)
            a, l32 = _step(*pair[0], batch, i)
        else:
            a, l32 = _step(*pair[0], batch, i)
            b, l16 = _step(*pair[1], batch, i, torch.bfloat16)
        if i:
            t32.append(a)
            t16.append(b)
        else:
            first = abs(l16 - l32) / abs(l32)
    return statistics.median(t32), statistics.median(t16), first


def _config(model: str) -> ModelConfig:
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ModelConfig), {"name": model}))


def _settings_child(trainer_settings: bool, model: str, windows: int, k: int, repeat: int) -> tuple[float, float]:
    """In a fresh process: median float32 and bf16 step seconds, in the trainer's settings (fused AdamW,
    freed memory reused) or in the baseline's (per-parameter AdamW, glibc's default allocator)."""
    if trainer_settings:
        reuse_freed_memory()
    torch.manual_seed(0)
    cfg = _config(model)
    t32, t16, _ = _fp32_vs_bf16(cfg, _segments(DiffusionPolicy(cfg), windows // k, k), repeat, fused=trainer_settings)
    return t32, t16


def _settings_ab(model: str, windows: int, k: int, repeat: int, rounds: int = 2) -> dict:
    """Baseline and trainer settings, each in ``rounds`` fresh processes, alternated."""
    times = {False: [], True: []}
    ctx = mp.get_context("spawn")
    for _ in range(rounds):
        for setting in (False, True):
            with ctx.Pool(1) as pool:
                times[setting].append(pool.apply(_settings_child, (setting, model, windows, k, repeat)))
    out = {}
    for setting, name in ((False, "before"), (True, "after")):
        t32, t16 = (statistics.median(x) for x in zip(*times[setting], strict=True))
        out |= {f"{name}_fp32_windows_per_s": round(windows / t32, 1),
                f"{name}_bf16_windows_per_s": round(windows / t16, 1)}
    out["after_over_before_bf16"] = round(out["after_bf16_windows_per_s"] / out["before_bf16_windows_per_s"], 2)
    return out


def run(repeat: int = 5, seed: int = 0, model: str = "small", windows: int = 32, k: int = 16) -> dict:
    reuse_freed_memory()  # the trainer's settings (train.reuse_memory, fused AdamW) throughout
    torch.manual_seed(seed)
    cfg = _config(model)
    policy = DiffusionPolicy(cfg)
    opt = _optimizer(policy)
    shared = _segments(policy, windows // k, k)
    naive = naive_windows(shared, cfg.window)
    repeat = max(2, min(repeat, 5))
    t_shared = _time(policy, opt, shared, repeat)
    t_naive = _time(policy, opt, naive, max(2, repeat // 2))
    t32, t16, rel = _fp32_vs_bf16(cfg, shared, 2 * repeat)  # interleaved pairs: twice the repetitions
    return {
        "model": f"{model} ({sum(p.numel() for p in policy.parameters()) / 1e6:.2f} M parameters)",
        "windows_per_step": windows, "segment_windows": k,
        "encoder_passes_shared": (windows // k) * (cfg.window - 1 + k), "encoder_passes_naive": windows * cfg.window,
        "windows_per_s": round(windows / t_shared, 1),
        "naive_windows_per_s": round(windows / t_naive, 1),
        "speedup": round(t_naive / t_shared, 1),
        "fp32_windows_per_s": round(windows / t32, 1),
        "bf16_windows_per_s": round(windows / t16, 1),
        "bf16_speedup": round(t32 / t16, 2),
        "bf16_loss_rel_diff": float(f"{rel:.1e}"),
        **_settings_ab(model, windows, k, 2 * repeat),
        "native_bf16": native_bf16(torch.device("cpu")),
        "threads": torch.get_num_threads(),
    }
