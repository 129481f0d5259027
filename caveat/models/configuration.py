"""The policy's architecture (docs/policy.md): encoders, GRU, U-Net, diffusion schedule, trail.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from caveat.errors import require

BETA_SCHEDULES = ("squaredcos_cap_v2", "linear", "scaled_linear")  # caveat.models.diffusion.make_betas


@dataclass
class ModelConfig:
    """The recurrent multimodal diffusion policy (paper Sec. II-A); ``model=paper`` | ``model=small``.

    The defaults are ``model=small``'s sizes (``model=small`` also sets ``action_frame=local``); where
    they differ from the paper, its value is given below and set by ``configs/model/paper.yaml``.

    Args:
        point_dim: width of the point-cloud feature (paper: 512, Sec. II-A).
        image_channels: the image encoder's three ResNet-style stages (Sec. II-A; widths not given).
        image_dim: width of the image feature (paper: 512, Sec. II-A).
        image_pool: adaptive average pooling of the image features to an 8 x 8 grid (Sec. II-A).
        pose_dim: width of the pose feature, from the 7-D pose (paper: 128, Sec. II-A).
        z_dim: n_z, width of the fused observation feature z_t (paper: 512, Sec. II-A).
        h_dim: n_h, width of the GRU's recurrent internal state h_t (paper: 512, Sec. II-A, Eq. 1).
        unet_dims: widths of the 1-D temporal U-Net with FiLM conditioning (Sec. II-A; the paper gives
            none, ``model=paper`` takes diffusion_policy's).
        step_dim: width of the diffusion-step embedding that FiLM uses with h_t (Sec. II-A; not given).
        window: observations per sequence, 32 history steps plus the current one (paper: 33,
            Sec. II-A and II-C).
        horizon: H, the number of waypoints x_{j|t} = [x, y, z, theta] per plan (paper: 8, Sec. II-A).
        diffusion_steps: K, the number of training diffusion steps (paper: 100, Sec. II-A and II-C).
        beta_schedule: the squared-cosine noise schedule (Sec. II-A).
        action_frame: the frame the model diffuses plans in; ``odometry`` is the paper's (Sec. II),
            ``local`` this project's (docs/design.md, interpretation 8).
        trail: past positions read beside the window, relative to the current pose, every
            ``trail_stride`` steps (not in the paper; docs/policy.md, "Trail memory"). 0 turns it off.
    """


    name: str = "small"
    point_hidden: list[int] = field(default_factory=lambda: [32, 64, 128])  # per-point MLP widths
    point_dim: int = 256  # paper: 512
    image_channels: list[int] = field(default_factory=lambda: [16, 32, 32])  # three stages
    image_dim: int = 256  # paper: 512
    image_pool: int = 8  # adaptive average pooling to pool x pool
    pose_dim: int = 64  # paper: 128
    z_dim: int = 256  # n_z, paper: 512
    h_dim: int = 256  # n_h (GRU), paper: 512
    unet_dims: list[int] = field(default_factory=lambda: [32, 64, 128])  # paper preset: [256, 512, 1024]
    unet_kernel: int = 5
    unet_groups: int = 8
    step_dim: int = 128  # diffusion-step embedding
    window: int = 33  # observations: 32 history + current
    horizon: int = 8  # H waypoints per plan
    diffusion_steps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    points_scale: float = 10.0  # m: points are divided by this before the encoder
    action_frame: str = "odometry"  # odometry (the paper) | local (relative to the current pose; model=small)
    trail: int = 0  # past positions the policy also reads (caveat/geometry/trail.py); 0: none (the paper)
    trail_stride: int = 4  # steps between them: the trail reaches trail * trail_stride steps back
    trail_hidden: list[int] = field(default_factory=lambda: [32, 64])  # the trail encoder's per-point MLP

    def __post_init__(self) -> None:
        require(self.window >= 1 and self.horizon >= 1, "model.window and model.horizon must be positive")
        require(self.trail >= 0 and self.trail_stride >= 1 and len(self.trail_hidden) >= 1,
               f"model.trail must be >= 0, model.trail_stride >= 1 and model.trail_hidden non-empty, got "
               f"{self.trail}, {self.trail_stride} and {self.trail_hidden}")
        require(self.action_frame in ("odometry", "local"),
               f"model.action_frame must be odometry or local, got {self.action_frame!r}")
        require(self.horizon % (2 ** (len(self.unet_dims) - 1)) == 0,
               f"model.horizon {self.horizon} must be divisible by 2^(len(unet_dims) - 1)")
        require(len(self.image_channels) == 3, "model.image_channels needs three stages")
        require(self.diffusion_steps >= 10, "model.diffusion_steps must be >= 10")
        require(self.beta_schedule in BETA_SCHEDULES,
               f"model.beta_schedule must be one of {', '.join(BETA_SCHEDULES)}, got {self.beta_schedule!r}")
