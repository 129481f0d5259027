"""ROS 2 bags of evaluation trials, and the planner replayed over a bag (docs/deployment.md, "Bags").

``python -m caveat.eval ... record=bag`` writes every trial as a rosbag2 folder with MCAP storage
(``<out_dir>/bags/<variant>/trial_<i>/``), on the node's topics: the scan, image and odometry the
planner saw at each decision, its plan (``nav_msgs/Path``) and the waypoint flown
(``geometry_msgs/PoseStamped``), stamped with the simulation time, and the trial's description
(seed, policy, planner settings) as JSON in a ``std_msgs/String`` on ``/caveat/trial``. The bags
open in Foxglove Studio and ``ros2 bag`` as they are; rosbags writes them.

A bag is written into ``<bag>.partial/`` and takes its name when it closes, so a recording killed
before it closed is left under that name: replay refuses it as an interrupted recording, and the next
recording of the same bag replaces it (a finished bag is never overwritten). Bags are written in
rosbag2's metadata version 8, which ROS 2 Humble and Iron read as well as Jazzy.

``python -m caveat.deploy.replay BAG [policy=...] [out=DIR] [topics.points=...]`` runs the planner over
the bag's scans, images and odometry and writes a new bag with the same inputs and its plans. On a
bag of caveat's it decides once per recorded step with the trial's seed and planner settings, and
gives the recorded plans again; on a real flight's recording (topics mapped by ``topics.*``), the
node's timer logic decides once per ``period`` of bag time.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import struct
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore

from caveat.common.files import writable_dir
from caveat.deploy.configuration import Ros2TopicsConfig
from caveat.deploy.ros2 import msgs as M
from caveat.errors import BagError, ConfigError, DataNotFoundError, OutputError

TRIAL_TOPIC = "/caveat/trial"
TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
PARTIAL = ".partial"  # <bag>.partial/<bag name>/: a bag until it closes
METADATA_VERSION = 8  # rosbag2's metadata format: 8 is the newest that Humble and Iron parse (9 is Jazzy's)
# what reading a damaged bag raises inside rosbags and the CDR decoder (a bug of caveat's is none of these)
DAMAGED = (ReaderError, UnicodeDecodeError, OverflowError, MemoryError, ValueError, KeyError, IndexError,
           TypeError, EOFError, struct.error)


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def partial_of(path: str | Path) -> Path:
    """Where the bag ``path`` is written until it closes."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL)


class BagWriter:
    """A rosbag2 (MCAP) of caveat's topics; ``write(topic, msg, t)`` with a msgs.py message. It is written
    into ``<path>.partial/`` and renamed to ``path`` by :meth:`close`; :meth:`discard` removes it. ``key``
    names the setting that chose ``path``, for the errors (``out_dir``, ``record_dir``, ``out=``)."""

    def __init__(self, path: str | Path, topics: Ros2TopicsConfig | None = None, key: str = "out_dir") -> None:
        self.path, self.topics = Path(path), topics or Ros2TopicsConfig()
        self.partial = partial_of(self.path)
        if self.path.exists():
            raise ConfigError(f"{self.path} exists: a bag is never overwritten (choose another {key})")
        writable_dir(self.path.parent, key)
        if self.partial.exists():  # an interrupted recording of this bag: caveat's own, recorded again
            if not self.partial.is_dir() or any(p.name != self.path.name for p in self.partial.iterdir()):
                raise ConfigError(f"{self.partial} is in the way of the bag {self.path} and is not an interrupted "
                                  f"recording of caveat's: move it away (or choose another {key})")
            shutil.rmtree(self.partial)
        self.writer = Writer(self.partial / self.path.name, version=METADATA_VERSION,
                             storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.conns: dict[str, object] = {}

    def _full(self, e: OSError) -> OutputError:
        return OutputError(f"cannot write the bag {self.path} ({e.strerror or type(e).__name__}): it is left "
                           f"unfinished in {self.partial}")

    def write(self, topic: str, msg, t: float) -> None:
        try:
            if topic not in self.conns:
                self.conns[topic] = self.writer.add_connection(topic, M.ROS_TYPES[type(msg)], typestore=TYPESTORE)
            self.writer.write(self.conns[topic], _ns(t), msg.serialize())
        except OSError as e:  # a full disk
            raise self._full(e) from None

    def close(self, finished: bool = True) -> None:
        """Close the bag (its metadata written); ``finished``: it takes its name, else it stays under
        ``<path>.partial`` (refused by replay, replaced by the next recording; an error closing it is then
        not raised, as the failure that left it unfinished is the one to report)."""
        try:
            self.writer.close()
            if finished:
                os.replace(self.partial / self.path.name, self.path)
                self.partial.rmdir()
        except OSError as e:
            if finished:
                raise self._full(e) from None

    def discard(self) -> None:
        """Close and remove the bag (a failed replay leaves nothing in the way of the next one)."""
        with contextlib.suppress(Exception):
            self.writer.close()
        shutil.rmtree(self.partial, ignore_errors=True)


class TrialBag:
    """What :func:`caveat.eval.trial.fly` records with ``record=bag``: one bag per trial. A finished bag
    of the same trial description (``meta``, with the evaluation's configuration digest) is kept as it is
    and nothing is recorded: a rerun of a killed evaluation keeps the bags it finished. Any other bag
    in the way is an error (a bag is never overwritten)."""

    def __init__(self, path: str | Path, meta: dict, frame_id: str = "odom", dt: float = 1.0,
                 key: str = "out_dir or record_dir") -> None:
        self.frame_id, self.dt = frame_id, dt
        text = json.dumps(meta, sort_keys=True)
        self.bag: BagWriter | None = None
        if Path(path).is_dir() and _recorded(path) == json.loads(text):  # this trial, recorded already
            return
        self.bag = BagWriter(path, key=key)
        self.bag.write(TRIAL_TOPIC, M.String(text), 0.0)

    def step(self, k: int, obs: dict, plan: np.ndarray, waypoint: np.ndarray) -> None:
        if self.bag is None:
            return
        t, tp = k * self.dt, self.bag.topics
        st = M.stamp(t)
        for topic, msg in zip((tp.points, tp.image, tp.odometry), M.observation_msgs(obs, st, self.frame_id),
                              strict=True):
            self.bag.write(topic, msg, t)
        head = M.Header(st, self.frame_id)
        self.bag.write(tp.plan, M.path_msg(plan, head), t)
        self.bag.write(tp.waypoint, M.waypoint_pose(waypoint, head), t)

    def close(self, finished: bool = True) -> None:
        if self.bag is not None:
            self.bag.close(finished)


def _recorded(path: str | Path) -> dict | None:
    """The trial description of a finished bag (None for another bag or one that cannot be read)."""
    try:
        return trial_meta(path)
    except (BagError, DataNotFoundError, json.JSONDecodeError):
        return None


def _interrupted(path: Path) -> str:
    return (f"{path} is a recording that was interrupted before it closed (killed, or its trial failed): it "
            "cannot be replayed; run the evaluation again to record it")


def read_messages(path: str | Path, topics: list[str]):
    """(topic, t (s), message) of ``topics`` in time order, decoded into msgs.py types. A
    :class:`~caveat.errors.BagError` for an interrupted recording or a damaged bag (naming it)."""
    path = Path(path)
    if path.name.endswith(PARTIAL) or (not path.exists() and partial_of(path).exists()):
        raise BagError(_interrupted(path if path.name.endswith(PARTIAL) else partial_of(path)))
    if not (path / "metadata.yaml").is_file():
        raise DataNotFoundError(f"{path} is not a rosbag2 folder (no metadata.yaml)")
    by_type = {v: k for k, v in M.ROS_TYPES.items()}
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic in topics]
            if not conns:  # rosbags reads every connection when given none
                return
            for conn, t, raw in reader.messages(connections=conns):
                cls = by_type.get(conn.msgtype)
                if cls is not None:
                    yield conn.topic, t * 1e-9, cls.deserialize(bytes(raw))
    except DAMAGED as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise BagError(f"{path} is damaged and cannot be read ({type(e).__name__}: {first})") from None


def trial_meta(path: str | Path) -> dict | None:
    """The trial description of a bag recorded by caveat (None for any other bag)."""
    for _, _, msg in read_messages(path, [TRIAL_TOPIC]):
        return json.loads(msg.data)
    return None


def recorded_plans(path: str | Path, topics: Ros2TopicsConfig | None = None) -> np.ndarray:
    """The plans (steps, H, 4) a bag holds on ``topics.plan``."""
    t = topics or Ros2TopicsConfig()
    return np.stack([M.path_plan(m) for _, _, m in read_messages(path, [t.plan])])
