"""``python -m caveat.deploy.sim_bridge [env=complex_topology_test] [seed=0] [steps=0]``: the simulator on
the ROS 2 topics of ``python -m caveat.deploy.ros2`` (caveat.deploy.ros2.bridge, docs/deployment.md)."""

from __future__ import annotations

import logging

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.config.help import quick_help
from caveat.errors import user_errors


@quick_help("sim_bridge", example="env=complex_topology_test seed=0 steps=100")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="sim_bridge")
@user_errors
def main(cfg) -> None:
    from caveat.deploy import require_extra

    require_extra("cyclonedds")
    from caveat.deploy.ros2.bridge import SimBridge
    from caveat.sim.env import CaveatEnv

    c = to_object(cfg)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    env = CaveatEnv(c)
    print(f"simulating {c.env.family} (seed {c.seed}) on DDS domain {c.dds.domain_id}; waiting for waypoints on "
          f"{c.topics.waypoint}", flush=True)
    out = SimBridge(c, env).run()
    env.close()
    print(" ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in out.items()))


register_configs()

if __name__ == "__main__":
    main()
