"""The simulator's schemas (docs/simulator.md): the scene family or mesh, the sensors, the flight layer,
the coverage reference and the servoing task's scenes.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from caveat.errors import require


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
    # a building of several storeys: their floor heights, lowest first (m, after scale and up axis); the flight
    # band, the expert's box and the coverage reference then span them all (docs/simulator.md); None: one storey
    levels: list[float] | None = None

    def __post_init__(self) -> None:
        require(self.up_axis == "auto" or self.up_axis.lstrip("+-") in ("x", "y", "z"),
               f"mesh.up_axis must be auto, x, y or z (optionally signed), got {self.up_axis!r}")
        require(math.isfinite(self.scale) and self.scale > 0,
               f"mesh.scale must be a positive finite number, got {self.scale}")
        require(self.bbox is None or len(self.bbox) == 6, "mesh.bbox must have 6 numbers")
        if self.bbox is not None:
            require(all(self.bbox[i] < self.bbox[i + 3] for i in range(3)), f"mesh.bbox is empty: {self.bbox}")
        require(self.start is None or len(self.start) == 4, "mesh.start must be [x, y, z, yaw]")
        require(self.levels is None or (len(self.levels) >= 1 and all(math.isfinite(z) for z in self.levels)
                                        and list(self.levels) == sorted(self.levels)),
               f"mesh.levels must be finite floor heights, lowest first, got {self.levels}")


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
        require(self.max_steps > 0, f"env.max_steps must be positive, got {self.max_steps}")
        require(self.start_margin >= 0, "env.start_margin must be >= 0")
        if self.family == "mesh":
            require(bool(self.mesh.path), "env=mesh needs env.mesh.path=<file>")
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
        require(self.channels > 0 and self.columns > 0, "os2.channels and os2.columns must be positive")
        require(0 < self.vfov_deg < 180, f"os2.vfov_deg must be in (0, 180), got {self.vfov_deg}")
        require(0 <= self.min_range < self.max_range, "os2 needs 0 <= min_range < max_range")
        require(self.noise_std >= 0 and 0 <= self.dropout < 1, "os2 needs noise_std >= 0, 0 <= dropout < 1")
        require(self.num_points > 0, "os2.num_points must be positive")
        require(len(self.mount) == 3, "os2.mount must be [x, y, z]")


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
        require(0 < self.hfov_deg <= 360, f"forward.hfov_deg must be in (0, 360], got {self.hfov_deg}")
        require(0 < self.vfov_deg < 180, f"forward.vfov_deg must be in (0, 180), got {self.vfov_deg}")
        require(self.columns > 0 and self.rows > 0, "forward lidar needs positive columns and rows")
        require(self.max_range > 0, "forward lidar max_range must be positive")
        require(len(self.mount) == 3, "forward.mount must be [x, y, z]")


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
            require(getattr(self, name) > 0, f"camera.{name} must be positive, got {getattr(self, name)}")
        require(self.width <= self.native_width and self.height <= self.native_height,
               f"camera output size width x height = {self.width} x {self.height} cannot exceed the native size "
               f"native_width x native_height = {self.native_width} x {self.native_height}")
        require(0 < self.hfov_deg < 170, f"camera.hfov_deg must be in (0, 170), got {self.hfov_deg}")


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
        require(self.ray_backend in ("auto", "caveat", "embree"),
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
        require(self.trajectory in ("tracker", "min_snap"),
               f"flight.trajectory must be tracker or min_snap, got {self.trajectory!r}")
        for name in ("v_max", "a_max", "yaw_rate_max", "yaw_acc_max"):
            require(getattr(self, name) > 0, f"flight.{name} must be positive, got {getattr(self, name)}")
        require(0 < self.control_dt <= self.decision_dt, "flight needs 0 < control_dt <= decision_dt")
        require(self.radius > 0 and self.contact_tol > 0, "flight.radius and contact_tol must be positive")
        require(self.z_min < self.z_max, "flight.z_min must be below z_max")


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
        require(self.voxel > 0, "coverage.voxel must be positive")
        require(self.z_band is None or (len(self.z_band) == 2 and self.z_band[0] < self.z_band[1]),
               f"coverage.z_band must be [low, high], got {self.z_band}")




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
        require(self.success_distance > 0, f"servoing.success_distance must be positive, got {self.success_distance}")
        require(0 < self.standoff < self.success_distance + 0.5,
               f"servoing needs 0 < standoff < success_distance + 0.5, got {self.standoff}, {self.success_distance}")
        require(len(self.z_band) == 2 and self.z_band[0] < self.z_band[1], "servoing.z_band must be [low, high]")
        require(len(self.start_distance) == 2 and 0 < self.start_distance[0] < self.start_distance[1],
               "servoing.start_distance must be [near, far] with 0 < near < far")
        require(0 < self.start_angle_deg < 90 and 0 <= self.start_yaw_deg < 45,
               "servoing needs 0 < start_angle_deg < 90 and 0 <= start_yaw_deg < 45")
        require(0 < self.yaw_gain <= 1 and self.hold_steps >= 0 and self.max_steps > 0,
               "servoing needs 0 < yaw_gain <= 1, hold_steps >= 0, max_steps > 0")
        require(0 <= self.demo_noise_p <= 1, f"servoing.demo_noise_p must be in [0, 1], got {self.demo_noise_p}")
        require(self.demo_noise_pos >= 0 and self.demo_noise_yaw_deg >= 0,
               "servoing.demo_noise_pos and servoing.demo_noise_yaw_deg must be >= 0")
