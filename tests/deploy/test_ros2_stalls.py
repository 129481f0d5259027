"""Issue 41, item 7: the ROS 2 node's loop used to stall on a big cloud (1 M points: 4.3 s, 4 M: 24 s, read,
decoded and farthest-point sampled on the loop) and on its cold first decision, neither hovering nor
reporting meanwhile. Clouds are now reduced on their own thread, newest only, after a stride; the loop keeps
its period and says why it hovers; a warm-up plans once before the node reads anything. Transport-free
(no DDS), on a real clock, with count-based checks only."""

import threading
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from caveat.config import Ros2NodeConfig  # noqa: E402
from caveat.deploy.ros2 import msgs as M  # noqa: E402
from tests.deploy.test_ros2 import FakePlanner  # noqa: E402


def _wait(cond, timeout=60.0, feed=lambda: None):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        feed()
        time.sleep(0.005)
    return cond()


def test_the_loop_keeps_deciding_and_says_why_while_a_big_cloud_is_reduced(monkeypatch):
    import caveat.deploy.ros2.node as node_mod

    entered, release, sizes = threading.Event(), threading.Event(), []
    fps = node_mod.farthest_point_sample

    def gated_fps(pts, n, ordered):  # the cloud's reduction lasts until the test has seen the loop decide
        sizes.append(len(pts))
        entered.set()
        release.wait(60)
        return fps(pts, n, ordered=ordered)

    monkeypatch.setattr(node_mod, "farthest_point_sample", gated_fps)
    node = node_mod.PlannerNode(Ros2NodeConfig(period=0.02, stale_periods=2.0), FakePlanner())
    node.readers = []  # no transport: the test hands the node its inputs
    status = []
    node.report = status.append

    def feed():
        head = M.Header(M.stamp(time.monotonic()), "odom")
        node.on_image(M.image_msg(np.zeros((6, 8), np.uint8), head))
        node.on_odometry(M.odometry_msg(np.array([1.0, 0, 1.2, 1, 0, 0, 0]), head))

    feed()
    node.on_points(M.cloud_msg(np.ones((16, 3)), M.Header(M.stamp(0.0), "os2")))  # the policy's 16: no FPS
    spin = threading.Thread(target=node.spin, kwargs={"poll_s": 0.001}, daemon=True)
    spin.start()
    try:
        assert _wait(lambda: "plan" in status, feed=feed), status[-3:]
        big = np.random.default_rng(0).normal(0, 4, (200_000, 3)).astype(np.float32)
        node.cloud_pending = M.cloud_from_cdr(M.cloud_msg(big, M.Header(M.stamp(1.0), "os2")).serialize())
        assert _wait(entered.is_set, feed=feed), "the ingest thread never reduced the cloud"
        seen = len(status)
        # the reduction holds: the loop goes on deciding at its period, and says why it hovers
        assert _wait(lambda: len(status) >= seen + 20 and status[-1].startswith("hover: "), feed=feed), status[-3:]
        assert status[-1].startswith("hover: scan is") and "a cloud of 200,000 points being reduced for" in status[-1]
        assert sizes == [50_000]  # thinned by a stride (4) to at most FPS_MAX before FPS
        release.set()
        assert _wait(lambda: node.points.stamp == M.stamp(1.0) and status[-1] == "plan", feed=feed), status[-3:]
        assert node.points.value.shape == (16, 3) and node.reducing is None
    finally:
        release.set()
        node.stopped.set()
        spin.join(timeout=10)
    assert not spin.is_alive() and node.hovers >= 20


def test_a_cloud_is_read_from_cdr_as_bytes_and_thinned_by_a_stride():
    pts = np.random.default_rng(1).normal(0, 3, (100, 3)).astype(np.float32)
    msg = M.cloud_from_cdr(M.cloud_msg(pts, M.Header(M.stamp(2.5), "os2")).serialize())
    assert isinstance(msg.data, bytes) and msg.header.stamp == M.stamp(2.5) and msg.width == 100
    np.testing.assert_array_equal(M.cloud_points(msg), pts)
    np.testing.assert_array_equal(M.cloud_points(msg, max_points=30), pts[::4])  # ceil(100 / 30) = 4
    np.testing.assert_array_equal(M.cloud_points(msg, max_points=100), pts)


class CountingPlanner(FakePlanner):
    def reset(self, seed=None):
        self.seeds = [*getattr(self, "seeds", []), seed]


def test_warm_up_plans_before_the_first_decision_and_resets_the_planner():
    from caveat.deploy.ros2.node import PlannerNode

    node = PlannerNode(Ros2NodeConfig(seed=7), CountingPlanner())
    node.warm_up()
    assert [o["points"].shape for o in node.planner.calls] == [(16, 3), (16, 3)]
    assert node.planner.calls[0]["image"].shape == (6, 8) and node.planner.seeds == [7]
    assert node.decisions == 0 and node.points.value is None and node.first_plan_ms is None


def test_a_warmed_up_planner_plans_as_a_fresh_one():
    """The warm-up leaves no trace in the plans: caveat-small warmed by the node and a fresh planner give the
    same first two plans on the same seed (the rolling initialisation and the noise start afresh)."""
    from omegaconf import OmegaConf

    from caveat.deploy.ros2.__main__ import make_node
    from caveat.inference.receding_horizon import RecedingHorizonPlanner
    from caveat.train.sources import load_policy

    c = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(Ros2NodeConfig), {"seed": 3}))
    warmed = make_node(c).planner
    fresh = RecedingHorizonPlanner(load_policy(c.policy), c.inference, tuple(c.mount))
    fresh.reset(c.seed)
    d = np.random.default_rng(2).normal(size=(1024, 3))
    obs = {"points": (4.0 * d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32),
           "image": np.random.default_rng(3).integers(0, 256, (100, 160), dtype=np.uint8),
           "pose": np.array([0.5, -0.2, 1.2, 1, 0, 0, 0], np.float32)}
    for _ in range(2):
        np.testing.assert_array_equal(warmed.act(obs), fresh.act(obs))
    assert len(warmed.latency_ms) == 2  # the warm-up's steps are not counted
