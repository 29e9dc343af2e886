//! The QoS profiles of ROS 2 (`rmw_qos_profile_*`) that a perception node uses.

use rustdds::policy::{Durability, History, Reliability};
use rustdds::{QosPolicies, QosPolicyBuilder};
use serde::{Deserialize, Serialize};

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

fn reliable() -> Reliability {
    Reliability::Reliable {
        max_blocking_time: rustdds::Duration::from_millis(100),
    }
}

/// The subscription profile for sensor topics, keeping the last `depth` samples
/// until the reception thread takes them (ROS's sensor-data profile keeps 5).
pub fn sensor(reliability: InputReliability, depth: i32) -> QosPolicies {
    match reliability {
        InputReliability::BestEffort => QosPolicyBuilder::new()
            .reliability(Reliability::BestEffort)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth })
            .build(),
        InputReliability::Reliable => default_profile(depth),
    }
}

/// ROS 2's default profile: reliable, volatile, keep last `depth`.
pub fn default_profile(depth: i32) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(reliable())
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
        .build()
}

/// Latched: reliable, transient local, keep last `depth` — a late-joining subscriber
/// (Nav2's costmap, a `/tf_static` reader) gets the last messages at once.
pub fn latched(depth: i32) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(reliable())
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
        .build()
}
