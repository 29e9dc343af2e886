"""Publishes one std_msgs message over Eclipse Cyclone DDS, as `ros2 topic pub --once`
would: waits for a subscriber to match, writes, waits for it to be delivered. The
`trav node` end-to-end test drives the node's control topics with it.

usage: ros_publish.py DOMAIN TOPIC bool|string VALUE
"""
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class String_(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


@dataclass
class Bool_(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
    data: bool


def main():
    domain, topic, kind, value = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    ty, msg = (Bool_, Bool_(value.lower() == "true")) if kind == "bool" else (String_, String_(value))
    dp = DomainParticipant(domain)
    tp = Topic(dp, "rt/" + topic.lstrip("/"), ty)
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.History.KeepLast(10),
    )
    writer = DataWriter(dp, tp, qos=qos)
    end = time.time() + 20
    while writer.get_matched_subscriptions() == [] and time.time() < end:
        time.sleep(0.05)
    if not writer.get_matched_subscriptions():
        sys.exit(f"no subscriber on {topic} within 20 s")
    time.sleep(0.5)  # let the subscriber's side of the match settle
    writer.write(msg)
    writer.wait_for_acks(duration(seconds=5))
    time.sleep(0.5)


if __name__ == "__main__":
    main()
