//! Helpers shared by the interop tests.
#![allow(dead_code)]

use std::path::PathBuf;

use serde_json::Value;
use trav_rosbag::msg::*;
use trav_rosbag::RosMessage;

pub fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// Equal JSON, where the fixture's "NaN" (JSON has none) matches our NaN (serialised as null).
pub fn same(expected: &Value, actual: &Value, path: &str) -> Result<(), String> {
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
            e.iter()
                .try_for_each(|(k, v)| same(v, &a[k], &format!("{path}.{k}")))
        }
        (Value::Array(e), Value::Array(a)) if e.len() == a.len() => e
            .iter()
            .zip(a)
            .enumerate()
            .try_for_each(|(i, (x, y))| same(x, y, &format!("{path}[{i}]"))),
        (Value::Number(e), Value::Number(a)) if e.as_f64() == a.as_f64() => Ok(()),
        (e, a) if e == a => Ok(()),
        (e, a) => Err(format!("{path}: expected {e}, got {a}")),
    }
}

pub fn fixtures_dir() -> PathBuf {
    std::env::var_os("TRAV_CDR_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cdr"))
}

/// The Python interpreter with the peers installed (`scripts/test.sh` sets it).
pub fn python() -> String {
    std::env::var("TRAV_PYTHON").unwrap_or_else(|_| "python3".into())
}

pub fn peers_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scripts/peers")
}

/// Every fixture document, sorted by type name.
pub fn fixtures() -> Vec<Value> {
    let dir = fixtures_dir();
    let mut docs: Vec<Value> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            serde_json::from_str(&std::fs::read_to_string(e.unwrap().path()).unwrap()).unwrap()
        })
        .collect();
    docs.sort_by(|a, b| a["type"].as_str().cmp(&b["type"].as_str()));
    docs
}

fn json_of<M: RosMessage + serde::Serialize>(data: &[u8]) -> Result<Value, String> {
    M::decode(data)
        .map(|m| serde_json::to_value(&m).unwrap())
        .map_err(|e| e.to_string())
}

/// Decodes serialized bytes of a known type into JSON (field names as in the .msg).
pub fn decode_json(type_name: &str, data: &[u8]) -> Result<Value, String> {
    match type_name {
        "std_msgs/msg/Bool" => json_of::<Bool>(data),
        "std_msgs/msg/String" => json_of::<StringMsg>(data),
        "std_msgs/msg/Header" => json_of::<Header>(data),
        "sensor_msgs/msg/PointCloud2" => json_of::<PointCloud2>(data),
        "sensor_msgs/msg/Image" => json_of::<Image>(data),
        "sensor_msgs/msg/CompressedImage" => json_of::<CompressedImage>(data),
        "sensor_msgs/msg/CameraInfo" => json_of::<CameraInfo>(data),
        "sensor_msgs/msg/Joy" => json_of::<Joy>(data),
        "tf2_msgs/msg/TFMessage" => json_of::<TfMessage>(data),
        "nav_msgs/msg/Odometry" => json_of::<Odometry>(data),
        "nav_msgs/msg/Path" => json_of::<Path>(data),
        "geometry_msgs/msg/PoseStamped" => json_of::<PoseStamped>(data),
        "geometry_msgs/msg/PoseWithCovarianceStamped" => json_of::<PoseWithCovarianceStamped>(data),
        "nav_msgs/msg/OccupancyGrid" => json_of::<OccupancyGrid>(data),
        "grid_map_msgs/msg/GridMap" => json_of::<GridMapMsg>(data),
        "visualization_msgs/msg/MarkerArray" => json_of::<MarkerArray>(data),
        "diagnostic_msgs/msg/DiagnosticArray" => json_of::<DiagnosticArray>(data),
        "trav_msgs/msg/Experience" => json_of::<Experience>(data),
        other => Err(format!("unknown type {other}")),
    }
}
