"""Training's schemas (docs/policy.md, "Training"): optimiser, schedule, EMA, batches, precision and the
camera augmentations.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from caveat.errors import require

AUG_OPS = ("brightness", "contrast", "gaussian_blur", "motion_blur", "distortion", "noise")  # applied in this order


@dataclass
class AugOp:
    """One image augmentation: each image draws its own strength uniformly in [0, ``strength``] and is
    changed with probability ``p``. Strength units: see :class:`AugmentConfig`."""

    strength: float = 0.0
    p: float = 0.5

    def __post_init__(self) -> None:
        require(self.strength >= 0 and 0 <= self.p <= 1, f"augmentation needs strength >= 0, 0 <= p <= 1, got {self}")


@dataclass
class AugmentConfig:
    """Camera augmentations applied on the fly to training images (``caveat.data.augment``), in this
    order; every one is the identity at strength 0. ``enabled=false`` (default) leaves images as
    they are."""

    enabled: bool = False
    seed: int = 0
    brightness: AugOp = field(default_factory=lambda: AugOp(0.2))  # max shift, fraction of full range
    contrast: AugOp = field(default_factory=lambda: AugOp(0.3))  # max relative change of the contrast
    gaussian_blur: AugOp = field(default_factory=lambda: AugOp(1.5))  # max sigma, pixels
    motion_blur: AugOp = field(default_factory=lambda: AugOp(7.0))  # max streak length, pixels (random angle)
    distortion: AugOp = field(default_factory=lambda: AugOp(0.3))  # max |k1| of r' = r (1 + k1 r^2), r in [0, 1]
    noise: AugOp = field(default_factory=lambda: AugOp(0.05))  # max std, fraction of full range


@dataclass
class TrainConfig:
    """Optimisation recipe; ``train=paper`` | ``train=cpu`` | ``train=quick``.

    The paper trains encoders, fusion, GRU and U-Net jointly with AdamW and a cosine learning-rate
    schedule with warm-up, on the denoising objective (Sec. II-C).

    Args:
        lr: AdamW learning rate (paper: 1e-4, Sec. II-C).
        betas: AdamW beta_1, beta_2 (paper: 0.95, 0.999, Sec. II-C).
        eps: AdamW epsilon (paper: 1e-8, Sec. II-C).
        weight_decay: AdamW weight decay (paper: 1e-6, Sec. II-C).
        warmup_steps: warm-up steps of the cosine schedule (paper: 500, Sec. II-C).
        batch: training batch size, in windows (paper: 96, Sec. II-C).
        epochs: training epochs (paper: 50, Sec. II-C).
        ema: keep an exponential moving average of the parameters (the paper does, Sec. II-C; its
            decay schedule is not given).
        val_fraction: share of trajectories held out for validation (paper: 2 %, Sec. III-A).
        split_seed: seed of the trajectory-level train/validation split (paper: 42, Sec. III-A).
    """


    name: str = "cpu"
    lr: float = 1e-4
    betas: list[float] = field(default_factory=lambda: [0.95, 0.999])
    eps: float = 1e-8
    weight_decay: float = 1e-6
    trail_lr_scale: float = 1.0  # the trail encoder's learning rate, as a multiple of lr (model.trail)
    # share of training windows whose trail is masked (emptied, as at an episode's first step), drawn
    # per window and step, seeded by (seed, step, rank): the policy learns to plan with and without its trail
    # (model.trail; docs/policy.md, "Trail memory"). Validation reads every trail. 0: none.
    trail_dropout: float = 0.0
    warmup_steps: int = 500
    grad_clip: float | None = None  # max global gradient norm (None: no clipping, as diffusion_policy)
    augment: AugmentConfig = field(default_factory=AugmentConfig)  # camera augmentations (off by default)
    batch: int = 96  # windows per optimisation step
    epochs: float = 50.0
    max_steps: int | None = None  # stop earlier (None: epochs decide)
    segment_windows: int = 16  # windows that share one encoded segment (1: naive per-window encoding)
    ema: bool = True
    ema_power: float = 0.75  # decay = 1 - (1 + step / inv_gamma) ^ -power, clamped to [0, ema_max]
    ema_inv_gamma: float = 1.0
    ema_max: float = 0.9999
    val_fraction: float = 0.02  # of trajectories
    split_seed: int = 42
    # each episode ends at its first step whose recorded coverage reached this %, as an evaluation trial
    # ends `complete` (99.9): for teachers that never finish on their own, such as the windowed expert
    # (docs/policy.md, "Training data that ends at coverage"). None: episodes as recorded
    end_at_coverage: float | None = None
    seed: int = 0
    log_every: int = 25
    val_every: int = 250
    ckpt_every: int = 500
    keep_checkpoints: int = 3
    val_windows: int = 256  # validation windows evaluated (sampling error on the first 64)
    workers: int = 2  # data-loading processes
    device: str = "auto"
    # forward pass precision: fp32, or bf16 autocast (weights, optimiser and loss stay float32); auto
    # picks bf16 where the device computes it natively (CUDA with bf16, CPUs with AMX or AVX512-BF16)
    # and fp32 elsewhere (docs/benchmarks.md)
    precision: str = "fp32"
    # keep freed memory for reuse instead of returning it to the OS after every step (glibc; faster on
    # CPU, the process keeps its peak memory; caveat.common.runtime.reuse_freed_memory, docs/benchmarks.md)
    reuse_memory: bool = True

    def __post_init__(self) -> None:
        require(self.precision in ("fp32", "bf16", "auto"),
               f"train.precision must be fp32, bf16 or auto, got {self.precision!r}")
        require(self.lr > 0 and self.batch > 0 and self.epochs > 0, "train.lr, batch and epochs must be positive")
        require(math.isfinite(self.trail_lr_scale) and self.trail_lr_scale > 0,
               f"train.trail_lr_scale must be positive, got {self.trail_lr_scale}")
        require(0 <= self.trail_dropout <= 1, f"train.trail_dropout must be in [0, 1], got {self.trail_dropout}")
        require(self.segment_windows >= 1, "train.segment_windows must be >= 1")
        require(0 <= self.val_fraction < 1, "train.val_fraction must be in [0, 1)")
        require(self.end_at_coverage is None or 0 < self.end_at_coverage <= 100,
               f"train.end_at_coverage must be a coverage in (0, 100] % or null, got {self.end_at_coverage}")
        for name in ("log_every", "val_every", "ckpt_every"):
            require(getattr(self, name) > 0, f"train.{name} must be positive, got {getattr(self, name)}")
