"""ROS 2 bags of evaluation trials, and the planner replayed over a bag (docs/deployment.md, "Bags").

``python -m caveat.eval ... record=bag`` writes every trial as a rosbag2 folder with MCAP storage
(``<out_dir>/bags/<variant>/trial_<i>/``), on the node's topics: the scan, image and odometry the
planner saw at each decision, its plan (``nav_msgs/Path``) and the waypoint flown
(``geometry_msgs/PoseStamped``), stamped with the simulation time, and the trial's description
(seed, policy, planner settings) as JSON in a ``std_msgs/String`` on ``/caveat/trial``. The bags
open in Foxglove Studio and ``ros2 bag`` as they are; rosbags writes them.

``python -m caveat.deploy.replay BAG [policy=...] [out=DIR] [topics.points=...]`` runs the planner over
the bag's scans, images and odometry and writes a new bag with the same inputs and its plans. On a
bag of caveat's it decides once per recorded step with the trial's seed and planner settings, and
gives the recorded plans again; on a real flight's recording (topics mapped by ``topics.*``), the
node's timer logic decides once per ``period`` of bag time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from caveat.deploy.configuration import Ros2TopicsConfig
from caveat.deploy.ros2 import msgs as M
from caveat.errors import ConfigError, DataNotFoundError

TRIAL_TOPIC = "/caveat/trial"
TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)


def _ns(t: float) -> int:
    return int(round(t * 1e9))


class BagWriter:
    """A rosbag2 (MCAP) of caveat's topics; ``write(topic, msg, t)`` with a msgs.py message."""

    def __init__(self, path: str | Path, topics: Ros2TopicsConfig | None = None) -> None:
        self.path, self.topics = Path(path), topics or Ros2TopicsConfig()
        if self.path.exists():
            raise ConfigError(f"{self.path} exists: a bag is never overwritten (choose another out_dir or record_dir)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.conns: dict[str, object] = {}

    def write(self, topic: str, msg, t: float) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, M.ROS_TYPES[type(msg)], typestore=TYPESTORE)
        self.writer.write(self.conns[topic], _ns(t), msg.serialize())

    def close(self) -> None:
        self.writer.close()


class TrialBag:
    """What :func:`caveat.eval.trial.fly` records with ``record=bag``: one bag per trial."""

    def __init__(self, path: str | Path, meta: dict, frame_id: str = "odom", dt: float = 1.0) -> None:
        self.bag, self.frame_id, self.dt = BagWriter(path), frame_id, dt
        self.bag.write(TRIAL_TOPIC, M.String(json.dumps(meta, sort_keys=True)), 0.0)

    def step(self, k: int, obs: dict, plan: np.ndarray, waypoint: np.ndarray) -> None:
        t, tp = k * self.dt, self.bag.topics
        st = M.stamp(t)
        for topic, msg in zip((tp.points, tp.image, tp.odometry), M.observation_msgs(obs, st, self.frame_id),
                              strict=True):
            self.bag.write(topic, msg, t)
        head = M.Header(st, self.frame_id)
        self.bag.write(tp.plan, M.path_msg(plan, head), t)
        self.bag.write(tp.waypoint, M.waypoint_pose(waypoint, head), t)

    def close(self) -> None:
        self.bag.close()


def read_messages(path: str | Path, topics: list[str]):
    """(topic, t (s), message) of ``topics`` in time order, decoded into msgs.py types."""
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise DataNotFoundError(f"{path} is not a rosbag2 folder (no metadata.yaml)")
    by_type = {v: k for k, v in M.ROS_TYPES.items()}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        if not conns:  # rosbags reads every connection when given none
            return
        for conn, t, raw in reader.messages(connections=conns):
            cls = by_type.get(conn.msgtype)
            if cls is not None:
                yield conn.topic, t * 1e-9, cls.deserialize(bytes(raw))


def trial_meta(path: str | Path) -> dict | None:
    """The trial description of a bag recorded by caveat (None for any other bag)."""
    for _, _, msg in read_messages(path, [TRIAL_TOPIC]):
        return json.loads(msg.data)
    return None


def recorded_plans(path: str | Path, topics: Ros2TopicsConfig | None = None) -> np.ndarray:
    """The plans (steps, H, 4) a bag holds on ``topics.plan``."""
    t = topics or Ros2TopicsConfig()
    return np.stack([M.path_plan(m) for _, _, m in read_messages(path, [t.plan])])
