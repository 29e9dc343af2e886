//! `trav node`: the live ROS 2 node over DDS, and `trav play`, which publishes a bag
//! over DDS for it (or any ROS 2 stack) as `ros2 bag play` would.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use trav_node::player::{play, PlayOptions};
use trav_rosbag::mcap_bag::BagReader;

use trav_runtime::config::TravConfig;
use trav_runtime::{build_pipeline, fill_open_inputs, Inputs};

#[derive(clap::Args)]
pub struct Options {
    /// Configuration file (TOML; `trav config --print-defaults`, section [node]).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Experience file (overrides [node] experience): loaded at start when it exists,
    /// saved on shutdown.
    #[arg(long)]
    experience: Option<PathBuf>,
    /// DDS domain (overrides ROS_DOMAIN_ID, which overrides [node] domain_id).
    #[arg(long)]
    domain: Option<u16>,
    /// Seconds to look for sensor topics on the network when [topics] clouds or
    /// [fusion] cameras are not configured.
    #[arg(long, default_value_t = 5.0)]
    discover: f64,
    /// Print a JSON summary at shutdown.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
pub struct PlayArgs {
    /// Bag folder, .mcap or .db3 file.
    bag: PathBuf,
    /// Playback speed (1 = real time).
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Play the bag this many times, stamps shifted so time runs on.
    #[arg(long = "loop", default_value_t = 1)]
    loops: u32,
    /// DDS domain (overrides ROS_DOMAIN_ID; default 0).
    #[arg(long)]
    domain: Option<u16>,
    /// Longest wait (s) for subscribers to match before playing.
    #[arg(long, default_value_t = 5.0)]
    wait: f64,
    /// Only these topics (comma-separated; default: all).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
    /// Refuse a damaged bag instead of playing what can be read (and warning).
    #[arg(long)]
    strict: bool,
}

fn ros_domain_id() -> Result<Option<u16>> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => {
            Ok(Some(v.trim().parse().with_context(|| {
                format!("ROS_DOMAIN_ID `{v}` is not a domain number")
            })?))
        }
        _ => Ok(None),
    }
}

/// RustDDS asks for 8 MiB socket receive buffers and Linux silently clamps the request
/// to `net.core.rmem_max`: with a stock kernel's 208 KB a 1 MB cloud (about 700
/// datagrams) overflows the buffer and is lost (seen: 15 of 121 clouds arrived; with
/// 4 MiB every one did).
fn warn_if_small_socket_buffers(log: &mut dyn FnMut(String)) {
    const NEED: u64 = 4 << 20;
    let read = |p| {
        std::fs::read_to_string(p)
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
    };
    if let Some(v) = read("/proc/sys/net/core/rmem_max") {
        if v < NEED {
            log(format!(
                "warning: net.core.rmem_max is {v} bytes, which caps DDS receive buffers: large clouds and images will be lost; \
                 raise it: sudo sysctl -w net.core.rmem_max=67108864 net.core.rmem_default=33554432"
            ));
        }
    }
}

fn logger(started: Instant) -> impl FnMut(String) {
    move |line| eprintln!("[{:9.3}] {line}", started.elapsed().as_secs_f64())
}

/// Fills the clouds and cameras the configuration leaves open from what the network
/// offers, as `trav run` does from a bag's topics.
fn discover_inputs(
    config: &mut TravConfig,
    participant: &rustdds::DomainParticipant,
    wait: f64,
    log: &mut dyn FnMut(String),
) -> Result<Vec<(String, String)>> {
    let need = config.topics.clouds.is_empty() || config.fusion.cameras.is_empty();
    let topics = if need && wait > 0.0 {
        log(format!("looking for sensor topics for {wait} s"));
        trav_node::discovery::ros_topics(participant, Duration::from_secs_f64(wait))
    } else {
        Vec::new()
    };
    fill_open_inputs(config, &topics);
    if config.topics.clouds.is_empty() {
        bail!(
            "no PointCloud2 topic on DDS domain {} within {wait} s: set [topics] clouds (seen: {})",
            participant.domain_id(),
            if topics.is_empty() {
                "nothing".to_owned()
            } else {
                topics
                    .iter()
                    .map(|(n, t)| format!("{n} [{t}]"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        );
    }
    Ok(topics)
}

pub fn run(o: Options) -> Result<()> {
    let started = Instant::now();
    let mut log = logger(started);
    let mut config = match &o.config {
        Some(path) => TravConfig::load(path)?,
        None => TravConfig::default(),
    };
    if let Some(d) = o.domain.or(ros_domain_id()?) {
        config.node.domain_id = d;
    }
    if let Some(e) = &o.experience {
        config.node.experience = e.display().to_string();
    }
    config.validate()?;
    let stop = crate::interrupt::flag()?;
    warn_if_small_socket_buffers(&mut log);
    let participant = trav_node::join(config.node.domain_id)?;
    let topics = discover_inputs(&mut config, &participant, o.discover, &mut log)?;
    let experience = PathBuf::from(&config.node.experience);
    // A file that is there but unreadable stops the start: overwriting it on
    // shutdown would lose what it holds.
    let experience_in = experience.exists().then_some(experience.as_path());
    let mut inputs = Inputs::live(&config, &topics);
    let mut pipeline = build_pipeline(&config, experience_in, &mut inputs).with_context(|| {
        if experience_in.is_some() {
            format!(
                "(move {} away to start with an empty experience)",
                experience.display()
            )
        } else {
            "cannot build the pipeline".into()
        }
    })?;
    log(format!(
        "clouds {:?}, cameras {:?}, experience {} ({} subclusters)",
        inputs.routes.clouds,
        inputs
            .routes
            .cameras
            .iter()
            .map(|c| c.image.as_str())
            .collect::<Vec<_>>(),
        experience.display(),
        pipeline.model().len()
    ));
    let summary = trav_node::run(
        &participant,
        &config.node,
        &inputs.routes,
        &mut pipeline,
        &stop,
        &mut log,
    )?;
    if o.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        let l = summary.latency;
        log(format!(
            "stopped after {:.0} s: {} clouds fused, {} maps published, latency p50 {} ms, p99 {} ms, {} subclusters",
            summary.seconds,
            summary.clouds_fused,
            summary.maps_published,
            l.map_or("-".into(), |l| format!("{:.1}", l.p50_ms)),
            l.map_or("-".into(), |l| format!("{:.1}", l.p99_ms)),
            summary.subclusters
        ));
    }
    if summary.save_errors > 0 && summary.saves == 0 {
        bail!(
            "the experience could not be saved to {}",
            experience.display()
        );
    }
    Ok(())
}

pub fn play_bag(o: PlayArgs) -> Result<()> {
    let started = Instant::now();
    let mut log = logger(started);
    let stop = crate::interrupt::flag()?;
    let reader = BagReader::open(&o.bag)?.strict(o.strict);
    let options = PlayOptions {
        domain_id: o.domain.or(ros_domain_id()?).unwrap_or(0),
        rate: o.rate,
        loops: o.loops,
        wait_for_subscribers: Duration::from_secs_f64(o.wait.max(0.0)),
        topics: o.topics,
    };
    let summary = play(&reader, &options, &stop, &mut log)
        .with_context(|| format!("cannot play {}", o.bag.display()))?;
    if o.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        log(format!(
            "{} messages ({:.1} s of recording, {} passes) in {:.1} s, at worst {:.1} ms behind",
            summary.messages,
            summary.recording_seconds,
            summary.loops,
            summary.seconds,
            summary.max_lag_ms
        ));
    }
    Ok(())
}
