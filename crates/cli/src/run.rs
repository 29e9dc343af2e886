//! `trav run BAG`: a recording through the whole pipeline, at full speed, into an output
//! bag (GridMap and Nav2 OccupancyGrid over time), final maps (PNG, a Nav2 map_server
//! map) and the learned experience.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use trav_gridmap::{ColorMap, GridMap};
use trav_rosbag::mcap_bag::{BagReader, BagWriter, Durability};
use trav_rosbag::msg::{GridMapMsg, OccupancyGrid};
use trav_traversability::nav2::{cost_grid, decision_grid};
use trav_traversability::TRAVERSABILITY;

use trav_runtime::config::TravConfig;
use trav_runtime::{build_pipeline, replay, resolve_topics, ReplayHooks};

#[derive(clap::Args)]
pub struct Options {
    /// Bag folder, .mcap or .db3 file.
    bag: PathBuf,
    /// Configuration file (TOML; `trav config --print-defaults`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (created; what a run writes replaces the same files there only once the run is complete: a failed run leaves it as it was).
    #[arg(long, default_value = "trav-run")]
    out: PathBuf,
    /// Start from this experience file instead of an empty model.
    #[arg(long)]
    experience_in: Option<PathBuf>,
    /// Where to save the experience (default: OUT/experience.birch).
    #[arg(long)]
    experience_out: Option<PathBuf>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
    /// Refuse a damaged bag (a damaged or cut-off file, a storage file metadata.yaml
    /// does not list) instead of reading past the damage with a warning.
    #[arg(long)]
    strict: bool,
}

const PNG_LAYERS: &str = "traversability.png";
/// The output bag's topics.
pub const TOPIC_GRID_MAP: &str = "/traversability/grid_map";
/// trav's decision for Nav2: 0 free, 100 lethal, −1 unknown ([`trav_traversability::nav2`]).
pub const TOPIC_OCCUPANCY: &str = "/traversability/occupancy";
/// The graded cost grid, for Nav2's StaticLayer with `trinary_costmap: false`.
pub const TOPIC_COST: &str = "/traversability/cost";

/// Writes trav's decision as a Nav2 map_server map: `map.pgm` (traversable 254,
/// not 0, unknown 205) and `map.yaml` in trinary mode. map_server reads a pixel p as
/// occupancy 1 − p/255 (negate 0): 0.004 is below free_thresh 0.1 (free), 1 above
/// occupied_thresh 0.65 (occupied), 0.196 between the two (unknown), with margins
/// either side.
fn write_nav2_map(map: &GridMap, tau: f32, dir: &Path) -> Result<()> {
    let layer = map.layer(TRAVERSABILITY)?;
    let size = map.size();
    let mut pgm = format!("P5\n{} {}\n255\n", size.nx, size.ny).into_bytes();
    // PGM rows run top to bottom: the max-y row first.
    for iy in (0..size.ny).rev() {
        for &v in &layer.data()[iy * size.nx..(iy + 1) * size.nx] {
            pgm.push(if v.is_nan() {
                205
            } else if v >= tau {
                254
            } else {
                0
            });
        }
    }
    std::fs::write(dir.join("map.pgm"), pgm).context("cannot write map.pgm")?;
    let o = map.geometry().origin();
    let yaml = format!(
        "image: map.pgm\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.1\n",
        map.resolution(),
        o[0],
        o[1]
    );
    std::fs::write(dir.join("map.yaml"), yaml).context("cannot write map.yaml")?;
    Ok(())
}

/// A message for the output bag, at its log time.
enum Output {
    Occupancy(u64, OccupancyGrid),
    Cost(u64, OccupancyGrid),
    GridMap(u64, GridMapMsg),
}

/// Output messages waiting for the writer (a GridMap of a 40 m map is ≈ 5 MB).
const WRITE_AHEAD: usize = 4;

/// The maps after a layer update: the decision and cost grids always, a GridMap when
/// `period_ns` has passed since the last one. They are built from the map here and
/// serialised, compressed and written on the writer's thread, while this one goes on.
fn publish(
    out: &std::sync::mpsc::SyncSender<Output>,
    map: &GridMap,
    t: u64,
    tau: f32,
    last_grid_map: &mut Option<u64>,
    period_ns: u64,
) -> Result<()> {
    let decision = decision_grid(map, tau)?;
    out.send(Output::Occupancy(t, OccupancyGrid::from(&decision)))
        .map_err(|_| writer_stopped())?;
    let cost = cost_grid(map, tau)?;
    out.send(Output::Cost(t, OccupancyGrid::from(&cost)))
        .map_err(|_| writer_stopped())?;
    if last_grid_map.is_none_or(|last| t.saturating_sub(last) >= period_ns) {
        let msg = map.to_grid_map_msg(None)?;
        out.send(Output::GridMap(t, GridMapMsg::from(&msg)))
            .map_err(|_| writer_stopped())?;
        *last_grid_map = Some(t);
    }
    Ok(())
}

/// A send to the writer failed: it returned (its own error says why).
fn writer_stopped() -> anyhow::Error {
    anyhow::anyhow!("the output bag's writer stopped")
}

/// Writes what `publish` sends, until the sender is dropped; the writer back, or the
/// first write error.
fn write_outputs(
    mut writer: BagWriter,
    messages: std::sync::mpsc::Receiver<Output>,
) -> Result<BagWriter> {
    for m in messages {
        match m {
            Output::Occupancy(t, msg) => writer.write(TOPIC_OCCUPANCY, t, &msg)?,
            Output::Cost(t, msg) => writer.write(TOPIC_COST, t, &msg)?,
            Output::GridMap(t, msg) => writer.write(TOPIC_GRID_MAP, t, &msg)?,
        }
    }
    Ok(writer)
}

#[derive(serde::Serialize)]
struct Summary {
    bag: PathBuf,
    out: PathBuf,
    clouds: usize,
    clouds_skipped: usize,
    points_fused: usize,
    windows_learned: usize,
    layer_updates: usize,
    subclusters: usize,
    traversable_cells: usize,
    known_cells: usize,
    /// Every warning: the fusion's and the damage the bag reader found.
    warnings: u64,
    /// How many inputs were skipped, per "topic: reason" (an unusable transform, a
    /// cloud without a transform, an unreadable cloud, …).
    skipped: std::collections::BTreeMap<String, u64>,
    /// What the bag reader found wrong with the recording: the maps miss what came
    /// after it.
    bag_damage: Vec<String>,
    seconds: f64,
    recording_seconds: f64,
}

pub fn run(o: Options) -> Result<()> {
    // Written aside and moved into place only when complete: a run that fails leaves
    // the previous output in `--out` as it was.
    let stage = beside(&o.out, |n| format!(".{n}.partial-{}", std::process::id()));
    // SIGINT or SIGTERM stops the replay: what was learned is kept, as after a failure.
    crate::interrupt::flag()?;
    let _ = std::fs::remove_dir_all(&stage);
    let produced = produce(&o, &stage);
    match produced {
        Ok(None) => move_into(&stage, &o.out),
        Ok(Some(failure)) => {
            let kept = beside(&o.out, |n| format!("{n}.stopped"));
            let _ = std::fs::remove_dir_all(&kept);
            std::fs::rename(&stage, &kept)
                .with_context(|| format!("cannot keep the partial output in {}", kept.display()))?;
            Err(failure.context(format!(
                "stopped early; {} is as it was, the maps and the experience so far are in {}",
                o.out.display(),
                kept.display()
            )))
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&stage);
            Err(e)
        }
    }
}

/// The folder named `name(NAME)` beside `out` (same filesystem, so that renames are
/// atomic), NAME being `out`'s own name.
fn beside(out: &Path, name: impl FnOnce(&str) -> String) -> PathBuf {
    let own = out.file_name().map_or_else(
        || "trav-run".to_owned(),
        |n| n.to_string_lossy().into_owned(),
    );
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    parent.join(name(&own))
}

/// Moves every entry of `stage` into `out`, replacing what is there under the same
/// names (files of `out` this run did not write stay), then removes `stage`.
fn move_into(stage: &Path, out: &Path) -> Result<()> {
    if !out.exists() {
        return std::fs::rename(stage, out)
            .with_context(|| format!("cannot move the output into {}", out.display()));
    }
    for entry in std::fs::read_dir(stage)? {
        let entry = entry?;
        let target = out.join(entry.file_name());
        if target.is_dir() && !target.is_symlink() {
            std::fs::remove_dir_all(&target)
        } else if target.exists() || target.is_symlink() {
            std::fs::remove_file(&target)
        } else {
            Ok(())
        }
        .with_context(|| format!("cannot replace {}", target.display()))?;
        std::fs::rename(entry.path(), &target)
            .with_context(|| format!("cannot move the output into {}", target.display()))?;
    }
    std::fs::remove_dir(stage).with_context(|| format!("cannot remove {}", stage.display()))
}

/// The output bag, its topics declared: zstd's fastest level, since the maps are
/// written while the recording is processed.
fn output_bag(path: &Path) -> Result<BagWriter> {
    let mut writer = BagWriter::create_with_level(path, 1)?;
    writer.add_topic::<GridMapMsg>(TOPIC_GRID_MAP, Durability::Volatile)?;
    writer.add_topic::<OccupancyGrid>(TOPIC_OCCUPANCY, Durability::Volatile)?;
    writer.add_topic::<OccupancyGrid>(TOPIC_COST, Durability::Volatile)?;
    Ok(writer)
}

fn progress_bar(o: &Options) -> ProgressBar {
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) && !o.json {
        ProgressBar::new(1000)
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({elapsed})") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(format!("trav run {}", o.bag.display()));
    bar
}

/// Replays the recording through the pipeline while a thread of its own writes each
/// update's maps into `writer`; the final maps always reach the bag, whatever the
/// GridMap period. Returns how the replay ended and the writer (or its error).
fn replay_into(
    reader: &BagReader,
    inputs: &trav_runtime::Inputs,
    pipeline: &mut trav_traversability::Pipeline,
    bar: &ProgressBar,
    writer: BagWriter,
    tau: f32,
    period_ns: u64,
) -> Result<(trav_runtime::ReplayEnd, Result<BagWriter>)> {
    let mut last_grid_map: Option<u64> = None;
    let mut last_update: Option<u64> = None;
    std::thread::scope(|scope| -> Result<_> {
        let (out, messages) = std::sync::mpsc::sync_channel(WRITE_AHEAD);
        let writing = scope.spawn(move || write_outputs(writer, messages));
        let progress = |permille| bar.set_position(permille);
        let warn = |line: &str| bar.suspend(|| eprintln!("warning: {line}"));
        let hooks = ReplayHooks {
            progress: &progress,
            warn: &warn,
            stop: &crate::interrupt::requested,
        };
        let end = replay(reader, inputs, pipeline, &hooks, &mut |pipeline, t| {
            last_update = Some(t);
            publish(&out, pipeline.map(), t, tau, &mut last_grid_map, period_ns)
        });
        let mut end = match end {
            Ok(end) => end,
            Err(e) => {
                drop(out);
                let _ = writing.join();
                return Err(e);
            }
        };
        if let Some(t) = last_update.filter(|t| last_grid_map.is_none_or(|g| g < *t)) {
            let msg = pipeline.map().to_grid_map_msg(None)?;
            if out
                .send(Output::GridMap(t, GridMapMsg::from(&msg)))
                .is_err()
                && end.failure.is_none()
            {
                end.failure = Some(writer_stopped());
            }
        }
        drop(out);
        let written = writing
            .join()
            .map_err(|_| anyhow::anyhow!("the output bag's writer panicked"))?;
        Ok((end, written))
    })
}

/// The run's summary on stdout: JSON with `--json`, else one line.
fn print_summary(o: &Options, summary: &Summary, tau: f32) -> Result<()> {
    if o.json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else {
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "{}: {} clouds ({} skipped), {} windows learned → {} subclusters; {} of {} known cells traversable (τ = {tau}); {:.1} s for {:.1} s of recording → {}",
            o.bag.display(),
            summary.clouds,
            summary.clouds_skipped,
            summary.windows_learned,
            summary.subclusters,
            summary.traversable_cells,
            summary.known_cells,
            summary.seconds,
            summary.recording_seconds,
            o.out.display()
        )?;
    }
    Ok(())
}

/// The layer's pictures and the Nav2 map.
fn write_pictures(map: &GridMap, tau: f32, dir: &Path) -> Result<()> {
    map.save_layer_png(
        dir.join(PNG_LAYERS),
        TRAVERSABILITY,
        ColorMap::RedYellowGreen,
        Some((0.0, 1.0)),
    )?;
    map.save_color_png(dir.join("colour.png"), ["r", "g", "b"])?;
    // An all-unknown elevation layer has no range to colour: no picture then.
    let _ = map.save_layer_png(
        dir.join("elevation.png"),
        "elevation",
        ColorMap::Viridis,
        None,
    );
    write_nav2_map(map, tau, dir)
}

/// Everything a run writes, into `dir`; the soft failure (a run that stopped early
/// with what it had learned) is returned, not raised, so that its output is kept.
fn produce(o: &Options, dir: &Path) -> Result<Option<anyhow::Error>> {
    let started = std::time::Instant::now();
    let mut config = match &o.config {
        Some(path) => TravConfig::load(path)?,
        None => TravConfig::default(),
    };
    let reader = BagReader::open(&o.bag)?.strict(o.strict);
    let mut inputs = resolve_topics(&o.bag, &reader, &mut config)?;
    let mut pipeline = build_pipeline(&config, o.experience_in.as_deref(), &mut inputs)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let writer = output_bag(&dir.join("maps"))?;
    let bar = progress_bar(o);
    let tau = config.traversability.tau;
    let (end, written) = replay_into(
        &reader,
        &inputs,
        &mut pipeline,
        &bar,
        writer,
        tau,
        (config.output.grid_map_period * 1e9) as u64,
    )?;
    let span = end.span;
    let bag_damage = end.bag_warnings;
    let mut failure = end.failure;
    bar.finish_and_clear();
    match written {
        Ok(writer) => {
            writer.finish()?;
        }
        // The writer's own error says why publishing stopped.
        Err(e) => failure = Some(e),
    }

    let map = pipeline.map();
    let stats = pipeline.stats();
    // A run that failed before its first layer update has no map to draw: its failure
    // is what it reports, not the missing layer.
    let (known, traversable) = if failure.is_none() || map.has_layer(TRAVERSABILITY) {
        write_pictures(map, tau, dir)?;
        let layer = map.layer(TRAVERSABILITY)?;
        (
            layer.data().iter().filter(|v| !v.is_nan()).count(),
            layer.data().iter().filter(|v| **v >= tau).count(),
        )
    } else {
        (0, 0)
    };
    let diagnostics = pipeline.fuser().diagnostics();
    let warnings = diagnostics.total() + bag_damage.len() as u64;
    let skipped = diagnostics
        .counts()
        .map(|(p, n)| (format!("{}: {}", p.source, p.reason), n))
        .collect();
    let experience = o
        .experience_out
        .clone()
        .unwrap_or_else(|| dir.join("experience.birch"));
    let model = pipeline.into_model();
    model
        .save(&experience)
        .with_context(|| format!("cannot save experience {}", experience.display()))?;
    if failure.is_some() {
        return Ok(failure);
    }
    let summary = Summary {
        bag: o.bag.clone(),
        out: o.out.clone(),
        clouds: stats.clouds,
        clouds_skipped: stats.clouds_skipped,
        points_fused: stats.points_fused,
        windows_learned: stats.windows_learned,
        layer_updates: stats.layer_updates,
        subclusters: model.len(),
        traversable_cells: traversable,
        known_cells: known,
        warnings,
        skipped,
        bag_damage,
        seconds: started.elapsed().as_secs_f64(),
        recording_seconds: span.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9),
    };
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    print_summary(o, &summary, tau)?;
    Ok(None)
}
