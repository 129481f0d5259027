"""ROS 2 interop over DDS without ROS (caveat.deploy.ros2): every message the node and the bridge write
decodes with rosbags' ROS 2 typestore (an independent CDR implementation) to the same fields, and back;
node + simulator bridge over DDS on the loopback interface give the in-process planner's plans; stale
inputs give a hover at the current pose; a malformed message is skipped. All traffic stays on 127.0.0.1
(the default transport), on test-only domain ids."""

import math
import threading

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
rosbags = pytest.importorskip("rosbags.typesys")

pytestmark = pytest.mark.xdist_group("dds")  # DDS domain 97 on loopback: one module at a time (conftest CONFLICTS)

from omegaconf import OmegaConf  # noqa: E402

from caveat.config import DdsConfig, Ros2NodeConfig, SimBridgeConfig  # noqa: E402
from caveat.deploy.ros2 import msgs as M  # noqa: E402
from caveat.deploy.ros2.dds import LOOPBACK, dds_topic, dds_xml  # noqa: E402
from caveat.errors import ConfigError  # noqa: E402

TYPESTORE = rosbags.get_typestore(rosbags.Stores.ROS2_HUMBLE)


def decode(msg):
    return TYPESTORE.deserialize_cdr(msg.serialize(), M.ROS_TYPES[type(msg)])


def test_every_message_decodes_with_the_ros2_typestore_to_the_same_fields():
    rng = np.random.default_rng(0)
    head = M.Header(M.stamp(12.25), "os2")
    pts = rng.normal(0, 3, (50, 3)).astype(np.float32)
    cloud = decode(M.cloud_msg(pts, head))
    assert (cloud.header.stamp.sec, cloud.header.stamp.nanosec, cloud.header.frame_id) == (12, 250_000_000, "os2")
    assert [f.name for f in cloud.fields] == ["x", "y", "z"] and cloud.point_step == 12 and cloud.width == 50
    np.testing.assert_array_equal(np.frombuffer(cloud.data.tobytes(), "<f4").reshape(-1, 3), pts)

    img = rng.integers(0, 256, (24, 32), dtype=np.uint8)
    image = decode(M.image_msg(img, head))
    assert image.encoding == "mono8" and (image.height, image.width, image.step) == (24, 32, 32)
    np.testing.assert_array_equal(image.data.reshape(24, 32), img)

    q = np.array([math.cos(0.35), 0.0, 0.0, math.sin(0.35)])
    odom = decode(M.odometry_msg(np.r_[1.0, -2.0, 1.2, q], M.Header(M.stamp(3.0), "odom")))
    o = odom.pose.pose.orientation
    assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, q[3], q[0]) and odom.pose.pose.position.y == -2.0
    assert odom.child_frame_id == "base_link" and len(odom.pose.covariance) == 36

    plan = np.c_[rng.normal(0, 2, (8, 3)), rng.uniform(-3, 3, 8)].astype(np.float32)
    path = decode(M.path_msg(plan, M.Header(M.stamp(3.0), "odom")))
    assert len(path.poses) == 8 and path.header.frame_id == "odom"
    for ps, wp in zip(path.poses, plan, strict=True):
        q = ps.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2))
        assert [ps.pose.position.x, ps.pose.position.y, ps.pose.position.z] == pytest.approx(wp[:3].tolist(), abs=1e-6)
        assert yaw == pytest.approx(float(wp[3]), abs=1e-6)

    # and back: what a ROS 2 publisher writes (rosbags' serialiser) is what the node reads
    raw = TYPESTORE.serialize_cdr(path, "nav_msgs/msg/Path")
    np.testing.assert_allclose(M.path_plan(M.Path.deserialize(raw)), plan, atol=1e-6)
    raw = TYPESTORE.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2")
    np.testing.assert_array_equal(M.cloud_points(M.PointCloud2.deserialize(raw)), pts)
    # ROS 2's names on the wire
    assert M.PointCloud2.__idl_typename__ == "sensor_msgs::msg::dds_::PointCloud2_"
    assert dds_topic("/os2/points") == "rt/os2/points"


def test_the_default_transport_stays_on_the_loopback_interface(tmp_path):
    assert dds_xml(DdsConfig()) == LOOPBACK
    assert '<NetworkInterface address="127.0.0.1"/>' in LOOPBACK
    assert "<AllowMulticast>false</AllowMulticast>" in LOOPBACK
    assert '<Peer address="127.0.0.1"/>' in LOOPBACK
    with pytest.raises(ConfigError, match="not a file"):
        dds_xml(DdsConfig(config=str(tmp_path / "none.xml")))
    with pytest.raises(ConfigError, match="absolute"):
        dds_topic("odom")


def test_a_dds_config_that_cyclone_refuses_is_one_line_and_exit_2(tmp_path):
    """Issue 41: a dds.config file that Cyclone DDS refuses ended the node with DDSException's traceback and
    exit status 1. An invalid file opens no socket: nothing leaves the loopback default of the other tests."""
    import subprocess
    import sys

    from caveat.deploy.ros2.dds import participant

    bad = tmp_path / "bad.xml"
    bad.write_text('<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any"><General><Bogus>1</Bogus>'
                   "</General></Domain></CycloneDDS>")
    with pytest.raises(ConfigError, match=f"Cyclone DDS cannot start domain 96 with dds.config {bad}"):
        participant(DdsConfig(domain_id=96, config=str(bad)))
    p = subprocess.run([sys.executable, "-m", "caveat.deploy.ros2", f"dds.config={bad}", "dds.domain_id=96",
                        "max_decisions=1"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.splitlines()[-1].startswith(f"error: Cyclone DDS cannot start domain 96 with dds.config {bad}")


class FakePlanner:
    def __init__(self, horizon=8):
        cfg = type("C", (), {"horizon": horizon, "image_channels": [4, 8]})()  # images of 4 x 4 and more
        self.policy = type("P", (), {"cfg": cfg, "checkpoint": {
            "data": {"points_shape": [16, 3], "image_shape": [6, 8]}}})()
        self.calls = []

    def act(self, obs):
        self.calls.append(obs)
        p = obs["pose"]
        return np.tile(np.r_[p[:3] + [0.5, 0.0, 0.0], 0.0], (8, 1)).astype(np.float32)


def test_stale_or_missing_inputs_give_a_hover_and_malformed_messages_are_skipped():
    from caveat.deploy.ros2.node import PlannerNode

    now = [0.0]
    node = PlannerNode(Ros2NodeConfig(period=1.0, stale_periods=2.0), FakePlanner(), clock=lambda: now[0])
    sent = []
    node.publish = lambda path, wp: sent.append((M.path_plan(path), M.pose_waypoint(wp), path.header.stamp))
    assert node.decide() is None and not sent  # no odometry: no pose to hold, nothing published
    pose = np.array([1.0, 2.0, 1.2, math.cos(0.2), 0, 0, math.sin(0.2)], np.float32)
    node.on_odometry(M.odometry_msg(pose, M.Header(M.stamp(0.0), "odom")))
    plan, why = node.decide()
    assert why == "no scan received yet" and np.allclose(plan, [1.0, 2.0, 1.2, 0.4], atol=1e-6)
    head = M.Header(M.stamp(0.0), "os2")
    node.on_points(M.cloud_msg(np.random.default_rng(0).normal(0, 2, (40, 3)), head))  # 40 points -> FPS to 16
    node.on_image(M.image_msg(np.zeros((12, 16), np.uint8), head))  # resized to the policy's 6 x 8
    plan, why = node.decide()
    assert why == "" and len(node.planner.calls) == 1
    obs = node.planner.calls[0]
    assert obs["points"].shape == (16, 3) and obs["image"].shape == (6, 8)
    assert np.allclose(sent[-1][1], [1.5, 2.0, 1.2, 0.0]) and sent[-1][2] == M.stamp(0.0)

    now[0] = 2.5  # fresh scan and image, but the odometry is 2.5 s old: hover at the last pose
    node.on_points(M.cloud_msg(np.ones((16, 3)), M.Header(M.stamp(2.5), "os2")))
    node.on_image(M.image_msg(np.zeros((6, 8), np.uint8), M.Header(M.stamp(2.5), "camera")))
    plan, why = node.decide()
    assert why.startswith("odometry is 2.50 s old") and len(node.planner.calls) == 1
    assert np.allclose(sent[-1][1], [1.0, 2.0, 1.2, 0.4], atol=1e-6) and np.allclose(sent[-1][0], sent[-1][1])
    assert node.hovers == 2

    bad = M.cloud_msg(np.ones((4, 3)), head)
    bad.fields = bad.fields[:2]  # no z
    node.on_points(bad)
    node.on_image(M.Image(head, 2, 2, "32FC1", 0, 8, [0] * 16))
    node.on_odometry(M.odometry_msg(np.array([0, 0, 1, 2.0, 0, 0, 0]), M.Header(M.stamp(3.0), "odom")))
    assert node.skipped == 3 and node.odometry.stamp == M.stamp(0.0)


def _node_stepper(**cfg):
    """A node on a fake clock and planner, and ``step(t, x, stamp)``: at clock time t, a scan, image and
    odometry at (x, 0, 1.2) stamped ``stamp`` (default t), then a decision; it returns the waypoint sent."""
    from caveat.deploy.ros2.node import PlannerNode

    now = [0.0]
    node = PlannerNode(Ros2NodeConfig(period=1.0, **cfg), FakePlanner(), clock=lambda: now[0])
    sent = []
    node.publish = lambda path, wp: sent.append(M.pose_waypoint(wp))

    def step(t, x, stamp=None, image=None):
        now[0] = t
        head = M.Header(M.stamp(t if stamp is None else stamp), "odom")
        node.on_points(M.cloud_msg(np.ones((16, 3)), head))
        node.on_image(M.image_msg(np.zeros((6, 8), np.uint8) if image is None else image, head))
        node.on_odometry(M.odometry_msg(np.array([x, 0, 1.2, 1, 0, 0, 0]), head))
        node.decide()
        return sent[-1]

    return node, step


def test_a_future_stamped_odometry_is_a_counted_glitch_not_a_lock_out():
    """Issue 41: one odometry at 50 m stamped 1e6 s used to lock the node out (every later message was
    older, so skipped as out of order, and the waypoint stayed at [50, 0, 1.2] forever)."""
    node, step = _node_stepper()
    for t in range(3):
        step(t, 0.1 * t)
    step(3, 50.0, stamp=1e6)  # 1e6 s ahead: rejected, the node keeps following the real stamps
    for t in range(4, 8):
        wp = step(t, 0.1 * t)
    np.testing.assert_allclose(wp, [0.7 + 0.5, 0, 1.2, 0], atol=1e-6)  # planned from the real pose at t = 7
    assert node.odometry.stamp == M.stamp(7.0) and node.hovers == 0
    assert node.out_of_line == 1 and node.resyncs == 0 and node.skipped == 1

    # within future_tolerance of the clock time since the last odometry: in line (a simulator faster than real time)
    node, step = _node_stepper(future_tolerance=10.0)
    step(0, 0.0)
    step(0.1, 0.1, stamp=9.0)
    assert node.out_of_line == 0 and node.odometry.stamp == M.stamp(9.0)

    # a glitch that came first, or a restarted simulator: resync_after messages in line with each other win
    node, step = _node_stepper(resync_after=3)
    step(0, 50.0, stamp=1e6)
    assert step(1, 0.1)[0] == pytest.approx(50.5) and step(2, 0.2)[0] == pytest.approx(50.5)  # 2 out of line
    np.testing.assert_allclose(step(3, 0.3), [0.8, 0, 1.2, 0], atol=1e-6)  # the third: the new timeline
    assert node.out_of_line == 2 and node.resyncs == 1 and node.odometry.stamp == M.stamp(3.0)
    step(4, 60.0, stamp=2.5)  # older than the latest, out of order, as before
    step(5, 0.5)
    assert node.out_of_line == 3 and node.odometry.stamp == M.stamp(5.0) and node.resyncs == 1


def test_an_image_the_planner_refuses_gives_a_hover_naming_it():
    """Issue 41: a 1 x 1 image used to be resized to the policy's shape and planned from, though the
    planner refuses an image smaller than its image encoder takes (ObservationError)."""
    node, step = _node_stepper()
    np.testing.assert_allclose(step(0, 1.0), [1.5, 0, 1.2, 0], atol=1e-6)  # a plan
    np.testing.assert_allclose(step(1, 1.0, image=np.full((1, 1), 128, np.uint8)), [1.0, 0, 1.2, 0], atol=1e-6)
    assert node.last_reason == ("the observation was refused: observation 'image' of shape (1, 1) is too small for "
                                "the image encoder (at least 4 x 4 pixels)")
    assert len(node.planner.calls) == 1 and node.hovers == 1
    np.testing.assert_allclose(step(2, 1.0), [1.5, 0, 1.2, 0], atol=1e-6)  # a good image again: a plan


def test_node_and_bridge_over_dds_fly_the_in_process_plans():
    """20 decision steps in closed loop over DDS (loopback, domain 97): the same plans as the in-process
    planner flying the same waypoints (through the PoseStamped the UAV would receive) on the same seeds."""
    from caveat.deploy.ros2.__main__ import make_node
    from caveat.deploy.ros2.bridge import SimBridge
    from caveat.sim.env import CaveatEnv

    steps, seed = 20, 5
    node_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(Ros2NodeConfig), {
        "dds": {"domain_id": 97}, "trigger": "odometry", "max_decisions": steps, "seed": seed}))
    bridge_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(SimBridgeConfig), {
        "dds": {"domain_id": 97}, "env": {"family": "complex_topology_test"}, "steps": steps, "seed": seed}))
    node = make_node(node_cfg).attach()
    spin = threading.Thread(target=node.spin, daemon=True)
    spin.start()
    env = CaveatEnv(bridge_cfg)
    bridge = SimBridge(bridge_cfg, env)
    out = bridge.run()
    spin.join(timeout=10)
    assert out["steps"] == steps and out["timeouts"] == 0 and node.hovers == 0 and node.decisions == steps

    planner = make_node(node_cfg).planner  # the same policy and planner seed, in process
    obs, _ = env.reset(seed=seed)
    for k in range(steps):
        plan = planner.act(obs)
        np.testing.assert_allclose(bridge.plans[k], plan, atol=1e-5, err_msg=f"step {k}")
        wp = M.pose_waypoint(M.waypoint_pose(plan[0], M.Header()))
        obs, *_ = env.step(wp)
    env.close()
    assert out["distance"] > 2.0  # it flew
