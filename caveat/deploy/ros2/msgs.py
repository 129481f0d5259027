"""The ROS 2 messages caveat speaks, as DDS types (docs/deployment.md, "ROS 2").

ROS 2 (rmw_cyclonedds, rmw_fastrtps) maps a message ``pkg/msg/Name`` to the DDS type
``pkg::msg::dds_::Name_`` and a topic ``/name`` to the DDS topic ``rt/name``; the payload is
XCDR1 little-endian, the layout below field for field (ROS 2 Humble and later). These IDL structs
let ``cyclonedds`` read and write them without a ROS install; tests/deploy/test_ros2.py decodes
every one with rosbags' ROS 2 typestore, an independent CDR implementation.

Conversions between the messages and caveat's observations and plans follow the message
documentation: ``geometry_msgs/Quaternion`` is (x, y, z, w), caveat's poses are (w, x, y, z);
``sensor_msgs/PointCloud2`` may carry any fields, the x, y, z float32 ones are read.
"""

# no ``from __future__ import annotations``: cyclonedds reads the field types from real annotations
from dataclasses import dataclass, field

import numpy as np
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32

from caveat.errors import ObservationError
from caveat.geometry.transforms import quat_to_yaw, yaw_to_quat


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class PointField(IdlStruct, typename="sensor_msgs::msg::dds_::PointField_"):
    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 1


@dataclass
class PointCloud2(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)
    is_dense: bool = False


@dataclass
class PointCloud2Bytes(IdlStruct, typename="sensor_msgs::msg::dds_::PointCloud2_"):
    """:class:`PointCloud2` as read by the node (:func:`cloud_from_cdr`): ``data`` as bytes, one copy,
    instead of a list of ints. The same CDR (a uint32 length, then the octets); never a topic's type."""

    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: bytes = b""
    is_dense: bool = False


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


ROS_TYPES = {String: "std_msgs/msg/String", Time: "builtin_interfaces/msg/Time", Header: "std_msgs/msg/Header",
             PointField: "sensor_msgs/msg/PointField", PointCloud2: "sensor_msgs/msg/PointCloud2",
             Image: "sensor_msgs/msg/Image", Point: "geometry_msgs/msg/Point",
             Quaternion: "geometry_msgs/msg/Quaternion", Pose: "geometry_msgs/msg/Pose",
             PoseWithCovariance: "geometry_msgs/msg/PoseWithCovariance", Vector3: "geometry_msgs/msg/Vector3",
             Twist: "geometry_msgs/msg/Twist", TwistWithCovariance: "geometry_msgs/msg/TwistWithCovariance",
             Odometry: "nav_msgs/msg/Odometry", PoseStamped: "geometry_msgs/msg/PoseStamped",
             Path: "nav_msgs/msg/Path"}
FLOAT32 = 7  # sensor_msgs/PointField datatype


# -- conversions ---------------------------------------------------------------------------------------
def stamp(t: float) -> Time:
    ns = round(t * 1e9)  # whole nanoseconds first: the seconds carry when the fraction rounds up
    return Time(int(ns // 1_000_000_000), int(ns % 1_000_000_000))


def seconds(t: Time) -> float:
    return t.sec + t.nanosec * 1e-9


def cloud_msg(points: np.ndarray, header: Header) -> PointCloud2:
    """An unorganised cloud (1 x N) of float32 x, y, z."""
    p = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
    fields = [PointField(n, 4 * i, FLOAT32, 1) for i, n in enumerate("xyz")]
    return PointCloud2(header, 1, len(p), fields, False, 12, 12 * len(p), list(p.tobytes()), True)


def cloud_from_cdr(raw: bytes) -> PointCloud2Bytes:
    """A PointCloud2's CDR payload (:func:`caveat.deploy.ros2.dds.take_raw`) with its data as bytes."""
    return PointCloud2Bytes.deserialize(raw)


def cloud_points(msg: PointCloud2 | PointCloud2Bytes, max_points: int = 0) -> np.ndarray:
    """The finite x, y, z points (M, 3) float32 of a cloud of any layout; ObservationError if it has none.
    ``max_points`` > 0: a bigger cloud is first thinned by a stride to at most that many points (numpy on
    the raw rows: O(N), before any per-point work)."""
    names = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in names]
    if missing:
        raise ObservationError(f"PointCloud2 has no {', '.join(missing)} field (fields: {sorted(names)})")
    if any(names[n].datatype != FLOAT32 for n in "xyz"):
        raise ObservationError("PointCloud2 x, y, z must be float32 (datatype 7)")
    w, h = int(msg.width), int(msg.height)
    step, row = int(msg.point_step), int(msg.row_step)
    if any(names[a].offset + 4 > step for a in "xyz"):
        raise ObservationError(f"PointCloud2 field offsets {[names[a].offset for a in 'xyz']} do not fit its "
                               f"point_step {step}")
    if row < w * step:
        raise ObservationError(f"PointCloud2 row_step {row} is shorter than width {w} x point_step {step}")
    data = bytes(msg.data)
    if len(data) < h * row:
        raise ObservationError(f"PointCloud2 holds {len(data)} bytes, fewer than {h} rows x {row} bytes")
    rows = np.frombuffer(data[: h * row], np.uint8).reshape(h, row)[:, : w * step]  # row padding dropped
    raw = rows.reshape(h * w, step)
    if max_points and len(raw) > max_points:
        raw = raw[:: -(-len(raw) // max_points)]
    dt = np.dtype(">f4" if msg.is_bigendian else "<f4")
    xyz = np.stack([raw[:, names[a].offset:names[a].offset + 4].copy().view(dt)[:, 0] for a in "xyz"], 1)
    return xyz[np.isfinite(xyz).all(axis=1)].astype(np.float32)


def image_msg(image: np.ndarray, header: Header) -> Image:
    img = np.ascontiguousarray(image, np.uint8)
    h, w = img.shape
    return Image(header, h, w, "mono8", 0, w, list(img.tobytes()))


def image_array(msg: Image) -> np.ndarray:
    """A mono8 image (H, W) uint8; rgb8/bgr8 are converted to luminance; other encodings are refused."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    channels = {"mono8": 1, "rgb8": 3, "bgr8": 3}.get(msg.encoding)
    if channels is None:
        raise ObservationError(f"Image encoding {msg.encoding!r} is not supported (mono8, rgb8 or bgr8)")
    data = bytes(msg.data)
    if h == 0 or w == 0:
        raise ObservationError(f"Image is empty ({h} x {w})")
    if step < w * channels or len(data) < h * step:
        raise ObservationError(f"Image of {h} x {w} {msg.encoding} holds {len(data)} bytes with step {step}")
    rows = np.frombuffer(data[: h * step], np.uint8).reshape(h, step)[:, : w * channels]
    if channels == 1:
        return rows.copy()
    px = rows.reshape(h, w, 3).astype(np.float32)
    r, g, b = (px[..., 0], px[..., 1], px[..., 2]) if msg.encoding == "rgb8" else (px[..., 2], px[..., 1], px[..., 0])
    return np.clip(np.rint(0.299 * r + 0.587 * g + 0.114 * b), 0, 255).astype(np.uint8)


def odometry_msg(pose7: np.ndarray, header: Header, child_frame_id: str = "base_link") -> Odometry:
    p = np.asarray(pose7, float)
    pose = Pose(Point(*p[:3]), Quaternion(p[4], p[5], p[6], p[3]))
    return Odometry(header, child_frame_id, PoseWithCovariance(pose))


def odometry_pose(msg: Odometry) -> np.ndarray:
    """caveat's pose (7,) [x, y, z, qw, qx, qy, qz] float32 from an Odometry message."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    return np.array([p.x, p.y, p.z, q.w, q.x, q.y, q.z], np.float32)


def observation_msgs(obs: dict, st: Time, frame_id: str) -> tuple[PointCloud2, Image, Odometry]:
    """One decision's observation as a UAV publishes it, stamped ``st``: the scan in the sensor's frame
    (``os2``), the camera (``camera``) and the pose in the odometry frame ``frame_id``."""
    return (cloud_msg(obs["points"], Header(st, "os2")), image_msg(obs["image"], Header(st, "camera")),
            odometry_msg(obs["pose"], Header(st, frame_id)))


def waypoint_pose(wp: np.ndarray, header: Header) -> PoseStamped:
    """A waypoint [x, y, z, yaw] as a PoseStamped (yaw about z)."""
    x, y, z, yaw = (float(v) for v in wp)
    w, qx, qy, qz = yaw_to_quat(yaw)
    return PoseStamped(header, Pose(Point(x, y, z), Quaternion(qx, qy, qz, w)))


def pose_waypoint(msg: PoseStamped) -> np.ndarray:
    p, q = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z, quat_to_yaw([q.w, q.x, q.y, q.z])], np.float32)


def path_msg(plan: np.ndarray, header: Header) -> Path:
    return Path(header, [waypoint_pose(wp, header) for wp in np.asarray(plan)])


def path_plan(msg: Path) -> np.ndarray:
    return np.stack([pose_waypoint(p) for p in msg.poses]) if msg.poses else np.zeros((0, 4), np.float32)
