//! ROS 2 names on the DDS wire: what rmw implementations put in the topic and type
//! names, so that ROS 2 nodes (and `ros2 topic`) see trav's topics as their own.

/// Why a ROS name cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("topic name `{0}` is not a ROS 2 name (letters, digits, `_` and `/`, not empty, no `//`, not ending in `/`)")]
    Topic(String),
    #[error("type name `{0}` is not `package/msg/Type`")]
    Type(String),
}

/// `/ns/points` → `rt/ns/points` (relative names are taken from the root, as a node
/// without a namespace resolves them).
pub fn dds_topic(ros: &str) -> Result<String, NameError> {
    let name = ros.strip_prefix('/').unwrap_or(ros);
    let valid = !name.is_empty()
        && !name.ends_with('/')
        && !name.starts_with('/')
        && !name.contains("//")
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
        && !name.starts_with(|c: char| c.is_ascii_digit());
    if !valid {
        return Err(NameError::Topic(ros.to_owned()));
    }
    Ok(format!("rt/{name}"))
}

/// `rt/ns/points` → `/ns/points`; `None` for DDS topics that are not ROS topics.
pub fn ros_topic(dds: &str) -> Option<String> {
    dds.strip_prefix("rt/").map(|t| format!("/{t}"))
}

/// `sensor_msgs/msg/PointCloud2` → `sensor_msgs::msg::dds_::PointCloud2_`.
pub fn dds_type(ros: &str) -> Result<String, NameError> {
    let parts: Vec<&str> = ros.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] if !pkg.is_empty() && !ty.is_empty() => {
            Ok(format!("{pkg}::msg::dds_::{ty}_"))
        }
        _ => Err(NameError::Type(ros.to_owned())),
    }
}

/// `sensor_msgs::msg::dds_::PointCloud2_` → `sensor_msgs/msg/PointCloud2`.
pub fn ros_type(dds: &str) -> Option<String> {
    let (pkg, rest) = dds.split_once("::msg::dds_::")?;
    let ty = rest.strip_suffix('_')?;
    (!pkg.is_empty() && !ty.is_empty()).then(|| format!("{pkg}/msg/{ty}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_and_types_map_both_ways() {
        assert_eq!(dds_topic("/ouster/points").unwrap(), "rt/ouster/points");
        assert_eq!(dds_topic("tf").unwrap(), "rt/tf");
        assert_eq!(ros_topic("rt/ouster/points").unwrap(), "/ouster/points");
        assert_eq!(ros_topic("ros_discovery_info"), None);
        for bad in ["", "/", "/a//b", "/a/", "/a b", "/1x"] {
            assert!(dds_topic(bad).is_err(), "{bad}");
        }
        assert_eq!(
            dds_type("sensor_msgs/msg/PointCloud2").unwrap(),
            "sensor_msgs::msg::dds_::PointCloud2_"
        );
        assert_eq!(
            ros_type("nav_msgs::msg::dds_::OccupancyGrid_").unwrap(),
            "nav_msgs/msg/OccupancyGrid"
        );
        assert!(dds_type("PointCloud2").is_err());
        assert_eq!(ros_type("HelloWorld"), None);
    }
}
