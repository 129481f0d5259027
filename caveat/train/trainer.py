"""The training loop (paper Sec. II-C), step-based and deterministic.

The batch of step s is a pure function of (seed, s): segments are drawn from a per-epoch
permutation seeded by (seed, epoch), and the diffusion noise and timesteps by (seed, s, rank). A
run killed and resumed from its last checkpoint therefore ends with the same weights as an
uninterrupted run (CPU). Under ``torchrun`` every rank takes its share of each step's segments and
DDP averages the gradients (gloo on CPU, nccl on GPU); rank 0 logs and checkpoints.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from omegaconf import OmegaConf
from torch import nn
from torch.optim.swa_utils import AveragedModel
from torch.utils.data import DataLoader, Sampler

from caveat.common.runtime import (
    native_bf16,
    progress,
    resolve_device,
    resolve_precision,
    reuse_freed_memory,
    step_seed,
)
from caveat.config import TrainRunConfig
from caveat.data.augment import augment
from caveat.data.dataset import (
    SegmentDataset,
    collate,
    data_fingerprint,
    find_demo_files,
    fingerprint_changes,
    list_episodes,
    observation_shapes,
    split_episodes,
)
from caveat.data.format import DemoFormatError
from caveat.errors import CaveatError, ConfigError, TrainingDivergedError
from caveat.models.configuration import ModelConfig
from caveat.models.policy import DiffusionPolicy, parameter_counts
from caveat.train.checkpoint import (
    CheckpointError,
    check_shapes,
    checkpoint_dir,
    load_checkpoint,
    save_checkpoint,
    state_shapes,
)
from caveat.train.configuration import TrainConfig
from caveat.train.sources import initial_weights

# the salts that give each random stream of a training step its own seed (step_seed(seed, step, rank, salt)),
# and validation's fixed stream (one per run, never a step number); changing one changes every run's draws
AUGMENT_STREAM = 0xA06  # camera augmentations (train.augment)
TRAIL_DROPOUT_STREAM = 0x7A1  # which windows lose their trail (train.trail_dropout)
VALIDATION_STREAM = 10**9  # the validation windows' diffusion noise and timesteps

# config keys that may change between a run and its resumption
# precision is compared as resolved (``auto`` is bf16 on one machine and fp32 on another), see _setup_run
RESUME_FREE = {"progress", "workers", "device", "log_every", "val_every", "ckpt_every", "keep_checkpoints",
               "precision", "reuse_memory"}
# model keys init_from may change: no weight's shape or meaning depends on them (the GRU is recurrent, so
# it runs over a window of any length)
WEIGHTLESS = ("window",)
# model keys of the trail (caveat/geometry/trail.py): a source without one (trail 0) may gain it, because
# the trail encoder starts at zero output
TRAIL_KEYS = ("trail", "trail_stride", "trail_hidden")


class StepBatches(Sampler):
    """Segment indices of steps ``start .. total - 1`` (this rank's share of each step)."""

    def __init__(self, n: int, per_step: int, seed: int, start: int, total: int, rank: int = 0, world: int = 1):
        self.n, self.per_step, self.seed, self.start, self.total = n, per_step, seed, start, total
        self.rank, self.world = rank, world
        self.steps_per_epoch = max(1, math.ceil(n / per_step))

    def indices(self, step: int) -> list[int]:
        epoch, i = divmod(step, self.steps_per_epoch)
        perm = np.random.default_rng(step_seed(self.seed, epoch)).permutation(self.n)
        ids = perm[i * self.per_step:(i + 1) * self.per_step]
        if len(ids) < self.per_step:  # the epoch's last, short step: top up from the next permutation
            ids = np.concatenate([ids, np.random.default_rng(step_seed(self.seed, epoch + 1)).permutation(self.n)[
                :self.per_step - len(ids)]])
        return ids[self.rank::self.world].tolist()

    def __iter__(self):
        for s in range(self.start, self.total):
            yield self.indices(s)

    def __len__(self) -> int:
        return self.total - self.start


class LossModule(nn.Module):
    """Wraps ``policy.loss`` as ``forward`` so that DDP can synchronise its gradients."""

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, batch, generator):
        return self.policy.loss(batch, generator=generator)


def drop_trails(batch: dict, p: float, generator: torch.Generator) -> dict:
    """``batch`` with the trail of each window masked with probability ``p`` (``train.trail_dropout``):
    its points zeroed and all invalid, as at an episode's first step (caveat.geometry.trail.trail_at).
    The draw is one per window of ``trail_valid`` (S, K, M); the other keys are passed through."""
    keep = torch.rand(batch["trail_valid"].shape[:-1], generator=generator) >= p  # (S, K)
    return {**batch, "trail": batch["trail"] * keep[..., None, None],
            "trail_valid": batch["trail_valid"] & keep[..., None]}


def ema_decay(n: int, power: float, inv_gamma: float, max_value: float) -> float:
    """diffusion_policy's EMA warm-up: decay = 1 - (1 + n / inv_gamma) ^ -power, clamped to [0, max]
    (0.999 after about 10 k updates with power 3/4, 0.9999 after 215 k)."""
    if n <= 0:
        return 0.0
    return float(min(max(1.0 - (1.0 + n / inv_gamma) ** -power, 0.0), max_value))


def make_ema(policy: DiffusionPolicy, cfg) -> AveragedModel:
    def avg(avg_ps, ps, n):  # avg <- d * avg + (1 - d) * p, as one fused update over all tensors
        d = ema_decay(int(n), cfg.ema_power, cfg.ema_inv_gamma, cfg.ema_max)
        torch._foreach_lerp_(avg_ps, ps, 1.0 - d)

    return AveragedModel(policy, multi_avg_fn=avg, use_buffers=True)


def parameter_groups(policy: DiffusionPolicy, t) -> list[dict]:
    """The optimiser's parameter groups: one at ``train.lr``; a policy with a trail puts its trail
    encoder in a second at ``train.lr * train.trail_lr_scale`` (the schedule scales both alike)."""
    trail = [p for n, p in policy.named_parameters() if n.startswith("trail_encoder.")]
    rest = [p for n, p in policy.named_parameters() if not n.startswith("trail_encoder.")]
    if not trail:
        return [{"params": rest}]
    return [{"params": rest}, {"params": trail, "lr": t.lr * t.trail_lr_scale}]


def make_optimizer(params, t, device) -> torch.optim.AdamW:
    """AdamW of ``train`` config ``t``; its fused kernel on CPU and CUDA (one pass over all parameters,
    the same update as the per-parameter loop to rounding; docs/benchmarks.md)."""
    params = list(params)
    kwargs = {"lr": t.lr, "betas": tuple(t.betas), "eps": t.eps, "weight_decay": t.weight_decay}
    if torch.device(device).type in ("cpu", "cuda"):
        try:
            return torch.optim.AdamW(params, fused=True, **kwargs)
        except RuntimeError:  # a torch without the fused kernel for this device (CPU: before 2.4)
            pass
    return torch.optim.AdamW(params, **kwargs)


def cosine_with_warmup(optimizer, warmup: int, total: int) -> torch.optim.lr_scheduler.LambdaLR:
    """Linear warm-up then half-cosine decay to zero, stepped every batch (diffusers' 'cosine')."""
    def f(step: int) -> float:
        if step < warmup:
            return step / max(1, warmup)
        return max(0.0, 0.5 * (1.0 + math.cos(math.pi * (step - warmup) / max(1, total - warmup))))

    return torch.optim.lr_scheduler.LambdaLR(optimizer, f)


def _dist() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if torch.cuda.is_available() else "gloo")
    return (dist.get_rank(), dist.get_world_size()) if world > 1 else (0, 1)


def _to(batch: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


def _plain(c: TrainRunConfig) -> dict:
    return OmegaConf.to_container(OmegaConf.structured(c), resolve=True)


def _new_run_dir(c: TrainRunConfig) -> Path:
    root = Path(c.runs_dir)
    base = f"{datetime.now():%Y%m%d-%H%M%S}_{c.model.name}_{c.train.name}"
    d, i = root / base, 1
    while d.exists():
        d, i = root / f"{base}_{i}", i + 1
    return d


def latest_run(runs_dir: str | Path) -> Path | None:
    p = Path(runs_dir) / "latest"
    if p.is_file() and (Path(runs_dir) / p.read_text().strip()).is_dir():
        return Path(runs_dir) / p.read_text().strip()
    return None


def _check_resume(c: TrainRunConfig, saved: dict, files: list[str], saved_files: list[str],
                  fingerprint: dict | None = None, saved_fingerprint: dict | None = None) -> None:
    """Refuse to resume a run whose configuration or data changed: the promise is the weights of an
    uninterrupted run, and the batches are a function of the episodes. Checkpoints older than the data
    fingerprint only get the file-list check."""
    now = _plain(c)
    # keys added since the run was written (the trail's) take their defaults, which it trained with
    saved = {**saved, "model": {**OmegaConf.to_container(OmegaConf.structured(ModelConfig)), **saved["model"]},
             "train": {**OmegaConf.to_container(OmegaConf.structured(TrainConfig)), **saved["train"]}}
    diffs = []
    for section in ("model", "train"):
        for k in sorted(set(now[section]) | set(saved[section])):
            if k not in RESUME_FREE and now[section].get(k) != saved[section].get(k):
                diffs.append(f"{section}.{k}: run {saved[section].get(k)!r}, now {now[section].get(k)!r}")
    if files != saved_files:
        diffs.append(f"data files: run {saved_files}, now {files}")
    elif saved_fingerprint is not None and fingerprint is not None:
        changed = fingerprint_changes(saved_fingerprint, fingerprint)
        if changed:
            diffs.append("data changed: " + "; ".join(changed))
    if diffs:
        raise CheckpointError("cannot resume: the configuration differs from the run's: " + "; ".join(diffs))


def _unwrapped(loader):
    """The loader's batches; a project error raised in a data-loading worker (a damaged demo file) is
    re-raised with its own message, not torch's wrapper around the worker's traceback."""
    try:
        yield from loader
    except CaveatError as e:
        text = str(e)
        if "Original Traceback" not in text:
            raise
        last = [line for line in text.strip().splitlines() if line.strip()][-1]
        raise type(e)(last.split(": ", 1)[1] if last.startswith(type(e).__name__) else last) from None


def _truncate_metrics(path: Path, step: int) -> None:
    """Drop the rows logged after ``step`` (the resumed checkpoint): they are logged again, and a row
    per step must stay unique. A torn last line (killed mid-write) is dropped too."""
    if not path.is_file():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if int(row.get("step", 0)) <= step:
            keep.append(line)
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(f"{line}\n" for line in keep))
    os.replace(tmp, path)


class Trainer:
    """One training run of the diffusion policy (docs/policy.md, "Training"): the demo files split by
    episode into training and validation windows, the policy, AdamW with a cosine schedule, the EMA,
    and the run directory with its checkpoints, metrics and TensorBoard log. ``run()`` trains from step
    ``start`` (0, or the resumed checkpoint's) to ``total``; resumption is bit-exact. Under
    ``torch.distributed`` each process trains its share of every step (DDP)."""

    def __init__(self, c: TrainRunConfig) -> None:
        self.c = c
        self.rank, self.world = _dist()
        self.device = resolve_device(c.train.device)
        self.autocast_dtype = resolve_precision(c.train.precision, self.device)  # torch.bfloat16, or None: fp32
        if c.train.reuse_memory and self.device.type == "cpu":
            reuse_freed_memory()
        self.precision = "fp32" if self.autocast_dtype is None else "bf16"
        t = c.train
        self.files = find_demo_files(c.data)
        eps = list_episodes(self.files, t.end_at_coverage)
        self.fingerprint = data_fingerprint(eps)
        self.obs_shapes = observation_shapes(eps)
        train_eps, val_eps = split_episodes(eps, t.val_fraction, t.split_seed)
        if not train_eps:
            raise DemoFormatError(f"no training episodes in {self.files}")
        m = c.model
        self.train_ds = SegmentDataset(train_eps, m.window, m.horizon, t.segment_windows, m.trail, m.trail_stride)
        self.val_ds = (SegmentDataset(val_eps, m.window, m.horizon, t.segment_windows, m.trail, m.trail_stride)
                       if val_eps else None)
        if len(self.train_ds) == 0:
            raise DemoFormatError(f"no training window: every episode is shorter than the horizon {m.horizon}")
        torch.manual_seed(t.seed)
        self.policy = DiffusionPolicy(m).to(self.device)
        self.per_step = max(1, t.batch // t.segment_windows)  # segments per step
        # train.epochs passes over the windows, or train.max_steps if that comes first
        epoch_steps = math.ceil(t.epochs * self.train_ds.num_windows / (self.per_step * t.segment_windows))
        self.total = epoch_steps if t.max_steps is None else min(t.max_steps, epoch_steps)
        self.opt = make_optimizer(parameter_groups(self.policy, t), t, self.device)
        self.sched = cosine_with_warmup(self.opt, t.warmup_steps, self.total)
        self.ema = None  # made by _setup_run: it copies the weights, so it follows the resume or the normaliser fit
        self.start = 0
        self.run_dir = self._setup_run()
        model = LossModule(self.policy)
        self.model = nn.parallel.DistributedDataParallel(model) if self.world > 1 else model

    # -- run directory, resume ---------------------------------------------------------------------
    def _setup_run(self) -> Path:
        """The run directory: the resumed run's (weights, optimizer, scheduler, EMA and RNG restored) or a
        new one (weights from ``init_from`` or a fitted normaliser, then the EMA copies them)."""
        c = self.c
        if c.resume:
            run = Path(c.run_dir) if c.run_dir else latest_run(c.runs_dir)
            if run is None:
                raise CheckpointError(f"resume=true but no run to resume in {c.runs_dir} (and no run_dir)")
            ckpt = load_checkpoint(run, map_location=self.device)
            missing = sorted({"model", "optimizer", "scheduler", "config", "data", "rng", "step"} - set(ckpt))
            if missing or "files" not in ckpt.get("data", {}):
                raise CheckpointError(f"{ckpt['path']} cannot resume a run: it lacks {missing or ['data.files']}")
            _check_resume(c, ckpt["config"], self.files, ckpt["data"]["files"], self.fingerprint,
                          ckpt["data"].get("fingerprint"))
            was = ckpt.get("precision", "fp32")  # checkpoints from before train.precision trained in float32
            if was != self.precision:
                raise CheckpointError(f"cannot resume: the run trained in {was}, and train.precision="
                                      f"{c.train.precision} is {self.precision} on {self.device}")
            check_shapes(state_shapes(self.policy.state_dict()), ckpt["model"], ckpt["path"])
            self.policy.load_state_dict(ckpt["model"])
            self.opt.load_state_dict(ckpt["optimizer"])
            self.sched.load_state_dict(ckpt["scheduler"])
            if c.train.ema:
                self.ema = make_ema(self.policy, c.train)
                self.ema.load_state_dict({**{f"module.{k}": v for k, v in ckpt["ema"].items()},
                                          "n_averaged": ckpt["ema_n_averaged"]})
            torch.set_rng_state(ckpt["rng"]["torch"])
            self.start = int(ckpt["step"])
            if self.rank == 0:
                _truncate_metrics(run / "metrics.jsonl", self.start)
            return run
        if c.init_from:
            self._init_weights(c.init_from)
        else:
            self.policy.fit_normalizer(*(torch.from_numpy(a) for a in self.train_ds.all_plans()))
        if c.train.ema:  # after the weights are final: the EMA starts as their copy
            self.ema = make_ema(self.policy, c.train)
        run = Path(c.run_dir) if c.run_dir else _new_run_dir(c)
        held = sorted(checkpoint_dir(run).glob("step_*.pt"))
        if held:
            raise ConfigError(f"run_dir {run} already holds checkpoints (up to {held[-1].name}): resume=true "
                              "continues that run; choose another run_dir for a new one")
        if self.rank == 0:
            run.mkdir(parents=True, exist_ok=True)
            (run / "metrics.jsonl").unlink(missing_ok=True)  # a run killed before its first checkpoint
            (run / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(c)))
            Path(c.runs_dir).mkdir(parents=True, exist_ok=True)
            try:
                rel = run.resolve().relative_to(Path(c.runs_dir).resolve())
                (Path(c.runs_dir) / "latest").write_text(str(rel))
            except ValueError:
                pass
        return run

    def _init_weights(self, source: str) -> None:
        """Start from ``source``'s weights and normaliser (``init_from``); its model must be this run's."""
        model_cfg, state, where = initial_weights(source)
        mine = OmegaConf.to_container(OmegaConf.structured(self.c.model))
        gains_trail = mine["trail"] > 0 and model_cfg.get("trail", 0) == 0
        no_trail = mine["trail"] == 0 and model_cfg.get("trail", 0) == 0  # its stride and widths weigh nothing
        free = ("name", *WEIGHTLESS, *(TRAIL_KEYS if gains_trail or no_trail else ()))
        differs = sorted(k for k in mine if k not in free and k in model_cfg and model_cfg[k] != mine[k])
        if differs:
            raise ConfigError(f"init_from={source}: its model differs from model={self.c.model.name} in "
                              f"{differs}; fine-tune with the model it was trained as")
        for k in WEIGHTLESS:
            if k in model_cfg and model_cfg[k] != mine[k] and self.rank == 0:
                print(f"init_from: model.{k} {model_cfg[k]} -> {mine[k]} (no weight depends on it)")
        if gains_trail:  # the new trail encoder keeps its initial weights: zero output, so the source's plans
            own = self.policy.state_dict()
            state = {**{k: v for k, v in own.items() if k.startswith("trail_encoder.")}, **state}
            if self.rank == 0:
                print(f"init_from: model.trail 0 -> {mine['trail']} (every {mine['trail_stride']} steps; the trail "
                      "encoder starts at zero output)")
        check_shapes(state_shapes(self.policy.state_dict()), state, where)
        self.policy.load_state_dict(state)

    # -- one step ----------------------------------------------------------------------------------
    def train_step(self, batch: dict, step: int) -> float:
        gen = torch.Generator(device="cpu").manual_seed(step_seed(self.c.train.seed, step, self.rank))
        if self.c.train.augment.enabled:  # on the fly, seeded by (augment seed, step, rank): resumable
            aug = torch.Generator().manual_seed(step_seed(self.c.train.augment.seed, step, self.rank, AUGMENT_STREAM))
            batch = {**batch, "image": augment(batch["image"], self.c.train.augment, aug)}
        if self.c.train.trail_dropout:  # seeded by (seed, step, rank): resumable
            drop = torch.Generator().manual_seed(step_seed(self.c.train.seed, step, self.rank, TRAIL_DROPOUT_STREAM))
            batch = drop_trails(batch, self.c.train.trail_dropout, drop)
        self.policy.train()
        with torch.autocast(self.device.type, dtype=self.autocast_dtype or torch.float32,
                            enabled=self.autocast_dtype is not None):
            loss = self.model(_to(batch, self.device), gen)
        if not torch.isfinite(loss):
            raise TrainingDivergedError(f"loss is {loss.item()} at step {step}: training diverged (lower train.lr, "
                                     "or check the demonstrations)")
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.c.train.grad_clip:
            nn.utils.clip_grad_norm_(self.policy.parameters(), self.c.train.grad_clip)
        self.opt.step()
        self.sched.step()
        if self.ema is not None:
            self.ema.update_parameters(self.policy)
        return float(loss.item())

    # -- validation --------------------------------------------------------------------------------
    @torch.no_grad()
    def validate(self) -> dict:
        ds = self.val_ds or self.train_ds
        net = self.ema.module if self.ema is not None else self.policy
        net.eval()
        gen = torch.Generator().manual_seed(step_seed(self.c.train.seed, VALIDATION_STREAM))
        n_seg = max(1, min(len(ds), math.ceil(self.c.train.val_windows / ds.k)))
        losses, errors, finals, firsts, hovers, plans = [], [], [], [], [], []
        for i in range(0, n_seg, 8):
            batch = _to(collate([ds[j] for j in range(i, min(n_seg, i + 8))]), self.device)
            losses.append(float(net.loss(batch, generator=gen)))
            if len(errors) * ds.k < 64:
                valid = batch["window_valid"].reshape(-1)
                h = net.condition(batch)[valid]
                truth = batch["actions"].reshape(-1, self.c.model.horizon, 4)[valid]
                current = net.current_poses(batch)[valid]
                pred = net.sample_from_state(h, sampler="ddim", steps=10, generator=gen, pose=current)
                d = (pred[..., :3] - truth[..., :3]).norm(dim=-1)
                errors.append(float(d.mean()))
                finals.append(float(d[:, -1].mean()))
                firsts.append(float(d[:, 0].mean()))
                # the same error for a plan that hovers at the current pose: the scale to judge it by
                hovers.append(float((truth[:, 0, :3] - current[:, :3]).norm(dim=-1).mean()))
                plans.append((pred[:6].cpu().numpy(), truth[:6].cpu().numpy()))
        return {"val/loss": float(np.mean(losses)), "val/sample_error_m": float(np.mean(errors)),
                "val/final_waypoint_error_m": float(np.mean(finals)),
                "val/first_waypoint_error_m": float(np.mean(firsts)),
                "val/first_waypoint_hover_error_m": float(np.mean(hovers)), "plans": plans[0]}

    def _figure(self, plans):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        pred, truth = plans
        n = len(pred)
        fig, axes = plt.subplots(1, n, figsize=(2.6 * n, 2.8))
        for ax, p, t in zip(np.atleast_1d(axes), pred, truth, strict=False):
            ax.plot(t[:, 0], t[:, 1], "o-", color="#444444", ms=3, label="expert")
            ax.plot(p[:, 0], p[:, 1], "o-", color="#1f3fbf", ms=3, label="policy")
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=6)
        np.atleast_1d(axes)[0].legend(fontsize=6)
        fig.suptitle("validation plans, odometry frame x-y [m]", fontsize=8)
        fig.tight_layout()
        return fig

    # -- checkpoints -------------------------------------------------------------------------------
    def save(self, step: int) -> Path:
        ema_state = ({k[len("module."):]: v for k, v in self.ema.state_dict().items() if k.startswith("module.")}
                     if self.ema is not None else None)
        payload = {
            "model": self.policy.state_dict(),
            "ema": ema_state,
            "ema_n_averaged": self.ema.n_averaged.clone() if self.ema is not None else None,
            "optimizer": self.opt.state_dict(),
            "scheduler": self.sched.state_dict(),
            "config": _plain(self.c),
            "shapes": {"state": state_shapes(self.policy.state_dict())},
            "normalizer": {"low": self.policy.normalizer.low.tolist(), "high": self.policy.normalizer.high.tolist()},
            "data": {"files": self.files, "fingerprint": self.fingerprint, "train_windows": self.train_ds.num_windows,
                     **self.obs_shapes},
            "rng": {"torch": torch.get_rng_state()},
            "total_steps": self.total,
            "precision": self.precision,  # as resolved on this machine
        }
        return save_checkpoint(self.run_dir, step, payload, self.c.train.keep_checkpoints)

    # -- loop --------------------------------------------------------------------------------------
    def run(self) -> Path:
        c, t = self.c, self.c.train
        main = self.rank == 0
        if main:
            counts = parameter_counts(self.policy)
            print(f"run directory: {self.run_dir}")
            print(f"demo files ({len(self.files)}): " + ", ".join(self.files))
            print(f"windows: {self.train_ds.num_windows} train, {self.val_ds.num_windows if self.val_ds else 0} val;"
                  f" model {c.model.name}: {counts['total'] / 1e6:.2f} M parameters; device {self.device}"
                  f" ({'bf16 autocast' if self.precision == 'bf16' else 'fp32'}); "
                  f"steps {self.start} -> {self.total}" + (f"; {self.world} processes" if self.world > 1 else ""))
            if self.precision == "bf16" and not native_bf16(self.device):
                print(f"note: train.precision=bf16 on a {self.device.type} without native bfloat16 (AMX or AVX512-BF16 "
                      "on a CPU): autocast is emulated and slower than float32 (docs/benchmarks.md); "
                      "train.precision=auto trains in float32 here", file=sys.stderr)
        sampler = StepBatches(len(self.train_ds), self.per_step, t.seed, self.start, self.total, self.rank, self.world)
        loader = DataLoader(self.train_ds, batch_sampler=sampler, num_workers=t.workers, collate_fn=collate,
                            persistent_workers=False)
        writer = None
        if main:
            from torch.utils.tensorboard import SummaryWriter

            writer = SummaryWriter(str(self.run_dir / "tb"), purge_step=self.start)
        metrics = self.run_dir / "metrics.jsonl"
        bar = progress(total=self.total, initial=self.start, desc="train", unit="step", enabled=c.progress and main)
        step, t0, loss = self.start, time.perf_counter(), float("nan")
        for step, batch in enumerate(_unwrapped(loader), start=self.start):
            loss = self.train_step(batch, step)
            done = step + 1
            bar.update()
            if main and (done % t.log_every == 0 or done == self.total):
                dt = (time.perf_counter() - t0) / max(1, done - self.start)
                row = {"step": done, "train/loss": loss, "train/lr": self.sched.get_last_lr()[0],
                       "train/ema_decay": ema_decay(int(self.ema.n_averaged) - 1, t.ema_power, t.ema_inv_gamma,
                                                    t.ema_max) if self.ema is not None else 0.0,
                       "time/step_ms": 1e3 * dt}
                self._log(writer, metrics, row)
                bar.set_postfix(loss=f"{loss:.4f}")
            if main and (done % t.val_every == 0 or done == self.total):
                v = self.validate()
                writer.add_figure("val/plans", self._figure(v.pop("plans")), done)
                self._log(writer, metrics, {"step": done, **v})
            if main and (done % t.ckpt_every == 0 or done == self.total):
                self.save(done)
        bar.close()
        if main:
            writer.close()
            if self.start >= self.total:
                print(f"already at step {self.total}; nothing to train; run directory: {self.run_dir}")
            else:
                print(f"finished at step {self.total}: train/loss {loss:.4f}; run directory: {self.run_dir}")
        if self.world > 1:
            dist.barrier()
        return self.run_dir

    @staticmethod
    def _log(writer, metrics: Path, row: dict) -> None:
        for k, v in row.items():
            if k != "step":
                writer.add_scalar(k, v, row["step"])
        with open(metrics, "a") as f:
            f.write(json.dumps(row) + "\n")


def train(c: TrainRunConfig) -> Path:
    """Train a policy as configured; returns the run directory."""
    return Trainer(c).run()
