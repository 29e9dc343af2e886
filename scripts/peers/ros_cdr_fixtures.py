#!/usr/bin/env python3
"""CDR fixtures for crates/rosbag from an independent implementation: `rosbags`.

For every message type trav uses, builds one message with distinctive values, lets
rosbags serialise it (little- and big-endian CDR) and writes OUT/<type>.json with the
bytes (hex) and the message as plain JSON (field names as in the .msg files).
Values of float32 fields are exactly representable, so both sides print them alike.

Usage: ros_cdr_fixtures.py OUT_DIR
"""
import dataclasses
import json
import os
import sys

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# grid_map_msgs is not in rosbags' stores: registered from its ROS 2 .msg files.
GRID_MAP_MSGS = {
    "grid_map_msgs/msg/GridMapInfo": "float64 resolution\nfloat64 length_x\nfloat64 length_y\ngeometry_msgs/Pose pose\n",
    "grid_map_msgs/msg/GridMap": (
        "std_msgs/Header header\ngrid_map_msgs/GridMapInfo info\nstring[] layers\nstring[] basic_layers\n"
        "std_msgs/Float32MultiArray[] data\nuint16 outer_start_index\nuint16 inner_start_index\n"
    ),
    # trav's own fleet-learning message (crates/rosbag/src/msg/diagnostics.rs).
    "trav_msgs/msg/Experience": "std_msgs/Header header\nstring robot\nuint64 sequence\nuint8[] model\n",
}


def plain(v):
    if dataclasses.is_dataclass(v):
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if f.name != "__msgtype__" and not f.name.isupper()}
    if isinstance(v, np.ndarray):
        return [plain(x) for x in v.tolist()]
    if isinstance(v, float) and v != v:
        return "NaN"  # JSON has no NaN
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in GRID_MAP_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    hdr = lambda frame, sec: Header(stamp=Time(sec=sec, nanosec=123456789), frame_id=frame)
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    P = T["geometry_msgs/msg/Point"]
    Pose = T["geometry_msgs/msg/Pose"]
    pose = lambda k: Pose(position=P(x=1.5 * k, y=-2.25, z=0.125), orientation=Q(x=0.0, y=0.0, z=0.38268343236509, w=0.923879532511287))
    cov = np.arange(36, dtype=np.float64) * 0.01
    PF = T["sensor_msgs/msg/PointField"]
    pts = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2")])
    pts["x"], pts["y"], pts["z"] = [1.0, 2.5, -3.0], [0.5, 0.25, 4.0], [0.0, -1.5, 2.0]
    pts["intensity"], pts["ring"] = [10.0, 20.0, 30.0], [0, 7, 15]
    raw = np.frombuffer(pts.tobytes(), dtype=np.uint8)
    MAD = T["std_msgs/msg/MultiArrayDimension"]
    F32MA = T["std_msgs/msg/Float32MultiArray"]
    MAL = T["std_msgs/msg/MultiArrayLayout"]
    msgs = {
        "std_msgs/msg/Bool": T["std_msgs/msg/Bool"](data=True),
        "std_msgs/msg/String": T["std_msgs/msg/String"](data='{"classes": ["grass", "path ✓"]}'),
        "std_msgs/msg/Header": hdr("base_link", 1700000000),
        "sensor_msgs/msg/PointCloud2": T["sensor_msgs/msg/PointCloud2"](
            header=hdr("os_sensor", 1700000001), height=1, width=3,
            fields=[PF(name="x", offset=0, datatype=7, count=1), PF(name="y", offset=4, datatype=7, count=1),
                    PF(name="z", offset=8, datatype=7, count=1), PF(name="intensity", offset=12, datatype=7, count=1),
                    PF(name="ring", offset=16, datatype=4, count=1)],
            is_bigendian=False, point_step=18, row_step=54, data=raw, is_dense=True),
        "sensor_msgs/msg/Image": T["sensor_msgs/msg/Image"](
            header=hdr("camera_optical", 1700000002), height=2, width=3, encoding="rgb8", is_bigendian=0, step=9,
            data=np.arange(18, dtype=np.uint8)),
        "sensor_msgs/msg/CompressedImage": T["sensor_msgs/msg/CompressedImage"](
            header=hdr("camera_optical", 1700000003), format="jpeg", data=np.array([255, 216, 255, 224, 0, 16], dtype=np.uint8)),
        "sensor_msgs/msg/CameraInfo": T["sensor_msgs/msg/CameraInfo"](
            header=hdr("camera_optical", 1700000004), height=480, width=640, distortion_model="plumb_bob",
            d=np.array([-0.25, 0.125, 0.001, -0.002, 0.0]), k=np.array([500.0, 0, 320.5, 0, 501.0, 240.25, 0, 0, 1]),
            r=np.eye(3).flatten(), p=np.array([500.0, 0, 320.5, 0.1, 0, 501.0, 240.25, 0, 0, 0, 1, 0]),
            binning_x=1, binning_y=2,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=4, y_offset=8, height=100, width=200, do_rectify=True)),
        "sensor_msgs/msg/Joy": T["sensor_msgs/msg/Joy"](
            header=hdr("joy", 1700000005), axes=np.array([0.5, -1.0, 0.25], dtype=np.float32),
            buttons=np.array([0, 1, 0, 1, 1], dtype=np.int32)),
        "tf2_msgs/msg/TFMessage": T["tf2_msgs/msg/TFMessage"](transforms=[
            T["geometry_msgs/msg/TransformStamped"](
                header=hdr("odom", 1700000006), child_frame_id="base_link",
                transform=T["geometry_msgs/msg/Transform"](translation=V3(x=1.0, y=2.0, z=0.5), rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0))),
            T["geometry_msgs/msg/TransformStamped"](
                header=hdr("base_link", 1700000006), child_frame_id="os_sensor",
                transform=T["geometry_msgs/msg/Transform"](translation=V3(x=0.1, y=0.0, z=0.75), rotation=Q(x=0.0, y=0.7071067811865476, z=0.0, w=0.7071067811865476)))]),
        "nav_msgs/msg/Odometry": T["nav_msgs/msg/Odometry"](
            header=hdr("odom", 1700000007), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(1), covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=V3(x=0.8, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=-0.3)),
                covariance=cov * 2)),
        "nav_msgs/msg/Path": T["nav_msgs/msg/Path"](header=hdr("map", 1700000008), poses=[
            T["geometry_msgs/msg/PoseStamped"](header=hdr("map", 1700000008 + k), pose=pose(k)) for k in range(3)]),
        "geometry_msgs/msg/PoseStamped": T["geometry_msgs/msg/PoseStamped"](header=hdr("map", 1700000009), pose=pose(2)),
        "geometry_msgs/msg/PoseWithCovarianceStamped": T["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header=hdr("map", 1700000010), pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(3), covariance=cov)),
        "nav_msgs/msg/OccupancyGrid": T["nav_msgs/msg/OccupancyGrid"](
            header=hdr("map", 1700000011),
            info=T["nav_msgs/msg/MapMetaData"](map_load_time=Time(sec=1700000011, nanosec=5), resolution=0.25,
                                               width=3, height=2, origin=pose(0)),
            data=np.array([-1, 0, 50, 100, 7, -1], dtype=np.int8)),
        "grid_map_msgs/msg/GridMap": T["grid_map_msgs/msg/GridMap"](
            header=hdr("map", 1700000012),
            info=T["grid_map_msgs/msg/GridMapInfo"](resolution=0.1, length_x=0.3, length_y=0.2, pose=pose(1)),
            layers=["elevation", "traversability"], basic_layers=["elevation"],
            data=[F32MA(layout=MAL(dim=[MAD(label="column_index", size=2, stride=6), MAD(label="row_index", size=3, stride=3)], data_offset=0),
                        data=np.array([0.5, 1.0, 1.5, 2.0, 2.5, 3.0], dtype=np.float32)),
                  F32MA(layout=MAL(dim=[MAD(label="column_index", size=2, stride=6), MAD(label="row_index", size=3, stride=3)], data_offset=0),
                        data=np.array([0.0, 0.25, 0.5, 0.75, 1.0, np.nan], dtype=np.float32))],
            outer_start_index=1, inner_start_index=0),
    }
    KV = T["diagnostic_msgs/msg/KeyValue"]
    Status = T["diagnostic_msgs/msg/DiagnosticStatus"]
    msgs["diagnostic_msgs/msg/DiagnosticArray"] = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=hdr("", 1700000014),
        status=[Status(level=1, name="trav: traversability", message="3 messages dropped", hardware_id="husky-7",
                       values=[KV(key="subclusters", value="128"), KV(key="latency_p99_ms", value="103.1")]),
                Status(level=0, name="other ✓", message="", hardware_id="", values=[])])
    msgs["trav_msgs/msg/Experience"] = T["trav_msgs/msg/Experience"](
        header=hdr("", 1700000015), robot="husky-7", sequence=2**40 + 3,
        model=np.array([84, 82, 65, 86, 0, 255, 1], dtype=np.uint8))
    Marker = T["visualization_msgs/msg/Marker"]
    RGBA = T["std_msgs/msg/ColorRGBA"]
    Duration = T["builtin_interfaces/msg/Duration"]
    msgs["visualization_msgs/msg/MarkerArray"] = T["visualization_msgs/msg/MarkerArray"](markers=[
        Marker(header=hdr("map", 1700000013), ns="traversability", id=k, type=[1, 6][k], action=0, pose=pose(k),
               scale=V3(x=0.1, y=0.1, z=0.05), color=RGBA(r=0.25, g=1.0, b=0.5, a=0.75),
               lifetime=Duration(sec=2, nanosec=500), frame_locked=bool(k),
               points=[P(x=float(i), y=0.5 * i, z=0.0) for i in range(k * 2)],
               colors=[RGBA(r=0.0, g=0.5, b=1.0, a=1.0) for _ in range(k * 2)],
               texture_resource="", texture=T["sensor_msgs/msg/CompressedImage"](header=hdr("", 0), format="", data=np.zeros(0, dtype=np.uint8)),
               uv_coordinates=[T["visualization_msgs/msg/UVCoordinate"](u=0.5, v=0.25)] * k,
               text=f"marker {k}", mesh_resource="",
               mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
               mesh_use_embedded_materials=False)
        for k in range(2)])
    for name, msg in msgs.items():
        doc = {
            "type": name,
            "le": bytes(ts.serialize_cdr(msg, name)).hex(),
            "be": bytes(ts.serialize_cdr(msg, name, little_endian=False)).hex(),
            "value": plain(msg),
        }
        with open(os.path.join(out, name.replace("/", "__") + ".json"), "w") as f:
            json.dump(doc, f)
    print(f"{len(msgs)} message types")


if __name__ == "__main__":
    main()
