"""``python -m caveat.deploy.ros2 [policy=caveat-small] [dds.domain_id=0] [dds.config=cyclonedds.xml]
[topics.points=/os2/points] ...``: the planner as a ROS 2 node (docs/deployment.md, "ROS 2")."""

from __future__ import annotations

import contextlib
import logging

import hydra

from caveat.config import CONFIG_DIR, register_configs, to_object
from caveat.config.help import quick_help
from caveat.errors import user_errors


def make_node(c):
    from caveat.deploy.ros2.node import PlannerNode
    from caveat.inference.receding_horizon import RecedingHorizonPlanner
    from caveat.train.sources import load_policy

    planner = RecedingHorizonPlanner(load_policy(c.policy), c.inference, tuple(c.mount))
    planner.reset(c.seed)
    node = PlannerNode(c, planner)
    node.warm_up()  # before reading anything: the first real decision is not a cold one
    return node


@quick_help("ros2", example="policy=caveat-small dds.domain_id=0 trigger=odometry")
@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="ros2")
@user_errors
def main(cfg) -> None:
    from caveat.deploy import require_extra

    require_extra("cyclonedds")
    c = to_object(cfg)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    node = make_node(c).attach()
    t = c.topics
    where = "this machine only (127.0.0.1)" if c.dds.config is None else f"the network of {c.dds.config}"
    print(f"caveat ROS 2 node on DDS domain {c.dds.domain_id}, {where}: {t.points}, {t.image}, {t.odometry} -> "
          f"{t.plan}, {t.waypoint}, {t.status} ({c.trigger}, period {c.period:g} s)", flush=True)
    with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C ends the node
        node.spin()
    print(f"{node.decisions} decisions, {node.hovers} hovers, {node.skipped} messages skipped ({node.out_of_line} "
          f"odometry messages stamped out of line, {node.resyncs} resyncs to new stamps)")


register_configs()

if __name__ == "__main__":
    main()
