"""The deployment path's latencies (docs/deployment.md): a ROS 2 decision of ``caveat-small`` end to end.

- ``encode_*_ms``: one observation as the bridge publishes it (PointCloud2 of 1024 points, a 160 x 100
  mono8 Image, Odometry) serialised to CDR; ``decode_*_ms``: read back by the node (CDR -> numpy), and
  ``fps_16k_to_1024_ms``: a real OS-2 frame (16,384 points) reduced to the policy's 1024;
- ``plan_torch_ms`` / ``plan_onnx_ms``: the planner step on those observations, torch and onnxruntime
  backends (same policy, same seeds: the in-run baseline of the ONNX backend);
- ``dds_round_trip_ms``: in closed loop over DDS on the loopback interface (node + simulator bridge in
  one process, ``trigger=odometry``), from the bridge publishing a step's messages to its receiving
  the waypoint, minus nothing: transport, conversion and planning together; ``dds_overhead_ms`` is
  that minus the node's planning time.
"""

from __future__ import annotations

import statistics
import threading
import time

import numpy as np

from caveat.bench import median_seconds


def _ms(fn, repeat):
    return round(1e3 * median_seconds(fn, repeat), 3)


def run(repeat: int = 20, seed: int = 0) -> dict:
    from omegaconf import OmegaConf

    from caveat.config import Ros2NodeConfig, SimBridgeConfig
    from caveat.deploy.ros2 import msgs as M
    from caveat.deploy.ros2.__main__ import make_node
    from caveat.deploy.ros2.bridge import SimBridge
    from caveat.geometry.fps import farthest_point_sample
    from caveat.inference.configuration import PlannerConfig
    from caveat.inference.receding_horizon import RecedingHorizonPlanner
    from caveat.sim.env import CaveatEnv
    from caveat.train.sources import load_policy

    bc = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(SimBridgeConfig), {
        "dds": {"domain_id": 113}, "env": {"family": "complex_topology_test"}, "steps": repeat + 5, "seed": seed}))
    env = CaveatEnv(bc)
    obs, _ = env.reset(seed=seed)
    head = M.Header(M.stamp(1.0), "odom")
    msgs = {"cloud": M.cloud_msg(obs["points"], head), "image": M.image_msg(obs["image"], head),
            "odometry": M.odometry_msg(obs["pose"], head)}
    out: dict = {}
    for k, m in msgs.items():
        out[f"encode_{k}_ms"] = _ms(m.serialize, repeat)
    raw = {k: m.serialize() for k, m in msgs.items()}
    out["decode_cloud_ms"] = _ms(lambda: M.cloud_points(M.PointCloud2.deserialize(raw["cloud"])), repeat)
    out["decode_image_ms"] = _ms(lambda: M.image_array(M.Image.deserialize(raw["image"])), repeat)
    out["decode_odometry_ms"] = _ms(lambda: M.odometry_pose(M.Odometry.deserialize(raw["odometry"])), repeat)
    frame = np.random.default_rng(seed).normal(0, 4, (16384, 3)).astype(np.float32)
    out["fps_16k_to_1024_ms"] = _ms(lambda: farthest_point_sample(frame, 1024, ordered=True), max(3, repeat // 4))

    stream = [obs]
    for _ in range(7):
        p = stream[-1]["pose"]
        o, *_ = env.step(np.array([p[0] + 0.3, p[1], p[2], 0.0], np.float32))
        stream.append(o)
    for backend in ("torch", "onnx"):
        planner = RecedingHorizonPlanner(load_policy("caveat-small"), PlannerConfig(backend=backend))
        planner.reset(seed)
        for k in range(repeat + 5):
            planner.act(stream[k % len(stream)])
        out[f"plan_{backend}_ms"] = round(statistics.median(planner.latency_ms[5:]), 2)
    out["plan_onnx_speedup"] = round(out["plan_torch_ms"] / out["plan_onnx_ms"], 2)

    nc = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(Ros2NodeConfig), {
        "dds": {"domain_id": 113}, "trigger": "odometry", "max_decisions": bc.steps, "seed": seed}))
    node = make_node(nc).attach()
    spin = threading.Thread(target=node.spin, kwargs={"poll_s": 0.0005}, daemon=True)
    spin.start()
    bridge = SimBridge(bc, env)
    trips: list[float] = []
    command = bridge.command

    def timed(st, o, resend):
        t0 = time.perf_counter()
        wp = command(st, o, resend)
        trips.append(1e3 * (time.perf_counter() - t0))
        return wp

    bridge.command = timed
    bridge.run()
    spin.join(timeout=10)
    env.close()
    out["dds_round_trip_ms"] = round(statistics.median(trips[5:]), 2)
    out["dds_node_plan_ms"] = round(statistics.median(node.planner.latency_ms[5:]), 2)
    out["dds_overhead_ms"] = round(out["dds_round_trip_ms"] - out["dds_node_plan_ms"], 2)
    out["dds_timeouts"] = bridge.timeouts
    return out
