"""ROS 2 messages over Cyclone DDS, without ROS 2 installed.

rmw_cyclonedds maps a ROS 2 topic ``/ns/name`` to the DDS topic ``rt/ns/name`` and a
message type ``pkg/msg/T`` to the DDS type ``pkg::msg::dds_::T_``, encoded as CDR.
The structs below follow the ROS 2 definitions field by field, so an rclpy node
subscribed to the same topic receives them (tests compare the bytes with rosbags'
ROS 2 serialiser).
"""
# no `from __future__ import annotations`: cyclonedds reads the field types at runtime

import os
import time
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, sequence, uint8, uint32

LOOPBACK = """<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface name="lo"/></Interfaces>
<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>
<MaxAutoParticipantIndex>40</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers>
</Discovery></Domain></CycloneDDS>"""


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str = ""
    size: uint32 = 0
    stride: uint32 = 0


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension] = field(default_factory=list)
    data_offset: uint32 = 0


@dataclass
class UInt8MultiArray(IdlStruct, typename="std_msgs::msg::dds_::UInt8MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Float32MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float32MultiArray_"):
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: sequence[float32] = field(default_factory=list)


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


def dds_topic(ros_topic: str) -> str:
    """``/robot1/dr_policy/bundle`` -> ``rt/robot1/dr_policy/bundle``."""
    return "rt/" + ros_topic.lstrip("/")


def use_loopback() -> None:
    """Keep DDS traffic on 127.0.0.1 (tests, single-machine demos); call before
    the first participant. An existing CYCLONEDDS_URI wins."""
    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK)


def latched():
    """ROS 2's 'latched' profile: reliable, transient local, keep last 1."""
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.util import duration

    return Qos(Policy.Reliability.Reliable(duration(seconds=5)), Policy.Durability.TransientLocal,
               Policy.History.KeepLast(1))


class Bus:
    """One DDS participant with ROS 2-named writers and readers."""

    def __init__(self, domain_id: int = 0):
        from cyclonedds.domain import DomainParticipant

        self.dp = DomainParticipant(domain_id)
        self._topics = {}

    def _topic(self, ros_topic: str, kind):
        from cyclonedds.topic import Topic

        key = dds_topic(ros_topic)
        if key not in self._topics:
            self._topics[key] = Topic(self.dp, key, kind)
        return self._topics[key]

    def writer(self, ros_topic: str, kind, qos=None):
        from cyclonedds.pub import DataWriter

        return DataWriter(self.dp, self._topic(ros_topic, kind), qos or latched())

    def reader(self, ros_topic: str, kind, qos=None):
        from cyclonedds.sub import DataReader

        return DataReader(self.dp, self._topic(ros_topic, kind), qos or latched())


def poll(reader, until: float, interval: float = 0.05):
    """Yield samples from ``reader`` until the monotonic deadline ``until``; the
    data-less samples DDS delivers when a writer goes away (``InvalidSample``) are
    skipped, not handed on."""
    from cyclonedds.internal import InvalidSample

    while time.monotonic() < until:
        got = reader.take(N=32)
        for sample in got:
            if isinstance(sample, InvalidSample):
                continue
            yield sample
        if not got:
            time.sleep(interval)
