"""Typed configuration schemas (Hydra structured configs).

Every YAML group under ``configs/`` is backed by a dataclass here, registered with Hydra's
ConfigStore by :func:`register_configs`, so a misspelt key or a wrong type fails at composition
time. Validation and derived values live in ``__post_init__`` (called by
:func:`caveat.config.to_object`), never in YAML. Units: metres, seconds, degrees where the name
says ``_deg``, radians otherwise.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from caveat.errors import ConfigError
from caveat.tasks import dotted, task

RUNNERS = ("local", "ray")  # caveat.parallel.Runner kinds

CONFIG_DIR = str(Path(__file__).resolve().parent.parent / "configs")


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


@dataclass
class MeshEnvConfig:
    """``env=mesh``: any STL/OBJ/PLY file as an environment."""

    path: str = ""  # mesh file (STL, OBJ, PLY, ... anything trimesh loads)
    up_axis: str = "auto"  # the file's up axis: x, y, z, optionally signed (-y); auto: its thinnest extent
    scale: float = 1.0  # multiply coordinates (e.g. 0.001 for millimetres)
    bbox: list[float] | None = None  # [xmin, ymin, zmin, xmax, ymax, zmax] crop after scale/up (m)
    start: list[float] | None = None  # [x, y, z, yaw] start; None: sampled in free space
    start_in_largest: bool = True  # the sampled start lies in the largest free component (not a closet)
    floor_z: float | None = None  # floor height; None: ray cast down from the start

    def __post_init__(self) -> None:
        _check(self.up_axis == "auto" or self.up_axis.lstrip("+-") in ("x", "y", "z"),
               f"mesh.up_axis must be auto, x, y or z (optionally signed), got {self.up_axis!r}")
        _check(math.isfinite(self.scale) and self.scale > 0,
               f"mesh.scale must be a positive finite number, got {self.scale}")
        _check(self.bbox is None or len(self.bbox) == 6, "mesh.bbox must have 6 numbers")
        if self.bbox is not None:
            _check(all(self.bbox[i] < self.bbox[i + 3] for i in range(3)), f"mesh.bbox is empty: {self.bbox}")
        _check(self.start is None or len(self.start) == 4, "mesh.start must be [x, y, z, yaw]")


@dataclass
class EnvConfig:
    """Which scenes an environment draws and how episodes run."""

    family: str = "four_rooms"  # scene family (caveat.sim.registry.FAMILIES), "mesh" among them
    params: dict[str, Any] = field(default_factory=dict)  # overrides of the family's parameters
    scene_seed: int | None = None  # fixed layout; None: a new layout per episode, from the reset seed
    random_start: bool = True  # draw a feasible start per episode (else the scene's default start)
    start_height: float = 1.2  # start altitude above the floor (m)
    start_margin: float = 0.5  # clearance beyond the cage radius every start has (m); explorers may rely on it
    max_steps: int = 300  # decision steps before truncation
    terminate_on_collision: bool = False
    mesh: MeshEnvConfig = field(default_factory=MeshEnvConfig)

    def __post_init__(self) -> None:
        _check(self.max_steps > 0, f"env.max_steps must be positive, got {self.max_steps}")
        _check(self.start_margin >= 0, "env.start_margin must be >= 0")
        if self.family == "mesh":
            _check(bool(self.mesh.path), "env=mesh needs env.mesh.path=<file>")
            if self.scene_seed is None:  # one mesh is one layout: load it once, vary only the starts
                self.scene_seed = 0


@dataclass
class Os2Config:
    """Ouster OS-2 32-beam 360-degree LiDAR (the policy's point cloud).

    The paper's simulated sensor suite (Sec. III-A); its points are the policy's LiDAR input
    (docs/design.md, interpretation 1) and feed the local SDF (Sec. II-B).

    Args:
        channels: the OS-2's 32 beams (Sec. III-A).
        vfov_deg: vertical field of view; 22.5 deg (+-11.25 deg) is the OS-2's specification, which
            the paper does not restate.
        num_points: points kept by farthest-point sampling, the point encoder's input size (paper:
            1024, Sec. II-A).
    """


    channels: int = 32
    vfov_deg: float = 22.5  # +-11.25 deg
    columns: int = 1024  # 512, 1024 or 2048 on the real sensor
    min_range: float = 0.3  # m; closer returns are dropped (the real sensor's blind zone)
    max_range: float = 50.0  # m; returns beyond are misses
    noise_std: float = 0.0  # m, Gaussian range noise
    dropout: float = 0.0  # probability that a return is lost
    mount: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.12])  # body frame (m)
    num_points: int = 1024  # farthest-point samples handed to the policy

    def __post_init__(self) -> None:
        _check(self.channels > 0 and self.columns > 0, "os2.channels and os2.columns must be positive")
        _check(0 < self.vfov_deg < 180, f"os2.vfov_deg must be in (0, 180), got {self.vfov_deg}")
        _check(0 <= self.min_range < self.max_range, "os2 needs 0 <= min_range < max_range")
        _check(self.noise_std >= 0 and 0 <= self.dropout < 1, "os2 needs noise_std >= 0, 0 <= dropout < 1")
        _check(self.num_points > 0, "os2.num_points must be positive")
        _check(len(self.mount) == 3, "os2.mount must be [x, y, z]")


@dataclass
class ForwardLidarConfig:
    """Forward-looking LiDAR (simulation only: the expert's map and the coverage metric)."""

    hfov_deg: float = 90.0
    vfov_deg: float = 60.0
    columns: int = 96
    rows: int = 64
    max_range: float = 5.0  # m; beams without a return carve free space to here
    mount: list[float] = field(default_factory=lambda: [0.15, 0.0, 0.0])

    def __post_init__(self) -> None:
        _check(0 < self.hfov_deg <= 360, f"forward.hfov_deg must be in (0, 360], got {self.hfov_deg}")
        _check(0 < self.vfov_deg < 180, f"forward.vfov_deg must be in (0, 180), got {self.vfov_deg}")
        _check(self.columns > 0 and self.rows > 0, "forward lidar needs positive columns and rows")
        _check(self.max_range > 0, "forward lidar max_range must be positive")
        _check(len(self.mount) == 3, "forward.mount must be [x, y, z]")


@dataclass
class CameraConfig:
    """Forward monochrome camera: rendered at native size, resized to the model's size."""

    native_width: int = 640
    native_height: int = 400
    width: int = 160  # image handed to the policy
    height: int = 100
    hfov_deg: float = 90.0  # horizontal field of view; the vertical one follows from the aspect
    mount: list[float] = field(default_factory=lambda: [0.18, 0.0, 0.0])
    enabled: bool = True

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view (MuJoCo's ``fovy``) implied by ``hfov_deg`` and the aspect."""
        half = math.radians(self.hfov_deg) / 2
        return math.degrees(2 * math.atan(math.tan(half) * self.native_height / self.native_width))

    def __post_init__(self) -> None:
        for name in ("native_width", "native_height", "width", "height"):
            _check(getattr(self, name) > 0, f"camera.{name} must be positive, got {getattr(self, name)}")
        _check(self.width <= self.native_width and self.height <= self.native_height,
               f"camera output size width x height = {self.width} x {self.height} cannot exceed the native size "
               f"native_width x native_height = {self.native_width} x {self.native_height}")
        _check(0 < self.hfov_deg < 170, f"camera.hfov_deg must be in (0, 170), got {self.hfov_deg}")


@dataclass
class SensorsConfig:
    """The UAV's sensors. ``ray_backend`` casts the LiDAR beams: ``caveat`` (the exact caster),
    ``embree`` (Intel Embree over the triangulated scene, the ``[embree]`` extra) or ``auto`` (Embree
    for scenes with a triangle mesh when embreex is installed, else exact; :mod:`caveat.geometry.embree`)."""

    os2: Os2Config = field(default_factory=Os2Config)
    forward: ForwardLidarConfig = field(default_factory=ForwardLidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    ray_backend: str = "auto"  # auto | caveat | embree

    def __post_init__(self) -> None:
        _check(self.ray_backend in ("auto", "caveat", "embree"),
               f"sensors.ray_backend must be auto, caveat or embree, got {self.ray_backend!r}")


@dataclass
class FlightConfig:
    """Waypoint flight layer: limits, timing and the UAV's collision cage.

    The paper interpolates the sparse waypoints under velocity, acceleration, angular-velocity and
    angular-acceleration limits (Sec. II) without giving the limits, except the expert's speed.

    Args:
        v_max: maximum speed; the expert demonstrations fly at up to 0.5 m/s (Sec. III-A).
        decision_dt: time between decision steps; demonstrations are recorded at 1 Hz (Sec. III-A).
        radius: the UAV's clearance radius, the 0.2 m robot-clearance radius of the SDF guidance
            (Sec. II-B).
        trajectory: how a waypoint is flown: ``tracker``, a braking point-mass tracker (the
            default, and every result so far), or ``min_snap``, the minimum-snap polynomial from
            the current state to rest at the waypoint (Richter, Bry and Roy 2016, what a real UAV's
            trajectory generator flies; docs/deployment.md).
    """


    v_max: float = 0.5  # m/s (expert demonstrations: 0.5)
    a_max: float = 1.0  # m/s^2
    yaw_rate_max: float = 1.0  # rad/s
    yaw_acc_max: float = 2.0  # rad/s^2
    decision_dt: float = 1.0  # s between waypoints (1 Hz)
    control_dt: float = 0.02  # s, interpolation step of the flight layer
    radius: float = 0.2  # m, cage radius
    z_min: float = 0.4  # m above the floor
    z_max: float = 2.2  # m above the floor
    contact_tol: float = 1e-3  # m: contact means clearance within [radius, radius + contact_tol]
    trajectory: str = "tracker"  # tracker | min_snap

    def __post_init__(self) -> None:
        _check(self.trajectory in ("tracker", "min_snap"),
               f"flight.trajectory must be tracker or min_snap, got {self.trajectory!r}")
        for name in ("v_max", "a_max", "yaw_rate_max", "yaw_acc_max"):
            _check(getattr(self, name) > 0, f"flight.{name} must be positive, got {getattr(self, name)}")
        _check(0 < self.control_dt <= self.decision_dt, "flight needs 0 < control_dt <= decision_dt")
        _check(self.radius > 0 and self.contact_tol > 0, "flight.radius and contact_tol must be positive")
        _check(self.z_min < self.z_max, "flight.z_min must be below z_max")


@dataclass
class CoverageConfig:
    """Ground-truth coverage (docs/design.md, interpretation 2).

    The paper reports coverage as the percentage of a reference set observed by the forward LiDAR,
    against distance travelled (Sec. III-A), but defines neither the reference set nor its
    resolution; both are this project's choice.

    Args:
        voxel: edge of the reference-set voxels (not given in the paper).
        z_band: the altitude band of the reference set, above the floor (not given in the paper).
    """


    voxel: float = 0.1  # m
    z_band: list[float] | None = field(default_factory=lambda: [0.5, 2.0])  # m above floor; None: whole box

    def __post_init__(self) -> None:
        _check(self.voxel > 0, "coverage.voxel must be positive")
        _check(self.z_band is None or (len(self.z_band) == 2 and self.z_band[0] < self.z_band[1]),
               f"coverage.z_band must be [low, high], got {self.z_band}")


@dataclass
class ExpertConfig:
    """FUEL-style frontier explorer (``caveat.expert``); FUEL's values in ``docs/expert.md``.

    The path and yaw-cost limits come from the flight config (``flight.v_max``,
    ``flight.yaw_rate_max``), so the planner and the flight layer cannot disagree.
    """

    kind: str = "fuel"  # fuel | nearest_frontier | servoing (the tag-approach expert of task=servoing)
    voxel: float = 0.1  # map resolution (m)
    p_hit: float = 0.65
    p_miss: float = 0.35
    p_min: float = 0.12
    p_max: float = 0.9
    p_occ: float = 0.8  # occupied above this probability
    p_first: float = 0.8  # a voxel's first observation starts here
    tsdf_trunc: float = 0.2  # TSDF truncation (m)
    inflate: float = 0.2  # planning keeps every point of its free voxels this far from occupied voxels (m)
    unknown_margin: float = 0.2  # and from unknown ones (m): the cage radius, so it never enters unknown space
    box_z: list[float] = field(default_factory=lambda: [0.5, 2.0])  # frontier box above the floor (m)
    plan_z: list[float] = field(default_factory=lambda: [0.6, 1.8])  # flight band of the planner (m)
    cluster_min: int = 40  # frontier cells of the smallest cluster planned for
    cluster_size_xy: float = 1.5  # clusters wider than this (m from their mean) are split by PCA
    down_sample: int = 3  # frontier cells are downsampled to voxel * down_sample for viewpoints
    vp_radii: list[float] = field(default_factory=lambda: [0.8, 1.2, 1.6, 2.0, 2.4])  # ring radii (m)
    vp_bearings: int = 24
    vp_min_coverage: int = 4  # downsampled cells a viewpoint must see
    vp_top: int = 15  # viewpoints kept per cluster
    vp_min_dist: float = 0.75  # FUEL's min_candidate_dist (m)
    vp_range: float = 4.5  # visibility range for viewpoint coverage (m, below the LiDAR's 5 m)
    w_dir: float = 1.5  # FUEL's motion-consistency weight
    refine_clusters: int = 7
    refine_dist: float = 5.0
    refine_ratio: float = 0.8
    reach_tol: float = 0.25  # a viewpoint counts as reached within this (m)
    exact_tsp: int = 11  # solve open ATSPs with up to this many clusters exactly (Held-Karp)
    tsp_time_limit: float = 2.0  # s, safety limit of OR-Tools' local descent beyond that (it stops earlier)
    max_steps: int = 400
    # corrective demonstrations (DART-style noise injection, collection only, docs/policy.md): with
    # probability demo_noise_p per step the UAV executes the expert's waypoint moved by N(0, demo_noise_pos) m
    # in x and y and turned by N(0, demo_noise_yaw_deg), when the expert's own motion check passes it; the
    # recorded label stays the expert's waypoint, so the demos show recoveries from the states the
    # perturbations lead to (0: no noise, the plain behaviour-cloning data)
    demo_noise_p: float = 0.0
    demo_noise_pos: float = 0.35
    demo_noise_yaw_deg: float = 15.0

    def __post_init__(self) -> None:
        _check(self.voxel > 0, f"expert.voxel must be positive, got {self.voxel}")
        _check(self.inflate >= 0 and self.unknown_margin >= 0, "expert.inflate and expert.unknown_margin must be >= 0")
        for name in ("p_hit", "p_miss", "p_min", "p_max", "p_occ", "p_first"):
            _check(0 < getattr(self, name) < 1, f"expert.{name} must be a probability in (0, 1)")
        _check(self.p_min < self.p_occ < self.p_max, "expert needs p_min < p_occ < p_max")
        _check(self.p_miss < 0.5 < self.p_hit, "expert needs p_miss < 0.5 < p_hit")
        _check(len(self.box_z) == 2 and self.box_z[0] < self.box_z[1], "expert.box_z must be [low, high]")
        _check(len(self.plan_z) == 2 and self.plan_z[0] < self.plan_z[1], "expert.plan_z must be [low, high]")
        for name in ("cluster_min", "down_sample", "vp_bearings", "vp_top"):
            _check(getattr(self, name) > 0, f"expert.{name} must be positive, got {getattr(self, name)}")
        _check(all(r > 0 for r in self.vp_radii), f"expert.vp_radii must be positive, got {self.vp_radii}")
        _check(1 <= self.exact_tsp <= 13, "expert.exact_tsp must be within 1..13 (Held-Karp is exponential)")
        _check(0 <= self.demo_noise_p <= 1, f"expert.demo_noise_p must be in [0, 1], got {self.demo_noise_p}")
        _check(self.demo_noise_pos >= 0 and self.demo_noise_yaw_deg >= 0,
               "expert.demo_noise_pos and expert.demo_noise_yaw_deg must be >= 0")




@dataclass
class ServoingConfig:
    """Target-directed visual servoing (``task=servoing``, paper Sec. III-C): the close view that counts
    as success, how starts are drawn, and the expert's standoff. Used with scenes that carry a tag
    (``env=servoing``); exploration ignores it."""

    standoff: float = 1.2  # m: the expert stops this far in front of the tag's centre, facing it
    success_distance: float = 1.5  # m: close view = camera within this of the tag's centre, centre in view
    z_band: list[float] = field(default_factory=lambda: [0.6, 1.8])  # m above floor for the standoff point
    start_distance: list[float] = field(default_factory=lambda: [2.5, 6.0])  # m, horizontal, tag to start
    start_angle_deg: float = 55.0  # starts lie within this angle of the tag's normal
    start_yaw_deg: float = 25.0  # start heading: toward the tag +- this (the whole tag is in view at the start)
    path_margin: float = 0.15  # m beyond the cage radius along the straight start -> standoff segment
    yaw_gain: float = 1.0  # expert: fraction of the bearing error corrected per step (within yaw limits)
    hold_steps: int = 8  # expert: hovers at the standoff this many steps, then the episode ends
    # demonstrations (DART-style noise injection): with probability demo_noise_p per approach step the UAV
    # executes the expert's waypoint moved by N(0, demo_noise_pos) m in x, y and turned by N(0,
    # demo_noise_yaw_deg); the expert's own waypoint stays the recorded label, so the demos show how to
    # recover from heading and position errors (0: no noise)
    demo_noise_p: float = 0.5
    demo_noise_pos: float = 0.25
    demo_noise_yaw_deg: float = 20.0
    max_steps: int = 60  # decision steps of a servoing episode / trial

    def __post_init__(self) -> None:
        _check(self.success_distance > 0, f"servoing.success_distance must be positive, got {self.success_distance}")
        _check(0 < self.standoff < self.success_distance + 0.5,
               f"servoing needs 0 < standoff < success_distance + 0.5, got {self.standoff}, {self.success_distance}")
        _check(len(self.z_band) == 2 and self.z_band[0] < self.z_band[1], "servoing.z_band must be [low, high]")
        _check(len(self.start_distance) == 2 and 0 < self.start_distance[0] < self.start_distance[1],
               "servoing.start_distance must be [near, far] with 0 < near < far")
        _check(0 < self.start_angle_deg < 90 and 0 <= self.start_yaw_deg < 45,
               "servoing needs 0 < start_angle_deg < 90 and 0 <= start_yaw_deg < 45")
        _check(0 < self.yaw_gain <= 1 and self.hold_steps >= 0 and self.max_steps > 0,
               "servoing needs 0 < yaw_gain <= 1, hold_steps >= 0, max_steps > 0")
        _check(0 <= self.demo_noise_p <= 1, f"servoing.demo_noise_p must be in [0, 1], got {self.demo_noise_p}")
        _check(self.demo_noise_pos >= 0 and self.demo_noise_yaw_deg >= 0,
               "servoing.demo_noise_pos and servoing.demo_noise_yaw_deg must be >= 0")


@dataclass
class SimConfig:
    """Everything an environment needs."""

    env: EnvConfig = field(default_factory=EnvConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    task: str = "exploration"  # exploration | servoing (``task=servoing`` also picks its scenes and expert)
    servoing: ServoingConfig = field(default_factory=ServoingConfig)

    def __post_init__(self) -> None:
        task(self.task)  # a known task (caveat.tasks.TASKS)


@dataclass
class SceneToolConfig(SimConfig):
    """``python -m caveat.sim.render|export|watch`` and the demo."""

    seed: int = 0  # scene seed (and episode seed)
    out: str | None = None  # output file (PNG for render, STL/OBJ/PLY for export, folder for watch)
    steps: int = 60  # decision steps for watch/demo
    viewer: str = "auto"  # watch: auto (viewer if a display exists), viewer, frames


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
        _check(self.window >= 1 and self.horizon >= 1, "model.window and model.horizon must be positive")
        _check(self.trail >= 0 and self.trail_stride >= 1 and len(self.trail_hidden) >= 1,
               f"model.trail must be >= 0, model.trail_stride >= 1 and model.trail_hidden non-empty, got "
               f"{self.trail}, {self.trail_stride} and {self.trail_hidden}")
        _check(self.action_frame in ("odometry", "local"),
               f"model.action_frame must be odometry or local, got {self.action_frame!r}")
        _check(self.horizon % (2 ** (len(self.unet_dims) - 1)) == 0,
               f"model.horizon {self.horizon} must be divisible by 2^(len(unet_dims) - 1)")
        _check(len(self.image_channels) == 3, "model.image_channels needs three stages")
        _check(self.diffusion_steps >= 10, "model.diffusion_steps must be >= 10")
        _check(self.beta_schedule in BETA_SCHEDULES,
               f"model.beta_schedule must be one of {', '.join(BETA_SCHEDULES)}, got {self.beta_schedule!r}")


AUG_OPS = ("brightness", "contrast", "gaussian_blur", "motion_blur", "distortion", "noise")  # applied in this order


@dataclass
class AugOp:
    """One image augmentation: each image draws its own strength uniformly in [0, ``strength``] and is
    changed with probability ``p``. Strength units: see :class:`AugmentConfig`."""

    strength: float = 0.0
    p: float = 0.5

    def __post_init__(self) -> None:
        _check(self.strength >= 0 and 0 <= self.p <= 1, f"augmentation needs strength >= 0, 0 <= p <= 1, got {self}")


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
    # CPU, the process keeps its peak memory; caveat.utils.reuse_freed_memory, docs/benchmarks.md)
    reuse_memory: bool = True

    def __post_init__(self) -> None:
        _check(self.precision in ("fp32", "bf16", "auto"),
               f"train.precision must be fp32, bf16 or auto, got {self.precision!r}")
        _check(self.lr > 0 and self.batch > 0 and self.epochs > 0, "train.lr, batch and epochs must be positive")
        _check(math.isfinite(self.trail_lr_scale) and self.trail_lr_scale > 0,
               f"train.trail_lr_scale must be positive, got {self.trail_lr_scale}")
        _check(0 <= self.trail_dropout <= 1, f"train.trail_dropout must be in [0, 1], got {self.trail_dropout}")
        _check(self.segment_windows >= 1, "train.segment_windows must be >= 1")
        _check(0 <= self.val_fraction < 1, "train.val_fraction must be in [0, 1)")
        for name in ("log_every", "val_every", "ckpt_every"):
            _check(getattr(self, name) > 0, f"train.{name} must be positive, got {getattr(self, name)}")


@dataclass
class TrainRunConfig:
    """``python -m caveat.train``."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    task: str = "exploration"  # exploration | servoing: picks the default data and runs folders
    data: list[str] | None = None  # demo files or folders of them (default: the task's demo folder)
    runs_dir: str | None = None  # run directories are created here (default: the task's runs folder)
    run_dir: str | None = None  # an explicit run directory (default: runs_dir/<time>_<model>_<train>)
    resume: bool = False  # continue the run in run_dir, or the latest one in runs_dir
    # fine-tune: a new run starts from these weights (a run's or checkpoint's EMA weights, or a policy
    # folder's) and keeps their action normaliser, so the network's outputs keep their meaning (DAgger)
    init_from: str | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        spec = task(self.task)
        if self.data is None:
            self.data = [spec.demo_dir]
        if self.runs_dir is None:
            self.runs_dir = spec.runs_dir
        _check(not self.train.trail_dropout or self.model.trail > 0,
               f"train.trail_dropout={self.train.trail_dropout} needs a policy with a trail (model.trail > 0)")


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
        _check(self.n_fixed >= 0 and all(a >= 0 for a in self.amplitudes),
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
        _check(self.d_min > 0 and self.cell > 0 and self.extent > 0, "guidance.d_min, cell, extent must be positive")
        _check(self.last_steps >= 0 and 0 < self.factor <= 1, "guidance.last_steps >= 0 and 0 < factor <= 1")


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
        _check(self.sampler in ("ddim", "ddpm"), f"planner sampler must be ddim or ddpm, got {self.sampler!r}")
        _check(self.steps >= 1, "planner steps must be >= 1")
        _check(self.on_invalid_plan in ("error", "hover"),
               f"inference.on_invalid_plan must be error or hover, got {self.on_invalid_plan!r}")
        _check(self.world_bound > 0 and 0 < self.quat_tol < 1, "inference needs world_bound > 0, 0 < quat_tol < 1")
        _check(self.backend in ("torch", "onnx"), f"inference.backend must be torch or onnx, got {self.backend!r}")
        _check(self.history in ("window", "episode"),
               f"inference.history must be window or episode, got {self.history!r}")
        _check(self.history == "window" or self.backend == "torch",
               "inference.history=episode needs inference.backend=torch (the ONNX GRU graph runs a window from "
               "a zero state)")
        _check(self.backend == "torch" or self.device == "cpu",
               f"inference.backend=onnx runs on the CPU (onnxruntime), got inference.device={self.device!r}")


@dataclass
class AblationConfig:
    """Variants evaluated on the same trials: name -> dotted overrides of the eval config."""

    name: str = ""
    variants: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass
class EvalConfig(SimConfig):
    """``python -m caveat.eval``: trials of one or more planners, coverage against distance."""

    planner: str = "caveat"  # caveat | expert | nearest_frontier | random_walk (servoing: caveat | expert)
    # protocol v2 (docs/evaluation.md): layouts x starts trials, the same for every variant. Trial i flies
    # layout i // starts from start i % starts: its seed episode_seed(seed, i) draws the start (and resets the
    # planner); its layout is scene seed first_layout + i // starts (layout_seeds=index), or drawn from the
    # trial's own seed (layout_seeds=trial: a new layout per trial, task=servoing). env.scene_seed fixes one
    # layout (layouts=1); a mesh is one layout.
    layouts: int = 5
    starts: int = 4
    first_layout: int = 0
    layout_seeds: str = "index"  # index | trial
    trials: int | None = None  # protocol v1's key: trials=N means layouts=1 starts=N
    seed: int = 0
    checkpoint: str | None = None  # default: the last checkpoint of the latest run in runs_dir
    checkpoints: dict[str, str] = field(default_factory=dict)  # named checkpoints (run dirs or files) ...
    policy: str = ""  # ... of which a variant may pick one by name (empty: checkpoint)
    degrade: dict[str, float] = field(default_factory=dict)  # test-time camera degradation: op -> strength
    runs_dir: str | None = None  # default: the task's runs folder
    out_dir: str | None = None  # default: runs_dir/eval/<time>_<env>_<ablation or planner>
    inference: PlannerConfig = field(default_factory=PlannerConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    ablation: AblationConfig = field(default_factory=AblationConfig)
    max_steps: int = 400  # a trial ends at this many decision steps ...
    max_distance: float = 200.0  # ... or this distance (m) ...
    # ... or when it stalled: over the last stall_distance m flown, or over the last stall_steps steps, coverage
    # grew by less than stall_gain points and the UAV ended less than stall_move m from where that stretch
    # began (so a planner still gaining coverage, or still travelling somewhere, is never stopped) ...
    stall_distance: float = 30.0
    stall_steps: int = 100
    stall_gain: float = 0.5
    stall_move: float = 2.0
    full_coverage: float = 99.9  # ... or when the coverage reference is observed to this % (complete) ...
    # ... or when the parallel frontier map has no frontier with a viewpoint left, after this many steps (a UAV
    # that faces a wall at the start sees too little free space for any frontier cluster: not "explored")
    min_steps: int = 30
    grid_step: float = 1.0  # m, the common distance grid of the curves
    auc_cap: float | None = None  # m, AUC up to here (default max_distance)
    runner: str = "local"  # local (process pool) | ray
    workers: int = 2
    trial_plots: int = 3  # top-down pictures of the first trials of each variant
    progress: bool = True
    # record=bag: every trial as a ROS 2 bag (MCAP) in <record_dir or out_dir/bags>/<variant>/trial_<i>/:
    # the observations, plans and waypoints on the ROS 2 node's topics (docs/deployment.md, "Bags"; [deploy]).
    # record=rerun: every trial as a Rerun recording, <record_dir or out_dir/rerun>/<variant>/trial_<i>.rrd
    # (caveat/viz/recording.py; [viz])
    record: str = "none"  # none | bag | rerun
    record_dir: str | None = None

    @property
    def n_trials(self) -> int:
        return self.layouts * self.starts

    def layout_of(self, index: int) -> int | None:
        """The scene seed trial ``index`` flies (None: drawn from the trial's seed)."""
        if self.layout_seeds == "trial":
            return None
        if self.env.scene_seed is not None:
            return int(self.env.scene_seed)
        return self.first_layout + index // self.starts

    def __post_init__(self) -> None:
        if self.trials is not None:  # protocol v1: N starts on one layout
            _check(self.trials > 0, f"trials must be positive, got {self.trials} (protocol v2: layouts= x starts=)")
            self.layouts, self.starts = 1, self.trials
        for name in ("layouts", "starts", "max_steps", "max_distance"):
            _check(getattr(self, name) > 0, f"{name} must be positive, got {getattr(self, name)}")
        _check(self.layout_seeds in ("index", "trial"),
               f"layout_seeds must be index or trial, got {self.layout_seeds!r}")
        _check(self.record in ("none", "bag", "rerun"), f"record must be none, bag or rerun, got {self.record!r}")
        if self.env.family == "mesh":
            self.layouts = 1  # one mesh, one layout: its starts vary
        _check(self.env.scene_seed is None or self.layouts == 1,
               f"env.scene_seed={self.env.scene_seed} fixes one layout, but layouts={self.layouts}: leave "
               "env.scene_seed unset (layout j is scene seed first_layout + j) or set layouts=1")
        _check(self.runner in RUNNERS, f"runner must be one of {RUNNERS}, got {self.runner!r}")
        _check(self.workers >= 1, f"workers must be >= 1, got {self.workers}")
        super().__post_init__()
        spec = task(self.task)
        _check(spec.planners is None or self.planner in spec.planners,
               f"task={self.task} evaluates planner {' or '.join(spec.planners or ())}, not {self.planner}")
        if spec.max_steps:
            self.max_steps = min(self.max_steps, dotted(self, spec.max_steps))
        _check(not self.policy or self.policy in self.checkpoints,
               f"policy={self.policy!r} names none of checkpoints {sorted(self.checkpoints)}")
        unknown = sorted(set(self.degrade) - set(AUG_OPS))
        _check(not unknown, f"degrade: unknown operations {unknown}; known: {list(AUG_OPS)}")
        _check(all(v >= 0 for v in self.degrade.values()), "degrade strengths must be >= 0")
        if self.runs_dir is None:
            self.runs_dir = spec.runs_dir
        if self.env.max_steps < self.max_steps:
            self.env.max_steps = self.max_steps


@dataclass
class DatasetConfig:
    """A mix of families to collect in one go (``dataset=paper``); empty: the single ``env`` family."""

    name: str = ""
    families: dict[str, int] = field(default_factory=dict)  # family -> episodes

    def __post_init__(self) -> None:
        _check(all(v > 0 for v in self.families.values()), "dataset.families needs positive episode counts")
        _check(not self.families or bool(self.name), "a dataset with families needs a name")


@dataclass
class LearnerConfig:
    """DAgger (``caveat.dagger``, docs/policy.md): a learned policy flies the collection episodes and the
    expert, mapping alongside from the same observations, labels every visited state.

    Args:
        policy: the learner: a training run, checkpoint, policy folder or shipped policy's name; None:
            the expert flies (ordinary collection).
        beta: per step, the probability that the expert's own waypoint is executed instead of the
            learner's (the DAgger mixture; 0: the learner always flies).
        inference: the learner's receding-horizon planner (the evaluation's defaults).
        plan_labels: label every step with the expert's whole look-ahead of the policy's horizon (the
            ``plans`` field; training targets it) instead of only its next waypoint, whose successors
            would trace the learner's path (docs/policy.md, "DAgger").
    """

    policy: str | None = None
    beta: float = 0.5
    plan_labels: bool = True
    inference: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        _check(0 <= self.beta <= 1, f"learner.beta must be in [0, 1], got {self.beta}")


@dataclass
class CollectConfig(SimConfig):
    """``python -m caveat.expert.collect``: demonstrations of an expert, as HDF5."""

    expert: ExpertConfig = field(default_factory=ExpertConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)  # DAgger: a policy flies, the expert labels
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    episodes: int = 8  # per family
    seed: int = 0  # run seed: episode i uses a seed derived from (seed, i)
    workers: int = 1  # 1: in this process; K > 1: K worker processes
    runner: str = "local"  # local (process pool) | ray
    out: str | None = None  # file for one family (default data/demos/<family>.h5), folder for a dataset
    on_error: str = "retry"  # a failing episode: retry (then raise), skip, raise
    retries: int = 2
    points_dtype: str = "float32"  # float32 | float16
    progress: bool = True

    def __post_init__(self) -> None:
        _check(self.episodes > 0, f"episodes must be positive, got {self.episodes}")
        _check(self.workers >= 1, f"workers must be >= 1, got {self.workers}")
        _check(self.runner in RUNNERS, f"runner must be one of {RUNNERS}, got {self.runner!r}")
        _check(self.on_error in ("retry", "skip", "raise"),
               f"on_error must be retry, skip or raise, got {self.on_error!r}")
        _check(self.retries >= 0, "retries must be >= 0")
        _check(self.points_dtype in ("float32", "float16"), "points_dtype must be float32 or float16")
        super().__post_init__()
        spec = task(self.task)
        _check(spec.expert is None or self.expert.kind == spec.expert,
               f"task={self.task} collects with expert={spec.expert}, not {self.expert.kind}")
        if spec.max_steps:
            self.env.max_steps = min(self.env.max_steps, dotted(self, spec.max_steps))
        if self.expert.max_steps > self.env.max_steps:
            self.expert.max_steps = self.env.max_steps  # the episode ends first anyway


@dataclass
class DemoConfig(CollectConfig):
    """``python -m caveat.demo``: the main job on small defaults."""

    out_dir: str = "demo_out"  # pictures, tables, demos, the training run and the evaluations go here
    workers: int = 2  # collection and evaluation processes
    stages: list[str] = field(default_factory=lambda: ["explore", "pretrained", "collect", "train", "eval"])
    pretrained: str = "caveat-small"  # the shipped policy the pretrained stage evaluates (or a run / folder)
    train_preset: str = "demo"  # train=... of python -m caveat.train (model=small)
    eval_env: str = "complex_topology_test"  # env=... of python -m caveat.eval (both evaluation stages)
    eval_ablation: str = "baselines"  # ablation=...: CAVEAT, the expert and a random walk
    layouts: int = 2  # evaluation protocol v2 (docs/evaluation.md): layouts x starts paired trials
    starts: int = 2
    train_args: list[str] = field(default_factory=list)  # more overrides, e.g. '["train.max_steps=100"]'
    eval_args: list[str] = field(default_factory=list)  # more overrides of both evaluations, e.g. '["max_steps=200"]'
    trials: int | None = None  # protocol v1's trial count: refused, with the keys that replaced it

    def __post_init__(self) -> None:
        super().__post_init__()
        known = {"explore", "pretrained", "collect", "train", "eval"}
        _check(set(self.stages) <= known, f"demo stages must be among {sorted(known)}, got {self.stages}")
        _check(self.trials is None, "demo trials= is protocol v1; the demo evaluates layouts x starts paired "
                                    f"trials now: use layouts=N starts=M (defaults {self.layouts} x {self.starts})")
        _check(self.layouts > 0 and self.starts > 0, "demo layouts and starts must be positive")


@dataclass
class DaggerConfig(CollectConfig):
    """``python -m caveat.dagger``: DAgger rounds with the map-based expert as labeller (docs/policy.md)."""

    policy: str = "caveat-small"  # round 0's learner: a shipped policy, policy folder, run or checkpoint
    rounds: int = 2
    betas: list[float] = field(default_factory=lambda: [0.5, 0.25])  # per round (the last repeats)
    base_data: list[str] = field(default_factory=lambda: ["data/demos/small"])  # aggregated with every round
    out: str | None = "data/dagger"  # round r's demo files: <out>/round_<r>/<family>.h5
    runs_dir: str = "runs/dagger"  # round r's run: <runs_dir>/round_<r>
    train_preset: str = "cpu"  # train=... of the fine-tuning
    train_args: list[str] = field(default_factory=list)  # more overrides, e.g. '["train.max_steps=500"]'

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(self.rounds >= 1, f"dagger rounds must be >= 1, got {self.rounds}")
        _check(len(self.betas) >= 1 and all(0 <= b <= 1 for b in self.betas),
               f"dagger betas must be probabilities in [0, 1], got {self.betas}")
        _check(bool(self.dataset.families), "dagger needs dataset=<name>: the families and episodes of a round")


@dataclass
class Ros2TopicsConfig:
    """ROS 2 topic names (docs/deployment.md, "ROS 2"): what the node reads and writes."""

    points: str = "/os2/points"  # sensor_msgs/PointCloud2, the OS-2 scan in its own frame
    image: str = "/camera/image_mono"  # sensor_msgs/Image, mono8 (rgb8/bgr8 are converted)
    odometry: str = "/odom"  # nav_msgs/Odometry: the pose in the odometry frame
    plan: str = "/caveat/plan"  # nav_msgs/Path: the 8-waypoint plan, odometry frame
    waypoint: str = "/caveat/waypoint"  # geometry_msgs/PoseStamped: the waypoint to fly this period


@dataclass
class DdsConfig:
    """The DDS transport. ``config``: a Cyclone DDS XML file; None: this machine only (127.0.0.1, no
    multicast, unicast discovery on localhost). A real network interface is an explicit opt-in."""

    domain_id: int = 0  # ROS_DOMAIN_ID
    config: str | None = None

    def __post_init__(self) -> None:
        _check(0 <= self.domain_id <= 232, f"dds.domain_id must be in [0, 232] (ROS_DOMAIN_ID), got {self.domain_id}")


@dataclass
class Ros2NodeConfig:
    """``python -m caveat.deploy.ros2``: the receding-horizon planner as a ROS 2 node over DDS.

    Args:
        period: s between decisions (``trigger=timer``); the policy was trained at 1 Hz.
        trigger: ``timer`` (every ``period``) or ``odometry`` (one decision per new odometry message:
            lock-step with a simulator bridge).
        stale_periods: an input older than this many periods (or never received) is stale: the node
            publishes a hover at the current pose instead of a plan, and logs why.
        max_decisions: stop after this many decisions (0: run until interrupted).
        mount: the OS-2's position on the body (m), for the SDF guidance.
    """

    policy: str = "caveat-small"
    dds: DdsConfig = field(default_factory=DdsConfig)
    topics: Ros2TopicsConfig = field(default_factory=Ros2TopicsConfig)
    frame_id: str = "odom"  # the outputs' frame when the odometry names none (else the odometry's own)
    period: float = 1.0
    trigger: str = "timer"  # timer | odometry
    stale_periods: float = 2.0
    max_decisions: int = 0
    mount: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.12])
    seed: int = 0
    inference: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        _check(self.period > 0 and self.stale_periods > 0, "ros2 period and stale_periods must be positive")
        _check(self.trigger in ("timer", "odometry"), f"ros2 trigger must be timer or odometry, got {self.trigger!r}")
        _check(self.max_decisions >= 0, "ros2 max_decisions must be >= 0")


@dataclass
class SimBridgeConfig(SimConfig):
    """``python -m caveat.deploy.sim_bridge``: the simulator on the node's topics. Per step it publishes
    the scan, image and odometry (stamped with the simulation time), waits up to ``command_timeout``
    s for the node's waypoint of that stamp, and flies it (a hover when none came)."""

    dds: DdsConfig = field(default_factory=DdsConfig)
    topics: Ros2TopicsConfig = field(default_factory=Ros2TopicsConfig)
    frame_id: str = "odom"
    seed: int = 0
    steps: int = 0  # 0: env.max_steps
    command_timeout: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(self.command_timeout > 0 and self.steps >= 0, "sim_bridge needs command_timeout > 0, steps >= 0")


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="scene_tool_schema", node=SceneToolConfig)
    cs.store(name="collect_schema", node=CollectConfig)
    cs.store(name="demo_schema", node=DemoConfig)
    cs.store(name="dagger_schema", node=DaggerConfig)
    cs.store(name="train_schema", node=TrainRunConfig)
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="ros2_schema", node=Ros2NodeConfig)
    cs.store(name="sim_bridge_schema", node=SimBridgeConfig)
    cs.store(group="ablation", name="ablation_schema", node=AblationConfig)
    cs.store(group="model", name="model_schema", node=ModelConfig)
    cs.store(group="train", name="train_schema", node=TrainConfig)
    cs.store(group="expert", name="expert_schema", node=ExpertConfig)
    cs.store(group="dataset", name="dataset_schema", node=DatasetConfig)
    cs.store(group="env", name="env_schema", node=EnvConfig)
    cs.store(group="sensors", name="sensors_schema", node=SensorsConfig)
    cs.store(group="flight", name="flight_schema", node=FlightConfig)
    cs.store(group="coverage", name="coverage_schema", node=CoverageConfig)


def nonfinite_keys(node: Any, path: str = "") -> list[str]:
    """Dotted keys of every NaN or infinite number in a config (a DictConfig, dict, list or dataclass)."""
    if OmegaConf.is_config(node) or hasattr(node, "__dataclass_fields__"):
        node = OmegaConf.to_container(OmegaConf.structured(node) if not OmegaConf.is_config(node) else node,
                                      resolve=True, throw_on_missing=False)
    if isinstance(node, float):
        return [] if math.isfinite(node) else [path or "<value>"]
    if isinstance(node, dict):
        return [k for key, v in node.items() for k in nonfinite_keys(v, f"{path}.{key}" if path else str(key))]
    if isinstance(node, list | tuple):
        return [k for i, v in enumerate(node) for k in nonfinite_keys(v, f"{path}[{i}]")]
    return []


def check_finite(cfg: Any) -> None:
    """Every number of a configuration must be finite: a NaN or inf size, limit or rate would pass the
    range checks (``inf > 0``) and fail far away, in numerical code."""
    bad = nonfinite_keys(cfg)
    if bad:
        raise ConfigError(f"{', '.join(bad)}: must be a finite number (got NaN or inf)")


def to_object(cfg: Any) -> Any:
    """A DictConfig backed by a schema -> the dataclass instance (checks every number is finite, then
    runs every ``__post_init__``)."""
    check_finite(cfg)
    return OmegaConf.to_object(cfg)


@functools.cache
def _schema_node(schema: type) -> Any:
    """``OmegaConf.structured(schema)``, built once per schema: building it walks every nested dataclass,
    several times the cost of the deep copy that ``OmegaConf.merge`` makes of its first argument. Only
    :func:`compose` sees it, and merge never changes it (tests/reliability/test_bad_inputs.py)."""
    return OmegaConf.structured(schema)


def compose(schema: type, *overrides: Any) -> Any:
    """The dataclass ``schema`` with nested-dict or DictConfig ``overrides`` merged in, validated. A wrong
    type or an unknown key is a :class:`ConfigError` naming the key."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        merged = OmegaConf.merge(_schema_node(schema), *(OmegaConf.create(o) if isinstance(o, dict) else o
                                                         for o in overrides))
    except OmegaConfBaseException as e:
        where = getattr(e, "full_key", None) or ", ".join(k for o in overrides for k in _dotted(o))
        raise ConfigError(f"{str(e).splitlines()[0]} (key {where})") from e
    return to_object(merged)


def _dotted(node: Any, prefix: str = "") -> list[str]:
    if OmegaConf.is_config(node):
        node = OmegaConf.to_container(node)
    if not isinstance(node, dict) or not node:
        return [prefix] if prefix else []
    return [k for key, v in node.items() for k in _dotted(v, f"{prefix}.{key}" if prefix else str(key))]


def sim_config(**overrides: Any) -> SimConfig:
    """A :class:`SimConfig` from nested keyword overrides, e.g. ``sim_config(env={"family": "two_rooms"})``."""
    return compose(SimConfig, overrides)


def compose_entry(name: str, overrides: list[str]):
    """Entry point ``name``'s config (``configs/<name>.yaml``) with command-line style overrides, inside or
    outside a running Hydra app (the demo and DAgger run collection, training and evaluation this way)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    if GlobalHydra.instance().is_initialized():
        return hydra_compose(config_name=name, overrides=overrides)
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return hydra_compose(config_name=name, overrides=overrides)
