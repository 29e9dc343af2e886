//! The `[node]` section of the configuration: DDS, the published topics, persistence
//! and fleet learning.

use serde::{Deserialize, Serialize};

use crate::names::dds_topic;

/// How the node's sensor subscriptions ask for data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InputReliability {
    /// ROS 2's sensor-data profile: best effort. Matches every
    /// publisher; a lost fragment loses the message, as a late one would be useless.
    #[default]
    BestEffort,
    /// Reliable: only reliable publishers match (`ros2 bag play`'s
    /// default); nothing is lost on the wire.
    Reliable,
}

/// What waits when clouds and images come faster than they are processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SensorQueue {
    #[default]
    Newest,
    All,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeConfig {
    /// DDS domain (`ROS_DOMAIN_ID`), 0–232.
    pub domain_id: u16,
    /// Sensor subscriptions: "best_effort" (ROS 2 sensor-data QoS) or "reliable".
    pub input_reliability: InputReliability,
    /// `nav_msgs/OccupancyGrid` for Nav2 (transient local), after every layer update:
    /// trav's decision, 0 free (traversability ≥ τ), 100 lethal, −1 unknown.
    pub occupancy_topic: String,
    /// The graded cost grid (transient local): 100 below τ, 0–99 above, −1 unknown,
    /// for Nav2's StaticLayer with `trinary_costmap: false`.
    pub cost_topic: String,
    /// `grid_map_msgs/GridMap` with every layer (transient local).
    pub grid_map_topic: String,
    /// Seconds between two GridMaps (0: after every layer update).
    pub grid_map_period: f64,
    /// `diagnostic_msgs/DiagnosticArray`.
    pub diagnostics_topic: String,
    /// Seconds between two diagnostics messages.
    pub diagnostics_period: f64,
    /// Prefix of the control topics: PREFIX/learning (std_msgs/Bool: learn or not),
    /// PREFIX/save and PREFIX/load (std_msgs/String: a file, "" = `experience`).
    pub control_prefix: String,
    /// The experience file: loaded at start when it exists, saved (atomically) on
    /// shutdown, every `autosave_period` and on PREFIX/save.
    pub experience: String,
    /// Seconds between two automatic saves (0: only on shutdown and on request).
    pub autosave_period: f64,
    /// `trav_msgs/Experience` topic robots share what they learn on ("" = no fleet).
    pub fleet_topic: String,
    /// Seconds between two fleet messages (what was learned since the last one).
    pub fleet_period: f64,
    /// This robot's name in fleet messages ("" = host name and process id).
    pub robot_id: String,
    /// Clouds and images waiting to be processed: "newest" (a newer message of the
    /// topic replaces a waiting one: live, a stale scan is worth nothing) or "all"
    /// (every message waits, up to the bounds below: replaying a recording where every
    /// scan counts).
    pub sensor_queue: SensorQueue,
    /// Bound of the receive queue, messages.
    pub max_queued_messages: usize,
    /// Bound of the receive queue, MiB.
    pub max_queued_mib: usize,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            domain_id: 0,
            input_reliability: InputReliability::BestEffort,
            occupancy_topic: "/traversability/occupancy".into(),
            cost_topic: "/traversability/cost".into(),
            grid_map_topic: "/traversability/grid_map".into(),
            grid_map_period: 1.0,
            diagnostics_topic: "/diagnostics".into(),
            diagnostics_period: 1.0,
            control_prefix: "/trav".into(),
            experience: "experience.birch".into(),
            autosave_period: 60.0,
            fleet_topic: String::new(),
            fleet_period: 5.0,
            robot_id: String::new(),
            sensor_queue: SensorQueue::Newest,
            max_queued_messages: 2000,
            max_queued_mib: 512,
        }
    }
}

impl NodeConfig {
    /// Refuses values the node cannot work with, naming the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.domain_id > 232 {
            return Err(format!(
                "[node] domain_id {} is out of range: DDS domains are 0–232",
                self.domain_id
            ));
        }
        for (key, topic) in [
            ("occupancy_topic", &self.occupancy_topic),
            ("cost_topic", &self.cost_topic),
            ("grid_map_topic", &self.grid_map_topic),
            ("diagnostics_topic", &self.diagnostics_topic),
            ("control_prefix", &self.control_prefix),
        ] {
            dds_topic(topic).map_err(|e| format!("[node] {key}: {e}"))?;
        }
        if !self.fleet_topic.is_empty() {
            dds_topic(&self.fleet_topic).map_err(|e| format!("[node] fleet_topic: {e}"))?;
        }
        for (key, v) in [
            ("grid_map_period", self.grid_map_period),
            ("diagnostics_period", self.diagnostics_period),
            ("autosave_period", self.autosave_period),
            ("fleet_period", self.fleet_period),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("[node] {key} must be ≥ 0 s, not {v}"));
            }
        }
        if self.diagnostics_period == 0.0 || self.fleet_period == 0.0 {
            return Err("[node] diagnostics_period and fleet_period must be > 0 s".into());
        }
        if self.max_queued_messages == 0 || self.max_queued_mib == 0 {
            return Err("[node] max_queued_messages and max_queued_mib must be at least 1".into());
        }
        Ok(())
    }

    pub fn control_topic(&self, what: &str) -> String {
        format!("{}/{what}", self.control_prefix.trim_end_matches('/'))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        NodeConfig::default().validate().unwrap();
        let bad = |f: fn(&mut NodeConfig), key: &str| {
            let mut c = NodeConfig::default();
            f(&mut c);
            let e = c.validate().unwrap_err();
            assert!(e.contains(key), "{e}");
        };
        bad(|c| c.domain_id = 300, "domain_id");
        bad(|c| c.occupancy_topic = "a b".into(), "occupancy_topic");
        bad(|c| c.fleet_topic = "//x".into(), "fleet_topic");
        bad(|c| c.autosave_period = -1.0, "autosave_period");
        bad(|c| c.diagnostics_period = 0.0, "diagnostics_period");
        bad(|c| c.max_queued_messages = 0, "max_queued_messages");
        assert_eq!(NodeConfig::default().control_topic("save"), "/trav/save");
    }
}
