//! Which ROS 2 topics are on the network, as DDS discovery announces them: a live
//! node finds its clouds and cameras the way `trav run` finds them in a bag.

use std::time::{Duration, Instant};

use rustdds::DomainParticipant;

use trav_runtime::names::{ros_topic, ros_type};

/// ROS topics and types seen on `participant`'s domain within `wait`: returns early,
/// once a PointCloud2 topic is known and nothing new has appeared for a second.
pub fn ros_topics(participant: &DomainParticipant, wait: Duration) -> Vec<(String, String)> {
    let start = Instant::now();
    let mut found: Vec<(String, String)> = Vec::new();
    let mut last_new = Instant::now();
    loop {
        for t in participant.discovered_topics() {
            let (Some(name), Some(ty)) = (ros_topic(t.topic_name()), ros_type(t.type_name()))
            else {
                continue;
            };
            if !found.iter().any(|(n, y)| *n == name && *y == ty) {
                found.push((name, ty));
                last_new = Instant::now();
            }
        }
        let has_cloud = found
            .iter()
            .any(|(_, y)| y == "sensor_msgs/msg/PointCloud2");
        if start.elapsed() >= wait || (has_cloud && last_new.elapsed() >= Duration::from_secs(1)) {
            found.sort();
            return found;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
