"""One planning step at batch 1: encode the new observation, GRU over the cached 33-step window of
features, full denoising (DDIM-10 and DDPM-100), for ``model=small`` and ``model=paper``.

Then the full receding-horizon planner step of ``caveat.inference`` (``plan_step_ms_median``: checks,
encode, GRU, DDIM-10 from the rolled previous plan, local SDF from the scan and guidance in the final
denoising steps) on real observations of ``complex_topology_test``, against the same planner that
re-encodes the whole 33-observation window at every step instead of caching features (the in-run
baseline, ``plan_step_nocache_ms_median``), and, with onnxruntime installed (the ``[deploy]`` extra),
the same step with the networks on onnxruntime (``inference.backend=onnx``, ``plan_step_onnx_ms_median``;
``plan_step_onnx_speedup`` = torch / onnx)."""

from __future__ import annotations

import statistics

import torch
from omegaconf import OmegaConf

from caveat.bench import median_seconds
from caveat.inference.receding_horizon import RecedingHorizonPlanner
from caveat.models.configuration import ModelConfig
from caveat.models.policy import DiffusionPolicy

PAPER = dict(name="paper", point_hidden=[64, 128, 256], point_dim=512, image_channels=[32, 64, 128], image_dim=512,
             pose_dim=128, z_dim=512, h_dim=512, unet_dims=[256, 512, 1024])


@torch.inference_mode()
def plan_step(policy: DiffusionPolicy, cache: torch.Tensor, obs: dict, sampler: str, steps: int) -> torch.Tensor:
    z = policy.encode(obs["points"], obs["image"], obs["pose"])  # (1, z)
    cache = torch.cat([cache[:, 1:], z[:, None]], dim=1)  # the rolling 33-step feature window
    return policy.sample_from_state(policy.state(cache), sampler=sampler, steps=steps, pose=obs["pose"])


def _scheduler_steps(ddpm) -> None:
    """The 100 ``DDPM.step`` calls of one DDPM plan, without the network (its share of DDPM-100)."""
    x, eps, g = torch.zeros(1, 8, 4), torch.zeros(1, 8, 4), torch.Generator().manual_seed(0)
    ddpm.set_timesteps(100)
    for t in ddpm.timesteps:
        x = ddpm.step(eps, t, x, generator=g).prev_sample


def _median_ms(fn, repeat: int) -> float:
    return 1e3 * median_seconds(fn, repeat)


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
    out["ddpm100_scheduler_only_ms_median"] = round(_median_ms(lambda: _scheduler_steps(policy.ddpm), repeat), 2)
    out["ddim10_ms_median"] = out["small_ddim10_ms_median"]
    out["ddpm100_ms_median"] = out["small_ddpm100_ms_median"]
    out.update(planner_step(repeat, seed))
    return out


def _has_onnxruntime() -> bool:
    import importlib.util

    return importlib.util.find_spec("onnxruntime") is not None


class _NoCachePlanner(RecedingHorizonPlanner):
    """The baseline: keeps raw observations and encodes all of the window at every step."""

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.raw: list[tuple] = []

    def _window_features(self, pts, img, pose):
        self.raw = (self.raw + [(pts, img, pose)])[-self.policy.cfg.window:]
        n = len(self.raw)
        z = self.policy.encode(*(torch.cat([r[k] for r in self.raw])[None] for k in range(3)))
        return torch.cat([torch.zeros(1, self.policy.cfg.window - n, z.shape[-1]), z], dim=1)


def planner_step(repeat: int, seed: int) -> dict:
    """Full planner steps on a recorded stream of observations (the first 33 fill the window)."""
    import numpy as np

    from caveat.config import sim_config
    from caveat.inference.configuration import PlannerConfig
    from caveat.inference.sdf import local_sdf
    from caveat.sim.env import CaveatEnv

    cfg = sim_config(env={"family": "complex_topology_test"})
    env = CaveatEnv(cfg)
    obs, _ = env.reset(seed=seed)
    stream, rng = [obs], np.random.default_rng(seed)
    for _ in range(7):  # a short random flight for distinct observations
        p = obs["pose"]
        obs, *_ = env.step(np.array([p[0] + rng.uniform(-0.3, 0.3), p[1] + rng.uniform(-0.3, 0.3), p[2], 0.0],
                                    np.float32))
        stream.append(obs)
    env.close()
    torch.manual_seed(seed)
    model = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ModelConfig),
                                                {"name": "small", "action_frame": "local"}))  # as model=small
    policy = DiffusionPolicy(model)
    policy.checkpoint = {"data": {"points_shape": list(stream[0]["points"].shape),  # what an ONNX export needs
                                  "image_shape": list(stream[0]["image"].shape)}}
    pc = PlannerConfig()
    out = {}
    n = max(repeat, 10)
    variants = [("plan_step", RecedingHorizonPlanner, pc), ("plan_step_nocache", _NoCachePlanner, pc)]
    if _has_onnxruntime():  # the [deploy] extra: the same planner step with the networks on onnxruntime
        variants.append(("plan_step_onnx", RecedingHorizonPlanner, PlannerConfig(backend="onnx")))
    for key, cls, c in variants:
        planner = cls(policy, c, tuple(cfg.sensors.os2.mount))
        for k in range(model.window + n):
            planner.act(stream[k % len(stream)])
        out[f"{key}_ms_median"] = round(statistics.median(planner.latency_ms[-n:]), 2)
    out["plan_step_cache_speedup"] = round(out["plan_step_nocache_ms_median"] / out["plan_step_ms_median"], 1)
    if "plan_step_onnx_ms_median" in out:
        out["plan_step_onnx_speedup"] = round(out["plan_step_ms_median"] / out["plan_step_onnx_ms_median"], 2)
    pose = np.asarray(stream[0]["pose"], float)
    out["local_sdf_ms_median"] = round(_median_ms(lambda: local_sdf(np.asarray(stream[0]["points"], float), pose,
                                                                    np.asarray(cfg.sensors.os2.mount), pc.guidance),
                                                  repeat), 2)
    return out
