"""scripts/trail_use.py: how much a trail run reads its trail (docs/studies/v13-trail.md, v14-trail-scratch.md
and v15-v16-trail-dropout.md): the same noise for every variant, so a silent trail scores the same on all."""

import importlib.util
from pathlib import Path

import numpy as np
import torch

from caveat.train.checkpoint import load_checkpoint, save_checkpoint
from caveat.train.trainer import train
from tests.train.fixtures import tiny_run, write_synthetic

ROOT = Path(__file__).resolve().parents[2]  # the repository, wherever pytest runs from
SPEC = importlib.util.spec_from_file_location("trail_use", ROOT / "scripts/trail_use.py")
trail_use = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(trail_use)


def test_a_read_trail_moves_the_loss_and_a_silent_one_does_not(tmp_path):
    demo = write_synthetic(tmp_path / "synthetic.h5")
    c = tiny_run([str(demo)], str(tmp_path / "r"), trail_lr_scale=10.0)
    c.model.trail, c.model.trail_stride = 5, 2
    run = train(c)
    ckpt = load_checkpoint(run)
    assert ckpt["ema"]["trail_encoder.proj.weight"].abs().sum() > 0  # trained: the zero start has moved
    used = trail_use.trail_use(str(run))
    assert used["windows"] > 0 and all(np.isfinite(used[k]) for k in trail_use.VARIANTS)
    assert used["masked"] != used["trail"]
    silent = {k: v for k, v in ckpt.items() if k not in ("path", "format_version", "step")}
    proj = "trail_encoder.proj.weight"
    silent["ema"] = {**ckpt["ema"], proj: torch.zeros_like(ckpt["ema"][proj])}
    save_checkpoint(tmp_path / "silent", 6, silent)
    quiet = trail_use.trail_use(str(tmp_path / "silent"))
    assert quiet["proj_abs_weight"] == 0 and quiet["trail"] == quiet["masked"] == quiet["swapped"]
