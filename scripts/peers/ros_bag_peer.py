#!/usr/bin/env python3
"""rosbag2 peer for crates/rosbag's tests, built on independent readers and writers.

  ros_bag_peer.py write BAG_DIR CDR_FIXTURE_DIR [mcap|sqlite3]
      Writes a rosbag2 bag (MCAP by default) with `rosbags`: one message per fixture
      (the bytes rosbags serialised), on topic /<pkg>/<Type>, at 1, 2, 3, ... seconds.
  ros_bag_peer.py read BAG_DIR
      Reads a bag twice, with `rosbags` and with Foxglove's `mcap` + `mcap-ros2-support`,
      and prints JSON: {"rosbags": [...], "mcap_ros2": [...]}, each message as
      {"topic", "type", "log_time", "value"} (values as ros_cdr_fixtures.py prints them).
"""
import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from ros_cdr_fixtures import GRID_MAP_MSGS, plain  # noqa: E402

from rosbags.rosbag2 import Reader, StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402


def typestore():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in GRID_MAP_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def write(bag, fixtures, storage="mcap"):
    ts = typestore()
    docs = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(fixtures, "*.json")))]
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    with Writer(bag, version=8, storage_plugin=plugin) as w:
        for i, doc in enumerate(docs):
            conn = w.add_connection("/" + doc["type"].replace("/msg/", "/"), doc["type"], typestore=ts)
            w.write(conn, (i + 1) * 1_000_000_000, bytes.fromhex(doc["le"]))


def ns(obj):
    slots = getattr(type(obj), "__slots__", None)
    if slots is not None and not isinstance(obj, (list, tuple, bytes, bytearray, str)):
        return {k: ns(getattr(obj, k)) for k in slots if not k.startswith("_") and not k.isupper()}
    if isinstance(obj, (list, tuple)):
        return [ns(x) for x in obj]
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    if isinstance(obj, float) and obj != obj:
        return "NaN"
    return obj


def read(bag):
    ts = typestore()
    out = {"rosbags": [], "mcap_ros2": []}
    with Reader(bag) as r:
        for conn in r.connections:
            if conn.msgtype not in ts.types:
                ts.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, t, data in r.messages():
            out["rosbags"].append({"topic": conn.topic, "type": conn.msgtype, "log_time": t,
                                   "value": plain(ts.deserialize_cdr(data, conn.msgtype))})
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    for path in sorted(glob.glob(os.path.join(bag, "*.mcap"))):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                out["mcap_ros2"].append({"topic": channel.topic, "type": schema.name, "log_time": message.log_time,
                                         "value": ns(decoded)})
    print(json.dumps(out))


if __name__ == "__main__":
    {"write": lambda: write(sys.argv[2], sys.argv[3], *sys.argv[4:5]), "read": lambda: read(sys.argv[2])}[sys.argv[1]]()
