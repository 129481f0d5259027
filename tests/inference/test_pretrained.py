"""Shipped, self-describing policies: a tiny run exported and loaded back gives the same plans, bad
folders are refused by name, the shipped caveat-small loads without pickle and reproduces its stored
reference plans, and evaluation falls back to it when no run exists."""

import json
import shutil

import numpy as np
import pytest
import torch

from caveat.errors import CheckpointError
from caveat.inference.pretrained import META, WEIGHTS, export_policy, load_reference, reference_plans
from caveat.train.sources import POLICY_DIR, load_policy, policy_folder, shipped
from tests.train.fixtures import tiny_run, write_synthetic


@pytest.fixture(scope="module")
def tiny_export(tmp_path_factory):
    from caveat.train.trainer import train

    root = tmp_path_factory.mktemp("pretrained")
    data = write_synthetic(root / "demo.h5")
    run = train(tiny_run([str(data)], str(root / "runs")))
    return run, export_policy(run, root / "tiny-policy", card="# tiny\n")


def test_export_round_trip_gives_the_checkpoints_plans(tiny_export):
    run, folder = tiny_export
    assert sorted(p.name for p in folder.iterdir()) == sorted(["README.md", META, WEIGHTS, "reference.npz"])
    from_ckpt, from_folder = load_policy(run), load_policy(folder)
    for (k, a), (k2, b) in zip(from_ckpt.state_dict().items(), from_folder.state_dict().items(), strict=True):
        assert k == k2 and torch.equal(a, b), k
    obs, plans = load_reference(folder)
    assert plans.shape == (3, from_folder.cfg.horizon, 4) and np.all(np.isfinite(plans))
    np.testing.assert_allclose(reference_plans(from_ckpt, obs), plans, atol=1e-5)
    # the plans depend on the observations (not a constant output)
    assert np.abs(plans[0] - plans[2]).max() > 1e-3


def test_one_load_policy_takes_a_name_a_folder_a_run_its_checkpoints_a_runs_dir_and_a_file(tiny_export):
    """caveat.load_policy (= caveat.train.load_policy, caveat/train/sources.py) resolves every source kind
    to the same weights; the shipped name loads the shipped folder. Mutation caught: a second loader that
    does not know shipped names (as caveat.train.load_policy did) fails the name case."""
    import caveat
    import caveat.train
    from caveat.train.checkpoint import checkpoint_dir, resolve
    from caveat.train.sources import locate

    assert caveat.load_policy is caveat.train.load_policy is load_policy
    run, folder = tiny_export
    file = resolve(run)
    assert file.name.startswith("step_") and file.suffix == ".pt"
    sources = {"run": run, "checkpoints folder": checkpoint_dir(run), "runs dir": run.parent, "file": file}
    assert {k: locate(v).kind for k, v in sources.items()} == dict.fromkeys(sources, "checkpoint")
    reference = load_policy(folder).state_dict()
    for kind, source in sources.items():
        got = caveat.load_policy(source)
        assert got.checkpoint["path"] == str(file), kind
        assert all(torch.equal(reference[k], v) for k, v in got.state_dict().items()), kind
    by_name = caveat.load_policy("caveat-small")
    assert locate("caveat-small") == type(locate(folder))("folder", POLICY_DIR / "caveat-small")
    assert by_name.checkpoint["path"] == str(POLICY_DIR / "caveat-small")
    with pytest.raises(CheckpointError, match=r"no policy 'caveat-large'.*shipped: .*caveat-small"):
        caveat.load_policy("caveat-large")


def test_damaged_or_foreign_policy_folders_are_refused_by_name(tiny_export, tmp_path):
    _, folder = tiny_export
    bad = tmp_path / "bad"
    shutil.copytree(folder, bad)
    raw = (bad / WEIGHTS).read_bytes()
    (bad / WEIGHTS).write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_policy(bad)
    shutil.copy(folder / WEIGHTS, bad / WEIGHTS)
    meta = json.loads((bad / META).read_text())
    meta["model"]["z_dim"] = 8
    (bad / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="does not match the model"):
        load_policy(bad)
    meta["format"] = "something-else/9"
    (bad / META).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="format"):
        load_policy(bad)
    with pytest.raises(CheckpointError, match="not a shipped policy"):
        load_policy("caveat-huge")


def test_the_shipped_policy_loads_without_pickle_and_reproduces_its_reference_plans():
    assert "caveat-small" in shipped()
    folder = policy_folder("caveat-small")
    assert folder == POLICY_DIR / "caveat-small"
    size = sum(p.stat().st_size for p in folder.iterdir())
    assert size <= 15e6
    assert (folder / "README.md").read_text().count("\n") > 20  # a model card, not a stub
    from safetensors.torch import load_file

    state = load_file(str(folder / WEIGHTS))  # plain tensors, no code
    assert all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point())
    policy = load_policy("caveat-small")
    meta = json.loads((folder / META).read_text())
    assert policy.checkpoint["data"]["image_shape"] == meta["data"]["image_shape"]
    obs, plans = load_reference(folder)
    # float32 sums in another order (another CPU) move plans by far less than a centimetre
    np.testing.assert_allclose(reference_plans(policy, obs), plans, atol=5e-3)


def test_eval_uses_the_shipped_policy_when_no_run_exists(tmp_path):
    from omegaconf import OmegaConf

    from caveat.config import EvalConfig
    from caveat.eval.run import resolve_checkpoint

    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig), {"runs_dir": str(tmp_path)}))
    assert resolve_checkpoint(c) == str(POLICY_DIR / "caveat-small")
    c.checkpoint = "caveat-small"
    assert resolve_checkpoint(c) == str(POLICY_DIR / "caveat-small")
    s = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EvalConfig),
                                            {"runs_dir": str(tmp_path), "task": "servoing"}))
    with pytest.raises(CheckpointError, match="no shipped policy for task 'servoing'"):
        resolve_checkpoint(s)
