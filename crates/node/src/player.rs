//! `trav play`: a recording published over DDS at its own pace, as `ros2 bag play`
//! does, without ROS. It feeds `trav node` (and any ROS 2 stack) from a bag; with
//! `loops` it plays the bag again and again with every header stamp shifted by the
//! time already played, so that a short bag makes a long, monotonic live stream (a
//! soak test).

use std::collections::HashMap;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rustdds::no_key::DataWriter;
use rustdds::{DataWriterStatus, DomainParticipant, StatusEvented, TopicKind};
use serde::Serialize;
use trav_rosbag::mcap_bag::{BagReader, TopicInfo};
use trav_rosbag::msg::{
    CameraInfo, CompressedImage, Header, Image, Joy, Odometry, PointCloud2, RosMessage, TfMessage,
    Time,
};
use trav_rosbag::{BagError, CdrError};

use crate::qos;
use crate::raw::{RawCdr, RawCdrAdapter};
use trav_runtime::names::{dds_topic, dds_type};

#[derive(Debug, Clone)]
pub struct PlayOptions {
    pub domain_id: u16,
    /// 1.0 = real time.
    pub rate: f64,
    /// Times the bag is played (≥ 1).
    pub loops: u32,
    /// Longest wait for a subscriber to match before playing starts.
    pub wait_for_subscribers: Duration,
    /// Only these topics (empty: all).
    pub topics: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("DDS: {0}")]
    Dds(String),
    #[error("{0}")]
    Options(String),
    #[error("cannot restamp a {type_name} message on {topic}: {source}")]
    Restamp {
        topic: String,
        type_name: String,
        source: CdrError,
    },
}

#[derive(Debug, Clone, Serialize)]
pub struct PlaySummary {
    pub messages: u64,
    pub loops: u32,
    /// Seconds of recording played.
    pub recording_seconds: f64,
    pub seconds: f64,
    /// Writes that came back as errors (a message too large, a closed transport).
    pub write_errors: u64,
    /// How far behind its schedule the latest message was, at worst (ms).
    pub max_lag_ms: f64,
    /// What the bag reader could not read (damage it read past), once per pass.
    pub bag_damage: Vec<String>,
}

type Writer = DataWriter<RawCdr, RawCdrAdapter>;

/// How often a replay waiting for a message's time checks whether it must stop.
const STOP_POLL: Duration = Duration::from_millis(100);

/// Refuses a rate, loop count or domain no replay can use.
fn check_options(options: &PlayOptions) -> Result<(), PlayError> {
    if !(options.rate.is_finite() && options.rate > 0.0) || options.loops == 0 {
        return Err(PlayError::Options(
            "the rate must be positive and loops at least 1".into(),
        ));
    }
    if options.domain_id > 232 {
        return Err(PlayError::Options(format!(
            "domain {} is out of range (0–232)",
            options.domain_id
        )));
    }
    Ok(())
}

/// A writer per bag topic to play (`only`, or all when empty); topics whose names or
/// types are not ROS 2's are skipped with a line in the log.
fn writers_for(
    participant: &DomainParticipant,
    topics: &[TopicInfo],
    only: &[String],
    log: &mut dyn FnMut(String),
) -> Result<HashMap<String, Writer>, PlayError> {
    let publisher = participant
        .create_publisher(&qos::default_profile(100))
        .map_err(|e| PlayError::Dds(e.to_string()))?;
    let mut writers: HashMap<String, Writer> = HashMap::new();
    for t in topics {
        if !only.is_empty() && !only.contains(&t.name) {
            continue;
        }
        let (Ok(name), Ok(ty)) = (dds_topic(&t.name), dds_type(&t.type_name)) else {
            log(format!(
                "{} [{}] is not a ROS 2 topic: skipped",
                t.name, t.type_name
            ));
            continue;
        };
        let qos = if t.name == "/tf_static" {
            qos::latched(100)
        } else {
            qos::default_profile(100)
        };
        let topic = participant
            .create_topic(name, ty, &qos, TopicKind::NoKey)
            .map_err(|e| PlayError::Dds(format!("{}: {e}", t.name)))?;
        let writer = publisher
            .create_datawriter_no_key::<RawCdr, RawCdrAdapter>(&topic, Some(qos))
            .map_err(|e| PlayError::Dds(format!("{}: {e}", t.name)))?;
        writers.insert(t.name.clone(), writer);
    }
    Ok(writers)
}

/// Which topics have subscribers, and a warning for those not yet confirmed.
fn report_subscribers(subscribers: &Subscribers, log: &mut dyn FnMut(String)) {
    log(format!(
        "subscribers matched on {}",
        if subscribers.matched.is_empty() {
            "no topic".to_owned()
        } else {
            subscribers.matched.join(", ")
        }
    ));
    if !subscribers.unconfirmed.is_empty() {
        log(format!(
            "warning: subscribers on {} had not acknowledged within the wait: their first messages may be lost",
            subscribers.unconfirmed.join(", ")
        ));
    }
}

/// Publishes `reader`'s bag; stops early when `stop` is set.
pub fn play(
    reader: &BagReader,
    options: &PlayOptions,
    stop: &AtomicBool,
    log: &mut dyn FnMut(String),
) -> Result<PlaySummary, PlayError> {
    check_options(options)?;
    let (topics, _) = reader.topics()?;
    let participant = DomainParticipant::new(options.domain_id)
        .map_err(|e| PlayError::Dds(format!("cannot join domain {}: {e}", options.domain_id)))?;
    let writers = writers_for(&participant, &topics, &options.topics, log)?;
    let subscribers = wait_for_subscribers(&writers, options.wait_for_subscribers, stop);
    report_subscribers(&subscribers, log);

    let started = Instant::now();
    // The schedule starts with the first message, not before the bag's first chunk
    // has been read.
    let mut clock: Option<Instant> = None;
    let mut summary = PlaySummary {
        messages: 0,
        loops: 0,
        recording_seconds: 0.0,
        seconds: 0.0,
        write_errors: 0,
        max_lag_ms: 0.0,
        bag_damage: Vec::new(),
    };
    let mut first_log: Option<u64> = None;
    let mut last_log = 0u64;
    let mut offset_ns = 0u64;
    for pass in 0..options.loops {
        let mut pass_first: Option<u64> = None;
        let report = reader.try_for_each::<PlayError>(None, None, |m| {
            if stop.load(Ordering::Relaxed) {
                return Ok(ControlFlow::Break(()));
            }
            let Some(writer) = writers.get(&m.topic) else {
                return Ok(ControlFlow::Continue(()));
            };
            pass_first.get_or_insert(m.log_time_ns);
            let t = m.log_time_ns + offset_ns;
            let t0 = *first_log.get_or_insert(t);
            last_log = last_log.max(t);
            let start = *clock.get_or_insert_with(Instant::now);
            let due = start + Duration::from_secs_f64((t - t0) as f64 * 1e-9 / options.rate);
            let now = Instant::now();
            if due > now {
                if !sleep_until(due, stop) {
                    return Ok(ControlFlow::Break(()));
                }
            } else {
                summary.max_lag_ms = summary.max_lag_ms.max((now - due).as_secs_f64() * 1e3);
            }
            let bytes = if offset_ns == 0 || m.topic == "/tf_static" {
                m.data
            } else {
                restamp(&m.type_name, &m.data, offset_ns).map_err(|source| PlayError::Restamp {
                    topic: m.topic.clone(),
                    type_name: m.type_name.clone(),
                    source,
                })?
            };
            if writer.write(RawCdr(bytes), None).is_err() {
                summary.write_errors += 1;
            }
            summary.messages += 1;
            Ok(ControlFlow::Continue(()))
        })?;
        if pass == 0 {
            for w in &report.warnings {
                log(format!("warning: the recording is damaged: {w}"));
            }
            summary.bag_damage = report.warnings;
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
        summary.loops = pass + 1;
        // The next pass starts one typical step after this one ended.
        let span = last_log.saturating_sub(pass_first.map_or(0, |f| f + offset_ns));
        offset_ns += span + 100_000_000;
        if options.loops > 1 {
            log(format!("pass {} of {} played", pass + 1, options.loops));
        }
    }
    // The last messages may still be in flight (a cloud is a thousand fragments): wait
    // for every subscriber's acknowledgement, up to ten seconds in all, before the
    // writers go.
    let deadline = Instant::now() + Duration::from_secs(10);
    for w in writers.values() {
        let left = deadline.saturating_duration_since(Instant::now());
        let _ = w.wait_for_acknowledgments(left.max(Duration::from_millis(100)));
    }
    summary.recording_seconds = first_log.map_or(0.0, |f| (last_log - f) as f64 * 1e-9);
    summary.seconds = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// Sleeps until `due`, in slices so that SIGINT or SIGTERM ends even a very slow replay
/// at once; false when `stop` was set.
fn sleep_until(due: Instant, stop: &AtomicBool) -> bool {
    while Instant::now() < due && !stop.load(Ordering::Relaxed) {
        std::thread::sleep(due.saturating_duration_since(Instant::now()).min(STOP_POLL));
    }
    !stop.load(Ordering::Relaxed)
}

/// Waits until discovery has settled — every writer has a matched subscriber, or the
/// number of writers with one has not grown for two seconds (some topics may have no
/// subscriber at all) — and then until each matched reliable subscriber has
/// acknowledged its writer, all within `limit`.
///
/// The acknowledgement is what proves a subscriber ready: a writer learns of a reader
/// before that reader has learnt of the writer, and until it has, the reader drops the
/// writer's samples and ignores its heartbeats. Under load that took seconds (a node's
/// cloud, `/tf` and `/tf_static` readers matched up to four seconds after their
/// writers had: the first clouds were lost, the others waited for a transform), so a
/// fixed settling time was not enough. Before anything is written a RustDDS writer
/// still sends heartbeats to a reader that has not acknowledged it, and a reader that
/// knows the writer answers one: the wait ends one heartbeat (a second) after the last
/// reader has matched.
fn wait_for_subscribers(
    writers: &HashMap<String, Writer>,
    limit: Duration,
    stop: &AtomicBool,
) -> Subscribers {
    let start = Instant::now();
    let mut current: HashMap<&str, i32> = HashMap::new();
    let mut matched = 0;
    let mut settled_since = Instant::now();
    while start.elapsed() < limit && !stop.load(Ordering::Relaxed) {
        let now_matched = poll_matches(writers, &mut current);
        if now_matched != matched {
            matched = now_matched;
            settled_since = Instant::now();
        }
        let all = matched == writers.len();
        if matched > 0 && (all || settled_since.elapsed() >= Duration::from_secs(2)) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // Acknowledged by every reader it knows of, writer by writer; a reader matched while
    // waiting joins the wait of its writer (the loop goes round until none is new).
    let mut unconfirmed = Vec::new();
    loop {
        unconfirmed.clear();
        let before: i32 = current.values().sum();
        for (name, w) in writers {
            if current.get(name.as_str()).copied().unwrap_or(0) == 0 {
                continue;
            }
            if stop.load(Ordering::Relaxed) {
                break;
            }
            // Past the limit a writer is not waited for, and so not confirmed either.
            let left = limit.saturating_sub(start.elapsed());
            if left.is_zero() || !matches!(w.wait_for_acknowledgments(left), Ok(true)) {
                unconfirmed.push(name.clone());
            }
        }
        poll_matches(writers, &mut current);
        let after: i32 = current.values().sum();
        if after <= before || start.elapsed() >= limit || stop.load(Ordering::Relaxed) {
            break;
        }
    }
    let mut names: Vec<String> = current
        .iter()
        .filter(|(_, &c)| c > 0)
        .map(|(n, _)| n.to_string())
        .collect();
    names.sort();
    unconfirmed.sort();
    Subscribers {
        matched: names,
        unconfirmed,
    }
}

/// Brings `current` (subscribers per topic) up to date; returns how many topics have one.
fn poll_matches<'a>(
    writers: &'a HashMap<String, Writer>,
    current: &mut HashMap<&'a str, i32>,
) -> usize {
    for (name, w) in writers {
        while let Some(status) = w.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current: c, .. } = status {
                current.insert(name.as_str(), c.count());
            }
        }
    }
    current.values().filter(|&&c| c > 0).count()
}

/// Who was listening when playing started.
struct Subscribers {
    /// Topics with a matched subscriber.
    matched: Vec<String>,
    /// Topics with a reliable subscriber that had not acknowledged its writer when the
    /// wait ran out: their first messages may be lost.
    unconfirmed: Vec<String>,
}

fn shift(header: &mut Header, offset_ns: u64) {
    header.stamp = Time::from_nanos(header.stamp.to_nanos() + offset_ns);
}

/// The message with every header stamp moved `offset_ns` later (types without a
/// header, or unknown to trav, unchanged).
pub fn restamp(type_name: &str, bytes: &[u8], offset_ns: u64) -> Result<Vec<u8>, CdrError> {
    fn with<M: RosMessage>(bytes: &[u8], f: impl FnOnce(&mut M)) -> Result<Vec<u8>, CdrError> {
        let mut m = M::decode(bytes)?;
        f(&mut m);
        Ok(m.encode())
    }
    match type_name {
        "tf2_msgs/msg/TFMessage" => with::<TfMessage>(bytes, |m| {
            for t in &mut m.transforms {
                shift(&mut t.header, offset_ns);
            }
        }),
        "sensor_msgs/msg/PointCloud2" => {
            with::<PointCloud2>(bytes, |m| shift(&mut m.header, offset_ns))
        }
        "sensor_msgs/msg/Image" => with::<Image>(bytes, |m| shift(&mut m.header, offset_ns)),
        "sensor_msgs/msg/CompressedImage" => {
            with::<CompressedImage>(bytes, |m| shift(&mut m.header, offset_ns))
        }
        "sensor_msgs/msg/CameraInfo" => {
            with::<CameraInfo>(bytes, |m| shift(&mut m.header, offset_ns))
        }
        "sensor_msgs/msg/Joy" => with::<Joy>(bytes, |m| shift(&mut m.header, offset_ns)),
        "nav_msgs/msg/Odometry" => with::<Odometry>(bytes, |m| shift(&mut m.header, offset_ns)),
        _ => Ok(bytes.to_vec()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trav_rosbag::msg::{Bool, TransformStamped};

    #[test]
    fn restamping_moves_every_header_and_leaves_the_rest() {
        let tf = TfMessage {
            transforms: vec![
                TransformStamped {
                    header: Header {
                        stamp: Time::from_nanos(5),
                        frame_id: "odom".into(),
                    },
                    child_frame_id: "base_link".into(),
                    ..TransformStamped::default()
                };
                2
            ],
        };
        let moved = restamp("tf2_msgs/msg/TFMessage", &tf.encode(), 1_000_000_000).unwrap();
        let moved = TfMessage::decode(&moved).unwrap();
        for t in &moved.transforms {
            assert_eq!(t.header.stamp.to_nanos(), 1_000_000_005);
            assert_eq!(t.header.frame_id, "odom");
        }
        let flag = Bool { data: true }.encode();
        assert_eq!(restamp("std_msgs/msg/Bool", &flag, 7).unwrap(), flag);
        assert!(restamp("sensor_msgs/msg/PointCloud2", &[0, 1, 0, 0, 9], 7).is_err());
    }
}
