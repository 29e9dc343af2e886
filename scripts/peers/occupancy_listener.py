"""An independent ROS 2 subscriber on Eclipse Cyclone DDS: receives
nav_msgs/OccupancyGrid (transient local, as Nav2's map subscribers ask) and writes the
newest one, and how many came, to a JSON file. Used by the `trav node` end-to-end test
to check the node's wire format and content without any trav code on this side. On
stderr it says when publishers match or go, samples lost or rejected, and at the end
how many maps came: what a failing test needs to tell discovery from delivery.

usage: occupancy_listener.py DOMAIN TOPIC OUT.json SECONDS
"""
import json
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
import cyclonedds.idl.types as t
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class Point_(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Quaternion_(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Pose_(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point_
    orientation: Quaternion_


@dataclass
class MapMetaData_(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time_
    resolution: t.float32
    width: t.uint32
    height: t.uint32
    origin: Pose_


@dataclass
class OccupancyGrid_(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header_
    info: MapMetaData_
    data: t.sequence[t.int8]


def main():
    domain, topic, out, seconds = int(sys.argv[1]), sys.argv[2], sys.argv[3], float(sys.argv[4])
    dp = DomainParticipant(domain)
    tp = Topic(dp, "rt/" + topic.lstrip("/"), OccupancyGrid_)
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(1),
    )
    reader = DataReader(dp, tp, qos=qos)
    received = 0
    start = time.time()
    end = start + seconds
    matched = lost = rejected = 0

    def say(text):
        print(f"[{time.time() - start:8.3f}] {text}", file=sys.stderr, flush=True)

    while time.time() < end:
        m_status = reader.get_subscription_matched_status()
        if m_status.current_count != matched:
            matched = m_status.current_count
            say(f"matched publishers: {matched} (ever {m_status.total_count})")
        l_status = reader.get_sample_lost_status()
        if l_status.total_count != lost:
            lost = l_status.total_count
            say(f"samples lost: {lost}")
        r_status = reader.get_sample_rejected_status()
        if r_status.total_count != rejected:
            rejected = r_status.total_count
            say(f"samples rejected: {rejected} ({r_status.last_reason})")
        samples = reader.take(N=100)
        for m in samples:
            if not isinstance(m, OccupancyGrid_):
                continue  # a writer going away (InvalidSample)
            received += 1
            record = {
                "received": received,
                "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
                "frame_id": m.header.frame_id,
                "resolution": m.info.resolution,
                "width": m.info.width,
                "height": m.info.height,
                "origin": [m.info.origin.position.x, m.info.origin.position.y, m.info.origin.position.z],
                "data": list(m.data),
            }
            tmp = out + ".tmp"
            with open(tmp, "w") as f:
                json.dump(record, f)
            os.replace(tmp, out)
            if received == 1:
                say("first map")
        if os.path.exists(out + ".stop"):
            break
        time.sleep(0.02)
    say(f"{received} maps received")


if __name__ == "__main__":
    main()
