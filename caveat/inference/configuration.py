"""The receding-horizon planner's schemas (docs/evaluation.md, "The receding-horizon planner"): the
sampler, the rolling initialisation (Eq. 2), the SDF guidance (Eq. 3) and the inference backend.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from caveat.errors import require


@dataclass
class RollingConfig:
    """Rolling initialisation (paper Eq. 2, docs/design.md, interpretation 3).

    Args:
        enabled: rolling initialisation instead of independent Gaussian initialisation at every step,
            the two variants of the rolling ablation (Sec. II-B, Sec. III-B).
        n_fixed: N_fixed, the shifted waypoints of the previous plan kept unchanged (paper: 3, Eq. 2,
            Sec. II-B).
        amplitudes: alpha_j, the noise amplitudes of the next waypoints, in normalized action units
            (paper: 0.1, 0.325, 0.55, 0.775, Eq. 2, Sec. II-B); the paper's final 1.0 is the last
            waypoint, which is replaced by fresh Gaussian noise.
    """


    enabled: bool = True  # false: every plan starts from fresh Gaussian noise
    n_fixed: int = 3  # N_fixed: shifted waypoints kept as they are
    amplitudes: list[float] = field(default_factory=lambda: [0.1, 0.325, 0.55, 0.775])  # alpha_j on the next ones

    def __post_init__(self) -> None:
        require(self.n_fixed >= 0 and all(a >= 0 for a in self.amplitudes),
               "rolling needs n_fixed >= 0 and amplitudes >= 0")


@dataclass
class GuidanceConfig:
    """Local SDF guidance (paper Eq. 3, docs/design.md, interpretation 4).

    Args:
        d_min: d_min, the clearance threshold below which a waypoint is pushed along the SDF gradient
            (paper: 0.5 m, 1.0 m in the threshold study; Eq. 3, Sec. II-B and III-B).
        last_steps: guidance runs during the final denoising steps (paper: four, Sec. II-B).
        factor: the factor the correction is applied with (paper: one half, Sec. II-B).
        cell: SDF grid resolution (paper: 0.05 m, implied by segments sampled at half of it, Sec. II-B).
        extent: half-size of the local grid around the UAV (not given in the paper).
        band: scan points within +-band of the flight altitude form the planar obstacles (paper:
            0.5 m, Sec. II-B).
        segment_step: sampling of the segment from the UAV to each waypoint in the blocked-segment
            test (paper: 0.025 m, Sec. II-B).
        robot_radius: the robot-clearance radius of the blocked-segment test; a segment is blocked
            after 2 x robot_radius through SDF <= robot_radius (paper: 0.2 m, Sec. II-B).
    """


    enabled: bool = True
    d_min: float = 0.5  # m: waypoints closer than this to the scan's obstacles are pushed away
    last_steps: int = 4  # applied during the final denoising steps
    factor: float = 0.5  # the correction is applied with this factor
    cell: float = 0.05  # m, SDF grid
    extent: float = 6.0  # m, half-size of the local SDF grid around the UAV
    band: float = 0.5  # m: scan points within +-band of the flight altitude form the obstacles
    segment_step: float = 0.025  # m, sampling of the current-position -> waypoint segments
    robot_radius: float = 0.2  # m: a segment is blocked after 2 * this through SDF <= this

    def __post_init__(self) -> None:
        require(self.d_min > 0 and self.cell > 0 and self.extent > 0, "guidance.d_min, cell, extent must be positive")
        require(self.last_steps >= 0 and 0 < self.factor <= 1, "guidance.last_steps >= 0 and 0 < factor <= 1")


@dataclass
class PlannerConfig:
    """Receding-horizon planner (``caveat.inference``).

    Args:
        sampler: DDIM or DDPM sampling, both used in the paper's real-world exploration (Sec. III-C).
        steps: DDIM denoising steps (paper: 10, against DDPM's 100, Sec. III-C); DDPM always uses
            all K training steps.
        rolling: rolling initialisation (Eq. 2, Sec. II-B).
        guidance: local SDF guidance (Eq. 3, Sec. II-B).
        backend: what runs the networks: ``torch``, or ``onnx`` (onnxruntime over the ONNX graphs of
            ``caveat.inference.onnx``, the ``[deploy]`` extra; same plans within 1e-4).
        onnx_dir: the ONNX backend's graphs (``python -m caveat.deploy.export``); None: exported from
            the policy when the planner is made.
        history: what the GRU's state h_t summarises. ``window`` (the paper): the last ``model.window``
            observations, from a zero state at every step. ``episode`` (beyond the paper): the same for
            the first ``model.window`` steps, then the state is carried from step to step, so that it
            summarises the whole episode (one GRU step per decision; torch backend only).
        trail_masked: a diagnostic for a policy with a trail (``model.trail``): its trail is masked out at
            every step, as at an episode's first step: the policy flies on its window and the trail
            encoder's empty-trail output. Training shows a trail this empty only at an episode's first
            ``trail_stride`` steps, never beside a full window.
    """

    sampler: str = "ddim"  # ddim | ddpm
    steps: int = 10  # DDIM steps (DDPM always uses all training steps)
    rolling: RollingConfig = field(default_factory=RollingConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    seed: int = 0
    device: str = "cpu"
    # a plan with NaN or inf values (corrupt weights, inputs far outside the training data): "error" raises
    # caveat.errors.PlanError; "hover" returns a plan that holds the current pose and counts the event
    # (RecedingHorizonPlanner.invalid_plans), and the next plan starts afresh
    on_invalid_plan: str = "error"
    world_bound: float = 1e4  # m: observation positions (pose, scan points) beyond this are rejected as absurd
    quat_tol: float = 1e-3  # the pose quaternion's norm must lie within 1 +- this
    backend: str = "torch"  # torch | onnx
    onnx_dir: str | None = None
    history: str = "window"  # window (the paper) | episode: the GRU's state carried over the whole episode
    trail_masked: bool = False  # a trail policy flies with its trail masked out at every step (a diagnostic)

    def __post_init__(self) -> None:
        require(self.sampler in ("ddim", "ddpm"), f"planner sampler must be ddim or ddpm, got {self.sampler!r}")
        require(self.steps >= 1, "planner steps must be >= 1")
        require(self.on_invalid_plan in ("error", "hover"),
               f"inference.on_invalid_plan must be error or hover, got {self.on_invalid_plan!r}")
        require(self.world_bound > 0 and 0 < self.quat_tol < 1, "inference needs world_bound > 0, 0 < quat_tol < 1")
        require(self.backend in ("torch", "onnx"), f"inference.backend must be torch or onnx, got {self.backend!r}")
        require(self.history in ("window", "episode"),
               f"inference.history must be window or episode, got {self.history!r}")
        require(self.history == "window" or self.backend == "torch",
               "inference.history=episode needs inference.backend=torch (the ONNX GRU graph runs a window from "
               "a zero state)")
        require(self.backend == "torch" or self.device == "cpu",
               f"inference.backend=onnx runs on the CPU (onnxruntime), got inference.device={self.device!r}")
