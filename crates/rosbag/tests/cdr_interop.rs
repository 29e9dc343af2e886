//! Our CDR codecs against an independent implementation (`rosbags`): fixtures written
//! by `scripts/peers/ros_cdr_fixtures.py` (committed under tests/fixtures/cdr and
//! regenerated live by CI into `$TRAV_CDR_FIXTURES`). For every type: decoding
//! rosbags' little- and big-endian bytes gives exactly its values, and encoding gives
//! exactly its little-endian bytes.

use std::path::PathBuf;

use serde_json::Value;
use trav_rosbag::msg::*;
use trav_rosbag::RosMessage;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

/// Equal JSON, where the fixture's "NaN" (JSON has none) matches our NaN (serialised as null).
fn same(expected: &Value, actual: &Value, path: &str) -> Result<(), String> {
    match (expected, actual) {
        (Value::String(s), Value::Null) if s == "NaN" => Ok(()),
        (Value::Object(e), Value::Object(a)) => {
            let mut ek: Vec<_> = e.keys().collect();
            let mut ak: Vec<_> = a.keys().collect();
            ek.sort();
            ak.sort();
            if ek != ak {
                return Err(format!("{path}: fields {ek:?} vs {ak:?}"));
            }
            e.iter().try_for_each(|(k, v)| same(v, &a[k], &format!("{path}.{k}")))
        }
        (Value::Array(e), Value::Array(a)) if e.len() == a.len() => {
            e.iter().zip(a).enumerate().try_for_each(|(i, (x, y))| same(x, y, &format!("{path}[{i}]")))
        }
        (Value::Number(e), Value::Number(a)) if e.as_f64() == a.as_f64() => Ok(()),
        (e, a) if e == a => Ok(()),
        (e, a) => Err(format!("{path}: expected {e}, got {a}")),
    }
}

fn check<M: RosMessage + serde::Serialize>(doc: &Value) {
    let name = doc["type"].as_str().unwrap();
    assert_eq!(M::type_name(), name);
    let le = hex(doc["le"].as_str().unwrap());
    let be = hex(doc["be"].as_str().unwrap());
    let from_le = M::decode(&le).unwrap_or_else(|e| panic!("{name}: decoding rosbags' LE bytes: {e}"));
    let from_be = M::decode(&be).unwrap_or_else(|e| panic!("{name}: decoding rosbags' BE bytes: {e}"));
    let value = serde_json::to_value(&from_le).unwrap();
    same(&doc["value"], &value, name).unwrap_or_else(|e| panic!("{name} (LE): {e}"));
    same(&doc["value"], &serde_json::to_value(&from_be).unwrap(), name).unwrap_or_else(|e| panic!("{name} (BE): {e}"));
    assert_eq!(from_le.encode(), le, "{name}: our encoding differs from rosbags' bytes");
    // Every truncation is an error, never a panic.
    for cut in 0..le.len() {
        let _ = M::decode(&le[..cut]);
    }
}

#[test]
fn every_type_matches_rosbags() {
    let dir = std::env::var_os("TRAV_CDR_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cdr"));
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.unwrap().path();
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        match doc["type"].as_str().unwrap() {
            "std_msgs/msg/Bool" => check::<Bool>(&doc),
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
            "geometry_msgs/msg/PoseWithCovarianceStamped" => check::<PoseWithCovarianceStamped>(&doc),
            "nav_msgs/msg/OccupancyGrid" => check::<OccupancyGrid>(&doc),
            "grid_map_msgs/msg/GridMap" => check::<GridMapMsg>(&doc),
            other => panic!("fixture for unknown type {other}"),
        }
        seen += 1;
    }
    assert_eq!(seen, 14, "expected one fixture per message type");
}
