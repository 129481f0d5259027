"""Run the planner over a ROS 2 bag: ``python -m caveat.deploy.replay BAG [policy=NAME_OR_PATH] [out=DIR]
[seed=S] [period=1.0] [topics.points=/os2/points] [topics.image=...] [topics.odometry=...]``
(docs/deployment.md, "Bags").

The bag's scans, images and odometry are handed, in time order, to the ROS 2 node's own logic
(:class:`caveat.deploy.ros2.node.PlannerNode`) on the bag's clock. A bag that caveat recorded
(``record=bag``) is replayed in lock-step, one decision per recorded step, with the trial's seed,
planner settings and policy, so it gives the recorded plans again. Any other bag (a real flight's,
its topics mapped by ``topics.*``) gets a decision every ``period`` s of bag time, with the node's
staleness rules. The output bag (default ``<BAG>_replay``) holds the inputs and the new plans and
waypoints; a replay that fails (a damaged bag, no decision) leaves none behind. A damaged bag, or an
interrupted recording (``<bag>.partial``), is a :class:`~caveat.errors.BagError`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from caveat.config import Ros2NodeConfig, to_object
from caveat.errors import ConfigError, user_errors
from caveat.inference.configuration import PlannerConfig

# the KEY=VALUE settings after the bag (the pipeline's override form), each with its type
SETTINGS = {"policy": str, "out": str, "seed": int, "period": float,
            **{f"topics.{k}": str for k in ("points", "image", "odometry", "plan", "waypoint")}}


def settings(items: list[str]) -> dict:
    """``KEY=VALUE`` command-line items as {key: value}, each value of its key's type (:data:`SETTINGS`); a
    :class:`ConfigError` for an item without ``=``, an unknown key or a value of the wrong type."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq:
            raise ConfigError(f"{item!r}: expected KEY=VALUE, one of {', '.join(SETTINGS)}")
        out[key] = value
    unknown = sorted(set(out) - set(SETTINGS))
    if unknown:
        raise ConfigError(f"unknown key(s) {', '.join(unknown)}; known: {', '.join(SETTINGS)}")
    for key, value in out.items():
        try:
            out[key] = SETTINGS[key](value)
        except ValueError:
            raise ConfigError(f"{key} takes {'an integer' if SETTINGS[key] is int else 'a number'}, "
                              f"got {value!r}") from None
    return out


def replay(bag: str | Path, policy: str | None = None, out: str | Path | None = None, seed: int | None = None,
           node: dict | None = None) -> tuple[Path, np.ndarray]:
    """Plan over ``bag``; returns the output bag and its plans (decisions, H, 4)."""
    from caveat.deploy.bag import TRIAL_TOPIC, BagWriter, read_messages, trial_meta
    from caveat.deploy.ros2 import msgs as M
    from caveat.deploy.ros2.node import PlannerNode
    from caveat.inference.onnx import policy_digest
    from caveat.inference.receding_horizon import RecedingHorizonPlanner
    from caveat.train.sources import load_policy

    bag = Path(bag)
    meta = trial_meta(bag) or {}
    source = policy or meta.get("checkpoint") or "caveat-small"
    loaded = load_policy(source)
    recorded = meta.get("policy_digest")
    if recorded and policy is None and policy_digest(loaded) != recorded:
        raise ConfigError(f"{bag} was recorded with a policy of weights digest {recorded}, but {source} has "
                          f"{policy_digest(loaded)}: name the policy that flew it with policy=...")
    nc = to_object(OmegaConf.merge(OmegaConf.structured(Ros2NodeConfig), {
        "period": meta.get("decision_dt", 1.0), "trigger": "odometry" if meta else "timer", **(node or {})}))
    inference = to_object(OmegaConf.merge(OmegaConf.structured(PlannerConfig), meta.get("inference", {})))
    planner = RecedingHorizonPlanner(loaded, inference, tuple(meta.get("mount", nc.mount)))
    planner.reset(int(seed if seed is not None else meta.get("seed", nc.seed)))
    now = [0.0]
    pn = PlannerNode(nc, planner, clock=lambda: now[0])
    out = Path(out or f"{bag}_replay")
    writer = BagWriter(out, nc.topics, key="out")
    plans: list[np.ndarray] = []

    def publish(path, waypoint):
        plans.append(M.path_plan(path))
        writer.write(nc.topics.plan, path, now[0])
        writer.write(nc.topics.waypoint, waypoint, now[0])

    pn.publish = publish
    t = nc.topics
    handlers = {t.points: pn.on_points, t.image: pn.on_image, t.odometry: pn.on_odometry}
    next_tick, odometry, finished = None, [0], False
    try:
        for topic, stamp, msg in read_messages(bag, [*handlers, TRIAL_TOPIC]):
            now[0] = stamp
            writer.write(topic, msg, stamp)
            if topic == TRIAL_TOPIC:
                continue
            handlers[topic](msg)
            odometry[0] += topic == t.odometry
            if nc.trigger == "odometry":
                if pn.new_odometry and pn.synchronised():
                    pn.decide()
            else:
                next_tick = stamp if next_tick is None else next_tick
                if stamp >= next_tick:  # one decision per period of bag time; a gap skips the missed ones
                    pn.decide()
                    next_tick += nc.period * (int((stamp - next_tick) // nc.period) + 1)
        if not plans:
            raise ConfigError(f"{bag} gave no decision: none of its messages are on {t.points}, {t.image} and "
                              f"{t.odometry} together (map a recording's topics with topics.points=... etc.)")
        finished = True
    finally:  # a failed replay leaves no output in the way of the next one
        if finished:
            writer.close()
        else:
            writer.discard()
    if meta and len(plans) != odometry[0]:
        print(f"warning: {len(plans)} decisions for the {odometry[0]} recorded steps (a step without its scan "
              "or image gets none)", file=sys.stderr)
    return out, np.stack(plans)


@user_errors
def main(argv: list[str] | None = None) -> None:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m caveat.deploy.replay",
        description="Run the planner over a ROS 2 bag (docs/deployment.md, \"Bags\"): a bag caveat recorded "
                    "(record=bag) in lock-step, one decision per recorded step, with the trial's seed, settings and "
                    "policy; any other bag with a decision every period s of bag time. Writes the inputs and the "
                    "new plans and waypoints to a new bag.")
    p.add_argument("bag", help="the rosbag2 folder to replay")
    p.add_argument("settings", nargs="*", default=[], metavar="KEY=VALUE",
                   help="policy=NAME_OR_PATH (default: the one the bag records, else caveat-small), out=DIR (default "
                        "<BAG>_replay), seed=S (default: the recorded one), period=SECONDS (a decision every period s "
                        "of bag time, for a bag caveat did not record), topics.points|image|odometry|plan|waypoint="
                        "TOPIC (the node's topics)")
    a = p.parse_args(argv)
    if "=" in a.bag:
        p.error(f"{a.bag!r} is a setting: the bag folder comes first")
    kv = settings(a.settings)
    from caveat.deploy import require_extra

    require_extra("cyclonedds", "rosbags")
    node: dict = {"topics": {k.split(".", 1)[1]: v for k, v in kv.items() if k.startswith("topics.")}}
    if "period" in kv:
        node["period"] = kv["period"]
    out, plans = replay(a.bag, kv.get("policy"), kv.get("out"), kv.get("seed"), node)
    print(f"wrote {out}: {len(plans)} plans")


if __name__ == "__main__":
    main()
