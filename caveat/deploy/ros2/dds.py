"""DDS participants, QoS profiles and topic names as ROS 2 uses them (docs/deployment.md, "ROS 2").

Network safety: without an explicit ``dds.config`` file every participant is made from
:data:`LOOPBACK`, which selects only the loopback interface (127.0.0.1), disables multicast and
discovers peers by unicast on localhost only. Nothing is sent off this machine unless a user names a
configuration that says otherwise (receive sockets bind every address, Cyclone's default).
"""

from __future__ import annotations

from pathlib import Path

from cyclonedds._clayer import ddspy_take
from cyclonedds.core import DDSException, InstanceState, SampleState, ViewState
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from caveat.deploy.configuration import DdsConfig
from caveat.errors import ConfigError

LOOPBACK = """<?xml version="1.0" encoding="UTF-8" ?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""

# ROS 2's profiles (rmw/qos_profiles.h): sensor data is best effort, keep last 5; everything else
# (the default profile) reliable, keep last 10; both volatile
SENSOR_QOS = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5), Policy.Durability.Volatile)
# the node's scan reader keeps only the newest cloud: the planner uses the latest scan, and a backlog of
# big clouds would only delay it (writers of either depth match it)
CLOUD_QOS = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1), Policy.Durability.Volatile)
COMMAND_QOS = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10),
                  Policy.Durability.Volatile)

_DOMAINS: dict[int, tuple[Domain, str]] = {}  # one Domain object per id and process, kept alive


def dds_xml(c: DdsConfig) -> str:
    if c.config is None:
        return LOOPBACK
    path = Path(c.config)
    if not path.is_file():
        raise ConfigError(f"dds.config {c.config} is not a file (a Cyclone DDS XML configuration)")
    return path.read_text()


def participant(c: DdsConfig) -> DomainParticipant:
    """A participant on ``c.domain_id`` with the transport of ``c`` (loopback only by default). A
    configuration that Cyclone DDS refuses is a :class:`~caveat.errors.ConfigError` naming ``dds.config``
    (Cyclone logs the element at fault on stderr just before)."""
    xml = dds_xml(c)
    try:
        if c.domain_id in _DOMAINS:
            if _DOMAINS[c.domain_id][1] != xml:
                raise ConfigError(f"DDS domain {c.domain_id} is already open in this process with another "
                                  "configuration")
        else:
            _DOMAINS[c.domain_id] = (Domain(c.domain_id, xml), xml)
        return DomainParticipant(c.domain_id)
    except DDSException as e:
        what = f"dds.config {c.config}" if c.config is not None else "the loopback configuration"
        raise ConfigError(f"Cyclone DDS cannot start domain {c.domain_id} with {what} ({e}): see its log line "
                          "above for the element at fault") from None


def dds_topic(name: str) -> str:
    """ROS 2's DDS topic name of ``name``: ``/odom`` -> ``rt/odom``."""
    if not name or not name.startswith("/") or name.endswith("/") or "//" in name:
        raise ConfigError(f"ROS 2 topic names are absolute (/a/b), got {name!r}")
    return "rt" + name


def reader(dp: DomainParticipant, name: str, msg_type, qos: Qos = SENSOR_QOS) -> DataReader:
    return DataReader(dp, Topic(dp, dds_topic(name), msg_type), qos=qos)


def writer(dp: DomainParticipant, name: str, msg_type, qos: Qos = COMMAND_QOS) -> DataWriter:
    return DataWriter(dp, Topic(dp, dds_topic(name), msg_type), qos=qos)


def take(r: DataReader, msg_type, n: int = 64) -> list:
    """The valid samples waiting on ``r`` (disposals and other invalid samples dropped)."""
    return [s for s in r.take(N=n) if isinstance(s, msg_type)]


def take_raw(r: DataReader, n: int = 64) -> list[bytes]:
    """The CDR payloads of the valid samples waiting on ``r``, not deserialised: cyclonedds turns a
    ``sequence<uint8>`` into a Python list of ints (a 4 M-point cloud: 48 M ints, over a second with
    the GIL held); :func:`caveat.deploy.ros2.msgs.cloud_from_cdr` reads the bytes as they are."""
    ret = ddspy_take(r._ref, SampleState.Any | ViewState.Any | InstanceState.Any, n)
    if isinstance(ret, int):
        raise DDSException(ret, f"Occurred while taking data in {r!r}")
    return [data for data, info in ret if info.valid_data]
