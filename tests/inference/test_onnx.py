"""The ONNX backend (caveat.inference.onnx): the encoder, GRU and denoiser exported to ONNX and run by
onnxruntime give the torch planner's plans within 1e-4 m on the same observations and seeds, rolling
initialisation and SDF guidance included; an export is checked against the policy it is loaded for."""

import numpy as np
import pytest
import torch

pytest.importorskip("onnxruntime")

from caveat.config import GuidanceConfig, PlannerConfig, RollingConfig  # noqa: E402
from caveat.data.format import read_episodes  # noqa: E402
from caveat.errors import CheckpointError, ConfigError  # noqa: E402
from caveat.inference.onnx import GRAPHS, MANIFEST, export_graphs, onnx_policy, write_graphs  # noqa: E402
from caveat.inference.receding_horizon import RecedingHorizonPlanner  # noqa: E402
from caveat.train.sources import load_policy  # noqa: E402
from tests.train.fixtures import tiny_run, write_synthetic  # noqa: E402


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from caveat.train.trainer import train

    root = tmp_path_factory.mktemp("onnx")
    data = write_synthetic(root / "demo.h5")
    run = train(tiny_run([str(data)], str(root / "runs")))
    policy = load_policy(run)
    folder = write_graphs(export_graphs(policy), root / "onnx")
    return run, folder, read_episodes(data)[0]


def observations(ep, n):
    return [{"points": ep.points[t], "image": ep.image[t], "pose": ep.pose[t]} for t in range(n)]


def test_onnx_plans_equal_torch_plans(exported):
    run, folder, ep = exported
    assert sorted(p.name for p in folder.iterdir()) == sorted([*(f"{g}.onnx" for g in GRAPHS), MANIFEST])
    plans = {}
    for backend in ("torch", "onnx"):
        planner = RecedingHorizonPlanner(load_policy(run), PlannerConfig(backend=backend, onnx_dir=str(folder)))
        planner.reset(seed=3)
        plans[backend] = np.stack([planner.act(o) for o in observations(ep, 6)])
    assert plans["torch"].shape == (6, 8, 4) and np.abs(np.diff(plans["torch"], axis=0)).max() > 1e-3
    np.testing.assert_allclose(plans["onnx"], plans["torch"], atol=1e-4, rtol=0)
    for sampler in ("ddpm",):  # DDPM-100 too: every denoising step through the ONNX graph
        cfg = dict(sampler=sampler, guidance=GuidanceConfig(enabled=False), rolling=RollingConfig(enabled=False))
        a = RecedingHorizonPlanner(load_policy(run), PlannerConfig(**cfg))
        b = RecedingHorizonPlanner(load_policy(run), PlannerConfig(**cfg, backend="onnx", onnx_dir=str(folder)))
        obs = observations(ep, 2)
        np.testing.assert_allclose([b.act(o) for o in obs], [a.act(o) for o in obs], atol=1e-4, rtol=0)


def test_a_trail_policy_exports_a_fourth_graph(exported, tmp_path):
    """A policy with a trail (model.trail): trail.onnx beside the three graphs, the same plans as torch."""
    import dataclasses
    import json

    from caveat.inference.onnx import read_graphs
    from caveat.models.policy import DiffusionPolicy

    run, _, ep = exported
    base = load_policy(run)
    policy = DiffusionPolicy(dataclasses.replace(base.cfg, trail=4, trail_stride=2))
    policy.load_state_dict({**policy.state_dict(), **base.state_dict()})
    policy.checkpoint = base.checkpoint
    with torch.no_grad():
        torch.nn.init.normal_(policy.trail_encoder.proj.weight, std=0.5)  # a trail that changes the plans
    folder = write_graphs(export_graphs(policy), tmp_path / "trail")
    assert sorted(p.name for p in folder.iterdir()) == sorted([*(f"{g}.onnx" for g in (*GRAPHS, "trail")), MANIFEST])
    manifest = json.loads((folder / MANIFEST).read_text())
    assert (manifest["trail"], manifest["trail_stride"]) == (4, 2)
    plans = {}
    for name, pol in (("torch", policy), ("onnx", onnx_policy(policy, folder)), ("no trail", base)):
        planner = RecedingHorizonPlanner(pol, PlannerConfig())
        planner.reset(seed=3)
        plans[name] = np.stack([planner.act(o) for o in observations(ep, 6)])
    np.testing.assert_allclose(plans["onnx"], plans["torch"], atol=1e-4, rtol=0)
    assert np.abs(plans["torch"] - plans["no trail"]).max() > 1e-3
    (folder / "trail.onnx").unlink()
    with pytest.raises(CheckpointError, match="lacks trail.onnx"):
        read_graphs(folder, policy)


def test_an_export_is_refused_for_another_policy_and_bad_settings(exported):
    run, folder, _ = exported
    other = load_policy(run)
    with torch.no_grad():
        other.unet.final[-1].weight.add_(1e-3)
    with pytest.raises(CheckpointError, match="exported from another policy"):
        onnx_policy(other, folder)
    with pytest.raises(CheckpointError, match="not an ONNX export"):
        onnx_policy(other, folder.parent)
    with pytest.raises(ConfigError, match="backend must be torch or onnx"):
        PlannerConfig(backend="tensorrt")
    with pytest.raises(ConfigError, match="runs on the CPU"):
        PlannerConfig(backend="onnx", device="cuda")
    policy = onnx_policy(load_policy(run), folder)
    with pytest.raises(ValueError, match="batch 1"):
        policy.encode(torch.zeros(2, 64, 3), torch.zeros(2, 24, 32, dtype=torch.uint8), torch.zeros(2, 7))
