//! Our CDR codecs against an independent implementation (`rosbags`): fixtures written
//! by `scripts/peers/ros_cdr_fixtures.py` (committed under tests/fixtures/cdr and
//! regenerated live by CI into `$TRAV_CDR_FIXTURES`). For every type: decoding
//! rosbags' little- and big-endian bytes gives exactly its values, and encoding gives
//! exactly its little-endian bytes.

use crate::common;

use common::{fixtures_dir, hex, same};
use serde_json::Value;
use trav_rosbag::msg::*;
use trav_rosbag::RosMessage;

fn check<M: RosMessage + serde::Serialize>(doc: &Value) {
    let name = doc["type"].as_str().unwrap();
    assert_eq!(M::type_name(), name);
    let le = hex(doc["le"].as_str().unwrap());
    let be = hex(doc["be"].as_str().unwrap());
    let from_le =
        M::decode(&le).unwrap_or_else(|e| panic!("{name}: decoding rosbags' LE bytes: {e}"));
    let from_be =
        M::decode(&be).unwrap_or_else(|e| panic!("{name}: decoding rosbags' BE bytes: {e}"));
    let value = serde_json::to_value(&from_le).unwrap();
    same(&doc["value"], &value, name).unwrap_or_else(|e| panic!("{name} (LE): {e}"));
    same(
        &doc["value"],
        &serde_json::to_value(&from_be).unwrap(),
        name,
    )
    .unwrap_or_else(|e| panic!("{name} (BE): {e}"));
    assert_eq!(
        from_le.encode(),
        le,
        "{name}: our encoding differs from rosbags' bytes"
    );
    // Every truncation is an error, never a panic.
    for cut in 0..le.len() {
        let _ = M::decode(&le[..cut]);
    }
}

#[test]
fn every_type_matches_rosbags() {
    let dir = fixtures_dir();
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        match doc["type"].as_str().unwrap() {
            "std_msgs/msg/Bool" => check::<Bool>(&doc),
            "std_msgs/msg/String" => check::<StringMsg>(&doc),
            "std_msgs/msg/Header" => check::<Header>(&doc),
            "sensor_msgs/msg/PointCloud2" => check::<PointCloud2>(&doc),
            "sensor_msgs/msg/Image" => check::<Image>(&doc),
            "sensor_msgs/msg/CompressedImage" => check::<CompressedImage>(&doc),
            "sensor_msgs/msg/CameraInfo" => check::<CameraInfo>(&doc),
            "sensor_msgs/msg/Joy" => check::<Joy>(&doc),
            "tf2_msgs/msg/TFMessage" => check::<TfMessage>(&doc),
            "nav_msgs/msg/Odometry" => check::<Odometry>(&doc),
            "nav_msgs/msg/Path" => check::<Path>(&doc),
            "geometry_msgs/msg/PoseStamped" => check::<PoseStamped>(&doc),
            "geometry_msgs/msg/PoseWithCovarianceStamped" => {
                check::<PoseWithCovarianceStamped>(&doc)
            }
            "nav_msgs/msg/OccupancyGrid" => check::<OccupancyGrid>(&doc),
            "grid_map_msgs/msg/GridMap" => check::<GridMapMsg>(&doc),
            "visualization_msgs/msg/MarkerArray" => check::<MarkerArray>(&doc),
            "diagnostic_msgs/msg/DiagnosticArray" => check::<DiagnosticArray>(&doc),
            "trav_msgs/msg/Experience" => check::<Experience>(&doc),
            other => panic!("fixture for unknown type {other}"),
        }
        seen += 1;
    }
    assert_eq!(seen, 18, "expected one fixture per message type");
}
