"""The ROS 2 interface's schemas (docs/deployment.md): topic names and the DDS transport.

Validation and derived values live in ``__post_init__`` (called by :func:`caveat.config.to_object`),
never in YAML. Units: metres, seconds, degrees where the name says ``_deg``, radians otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

from caveat.errors import require


@dataclass
class Ros2TopicsConfig:
    """ROS 2 topic names (docs/deployment.md, "ROS 2"): what the node reads and writes."""

    points: str = "/os2/points"  # sensor_msgs/PointCloud2, the OS-2 scan in its own frame
    image: str = "/camera/image_mono"  # sensor_msgs/Image, mono8 (rgb8/bgr8 are converted)
    odometry: str = "/odom"  # nav_msgs/Odometry: the pose in the odometry frame
    plan: str = "/caveat/plan"  # nav_msgs/Path: the 8-waypoint plan, odometry frame
    waypoint: str = "/caveat/waypoint"  # geometry_msgs/PoseStamped: the waypoint to fly this period
    status: str = "/caveat/status"  # std_msgs/String, once per decision: "plan" or "hover: <reason>"


@dataclass
class DdsConfig:
    """The DDS transport. ``config``: a Cyclone DDS XML file; None: this machine only (127.0.0.1, no
    multicast, unicast discovery on localhost). A real network interface is an explicit opt-in."""

    domain_id: int = 0  # ROS_DOMAIN_ID
    config: str | None = None

    def __post_init__(self) -> None:
        require(0 <= self.domain_id <= 232, f"dds.domain_id must be in [0, 232] (ROS_DOMAIN_ID), got {self.domain_id}")
