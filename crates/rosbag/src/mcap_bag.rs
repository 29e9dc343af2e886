//! rosbag2 bags in MCAP storage: writing (chunked, zstd, `ros2msg` schemas, CDR, plus
//! `metadata.yaml`) and reading (a linear scan that reads past damaged chunks, so bags
//! without a summary, cut short by a crash or hit by a bad sector still yield every
//! whole message: [`crate::mcap_read`]).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use crate::error::BagError;
use crate::mcap_read::ChunkOrder;
use crate::msg::RosMessage;

fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> BagError {
    let path = path.to_path_buf();
    move |source| BagError::Io {
        action,
        path,
        source,
    }
}

fn format_err(path: &Path, reason: impl std::fmt::Display) -> BagError {
    BagError::Format {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// A bag folder's storage files, and those beside them `metadata.yaml` does not list.
fn folder_files(dir: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>), BagError> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io("list", dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap" || x == "db3"))
        .collect();
    found.sort();
    let listed = std::fs::read_to_string(dir.join("metadata.yaml"))
        .ok()
        .and_then(|yaml| crate::metadata::listed_files(&yaml));
    let Some(listed) = listed else {
        if found.is_empty() {
            return Err(format_err(dir, "holds no .mcap or .db3 file"));
        }
        return Ok((found, Vec::new()));
    };
    let mut files = Vec::with_capacity(listed.len());
    for name in &listed {
        let file = dir.join(name);
        if !file.is_file() {
            return Err(format_err(
                dir,
                format!("its metadata.yaml lists {name}, which is not in the folder"),
            ));
        }
        if !file.extension().is_some_and(|x| x == "mcap" || x == "db3") {
            return Err(format_err(
                dir,
                format!("its metadata.yaml lists {name}: only .mcap and .db3 files are read (decompress it first)"),
            ));
        }
        files.push(file);
    }
    let unlisted = found.into_iter().filter(|f| !files.contains(f)).collect();
    Ok((files, unlisted))
}

/// QoS of a recorded topic, as rosbag2 stores it for `ros2 bag play`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    Volatile,
    /// Late subscribers get the last messages (`/tf_static`, maps).
    TransientLocal,
}

/// The `offered_qos_profiles` YAML of rosbag2 (Humble layout) for one publisher.
fn qos_yaml(durability: Durability) -> String {
    let durability = match durability {
        Durability::TransientLocal => 1,
        Durability::Volatile => 2,
    };
    format!(
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: {durability}\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false"
    )
}

struct WrittenTopic {
    name: String,
    type_name: String,
    channel: u16,
    durability: Durability,
    count: u64,
}

/// Writes a rosbag2 bag: a folder with `<name>_0.mcap` and `metadata.yaml`.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: mcap::Writer<BufWriter<File>>,
    topics: Vec<WrittenTopic>,
    schemas: BTreeMap<String, u16>,
    first_ns: Option<u64>,
    last_ns: u64,
    finished: bool,
}

impl BagWriter {
    /// Creates the bag folder (it must not exist yet, as with `ros2 bag record -o`),
    /// chunks compressed with zstd at its default level (3).
    pub fn create(dir: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::create_with_level(dir, 0)
    }

    /// [`create`](Self::create) with zstd at `level` (0: zstd's default; 1: the
    /// fastest, for outputs written while processing: ≈ 2× faster, a little larger).
    pub fn create_with_level(dir: impl AsRef<Path>, level: u32) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_path_buf();
        if dir.exists() {
            return Err(format_err(
                &dir,
                "already exists; rosbag2 writes a new folder per bag",
            ));
        }
        std::fs::create_dir_all(&dir).map_err(io("create", &dir))?;
        let stem = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        let file_name = format!("{stem}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(io("create", &path))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("trav-rosbag ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(level)
            .chunk_size(Some(4 << 20));
        let mcap = options
            .create(BufWriter::new(file))
            .map_err(|e| format_err(&path, e))?;
        Ok(Self {
            dir,
            file_name,
            mcap,
            topics: Vec::new(),
            schemas: BTreeMap::new(),
            first_ns: None,
            last_ns: 0,
            finished: false,
        })
    }

    /// Declares a topic of type `M` (done automatically by [`write`](Self::write)).
    pub fn add_topic<M: RosMessage>(
        &mut self,
        topic: &str,
        durability: Durability,
    ) -> Result<usize, BagError> {
        if let Some(i) = self.topics.iter().position(|t| t.name == topic) {
            if self.topics[i].type_name != M::type_name() {
                return Err(BagError::WrongType {
                    topic: topic.into(),
                    expected: self.topics[i].type_name.clone(),
                    actual: M::type_name(),
                });
            }
            return Ok(i);
        }
        let path = self.dir.join(&self.file_name);
        let type_name = M::type_name();
        let schema = match self.schemas.get(&type_name) {
            Some(&id) => id,
            None => {
                let id = self
                    .mcap
                    .add_schema(&type_name, "ros2msg", M::definition().as_bytes())
                    .map_err(|e| format_err(&path, e))?;
                self.schemas.insert(type_name.clone(), id);
                id
            }
        };
        let metadata = BTreeMap::from([("offered_qos_profiles".to_owned(), qos_yaml(durability))]);
        let channel = self
            .mcap
            .add_channel(schema, topic, "cdr", &metadata)
            .map_err(|e| format_err(&path, e))?;
        self.topics.push(WrittenTopic {
            name: topic.into(),
            type_name,
            channel,
            durability,
            count: 0,
        });
        Ok(self.topics.len() - 1)
    }

    /// Writes one message at `log_time_ns`. `/tf_static` is recorded transient-local.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        let durability = if topic.ends_with("tf_static") {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        };
        let i = self.add_topic::<M>(topic, durability)?;
        self.write_raw(i, log_time_ns, &msg.encode())
    }

    fn write_raw(&mut self, topic: usize, log_time_ns: u64, data: &[u8]) -> Result<(), BagError> {
        let t = &mut self.topics[topic];
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: t.count as u32,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        t.count += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |f| f.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        let path = self.dir.join(&self.file_name);
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| format_err(&path, e))
    }

    /// Finishes the MCAP file (summary, index) and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.finish_inner()?;
        Ok(self.dir.clone())
    }

    fn finish_inner(&mut self) -> Result<(), BagError> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        let path = self.dir.join(&self.file_name);
        self.mcap.finish().map_err(|e| format_err(&path, e))?;
        let start = self.first_ns.unwrap_or(0);
        let duration = self.last_ns.saturating_sub(start);
        let total: u64 = self.topics.iter().map(|t| t.count).sum();
        let mut yaml = format!(
            "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  message_count: {total}\n  topics_with_message_count:\n"
        );
        for t in &self.topics {
            let qos = qos_yaml(t.durability)
                .replace('"', "\\\"")
                .replace('\n', "\\n");
            yaml.push_str(&format!(
                "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles: \"{qos}\"\n      message_count: {}\n",
                t.name, t.type_name, t.count
            ));
        }
        yaml.push_str(&format!(
            "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {f}\n  files:\n    - path: {f}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: {total}\n",
            f = self.file_name
        ));
        let meta = self.dir.join("metadata.yaml");
        std::fs::write(&meta, yaml).map_err(io("write", &meta))
    }
}

impl Drop for BagWriter {
    /// A writer dropped without `finish` still leaves a readable bag behind.
    fn drop(&mut self) {
        let _ = self.finish_inner();
    }
}

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    pub name: String,
    pub type_name: String,
    pub message_count: u64,
}

/// One message of a bag, still serialized.
#[derive(Debug, Clone)]
pub struct BagMessage {
    pub topic: String,
    pub type_name: String,
    pub log_time_ns: u64,
    pub data: Vec<u8>,
}

impl BagMessage {
    /// Decodes the message as `M`, checking the recorded type first.
    pub fn decode<M: RosMessage>(&self) -> Result<M, BagError> {
        if self.type_name != M::type_name() {
            return Err(BagError::WrongType {
                topic: self.topic.clone(),
                expected: M::type_name(),
                actual: self.type_name.clone(),
            });
        }
        M::decode(&self.data).map_err(|cause| BagError::Decode {
            topic: self.topic.clone(),
            stamp_ns: self.log_time_ns,
            cause,
        })
    }
}

/// In which order [`BagReader::for_each`] delivers messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReadOrder {
    /// By log time across all files and topics (ties keep file order). A bag whose
    /// chunks follow each other in time — as rosbag2 records them — streams in constant
    /// memory, each chunk sorted as it is read (its header says when its messages lie,
    /// so the check costs no decompression); one whose chunks overlap is held in memory
    /// (its selected messages) to be sorted.
    #[default]
    LogTime,
    /// As stored, streaming: constant memory, for very large bags.
    File,
}

/// How a log-time read goes, for one bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LogOrder {
    /// Every chunk's log times (by its header) come at or after the one before: stream,
    /// each chunk sorted on its own.
    ChunksInTurn,
    /// Read message by message (a `.db3` file, or damage), already in order: stream.
    Sorted,
    /// Hold the messages and sort them.
    Unsorted,
}

/// Reads a bag: a rosbag2 folder or a single `.mcap` / `.db3` file.
#[derive(Debug, Clone)]
pub struct BagReader {
    files: Vec<PathBuf>,
    /// Storage files beside the listed ones that `metadata.yaml` does not list: not
    /// read, and named in every read's warnings.
    unlisted: Vec<PathBuf>,
    order: ReadOrder,
    /// Whether a log-time read can stream (found by the first one).
    log_order: std::sync::OnceLock<LogOrder>,
    strict: bool,
}

/// What a read found beyond the messages: a file cut short, for instance.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadReport {
    pub warnings: Vec<String>,
    /// Damage is an error rather than a warning ([`BagReader::strict`]).
    strict: bool,
}

impl ReadReport {
    /// Records damage: a warning, or in a strict read the error that ends it.
    pub(crate) fn damage(&mut self, warning: String) -> Result<(), BagError> {
        if self.strict {
            return Err(BagError::Damaged(warning));
        }
        self.warnings.push(warning);
        Ok(())
    }
}

impl BagReader {
    /// Opens a bag: a folder, or one `.mcap` or `.db3` file. A folder is read as its
    /// `metadata.yaml` lists its storage files (a listed file that is missing is an
    /// error; a storage file it does not list is left out, with a warning); without a
    /// `metadata.yaml` (a recorder that died before writing it) its storage files are
    /// read in name order (rosbag2 names split files `<name>_0.mcap`, `<name>_1.mcap`, …).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(io("open", path))?;
        let (files, unlisted) = if meta.is_dir() {
            folder_files(path)?
        } else {
            (vec![path.to_path_buf()], Vec::new())
        };
        Ok(Self {
            files,
            unlisted,
            order: ReadOrder::default(),
            log_order: std::sync::OnceLock::new(),
            strict: false,
        })
    }

    /// Chooses the delivery order (default: log time).
    pub fn order(mut self, order: ReadOrder) -> Self {
        self.order = order;
        self
    }

    /// Makes any damage (a damaged or cut-off file, a storage file `metadata.yaml` does
    /// not list) an error that ends the read, instead of a warning after which reading
    /// goes on. Topics in another encoding than CDR are still skipped with a warning:
    /// they are not damage.
    pub fn strict(mut self, strict: bool) -> Self {
        self.strict = strict;
        self
    }

    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Visits every message (optionally only some topics and a log-time range) in
    /// the [`ReadOrder`] chosen. A file that ends early (no footer, a chunk cut off)
    /// yields its complete messages and a warning; other damage is an error naming the
    /// file.
    pub fn for_each(
        &self,
        topics: Option<&[&str]>,
        time_range_ns: Option<(u64, u64)>,
        visit: impl FnMut(BagMessage) -> Result<(), BagError>,
    ) -> Result<ReadReport, BagError> {
        let chunks = match self.order {
            ReadOrder::File => Some(ChunkOrder::File),
            ReadOrder::LogTime => match self.log_order()? {
                LogOrder::ChunksInTurn => Some(ChunkOrder::LogTime),
                LogOrder::Sorted => Some(ChunkOrder::File),
                LogOrder::Unsorted => None,
            },
        };
        if let Some(chunks) = chunks {
            return self.for_each_in_file_order(topics, time_range_ns, chunks, visit);
        }
        let mut all = Vec::new();
        let report = self.for_each_in_file_order(topics, time_range_ns, ChunkOrder::File, |m| {
            all.push(m);
            Ok(())
        })?;
        if !all.is_sorted_by_key(|m| m.log_time_ns) {
            all.sort_by_key(|m| m.log_time_ns); // stable: ties keep file order
        }
        all.into_iter().try_for_each(visit)?;
        Ok(report)
    }

    /// Whether a log-time read can stream, found once and remembered. From the MCAP
    /// files' chunk headers when every file is MCAP and framed whole (no decompression:
    /// reading every message to find out took a tenth of `trav run`); otherwise by
    /// reading every message in file order.
    fn log_order(&self) -> Result<LogOrder, BagError> {
        if let Some(&known) = self.log_order.get() {
            return Ok(known);
        }
        let order = match self.spans_in_file_order() {
            Some(spans) if spans.windows(2).all(|w| w[0].1 <= w[1].0) => LogOrder::ChunksInTurn,
            // A chunk overlapping the next one holds a message later than one after it.
            Some(_) => LogOrder::Unsorted,
            None => {
                let (mut last, mut sorted) = (0u64, true);
                self.for_each_in_file_order(None, None, ChunkOrder::File, |m| {
                    sorted &= m.log_time_ns >= last;
                    last = m.log_time_ns;
                    Ok(())
                })?;
                if sorted {
                    LogOrder::Sorted
                } else {
                    LogOrder::Unsorted
                }
            }
        };
        Ok(*self.log_order.get_or_init(|| order))
    }

    /// [`crate::mcap_read::time_spans`] of every file in turn, or `None` if a file is
    /// not MCAP, cannot be mapped or is damaged.
    fn spans_in_file_order(&self) -> Option<Vec<(u64, u64)>> {
        let mut spans = Vec::new();
        for path in &self.files {
            spans.extend(crate::mcap_read::time_spans(&map_mcap(path)?)?);
        }
        Some(spans)
    }

    /// [`for_each`](Self::for_each) for visitors with errors of their own that may also
    /// stop early: `visit` returns `Break` to stop (the rest of the bag is not read) or
    /// an error, which ends the read and is returned as it is. Errors reading the bag
    /// come back converted into `E`.
    pub fn try_for_each<E: From<BagError>>(
        &self,
        topics: Option<&[&str]>,
        time_range_ns: Option<(u64, u64)>,
        mut visit: impl FnMut(BagMessage) -> Result<ControlFlow<()>, E>,
    ) -> Result<ReadReport, E> {
        // The visitor's outcome, when it ended the read; a private error stops it.
        let mut ended: Option<Result<(), E>> = None;
        let read = self.for_each(topics, time_range_ns, |m| {
            let outcome = match visit(m) {
                Ok(ControlFlow::Continue(())) => return Ok(()),
                Ok(ControlFlow::Break(())) => Ok(()),
                Err(e) => Err(e),
            };
            ended = Some(outcome);
            Err(BagError::Format {
                path: PathBuf::new(),
                reason: "stopped by the visitor".into(),
            })
        });
        match ended {
            Some(Err(e)) => Err(e),
            Some(Ok(())) => Ok(ReadReport::default()),
            None => Ok(read?),
        }
    }

    /// A read's report before any message: the files left out.
    fn new_report(&self) -> Result<ReadReport, BagError> {
        let mut report = ReadReport {
            warnings: Vec::new(),
            strict: self.strict,
        };
        for p in &self.unlisted {
            report.damage(format!(
                "{} is not listed in the bag's metadata.yaml: not read",
                p.display()
            ))?;
        }
        Ok(report)
    }

    fn for_each_in_file_order(
        &self,
        topics: Option<&[&str]>,
        time_range_ns: Option<(u64, u64)>,
        chunks: ChunkOrder,
        mut visit: impl FnMut(BagMessage) -> Result<(), BagError>,
    ) -> Result<ReadReport, BagError> {
        let mut report = self.new_report()?;
        for path in &self.files {
            if path.extension().is_some_and(|x| x == "db3") {
                crate::sqlite_bag::for_each(path, topics, time_range_ns, &mut report, &mut visit)?;
            } else {
                mcap_for_each(path, topics, time_range_ns, chunks, &mut report, &mut visit)?;
            }
        }
        Ok(report)
    }

    /// Topics, types and message counts, like `ros2 bag info`: from the MCAP files'
    /// summary sections when every file is whole and has its statistics (reading every
    /// message first took ≈ 2 s per 1.4 GB of a simulated recording, before `trav run`
    /// had done anything); otherwise by reading the messages. Damaged chunks of a whole
    /// file are then reported when its messages are read.
    pub fn topics(&self) -> Result<(Vec<TopicInfo>, ReadReport), BagError> {
        if let Some(found) = self.topics_from_summaries() {
            return Ok(found);
        }
        let mut topics: Vec<TopicInfo> = Vec::new();
        let report = self.for_each_in_file_order(None, None, ChunkOrder::File, |m| {
            count_messages(&mut topics, &m.topic, || m.type_name, 1);
            Ok(())
        })?;
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        Ok((topics, report))
    }

    /// [`topics`](Self::topics) from the summary sections, or `None` when a file is
    /// not an MCAP file, is damaged or cut off, cannot be opened (the full read then
    /// says why) or has no statistics record.
    fn topics_from_summaries(&self) -> Option<(Vec<TopicInfo>, ReadReport)> {
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut report = self.new_report().ok()?;
        for path in &self.files {
            let map = map_mcap(path)?;
            let bytes: &[u8] = &map;
            if crate::mcap_read::whole_records(bytes) + mcap::MAGIC.len() < bytes.len() {
                return None;
            }
            let summary = std::panic::catch_unwind(|| mcap::Summary::read(bytes))
                .ok()?
                .ok()??;
            let stats = summary.stats?;
            let mut skipped: Vec<String> = Vec::new();
            for (id, &count) in &stats.channel_message_counts {
                let channel = summary.channels.get(id)?;
                if count == 0 || !is_cdr(path, channel, &mut skipped, &mut report) {
                    continue;
                }
                count_messages(&mut topics, &channel.topic, || type_name(channel), count);
            }
        }
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        Some((topics, report))
    }
}

/// `path` mapped for a pass that reads only the MCAP file's framing (its summary, its
/// chunk headers), or `None` where such a pass cannot tell: a `.db3` file, a file that
/// cannot be opened or mapped (the full read then says why), or no MCAP magic.
fn map_mcap(path: &Path) -> Option<memmap2::Mmap> {
    if path.extension().is_some_and(|x| x == "db3") {
        return None;
    }
    let file = File::open(path).ok()?;
    // SAFETY: as in `mcap_for_each`: the mapping is only read, by the caller, while
    // it holds it.
    let map = unsafe { memmap2::Mmap::map(&file) }.ok()?;
    map.starts_with(mcap::MAGIC).then_some(map)
}

/// Adds `count` messages of `topic` to `topics` (its type, from `type_name`, when the
/// topic is new).
fn count_messages(
    topics: &mut Vec<TopicInfo>,
    topic: &str,
    type_name: impl FnOnce() -> String,
    count: u64,
) {
    match topics.iter_mut().find(|t| t.name == topic) {
        Some(t) => t.message_count += count,
        None => topics.push(TopicInfo {
            name: topic.to_owned(),
            type_name: type_name(),
            message_count: count,
        }),
    }
}

/// Whether `channel` carries CDR, the only encoding read; the first time a topic does
/// not, a warning naming it (`skipped` remembers which were named).
fn is_cdr(
    path: &Path,
    channel: &mcap::Channel<'_>,
    skipped: &mut Vec<String>,
    report: &mut ReadReport,
) -> bool {
    if channel.message_encoding == "cdr" {
        return true;
    }
    if !skipped.contains(&channel.topic) {
        skipped.push(channel.topic.clone());
        report.warnings.push(format!(
            "{}: topic {} has message encoding `{}`, not CDR: skipped",
            path.display(),
            channel.topic,
            channel.message_encoding
        ));
    }
    false
}

/// The ROS type of a channel: its schema's name (`""` without a schema).
fn type_name(channel: &mcap::Channel<'_>) -> String {
    channel
        .schema
        .as_ref()
        .map(|s| s.name.clone())
        .unwrap_or_default()
}

/// The messages of one MCAP file, in file order.
fn mcap_for_each(
    path: &Path,
    topics: Option<&[&str]>,
    time_range_ns: Option<(u64, u64)>,
    chunks: ChunkOrder,
    report: &mut ReadReport,
    visit: &mut impl FnMut(BagMessage) -> Result<(), BagError>,
) -> Result<(), BagError> {
    let file = File::open(path).map_err(io("open", path))?;
    // Mapped, not read: a bag of many gigabytes costs page cache, not heap. (A file
    // truncated by another process while it is read ends the process with SIGBUS, as
    // with every memory-mapped reader; rosbag2 does not truncate finished bags.)
    // SAFETY: the mapping is only read, and lives until the end of this function.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io("map", path))?;
    let bytes: &[u8] = &map;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(format_err(
            path,
            "not an MCAP file (its first bytes are not the MCAP magic)",
        ));
    }
    let mut skipped: Vec<String> = Vec::new();
    let mut cdr_report = ReadReport::default();
    crate::mcap_read::for_each_message(
        path,
        bytes,
        chunks,
        report,
        &mut |channel, log_time, data| {
            if topics.is_some_and(|t| !t.contains(&channel.topic.as_str())) {
                return Ok(());
            }
            if time_range_ns.is_some_and(|(a, b)| log_time < a || log_time > b) {
                return Ok(());
            }
            if !is_cdr(path, channel, &mut skipped, &mut cdr_report) {
                return Ok(());
            }
            visit(BagMessage {
                topic: channel.topic.clone(),
                type_name: type_name(channel),
                log_time_ns: log_time,
                data: data.to_vec(),
            })
        },
    )?;
    report.warnings.append(&mut cdr_report.warnings);
    Ok(())
}
