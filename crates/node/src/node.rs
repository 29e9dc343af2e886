//! The live node: DDS subscriptions → [`Inbox`] → the [`Pipeline`] → DDS publications.
//!
//! Two threads. Reception takes every sample from the DDS readers as soon as it
//! arrives and queues it (it never waits for processing: the inbox drops stale clouds
//! and images instead). Processing, on the caller's thread, feeds the pipeline in
//! arrival order, publishes the maps after every layer update, the diagnostics, the
//! fleet messages, saves the experience, and answers the control topics. On stop it
//! drains what was received, fuses the last clouds, publishes the final maps, saves
//! the model and waits (a little) for subscribers to acknowledge the last map.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use rustdds::no_key::{DataReader, DataWriter};
use rustdds::{
    DataWriterStatus, DomainParticipant, Publisher, QosPolicies, StatusEvented, TopicKind,
};
use serde::Serialize;
use trav_birch::Birch;
use trav_rosbag::msg::{
    Bool, DiagnosticArray, DiagnosticStatus, Experience, GridMapMsg, Header, KeyValue,
    OccupancyGrid, RosMessage, StringMsg, Time,
};
use trav_traversability::nav2::{cost_grid, decision_grid};
use trav_traversability::Pipeline;

use crate::grid_map_sender::GridMapSender;
use crate::inbox::{Bounds, Inbox, Incoming, Keep};
use crate::latency::{Latency, LatencySummary};
use crate::qos;
use crate::raw::{RawCdr, RawCdrAdapter};
use trav_runtime::names::{dds_topic, dds_type};
use trav_runtime::route::{Message, RouteError, Routes};
use trav_runtime::{NodeConfig, SensorQueue};

type Reader = DataReader<RawCdr, RawCdrAdapter>;
type Writer = DataWriter<RawCdr, RawCdrAdapter>;

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("DDS: {0}")]
    Dds(String),
    #[error("{0}")]
    Config(String),
}

fn dds(context: &str) -> impl FnOnce(String) -> NodeError + '_ {
    move |e| NodeError::Dds(format!("{context}: {e}"))
}

/// What a subscription is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    Sensor,
    Learning,
    Save,
    Load,
    Fleet,
}

struct Subscription {
    topic: String,
    type_name: String,
    role: Role,
    errors: u64,
}

/// Messages of one subscription.
#[derive(Debug, Clone, Serialize)]
pub struct TopicCounts {
    pub topic: String,
    pub type_name: String,
    pub received: u64,
    /// Dropped unprocessed: a newer message of the topic came first, or the queue
    /// was full.
    pub dropped: u64,
    /// Could not be decoded or used.
    pub errors: u64,
}

/// What the node did, for `--json` and the diagnostics.
#[derive(Debug, Clone, Serialize)]
pub struct NodeSummary {
    pub topics: Vec<TopicCounts>,
    pub clouds_fused: usize,
    pub layer_updates: u64,
    pub maps_published: u64,
    pub latency: Option<LatencySummary>,
    /// Time the processing loop spends making and handing over a GridMap (its own
    /// thread encodes and sends it).
    pub grid_map_publish: Option<LatencySummary>,
    /// GridMaps skipped because the previous one was still going out.
    pub grid_maps_skipped: u64,
    /// Writes DDS refused (a subscriber so far behind that the writer's window of
    /// unacknowledged maps stayed full past its blocking time, a closed transport).
    pub publish_failures: u64,
    pub subclusters: usize,
    pub samples: u64,
    pub learning: bool,
    pub saves: u64,
    pub save_errors: u64,
    pub fleet_sent: u64,
    pub fleet_merged: u64,
    /// Fleet messages of other robots that never arrived (gaps in their sequence).
    pub fleet_missed: u64,
    /// Pipeline warnings (unknown frames, unreadable images, …).
    pub warnings: u64,
    pub seconds: f64,
}

/// Joins DDS domain `domain_id`.
pub fn join(domain_id: u16) -> Result<DomainParticipant, NodeError> {
    if domain_id > 232 {
        return Err(NodeError::Config(format!(
            "DDS domain {domain_id} is out of range (0–232)"
        )));
    }
    DomainParticipant::new(domain_id)
        .map_err(|e| NodeError::Dds(format!("cannot join domain {domain_id}: {e}")))
}

/// Runs until `stop` is set (a signal handler sets it), then shuts down cleanly.
/// `log` receives one line per event worth a human's attention.
pub fn run(
    participant: &DomainParticipant,
    config: &NodeConfig,
    routes: &Routes,
    pipeline: &mut Pipeline,
    stop: &AtomicBool,
    log: &mut dyn FnMut(String),
) -> Result<NodeSummary, NodeError> {
    config.validate().map_err(NodeError::Config)?;
    let mut node = Node::new(config, routes, participant)?;
    if !config.fleet_topic.is_empty() {
        pipeline
            .record_learned()
            .map_err(|e| NodeError::Config(e.to_string()))?;
    }
    let reception_stop = Arc::new(AtomicBool::new(false));
    let readers = std::mem::take(&mut node.readers);
    let reception = {
        let inbox = node.inbox.clone();
        let stop = reception_stop.clone();
        std::thread::Builder::new()
            .name("trav-dds-rx".into())
            .spawn(move || receive(readers, &inbox, &stop))
            .map_err(|e| NodeError::Dds(format!("cannot start the reception thread: {e}")))?
    };
    log(format!(
        "domain {}: {} subscriptions, publishing {}, {} and {}",
        participant.domain_id(),
        node.subs.len(),
        config.occupancy_topic,
        config.cost_topic,
        config.grid_map_topic
    ));
    while !stop.load(Ordering::Relaxed) {
        let batch = node.inbox.take(Duration::from_millis(50));
        for m in batch {
            node.handle(m, pipeline, log);
        }
        node.periodic(pipeline, log);
    }
    // Shutdown: stop receiving, process what came, fuse the last clouds.
    reception_stop.store(true, Ordering::Relaxed);
    let rx_error = match reception.join() {
        Ok(r) => r.err(),
        Err(_) => Some("the reception thread panicked".to_owned()),
    };
    loop {
        let batch = node.inbox.take(Duration::ZERO);
        if batch.is_empty() {
            break;
        }
        for m in batch {
            node.handle(m, pipeline, log);
        }
    }
    match pipeline.finish() {
        Ok(Some(_)) => {
            node.layer_updates += 1;
            node.publish_maps(pipeline, true, log);
        }
        Ok(None) => {}
        Err(e) => log(format!("the last clouds could not be fused: {e}")),
    }
    node.send_fleet(pipeline, log);
    node.save(pipeline, None, log);
    if let Some(sender) = &mut node.grid_map {
        node.publish_failures += sender.finish();
    }
    // Let subscribers acknowledge the last map and experience before the writers go.
    for w in [&node.occupancy, &node.fleet].into_iter().flatten() {
        let _ = w.wait_for_acknowledgments(Duration::from_secs(2));
    }
    if let Some(e) = rx_error {
        log(format!("reception stopped with an error: {e}"));
    }
    Ok(node.summary(pipeline))
}

/// Takes every sample of every reader, in subscription order (transforms before the
/// clouds that need them), until `stop`.
fn receive(mut readers: Vec<Reader>, inbox: &Inbox, stop: &AtomicBool) -> Result<(), String> {
    let result = (|| {
        let mut poll = mio::Poll::new().map_err(|e| e.to_string())?;
        for (i, r) in readers.iter_mut().enumerate() {
            poll.registry()
                .register(r, mio::Token(i), mio::Interest::READABLE)
                .map_err(|e| e.to_string())?;
        }
        let mut events = mio::Events::with_capacity(64);
        while !stop.load(Ordering::Relaxed) {
            if let Err(e) = poll.poll(&mut events, Some(Duration::from_millis(50))) {
                if e.kind() != std::io::ErrorKind::Interrupted {
                    return Err(e.to_string());
                }
            }
            for (i, r) in readers.iter_mut().enumerate() {
                // Samples in an encoding other than plain CDR come back as errors;
                // they are skipped (the reader moves past them).
                for _ in 0..10_000 {
                    match r.take_next_sample() {
                        Ok(Some(sample)) => inbox.push(Incoming {
                            topic: i,
                            bytes: sample.into_value().0,
                            received: Instant::now(),
                        }),
                        Ok(None) => break,
                        Err(_) => continue,
                    }
                }
            }
        }
        Ok(())
    })();
    inbox.close();
    result
}

struct Node<'a> {
    config: &'a NodeConfig,
    routes: &'a Routes,
    subs: Vec<Subscription>,
    readers: Vec<Reader>,
    inbox: Arc<Inbox>,
    occupancy: Option<Writer>,
    cost: Option<Writer>,
    grid_map: Option<GridMapSender>,
    diagnostics: Option<Writer>,
    fleet: Option<Writer>,
    robot: String,
    experience: PathBuf,
    started: Instant,
    last_cloud: Option<Instant>,
    last_grid_map: Option<Instant>,
    last_diagnostics: Instant,
    last_save: Instant,
    last_fleet: Instant,
    latency: Latency,
    grid_map_cost: Latency,
    layer_updates: u64,
    maps_published: u64,
    saves: u64,
    save_errors: u64,
    fleet_sequence: u64,
    fleet_sent: u64,
    fleet_merged: u64,
    fleet_missed: u64,
    fleet_last: HashMap<String, u64>,
    /// Errors reported so far (a flood of broken messages is logged once a second).
    last_error_log: Option<Instant>,
    publish_failures: u64,
}

fn now_stamp() -> Time {
    let ns = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    Time::from_nanos(ns)
}

/// One topic the node reads: its name, type, what it is for, its QoS, and how its queue
/// is kept.
type Wanted = (String, String, Role, QosPolicies, Keep);

/// The topics the node subscribes to: the routed sensor topics (clouds and images
/// keep only their newest message when so configured), the control topics and the
/// fleet topic.
fn subscriptions(config: &NodeConfig, routes: &Routes) -> Vec<Wanted> {
    let mut wanted: Vec<Wanted> = Vec::new();
    for (topic, type_name) in routes.subscriptions() {
        let latest = routes.is_cloud(&topic) || routes.cameras.iter().any(|c| c.image == topic);
        let qos = match topic.as_str() {
            "/tf_static" => qos::latched(100),
            "/tf" => qos::sensor(config.input_reliability, 100),
            _ => qos::sensor(config.input_reliability, 5),
        };
        let keep = if latest && config.sensor_queue == SensorQueue::Newest {
            Keep::Latest
        } else {
            Keep::All
        };
        wanted.push((topic, type_name, Role::Sensor, qos, keep));
    }
    let control = |what: &str, ty: String, role| {
        (
            config.control_topic(what),
            ty,
            role,
            qos::default_profile(10),
            Keep::All,
        )
    };
    wanted.push(control("learning", Bool::type_name(), Role::Learning));
    wanted.push(control("save", StringMsg::type_name(), Role::Save));
    wanted.push(control("load", StringMsg::type_name(), Role::Load));
    if !config.fleet_topic.is_empty() {
        wanted.push((
            config.fleet_topic.clone(),
            Experience::type_name(),
            Role::Fleet,
            qos::default_profile(100),
            Keep::All,
        ));
    }
    wanted
}

/// Per wanted topic: its subscription record, its reader, its queue policy.
type Subscribed = (Vec<Subscription>, Vec<Reader>, Vec<Keep>);

/// A reader per wanted topic, with its subscription record and queue policy.
fn subscribe(
    participant: &DomainParticipant,
    wanted: Vec<Wanted>,
) -> Result<Subscribed, NodeError> {
    let subscriber = participant
        .create_subscriber(&qos::default_profile(10))
        .map_err(|e| NodeError::Dds(format!("cannot create a subscriber: {e}")))?;
    let (mut subs, mut readers, mut keeps) = (Vec::new(), Vec::new(), Vec::new());
    for (topic, type_name, role, qos, keep) in wanted {
        let name = dds_topic(&topic).map_err(|e| NodeError::Config(e.to_string()))?;
        let ty = dds_type(&type_name).map_err(|e| NodeError::Config(e.to_string()))?;
        let t = participant
            .create_topic(name, ty, &qos, TopicKind::NoKey)
            .map_err(|e| e.to_string())
            .map_err(dds(&topic))?;
        let reader = subscriber
            .create_datareader_no_key::<RawCdr, RawCdrAdapter>(&t, Some(qos))
            .map_err(|e| e.to_string())
            .map_err(dds(&topic))?;
        readers.push(reader);
        keeps.push(keep);
        subs.push(Subscription {
            topic,
            type_name,
            role,
            errors: 0,
        });
    }
    Ok((subs, readers, keeps))
}

/// A writer of serialised messages on `topic`.
fn raw_writer(
    participant: &DomainParticipant,
    publisher: &Publisher,
    topic: &str,
    type_name: &str,
    qos: QosPolicies,
) -> Result<DataWriter<RawCdr, RawCdrAdapter>, NodeError> {
    let name = dds_topic(topic).map_err(|e| NodeError::Config(e.to_string()))?;
    let ty = dds_type(type_name).map_err(|e| NodeError::Config(e.to_string()))?;
    let t = participant
        .create_topic(name, ty, &qos, TopicKind::NoKey)
        .map_err(|e| e.to_string())
        .map_err(dds(topic))?;
    publisher
        .create_datawriter_no_key::<RawCdr, RawCdrAdapter>(&t, Some(qos))
        .map_err(|e| e.to_string())
        .map_err(dds(topic))
}

impl<'a> Node<'a> {
    fn new(
        config: &'a NodeConfig,
        routes: &'a Routes,
        participant: &DomainParticipant,
    ) -> Result<Self, NodeError> {
        let (subs, readers, keeps) = subscribe(participant, subscriptions(config, routes))?;
        let publisher = participant
            .create_publisher(&qos::default_profile(10))
            .map_err(|e| NodeError::Dds(format!("cannot create a publisher: {e}")))?;
        let writer = |topic: &str, type_name: String, qos: QosPolicies| {
            raw_writer(participant, &publisher, topic, &type_name, qos)
        };
        let occupancy = writer(
            &config.occupancy_topic,
            OccupancyGrid::type_name(),
            qos::latched(1),
        )?;
        let cost = writer(
            &config.cost_topic,
            OccupancyGrid::type_name(),
            qos::latched(1),
        )?;
        let grid_map = writer(
            &config.grid_map_topic,
            GridMapMsg::type_name(),
            qos::latched(1),
        )?;
        let diagnostics = writer(
            &config.diagnostics_topic,
            DiagnosticArray::type_name(),
            qos::default_profile(10),
        )?;
        let fleet = if config.fleet_topic.is_empty() {
            None
        } else {
            Some(writer(
                &config.fleet_topic,
                Experience::type_name(),
                qos::default_profile(100),
            )?)
        };
        let robot = if config.robot_id.is_empty() {
            let host = std::fs::read_to_string("/etc/hostname")
                .map(|h| h.trim().to_owned())
                .unwrap_or_else(|_| "robot".into());
            format!("{host}-{}", std::process::id())
        } else {
            config.robot_id.clone()
        };
        let bounds = Bounds {
            max_messages: config.max_queued_messages,
            max_bytes: config.max_queued_mib.saturating_mul(1 << 20),
        };
        let now = Instant::now();
        Ok(Node {
            config,
            routes,
            subs,
            readers,
            inbox: Arc::new(Inbox::new(keeps, bounds)),
            occupancy: Some(occupancy),
            cost: Some(cost),
            grid_map: Some(
                GridMapSender::start(grid_map)
                    .map_err(|e| NodeError::Dds(format!("cannot start the GridMap sender: {e}")))?,
            ),
            diagnostics: Some(diagnostics),
            fleet,
            robot,
            experience: PathBuf::from(&config.experience),
            started: now,
            last_cloud: None,
            last_grid_map: None,
            last_diagnostics: now,
            last_save: now,
            last_fleet: now,
            latency: Latency::default(),
            grid_map_cost: Latency::default(),
            layer_updates: 0,
            maps_published: 0,
            saves: 0,
            save_errors: 0,
            fleet_sequence: 0,
            fleet_sent: 0,
            fleet_merged: 0,
            fleet_missed: 0,
            fleet_last: HashMap::new(),
            last_error_log: None,
            publish_failures: 0,
        })
    }

    /// Logs a problem with incoming data at most once a second (the counters keep
    /// the full tally).
    fn complain(&mut self, log: &mut dyn FnMut(String), line: impl FnOnce() -> String) {
        let now = Instant::now();
        if self
            .last_error_log
            .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            self.last_error_log = Some(now);
            log(line());
        }
    }

    fn handle(&mut self, m: Incoming, pipeline: &mut Pipeline, log: &mut dyn FnMut(String)) {
        let Some(sub) = self.subs.get(m.topic) else {
            return;
        };
        let (role, topic, type_name) = (sub.role, sub.topic.clone(), sub.type_name.clone());
        let result: Result<(), String> = match role {
            Role::Sensor => {
                if self.routes.is_cloud(&topic) {
                    self.last_cloud = Some(m.received);
                }
                let message = Message {
                    topic: &topic,
                    type_name: &type_name,
                    bytes: &m.bytes,
                    time_ns: None,
                };
                match self.routes.push(message, pipeline) {
                    Ok(true) => {
                        self.layer_updates += 1;
                        self.publish_maps(pipeline, false, log);
                        Ok(())
                    }
                    Ok(false) => Ok(()),
                    Err(RouteError::Pipeline(e)) => Err(format!("{topic}: {e}")),
                }
            }
            Role::Learning => Bool::decode(&m.bytes)
                .map(|b| {
                    pipeline.set_learning_enabled(b.data);
                    log(format!("learning {}", if b.data { "on" } else { "off" }));
                })
                .map_err(|e| format!("{topic}: {e}")),
            Role::Save => match StringMsg::decode(&m.bytes) {
                Ok(s) => {
                    let path = (!s.data.is_empty()).then(|| PathBuf::from(s.data));
                    self.save(pipeline, path.as_deref(), log);
                    Ok(())
                }
                Err(e) => Err(format!("{topic}: {e}")),
            },
            Role::Load => match StringMsg::decode(&m.bytes) {
                Ok(s) => {
                    let path = if s.data.is_empty() {
                        self.experience.clone()
                    } else {
                        PathBuf::from(s.data)
                    };
                    self.load(pipeline, &path, log);
                    Ok(())
                }
                Err(e) => Err(format!("{topic}: {e}")),
            },
            Role::Fleet => self.merge_fleet(&m.bytes, pipeline),
        };
        if let Err(line) = result {
            if let Some(sub) = self.subs.get_mut(m.topic) {
                sub.errors += 1;
            }
            self.complain(log, || line);
        }
        for line in pipeline.diagnostics_mut().drain_messages() {
            log(format!("warning: {line}"));
        }
    }

    fn write(&mut self, which: Output, bytes: Vec<u8>) -> bool {
        let writer = match which {
            Output::Occupancy => &self.occupancy,
            Output::Cost => &self.cost,
            Output::Diagnostics => &self.diagnostics,
            Output::Fleet => &self.fleet,
        };
        let ok = writer
            .as_ref()
            .is_some_and(|w| w.write(RawCdr(bytes), None).is_ok());
        if !ok {
            self.publish_failures += 1;
        }
        ok
    }

    /// The OccupancyGrid after every update; the GridMap when its period has passed
    /// (or `force`). The latency is measured from the arrival of the last cloud.
    fn publish_maps(&mut self, pipeline: &Pipeline, force: bool, log: &mut dyn FnMut(String)) {
        let map = pipeline.map();
        let tau = pipeline.tau();
        let (decision, cost) = match (decision_grid(map, tau), cost_grid(map, tau)) {
            (Ok(d), Ok(c)) => (d, c),
            (Err(e), _) | (_, Err(e)) => {
                log(format!("cannot make the OccupancyGrids: {e}"));
                return;
            }
        };
        if self.write(Output::Occupancy, OccupancyGrid::from(&decision).encode()) {
            self.maps_published += 1;
        }
        self.write(Output::Cost, OccupancyGrid::from(&cost).encode());
        if let Some(t) = self.last_cloud {
            self.latency.record(t.elapsed());
        }
        let period = Duration::from_secs_f64(self.config.grid_map_period);
        let due = force || self.last_grid_map.is_none_or(|t| t.elapsed() >= period);
        if due {
            let started = Instant::now();
            match map.to_grid_map_msg(None) {
                Ok(msg) => {
                    if let Some(sender) = &mut self.grid_map {
                        if force {
                            sender.send(msg);
                        } else {
                            sender.offer(msg);
                        }
                    }
                    self.last_grid_map = Some(Instant::now());
                    self.grid_map_cost.record(started.elapsed());
                }
                Err(e) => log(format!("cannot make the GridMap: {e}")),
            }
        }
    }

    /// Says when a subscriber of the OccupancyGrid comes or goes, or asks for a QoS the
    /// map does not offer: what a Nav2 user checks first when the costmap stays empty.
    fn watch_occupancy_subscribers(&self, log: &mut dyn FnMut(String)) {
        let Some(writer) = &self.occupancy else {
            return;
        };
        while let Some(status) = writer.try_recv_status() {
            match status {
                DataWriterStatus::PublicationMatched { current, .. } => log(format!(
                    "{}: {} subscriber(s)",
                    self.config.occupancy_topic,
                    current.count()
                )),
                DataWriterStatus::OfferedIncompatibleQos { last_policy_id, .. } => log(format!(
                    "warning: {}: a subscriber asks for a QoS this map does not offer ({last_policy_id:?}); it is published reliable and transient local",
                    self.config.occupancy_topic
                )),
                _ => {}
            }
        }
    }

    fn periodic(&mut self, pipeline: &mut Pipeline, log: &mut dyn FnMut(String)) {
        self.watch_occupancy_subscribers(log);
        if self.last_diagnostics.elapsed().as_secs_f64() >= self.config.diagnostics_period {
            self.last_diagnostics = Instant::now();
            let bytes = self.diagnostics_message(pipeline).encode();
            self.write(Output::Diagnostics, bytes);
        }
        if self.config.autosave_period > 0.0
            && self.last_save.elapsed().as_secs_f64() >= self.config.autosave_period
        {
            self.save(pipeline, None, log);
        }
        if self.fleet.is_some()
            && self.last_fleet.elapsed().as_secs_f64() >= self.config.fleet_period
        {
            self.send_fleet(pipeline, log);
        }
    }

    fn save(&mut self, pipeline: &Pipeline, path: Option<&Path>, log: &mut dyn FnMut(String)) {
        self.last_save = Instant::now();
        let path = path.unwrap_or(&self.experience).to_owned();
        match pipeline.model().save(&path) {
            Ok(()) => {
                self.saves += 1;
                log(format!(
                    "experience saved to {} ({} subclusters)",
                    path.display(),
                    pipeline.model().len()
                ));
            }
            Err(e) => {
                self.save_errors += 1;
                log(format!("cannot save the experience: {e}"));
            }
        }
    }

    fn load(&mut self, pipeline: &mut Pipeline, path: &Path, log: &mut dyn FnMut(String)) {
        let loaded = Birch::load_with_dim(path, pipeline.model().dim())
            .map_err(|e| e.to_string())
            .and_then(|m| pipeline.replace_model(m).map_err(|e| e.to_string()));
        match loaded {
            Ok(_) => log(format!(
                "experience loaded from {} ({} subclusters)",
                path.display(),
                pipeline.model().len()
            )),
            Err(e) => log(format!(
                "experience not loaded, the current one is kept: {e}"
            )),
        }
    }

    /// What was learned since the last fleet message, if anything.
    fn send_fleet(&mut self, pipeline: &mut Pipeline, log: &mut dyn FnMut(String)) {
        self.last_fleet = Instant::now();
        if self.fleet.is_none() {
            return;
        }
        let learned = match pipeline.take_learned() {
            Ok(Some(m)) if !m.is_empty() => m,
            Ok(_) => return,
            Err(e) => {
                log(format!("fleet: {e}"));
                return;
            }
        };
        let msg = Experience {
            header: Header {
                stamp: now_stamp(),
                frame_id: String::new(),
            },
            robot: self.robot.clone(),
            sequence: self.fleet_sequence,
            model: learned.to_bytes(),
        };
        self.fleet_sequence += 1;
        if self.write(Output::Fleet, msg.encode()) {
            self.fleet_sent += 1;
        }
    }

    fn merge_fleet(&mut self, bytes: &[u8], pipeline: &mut Pipeline) -> Result<(), String> {
        let msg = Experience::decode(bytes).map_err(|e| format!("fleet message: {e}"))?;
        if msg.robot == self.robot {
            return Ok(());
        }
        if let Some(&last) = self.fleet_last.get(&msg.robot) {
            if msg.sequence <= last {
                return Ok(()); // a repeat
            }
            self.fleet_missed += msg.sequence - last - 1;
        } else {
            self.fleet_missed += msg.sequence;
        }
        self.fleet_last.insert(msg.robot.clone(), msg.sequence);
        let source = format!("fleet message {} of {}", msg.sequence, msg.robot);
        let model = Birch::from_bytes(&msg.model, Path::new(&source))
            .map_err(|e| format!("{source}: {e}"))?;
        pipeline
            .merge_experience(&model)
            .map_err(|e| format!("{source}: {e}"))?;
        self.fleet_merged += 1;
        Ok(())
    }

    fn summary(&self, pipeline: &Pipeline) -> NodeSummary {
        let received = self.inbox.received();
        let dropped = self.inbox.dropped();
        NodeSummary {
            topics: self
                .subs
                .iter()
                .enumerate()
                .map(|(i, s)| TopicCounts {
                    topic: s.topic.clone(),
                    type_name: s.type_name.clone(),
                    received: received.get(i).copied().unwrap_or(0),
                    dropped: dropped.get(i).copied().unwrap_or(0),
                    errors: s.errors,
                })
                .collect(),
            clouds_fused: pipeline.stats().clouds,
            layer_updates: self.layer_updates,
            maps_published: self.maps_published,
            latency: self.latency.summary(),
            grid_map_publish: self.grid_map_cost.summary(),
            grid_maps_skipped: self.grid_map.as_ref().map_or(0, GridMapSender::skipped),
            publish_failures: self.publish_failures,
            subclusters: pipeline.model().len(),
            samples: pipeline.model().samples_seen(),
            learning: pipeline.is_learning(),
            saves: self.saves,
            save_errors: self.save_errors,
            fleet_sent: self.fleet_sent,
            fleet_merged: self.fleet_merged,
            fleet_missed: self.fleet_missed,
            warnings: pipeline.fuser().diagnostics().total(),
            seconds: self.started.elapsed().as_secs_f64(),
        }
    }

    /// One status: WARN while anything is dropped or broken, with every counter as a
    /// key/value pair.
    fn diagnostics_message(&self, pipeline: &Pipeline) -> DiagnosticArray {
        let s = self.summary(pipeline);
        let dropped: u64 = s.topics.iter().map(|t| t.dropped).sum();
        let errors: u64 = s.topics.iter().map(|t| t.errors).sum();
        let mut values = vec![
            kv("subclusters", s.subclusters),
            kv("samples", s.samples),
            kv("learning", s.learning),
            kv("layer_updates", s.layer_updates),
            kv("maps_published", s.maps_published),
            kv("messages_dropped", dropped),
            kv("message_errors", errors),
            kv("pipeline_warnings", s.warnings),
            kv("publish_failures", self.publish_failures),
            kv("saves", s.saves),
            kv("fleet_merged", s.fleet_merged),
            kv("fleet_missed", s.fleet_missed),
        ];
        if let Some(l) = s.latency {
            values.push(kv("latency_p50_ms", format!("{:.1}", l.p50_ms)));
            values.push(kv("latency_p99_ms", format!("{:.1}", l.p99_ms)));
        }
        for t in &s.topics {
            values.push(kv(&format!("{} received", t.topic), t.received));
            values.push(kv(&format!("{} dropped", t.topic), t.dropped));
        }
        let bad = dropped > 0 || errors > 0 || s.save_errors > 0;
        DiagnosticArray {
            header: Header {
                stamp: now_stamp(),
                frame_id: String::new(),
            },
            status: vec![DiagnosticStatus {
                level: if bad {
                    DiagnosticStatus::WARN
                } else {
                    DiagnosticStatus::OK
                },
                name: "trav: traversability".into(),
                message: if bad {
                    format!("{dropped} messages dropped, {errors} unusable")
                } else {
                    "ok".into()
                },
                hardware_id: self.robot.clone(),
                values,
            }],
        }
    }
}

#[derive(Clone, Copy)]
enum Output {
    Occupancy,
    Cost,
    Diagnostics,
    Fleet,
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.to_owned(),
        value: value.to_string(),
    }
}
