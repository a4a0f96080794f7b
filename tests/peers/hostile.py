"""A hostile peer from another DDS vendor (Cyclone DDS, Python): samples
whose type names claim std_msgs/Float64 and sensor_msgs/JointState, on
the node's command topics, in layouts that differ:

- torque_command: a string where the f64 is ("hello world", whose bytes
  would read as a huge finite number), and a single byte;
- joint_commands: a header, then a name sequence claiming 2^31 - 1
  entries, then a few bytes; and a JointState of the right layout but
  10 MB, 1.3 million positions (BIG times, each acknowledged by the
  node's reader before the next: the node must refuse it without decoding
  it all, and give the memory back).

Each small kind goes out COUNT times, 10 ms apart, once its writer has
matched the node's reader (samples before discovery are lost). Prints
the counts sent (for the 10-MB kind, acknowledged) as JSON.

usage: hostile.py COUNT BIG
"""
import json
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic
from cyclonedds.util import duration

COUNT = int(sys.argv[1])
BIG = int(sys.argv[2])
DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "0"))


@dataclass
class StringAsFloat64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: str


@dataclass
class ByteAsFloat64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: uint8


@dataclass
class HugeJointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    sec: int32
    nanosec: uint32
    frame_id: str
    claimed_names: uint32
    tail: str


@dataclass
class BigJointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    sec: int32
    nanosec: uint32
    frame_id: str
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


def send(topic, sample, count=COUNT, gap=0.01, acked=False):
    """Writes `sample` `count` times, `gap` s apart, or (`acked`) each once
    the last is acknowledged; returns how many went out (were acknowledged)."""
    # A participant per layout: one participant cannot hold two types of
    # one name.
    dp = DomainParticipant(DOMAIN)
    w = DataWriter(dp, Topic(dp, topic, type(sample)))
    end = time.monotonic() + 20.0
    while not w.get_matched_subscriptions() and time.monotonic() < end:
        time.sleep(0.01)
    if not w.get_matched_subscriptions():
        return 0
    # Give the reader's side of the match a moment to complete too.
    time.sleep(0.2)
    done = 0
    for _ in range(count):
        w.write(sample)
        if acked:
            if not w.wait_for_acks(duration(seconds=20)):
                break
        else:
            time.sleep(gap)
        done += 1
    time.sleep(0.2)
    return done


sent = {
    "string": send("rt/torque_command", StringAsFloat64(data="hello world")),
    "byte": send("rt/torque_command", ByteAsFloat64(data=7)),
    "huge": send("rt/joint_commands",
                 HugeJointState(sec=1, nanosec=2, frame_id="", claimed_names=0x7FFFFFFF,
                                tail="abcdefgh")),
}
big = BigJointState(sec=1, nanosec=2, frame_id="",
                    name=["crank_joint", "rod_joint", "slider_joint"],
                    position=[0.5] * (10 * 1024 * 1024 // 8), velocity=[], effort=[0.1])
# Each whole before the next: the writer keeps the last sample only, so
# one whose lost fragments are still being repaired when the next is
# written is never completed, and RustDDS keeps its 10-MB reassembly
# (docs/ros.md, "Known limits"). A second apart without the wait, that
# is usual but not certain.
sent["big"] = send("rt/joint_commands", big, BIG, acked=True)
print(json.dumps(sent), flush=True)
