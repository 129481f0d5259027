"""Tiny synthetic demo files in the real layout, and tiny model/training configs, for tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from caveat.config import ModelConfig, TrainRunConfig
from caveat.data.format import Episode, write_file

TINY_MODEL = dict(name="tiny", point_hidden=[16, 32], point_dim=32, image_channels=[4, 8, 8], image_dim=32,
                  image_pool=4, pose_dim=16, z_dim=32, h_dim=32, unet_dims=[32, 64], step_dim=32)


def synthetic_episode(t: int, seed: int, n_points: int = 64, hw=(24, 32)) -> Episode:
    rng = np.random.default_rng(seed)
    # a smooth flight: random accelerations, 0.5 m steps at most (like the expert's 1 Hz commands)
    vel = np.cumsum(rng.normal(0, 0.08, (t + 1, 3)), axis=0).clip(-0.4, 0.4)
    vel[:, 2] *= 0.2
    pos = (np.cumsum(vel, axis=0) + [0.0, 0.0, 1.2]).astype(np.float32)
    yaw = np.cumsum(rng.normal(0, 0.1, t + 1)).astype(np.float32)
    actions = np.concatenate([pos[1:], yaw[1:, None]], 1).astype(np.float32)  # command: the next pose
    pos, yaw = pos[:-1], yaw[:-1]
    pose = np.concatenate([pos, np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], 1)], 1)
    return Episode(points=rng.normal(0, 2, (t, n_points, 3)).astype(np.float32),
                   image=rng.integers(0, 255, (t, *hw), dtype=np.uint8), pose=pose.astype(np.float32),
                   actions=actions, coverage=np.linspace(0, 90, t).astype(np.float32),
                   distance=np.linspace(0, 5, t).astype(np.float32),
                   attrs={"episode": seed, "env_family": "synthetic"})


def write_synthetic(path: Path, lengths=(20, 14, 11), seed: int = 0) -> Path:
    eps = {i: synthetic_episode(n, seed + i) for i, n in enumerate(lengths)}
    write_file(path, {i: (lambda e=e: e) for i, e in eps.items()}, {"env_family": "synthetic", "config": ""})
    return path


def tiny_model_args() -> list[str]:
    """TINY_MODEL as command-line overrides (``model.unet_dims=[32,64]``, ...) for the entry points."""
    return [f"model.{k}={v}".replace(" ", "") for k, v in TINY_MODEL.items()]


def tiny_run(data: list[str], runs_dir: str, **train) -> TrainRunConfig:
    base = OmegaConf.structured(TrainRunConfig)
    t = dict(name="test", batch=8, warmup_steps=2, epochs=1000, max_steps=6, segment_windows=4, log_every=2,
             val_every=3, ckpt_every=3, val_windows=8, workers=0, val_fraction=0.3)
    t.update(train)
    return OmegaConf.to_object(OmegaConf.merge(base, {"model": TINY_MODEL, "train": t, "data": data,
                                                      "runs_dir": runs_dir, "progress": False}))


def tiny_model() -> ModelConfig:
    return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ModelConfig), TINY_MODEL))


def train_until_crash(c: TrainRunConfig, step: int, monkeypatch) -> None:
    """Run ``c`` and let it crash (KeyboardInterrupt) when it reaches ``step``, as a killed run would."""
    import pytest

    from caveat.train.trainer import Trainer, train

    real = Trainer.train_step

    def crash(self, batch, s):
        if s == step:
            raise KeyboardInterrupt("killed")
        return real(self, batch, s)

    monkeypatch.setattr(Trainer, "train_step", crash)
    with pytest.raises(KeyboardInterrupt):
        train(c)
    monkeypatch.setattr(Trainer, "train_step", real)
