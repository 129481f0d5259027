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


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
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


def test_a_graph_file_not_exported_with_the_manifest_is_refused(exported, tmp_path):
    """Issue 41: a denoiser.onnx copied from another export used to load (an evaluation exited 0 with plans
    1.22 m off torch's); a damaged graph or manifest gave onnxruntime's InvalidProtobuf or a JSONDecodeError."""
    import hashlib
    import json
    import shutil

    run, folder, _ = exported
    other = load_policy(run)
    with torch.no_grad():
        other.unet.final[-1].weight.add_(1e-2)
    foreign = write_graphs(export_graphs(other), tmp_path / "other")
    mixed = shutil.copytree(folder, tmp_path / "mixed")
    shutil.copy(foreign / "denoiser.onnx", mixed / "denoiser.onnx")
    with pytest.raises(CheckpointError, match=r"mixed/denoiser\.onnx is not the graph exported with manifest\.json"):
        onnx_policy(load_policy(run), mixed)

    damaged = shutil.copytree(folder, tmp_path / "damaged")  # a damaged graph that the manifest vouches for
    (damaged / "encoder.onnx").write_bytes(b"\x08\x07garbage" * 100)
    manifest = json.loads((damaged / MANIFEST).read_text())
    manifest["graphs"]["encoder.onnx"] = hashlib.sha256((damaged / "encoder.onnx").read_bytes()).hexdigest()
    (damaged / MANIFEST).write_text(json.dumps(manifest))
    with pytest.raises(CheckpointError, match=r"damaged/encoder\.onnx cannot be loaded by onnxruntime \(Invalid"):
        onnx_policy(load_policy(run), damaged)

    (damaged / MANIFEST).write_text(json.dumps(manifest)[:40])  # a torn manifest
    with pytest.raises(CheckpointError, match="manifest.json is damaged"):
        onnx_policy(load_policy(run), damaged)
    manifest.pop("graphs")  # an export by an older caveat: no SHA-256 to check the graphs by
    (damaged / MANIFEST).write_text(json.dumps({**manifest, "format": "caveat-onnx/1"}))
    with pytest.raises(CheckpointError, match="older caveat records no SHA-256"):
        onnx_policy(load_policy(run), damaged)


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_an_unwritable_or_full_export_folder_is_one_line_and_leaves_no_torn_graph(exported, tmp_path, capsys):
    """Issue 41: python -m caveat.deploy.export into a folder it cannot write gave a traceback after the
    whole export, and a full disk left a truncated encoder.onnx. Now the folder is checked first, and each
    file is written to a temporary file and renamed."""
    import resource
    import subprocess
    import sys

    from caveat.deploy.export import main

    run, folder, _ = exported
    (tmp_path / "a_file").write_text("")
    with pytest.raises(SystemExit) as e:  # a path through a file: refused before exporting
        main([str(run), "--out", str(tmp_path / "a_file" / "onnx")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.startswith(f"error: --out {tmp_path / 'a_file' / 'onnx'} cannot be written (")
    assert len(err.splitlines()) == 1

    # a full disk: the file-size limit stops the write half-way into encoder.onnx (EFBIG, as ENOSPC would)
    limit = (folder / "encoder.onnx").stat().st_size // 2
    out = tmp_path / "full"

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))

    p = subprocess.run([sys.executable, "-m", "caveat.deploy.export", str(run), "--out", str(out)],
                       capture_output=True, text=True, preexec_fn=small_files, timeout=600)
    assert p.returncode == 2 and p.stderr.startswith(f"error: cannot write {out / 'encoder.onnx'} ("), p.stderr
    assert "Traceback" not in p.stderr and list(out.iterdir()) == []  # no torn graph, no temporary file
