//! The QoS profiles of ROS 2 (`rmw_qos_profile_*`) that a perception node uses.

use rustdds::policy::{Durability, History, Reliability, ResourceLimits};
use rustdds::{QosPolicies, QosPolicyBuilder};
use trav_runtime::InputReliability;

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

/// Unacknowledged samples a latched writer may have in flight, at least.
const LATCHED_MIN_WINDOW: i32 = 4;

/// Latched: reliable, transient local, keep last `depth` — a late-joining subscriber
/// (Nav2's costmap, a `/tf_static` reader) gets the last messages at once.
///
/// With a resource limit: RustDDS 0.15 keeps a transient-local writer's samples until
/// every reader has acknowledged them and, with no reader at all, keeps them all, up
/// to 8 192 (its default limit) — 40 GB of 5 MB GridMaps. Seen as the node's memory
/// growing by the rate it published (4–8 MiB/s) when nothing subscribed. The limit
/// bounds what it keeps to `max(depth, 4)` samples (trimmed every 6 s) and the
/// samples in flight to as many.
pub fn latched(depth: i32) -> QosPolicies {
    let keep = depth.max(LATCHED_MIN_WINDOW);
    QosPolicyBuilder::new()
        .reliability(reliable())
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
        .resource_limits(ResourceLimits {
            max_samples: keep,
            max_instances: 1,
            max_samples_per_instance: keep,
        })
        .build()
}
