import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from caveat.data.dataset import SegmentDataset, collate, list_episodes
from caveat.data.format import DemoFormatError
from caveat.train.checkpoint import CheckpointError, load_checkpoint
from caveat.train.sources import load_policy
from caveat.train.trainer import Trainer, ema_decay, latest_run, train
from tests.train.fixtures import tiny_run, train_until_crash, write_synthetic

ROOT = Path(__file__).resolve().parents[2]  # the repository, wherever pytest runs from
GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return write_synthetic(tmp_path_factory.mktemp("demo") / "synthetic.h5")


def test_quick_run_logs_checkpoints_and_reloads(demo, tmp_path):
    run = train(tiny_run([str(demo)], str(tmp_path / "runs")))
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    keys = set().union(*rows)
    assert {"train/loss", "train/lr", "train/ema_decay", "val/loss", "val/sample_error_m", "val/first_waypoint_error_m",
            "val/first_waypoint_hover_error_m"} <= keys
    assert (run / "config.yaml").is_file() and list((run / "tb").glob("events.*"))
    assert (run / "checkpoints" / "last").read_text() == "step_00000006.pt"
    ckpt = load_checkpoint(run)
    assert ckpt["step"] == 6 and set(ckpt) >= {"model", "ema", "optimizer", "scheduler", "config", "shapes",
                                              "normalizer", "rng"}
    policy = load_policy(run)  # rebuilt from the checkpoint alone
    assert policy.checkpoint["weights"] == "ema"
    torch.testing.assert_close(policy.normalizer.low, torch.tensor(ckpt["normalizer"]["low"]))
    ds = SegmentDataset(list_episodes([str(demo)]), k=2)
    batch = collate([ds[0]])
    h = policy.condition(batch)
    a = policy.sample_from_state(h, init=torch.zeros(h.shape[0], 8, 4))
    b = load_policy(ckpt["path"]).sample_from_state(h, init=torch.zeros(h.shape[0], 8, 4))
    torch.testing.assert_close(a, b)
    assert (tmp_path / "runs" / "latest").read_text() == run.name


@pytest.mark.slow
def test_overfits_a_tiny_dataset(tmp_path):
    """Loss drops >= 10x and DDIM-10 samples (EMA weights) reproduce the training plans within 0.1 in
    normalized units, averaged over windows and four sampling seeds."""
    demo = write_synthetic(tmp_path / "one.h5", lengths=(12,))
    # 1400 steps at lr 3e-3 (sample error 0.065 on a 2-core Cascade Lake) where 2000 at 1e-3 took 43 % longer
    c = tiny_run([str(demo)], str(tmp_path / "runs"), max_steps=1400, lr=3e-3, warmup_steps=20, batch=20,
                 segment_windows=5, val_every=10**6, ckpt_every=10**6, log_every=10**6, val_fraction=0.0,
                 epochs=1e6)
    c.model.unet_dims, c.model.z_dim, c.model.h_dim = [64, 128], 64, 64
    trainer = Trainer(c)
    ds = trainer.train_ds
    batch = collate([ds[i] for i in range(len(ds))])

    def mean_loss(policy):
        with torch.no_grad():
            return np.mean([float(policy.loss(batch, generator=torch.Generator().manual_seed(s))) for s in range(5)])

    before = mean_loss(trainer.policy)
    trainer.run()
    policy = trainer.ema.module.eval()
    assert mean_loss(policy) < before / 10
    valid = batch["window_valid"].reshape(-1)
    h = policy.condition(batch)[valid]
    truth = policy.normalizer.normalize(batch["actions"].reshape(-1, 8, 4)[valid])
    errors = [float((policy.normalizer.normalize(policy.sample_from_state(
        h, steps=10, generator=torch.Generator().manual_seed(s))) - truth).abs().mean()) for s in range(4)]
    assert np.mean(errors) < 0.1, errors


def test_resume_after_a_crash_ends_with_the_uninterrupted_weights(demo, tmp_path, monkeypatch):
    straight = train(tiny_run([str(demo)], str(tmp_path / "a")))
    c = tiny_run([str(demo)], str(tmp_path / "b"))
    train_until_crash(c, 4, monkeypatch)
    assert load_checkpoint(latest_run(tmp_path / "b"))["step"] == 3
    c.resume = True
    resumed = train(c)
    a, b = load_checkpoint(straight), load_checkpoint(resumed)
    for key in ("model", "ema"):
        for name, v in a[key].items():
            torch.testing.assert_close(b[key][name], v, atol=0, rtol=0)


def test_a_run_ending_episodes_at_coverage_trains_on_the_cut_and_resumes_only_so(demo, tmp_path):
    """train.end_at_coverage reaches the trainer: its windows and data fingerprint are the cut episodes'
    (the synthetic coverage rises to 90 %), and a resume without the setting is refused by name."""
    c = tiny_run([str(demo)], str(tmp_path / "r"), end_at_coverage=50.0)
    trainer = Trainer(c)
    cut = sum(e.length for e in list_episodes([str(demo)], 50.0))
    assert cut < sum(e.length for e in list_episodes([str(demo)]))
    assert trainer.fingerprint[str(demo)]["steps"] == cut
    assert trainer.train_ds.num_windows + trainer.val_ds.num_windows == cut - 3 * (c.model.horizon - 1)
    run = trainer.run()
    other = tiny_run([str(demo)], str(tmp_path / "r"))
    other.resume = True
    with pytest.raises(CheckpointError, match="end_at_coverage"):
        train(other)
    assert run.exists()


def test_clear_errors(demo, tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="no demo files"):
        train(tiny_run([str(tmp_path / "empty")], str(tmp_path / "r")) if (tmp_path / "empty").mkdir() is None
              else None)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"junk")
    with pytest.raises(DemoFormatError):
        train(tiny_run([str(junk)], str(tmp_path / "r")))
    run = train(tiny_run([str(demo)], str(tmp_path / "r2")))
    other = tiny_run([str(demo)], str(tmp_path / "r2"), lr=1e-3)
    other.resume = True
    with pytest.raises(CheckpointError, match="train.lr"):
        train(other)
    ckpt = load_checkpoint(run)
    ckpt["ema"]["unet.final.1.weight"] = torch.zeros(3, 3)
    bad = tmp_path / "bad.pt"
    torch.save({k: v for k, v in ckpt.items() if k != "path"}, bad)
    with pytest.raises(CheckpointError, match="does not match"):
        load_policy(bad)
    from caveat.models.policy import DiffusionPolicy

    monkeypatch.setattr(DiffusionPolicy, "loss", lambda self, batch, generator=None: torch.tensor(float("nan"),
                                                                                                 requires_grad=True))
    with pytest.raises(FloatingPointError, match="at step 0"):
        train(tiny_run([str(demo)], str(tmp_path / "r3")))


def test_sensor_shapes_are_recorded_checked_and_enforced(demo, tmp_path):
    from caveat.data.format import write_file
    from caveat.inference.receding_horizon import RecedingHorizonPlanner
    from tests.train.fixtures import synthetic_episode

    other = tmp_path / "other.h5"
    ep = synthetic_episode(12, 7, hw=(30, 40))
    write_file(other, {0: lambda: ep}, {"env_family": "synthetic", "config": ""})
    with pytest.raises(DemoFormatError, match="disagree on observation shapes"):
        train(tiny_run([str(demo), str(other)], str(tmp_path / "r")))
    run = train(tiny_run([str(demo)], str(tmp_path / "r2")))
    assert load_checkpoint(run)["data"]["image_shape"] == [24, 32]
    planner = RecedingHorizonPlanner(load_policy(run))
    obs = {"points": np.zeros((64, 3), np.float32), "image": np.zeros((30, 40), np.uint8),
           "pose": np.array([0, 0, 1, 1, 0, 0, 0], np.float32)}
    with pytest.raises(ValueError, match="trained on"):
        planner.act(obs)
    obs["image"] = np.zeros((24, 32), np.uint8)
    obs["points"][3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        planner.act(obs)
    obs["points"][3, 1] = 0.0
    assert planner.act(obs).shape == (8, 4)


def test_ema_decay_schedule():
    assert ema_decay(0, 0.75, 1.0, 0.9999) == 0.0
    assert 0.998 < ema_decay(10_000, 0.75, 1.0, 0.9999) < 0.9991
    assert ema_decay(10**9, 0.75, 1.0, 0.9999) == 0.9999


def test_fused_optimiser_and_ema_match_their_per_parameter_references():
    from types import SimpleNamespace

    from caveat.train.trainer import make_ema, make_optimizer

    t = SimpleNamespace(lr=1e-2, betas=(0.9, 0.999), eps=1e-8, weight_decay=1e-2, ema_power=0.75,
                        ema_inv_gamma=1.0, ema_max=0.9999)
    torch.manual_seed(0)
    nets = [torch.nn.Sequential(torch.nn.Linear(5, 7), torch.nn.LayerNorm(7), torch.nn.Linear(7, 2)) for _ in range(2)]
    nets[1].load_state_dict(nets[0].state_dict())
    fused = make_optimizer(nets[0].parameters(), t, "cpu")
    plain = torch.optim.AdamW(nets[1].parameters(), lr=t.lr, betas=t.betas, eps=t.eps, weight_decay=t.weight_decay,
                              foreach=False, fused=False)
    assert fused.defaults["fused"]
    ema = make_ema(nets[0], t)
    reference = {}
    x = torch.randn(16, 5)
    for n in range(1, 6):
        for net, opt in zip(nets, (fused, plain), strict=True):
            opt.zero_grad()
            net(x).square().sum().backward()
            opt.step()
        ema.update_parameters(nets[0])  # the first update copies; update n averages with n - 1 before it
        d = ema_decay(n - 1, t.ema_power, t.ema_inv_gamma, t.ema_max)
        reference = {k: d * reference.get(k, 0) + (1 - d) * v for k, v in nets[0].state_dict().items()}
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for k, v in ema.module.state_dict().items():
        torch.testing.assert_close(v, reference[k], rtol=1e-5, atol=1e-6)
    assert not torch.equal(ema.module[0].weight, nets[0][0].weight)  # it averages, it does not copy


def free_loopback_port() -> int:
    """A port free on 127.0.0.1 now (so two runs of this test, on two workers, never share one)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_two_process_ddp_step(demo, tmp_path):
    script = tmp_path / "ddp_train.py"
    script.write_text("from tests.train.fixtures import tiny_run\n"
                      "from caveat.train.trainer import train\n"
                      f"train(tiny_run([{str(demo)!r}], {str(tmp_path / 'ddp')!r}, max_steps=4, ckpt_every=4, "
                      "val_every=4))\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # the script imports the test fixtures
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={free_loopback_port()}", str(script)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "2 processes" in out.stdout
    ckpt = load_checkpoint(latest_run(tmp_path / "ddp"))
    assert ckpt["step"] == 4 and all(torch.isfinite(v).all() for v in ckpt["model"].values())


def test_training_augments_camera_images_on_the_fly_and_reproducibly(demo, tmp_path, monkeypatch):
    from caveat.models.policy import DiffusionPolicy

    seen = []
    real = DiffusionPolicy.loss

    def spy(self, batch, generator=None, **kw):
        if self.training:
            seen.append(batch["image"].clone())
        return real(self, batch, generator, **kw)

    monkeypatch.setattr(DiffusionPolicy, "loss", spy)
    runs = {}
    for name, enabled in (("plain", False), ("aug", True), ("aug2", True)):
        seen.clear()
        c = tiny_run([str(demo)], str(tmp_path / name), max_steps=2, val_every=10**6)
        c.train.augment.enabled = enabled
        c.train.augment.gaussian_blur.p = 1.0
        train(c)
        runs[name] = [s.clone() for s in seen]
    assert len(runs["plain"]) == 2
    for a, b, c in zip(runs["plain"], runs["aug"], runs["aug2"], strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype == torch.uint8
        assert not torch.equal(a, b) and torch.equal(b, c)  # augmented, and the same on a rerun


@pytest.mark.slow  # over 8 s on a 2-core EPYC: make test runs it, make test-fast does not
def test_bf16_autocast_matches_float32_and_trains(demo, tmp_path):
    """``train.precision=bf16``: the first step's loss matches float32's from the same weights and batch
    (bf16 keeps 8 bits of mantissa), the weights stay float32, and a short run lowers the loss."""
    losses = {}
    for precision in ("fp32", "bf16"):
        trainer = Trainer(tiny_run([str(demo)], str(tmp_path / precision), precision=precision, max_steps=80,
                                   lr=1e-3, warmup_steps=2, val_every=10**6, ckpt_every=10**6))
        assert trainer.precision == precision and (trainer.autocast_dtype is None) == (precision == "fp32")
        batch = collate([trainer.train_ds[i] for i in range(4)])
        losses[precision] = [trainer.train_step(batch, step) for step in range(80)]
        assert all(p.dtype == torch.float32 for p in trainer.policy.parameters())
    assert losses["bf16"][0] == pytest.approx(losses["fp32"][0], rel=2e-2)
    first, last = (np.mean(losses["bf16"][:10]), np.mean(losses["bf16"][-10:]))
    assert last < 0.85 * first
    assert last == pytest.approx(np.mean(losses["fp32"][-10:]), rel=0.15)
    with pytest.raises(Exception, match="train.precision must be fp32, bf16 or auto"):
        tiny_run([str(demo)], str(tmp_path / "bad"), precision="fp16")


@pytest.mark.parametrize("native", [False, True])
def test_bf16_on_a_cpu_without_native_bfloat16_says_it_is_slower(demo, tmp_path, monkeypatch, capsys, native):
    """Emulated bf16 autocast runs at about 0.6x float32 (docs/benchmarks.md): an explicit
    ``train.precision=bf16`` says so where the CPU lacks AMX and AVX512-BF16, and trains in bf16 as asked."""
    import caveat.train.trainer as trainer_mod

    monkeypatch.setattr(trainer_mod, "native_bf16", lambda device: native)
    trainer = Trainer(tiny_run([str(demo)], str(tmp_path / "run"), precision="bf16", max_steps=1,
                               val_every=10**6, ckpt_every=10**6))
    trainer.run()
    err = capsys.readouterr().err
    assert trainer.precision == "bf16"
    assert ("without native bfloat16" in err and "train.precision=auto" in err) == (not native)


def test_resume_compares_the_precision_as_resolved(demo, tmp_path, monkeypatch):
    """A checkpoint from before ``train.precision``, ``train.reuse_memory`` and ``model.trail`` existed (no
    keys: it trained in float32, without a trail) resumes under the defaults; resuming it in bf16 is
    refused by name."""
    c = tiny_run([str(demo)], str(tmp_path / "r"))
    train_until_crash(c, 4, monkeypatch)
    ckpt = load_checkpoint(latest_run(tmp_path / "r"))
    assert ckpt["precision"] == "fp32"
    old = {k: v for k, v in ckpt.items() if k not in ("precision", "path")}
    old["config"]["train"].pop("precision")
    old["config"]["train"].pop("reuse_memory")  # nor train.reuse_memory, which may change on resume
    for k in ("trail", "trail_stride", "trail_hidden"):  # nor the trail: it trained without one
        old["config"]["model"].pop(k)
    old["config"]["train"].pop("trail_lr_scale")
    old["config"]["train"].pop("trail_dropout")
    torch.save(old, ckpt["path"])
    bf16 = tiny_run([str(demo)], str(tmp_path / "r"), precision="bf16")
    bf16.resume = True
    with pytest.raises(CheckpointError, match="trained in fp32, and train.precision=bf16 is bf16"):
        train(bf16)
    c.resume = True
    assert load_checkpoint(train(c))["step"] == 6


def test_reuse_freed_memory_applies_on_glibc_only():
    from caveat.common.runtime import reuse_freed_memory

    assert reuse_freed_memory() == GLIBC


@pytest.mark.skipif(not GLIBC, reason=f"glibc's malloc only (mallopt); this is {platform.system()} "
                                      f"{platform.libc_ver()[0] or 'without glibc'}")
def test_reuse_freed_memory_keeps_large_blocks_for_the_next_allocation():
    import resource

    from caveat.common.runtime import reuse_freed_memory

    assert reuse_freed_memory()

    def faults_of_cycles(n: int) -> int:  # 40 MB written, freed, allocated again (glibc maps anything
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt  # above 32 MiB afresh by default)
        for _ in range(n):
            x = torch.ones(10_000_000)
            assert float(x[-1]) == 1.0
            del x
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

    faults_of_cycles(20)  # the heap first grows to hold the blocks (aligned allocations leave gaps)
    # an mmap per block faults its 9,766 pages every time (195 k); the tuned heap faults next to none, and a
    # quarter of the failure mode leaves room for the pages other threads touch on a loaded machine
    assert faults_of_cycles(20) < 0.25 * 20 * 9766


def test_init_from_starts_from_the_sources_weights_and_refuses_another_model(demo, tmp_path, capsys):
    from caveat.errors import ConfigError

    source = train(tiny_run([str(demo)], str(tmp_path / "runs")))
    ema = load_checkpoint(source)["ema"]
    longer = tiny_run([str(demo)], str(tmp_path / "runs"), seed=3)
    longer.init_from, longer.model.window = str(source), 9  # the window is free: the GRU runs over any length
    trainer = Trainer(longer)
    assert "model.window 33 -> 9" in capsys.readouterr().out
    state = trainer.policy.state_dict()
    assert set(state) == set(ema)
    for k, v in ema.items():
        torch.testing.assert_close(state[k], v, msg=k)
    batch = collate([trainer.train_ds[0]])
    assert batch["points"].shape[1] == 9 - 1 + 4  # segments now carry the longer history
    assert torch.isfinite(trainer.policy.loss(batch, generator=torch.Generator().manual_seed(0)))
    wider = tiny_run([str(demo)], str(tmp_path / "runs"))
    wider.init_from, wider.model.z_dim = str(source), 48
    with pytest.raises(ConfigError, match=r"differs from model=tiny in \['z_dim'\]"):
        Trainer(wider)
    # a trail may be gained: its encoder starts at zero output, so the fine-tune starts at the source's plans
    trailed = tiny_run([str(demo)], str(tmp_path / "runs"), seed=4)
    trailed.init_from, trailed.model.trail, trailed.model.trail_stride = str(source), 5, 2
    gained = Trainer(trailed)
    assert "model.trail 0 -> 5 (every 2 steps" in capsys.readouterr().out
    state = gained.policy.state_dict()
    assert {k for k in state if k not in ema} == {k for k in state if k.startswith("trail_encoder.")} != set()
    for k, v in ema.items():
        torch.testing.assert_close(state[k], v, msg=k)
    assert not state["trail_encoder.proj.weight"].any() and not state["trail_encoder.proj.bias"].any()
    batch = collate([gained.train_ds[0]])
    assert batch["trail"].shape == (1, 4, 5, 4)
    plain = Trainer(tiny_run([str(demo)], str(tmp_path / "runs"), seed=5))
    plain.policy.load_state_dict(ema)
    torch.testing.assert_close(gained.policy.condition(batch),
                               plain.policy.condition({k: v for k, v in batch.items() if not k.startswith("trail")}))


def test_a_trail_run_trains_resumes_and_its_trail_is_not_dropped(demo, tmp_path, monkeypatch):
    from caveat.errors import ConfigError

    c = tiny_run([str(demo)], str(tmp_path / "r"), trail_lr_scale=10.0)
    c.model.trail, c.model.trail_stride = 5, 2
    first = Trainer(c)  # the trail encoder learns at 10 x lr, the schedule scaling both
    groups = first.opt.param_groups
    assert len(groups) == 2 and groups[1]["initial_lr"] == pytest.approx(10 * groups[0]["initial_lr"])
    assert groups[0]["initial_lr"] == c.train.lr > 0
    trail_params = sum(p.numel() for p in first.policy.trail_encoder.parameters())
    assert sum(p.numel() for p in groups[1]["params"]) == trail_params
    train_until_crash(c, 4, monkeypatch)
    c.resume = True
    run = train(c)
    ckpt = load_checkpoint(run)
    assert ckpt["step"] == 6 and ckpt["config"]["model"]["trail"] == 5
    assert ckpt["ema"]["trail_encoder.proj.weight"].abs().sum() > 0  # trained: the zero start has moved
    policy = load_policy(run)
    assert policy.trail_encoder is not None and policy.cfg.trail_stride == 2
    plain = tiny_run([str(demo)], str(tmp_path / "p"))
    plain.init_from = str(run)
    with pytest.raises(ConfigError, match=r"differs from model=tiny in \['trail', 'trail_stride'\]"):
        Trainer(plain)
    other = tiny_run([str(demo)], str(tmp_path / "p"))
    other.init_from, other.model.trail, other.model.trail_stride = str(run), 5, 3
    with pytest.raises(ConfigError, match=r"in \['trail_stride'\]"):
        Trainer(other)


def test_trail_dropout_masks_whole_windows_reproducibly_and_resumes(demo, tmp_path, monkeypatch):
    """``train.trail_dropout``: a training window's trail is either kept as the dataset built it or
    emptied whole (zero and invalid, as at an episode's first step), about p of them, the same draws on
    a rerun and after a resume; validation reads every trail; a policy without a trail refuses it."""
    from omegaconf import OmegaConf

    from caveat.config import TrainRunConfig
    from caveat.errors import ConfigError
    from caveat.models.policy import DiffusionPolicy

    seen = []
    real = DiffusionPolicy.loss

    def spy(self, batch, generator=None, **kw):
        seen.append((self.training, batch["trail"].clone(), batch["trail_valid"].clone()))
        return real(self, batch, generator, **kw)

    def run(name, p, **kw):
        c = tiny_run([str(demo)], str(tmp_path / name), **kw)
        c.model.trail, c.model.trail_stride, c.train.trail_dropout = 5, 2, p
        return c

    monkeypatch.setattr(DiffusionPolicy, "loss", spy)
    draws, checks = {}, {}
    for name, p in (("kept", 0.0), ("half", 0.5), ("half2", 0.5), ("all", 1.0)):
        seen.clear()
        train(run(name, p, max_steps=4, val_every=2))
        draws[name] = [(t, v) for training, t, v in seen if training]
        checks[name] = [(t, v) for training, t, v in seen if not training]
    assert len(checks["kept"]) >= 2 and any(v.any() for _, v in checks["kept"])
    for name in ("half", "all"):  # validation reads every trail: the same as the undropped run's
        for (a, va), (b, vb) in zip(checks[name], checks["kept"], strict=True):
            assert torch.equal(a, b) and torch.equal(va, vb)
    share, patterns = {}, {}
    for name, steps in draws.items():  # the same batches in every run (the sampler is seeded alike)
        assert len(steps) == 4
        dropped = []
        for (t, v), (t0, v0) in zip(steps, draws["kept"], strict=True):
            same = (t == t0).all((-2, -1)) & (v == v0).all(-1)  # (S, K) windows as the dataset built them
            empty = (t == 0).all((-2, -1)) & ~v.any(-1)
            assert torch.all(same | empty)  # each window kept as built or emptied whole
            dropped.append(~same | (empty & ~v0.any(-1)))
            patterns.setdefault(name, []).append((~same, v0.any(-1)))  # the draws where a trail was there
        share[name] = sum(int(d.sum()) for d in dropped) / sum(d.numel() for d in dropped)
    empty_at_start = share["kept"]  # windows with nothing to read (an episode's start, padding)
    assert share["all"] == 1.0 and empty_at_start < 0.3
    assert empty_at_start + 0.2 < share["half"] < 0.8
    (first, had), *later = patterns["half"]
    assert any(not torch.equal(first[had & h], d[had & h]) for d, h in later)  # drawn anew at every step
    for (a, va), (b, vb) in zip(draws["half"], draws["half2"], strict=True):
        assert torch.equal(a, b) and torch.equal(va, vb)  # seeded by (seed, step, rank)
    monkeypatch.setattr(DiffusionPolicy, "loss", real)
    straight = load_checkpoint(train(run("a", 0.5)))
    c = run("b", 0.5)
    train_until_crash(c, 4, monkeypatch)
    c.resume = True
    resumed = load_checkpoint(train(c))
    for name, v in straight["ema"].items():
        torch.testing.assert_close(resumed["ema"][name], v, atol=0, rtol=0)
    for bad in ({"train": {"trail_dropout": 1.5}}, {"train": {"trail_dropout": float("nan")}},
                {"train": {"trail_dropout": 0.5}, "model": {"trail": 0}}):
        with pytest.raises(ConfigError, match="trail_dropout"):
            OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainRunConfig), bad))
