"""One planning step at batch 1: encode the new observation, GRU over the cached 33-step window of
features, full denoising (DDIM-10 and DDPM-100), for ``model=small`` and ``model=paper``."""

from __future__ import annotations

import statistics
import time

import torch
from omegaconf import OmegaConf

from caveat.config import ModelConfig
from caveat.models.policy import DiffusionPolicy

PAPER = dict(name="paper", point_hidden=[64, 128, 256], point_dim=512, image_channels=[32, 64, 128], image_dim=512,
             pose_dim=128, z_dim=512, h_dim=512, unet_dims=[256, 512, 1024])


@torch.inference_mode()
def plan_step(policy: DiffusionPolicy, cache: torch.Tensor, obs: dict, sampler: str, steps: int) -> torch.Tensor:
    z = policy.encode(obs["points"], obs["image"], obs["pose"])  # (1, z)
    cache = torch.cat([cache[:, 1:], z[:, None]], dim=1)  # the rolling 33-step feature window
    return policy.sample_from_state(policy.state(cache), sampler=sampler, steps=steps)


def _median_ms(fn, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def run(repeat: int = 20, seed: int = 0) -> dict:
    torch.manual_seed(seed)
    out = {"threads": torch.get_num_threads()}
    obs = {"points": torch.randn(1, 1024, 3) * 3, "image": torch.randint(0, 255, (1, 100, 160), dtype=torch.uint8),
           "pose": torch.randn(1, 7)}
    for name, over in (("small", {"name": "small"}), ("paper", PAPER)):
        cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ModelConfig), over))
        policy = DiffusionPolicy(cfg).optimize_for_inference()
        cache = torch.zeros(1, cfg.window, cfg.z_dim)
        out[f"{name}_parameters_m"] = round(sum(p.numel() for p in policy.parameters()) / 1e6, 2)
        out[f"{name}_ddim10_ms_median"] = round(_median_ms(lambda p=policy, c=cache: plan_step(p, c, obs, "ddim", 10),
                                                           repeat), 2)
        out[f"{name}_ddpm100_ms_median"] = round(_median_ms(lambda p=policy, c=cache: plan_step(p, c, obs, "ddpm", 100),
                                                            max(3, repeat // 4)), 2)
    out["ddim10_ms_median"] = out["small_ddim10_ms_median"]
    out["ddpm100_ms_median"] = out["small_ddpm100_ms_median"]
    return out
