//! `trav eval BAG --maps OUT`: scores the maps of `trav run` (its output bag's GridMap
//! messages) against the ground truth the simulator recorded in BAG, beside the
//! geometric baseline computed from the same maps' elevation.

use std::io::Write;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use trav_eval::report::{adaptation_table, checkpoint_table, error_places_table, final_table};
use trav_eval::{
    ground_truth_from_bag, DrivenGate, Evaluator, GroundTruth, MethodResult, TruthOptions,
};
use trav_gridmap::convert::GridMapMsgData;
use trav_gridmap::GridMap;
use trav_mapping::elevation::ELEVATION;
use trav_rosbag::mcap_bag::{BagReader, ReadOrder};
use trav_rosbag::msg::GridMapMsg;
use trav_traversability::{geometric_verdict, LearningGate, TRAVERSABILITY};

use crate::run::TOPIC_GRID_MAP;
use trav_runtime::config::TravConfig;

#[derive(clap::Args)]
pub struct Options {
    /// The recording `trav run` processed (with the simulator's ground truth).
    bag: PathBuf,
    /// `trav run`'s output folder, or its `maps` bag.
    #[arg(long)]
    maps: PathBuf,
    /// The configuration `trav run` used (footprint, τ, learning gate, evaluation).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// Refuse a damaged maps bag or recording instead of scoring what can be read.
    #[arg(long)]
    strict: bool,
}

/// Method names in tables.
pub const GEOMETRIC: &str = "geometric";

/// The ground-truth options `config` implies for maps of cell size `resolution`.
pub fn truth_options(config: &TravConfig, resolution: f64) -> TruthOptions {
    TruthOptions {
        resolution,
        clearance: config.evaluation.clearance,
        min_driven_area: config.evaluation.min_driven_area,
        footprint: config.footprint.polygon.clone(),
        map_frame: config.map.frame_id.clone(),
        base_frame: config.fusion.base_frame.clone(),
        gate: match config.topics.learning {
            LearningGate::Always => DrivenGate::Always,
            LearningGate::Teleop => DrivenGate::Flag(config.topics.teleop.clone()),
            LearningGate::Joy => DrivenGate::Joy {
                topic: config.topics.joy.clone(),
                button: config.topics.joy_button,
            },
            LearningGate::Spans => DrivenGate::Spans(config.topics.spans.clone()),
        },
        strict: false,
    }
}

/// The cells every method is scored on: every cell the fused map observed (it has an
/// elevation), whether or not the layer judged it. A cell the layer left unknown counts
/// as "not traversable", as a planner reads it; the judged-only figure and the share of
/// observed cells judged are reported beside.
pub fn observed(map: &GridMap) -> Result<&[f32]> {
    Ok(map.layer(ELEVATION)?.data())
}

/// Slack on the recording's span: a map is stamped with the cloud that led to it.
const SPAN_SLACK_NS: u64 = 2_000_000_000;

/// Refuses a map that cannot come from the recording the truth was built from (maps
/// of another world or another drive would score as if every answer were wrong).
fn belongs_to(map: &GridMap, stamp_ns: u64, truth: &GroundTruth) -> Result<()> {
    let (first, last) = truth.span_ns;
    if stamp_ns + SPAN_SLACK_NS < first || stamp_ns > last.saturating_add(SPAN_SLACK_NS) {
        bail!(
            "a map stamped {:.1} s lies outside the recording ({:.1}–{:.1} s)",
            stamp_ns as f64 * 1e-9,
            first as f64 * 1e-9,
            last as f64 * 1e-9
        );
    }
    let (a, b) = (map.geometry(), truth.pillars.geometry());
    let overlap = (0..2).all(|k| {
        let lo = a.origin()[k].max(b.origin()[k]);
        let hi = (a.origin()[k] + a.length()[k]).min(b.origin()[k] + b.length()[k]);
        hi > lo
    });
    if !overlap {
        bail!(
            "the map ({:?} + {:?} m) does not overlap the world ({:?} + {:?} m)",
            a.origin(),
            a.length(),
            b.origin(),
            b.length()
        );
    }
    // The maps were fused from the recording's own clouds, whose labelled points make
    // the truth: nearly every cell a map observed has a label. Another drive's maps
    // observed cells this recording never saw.
    let observed = observed(map)?;
    let (mut seen, mut labelled) = (0usize, 0usize);
    for (i, v) in observed.iter().enumerate() {
        if v.is_nan() {
            continue;
        }
        seen += 1;
        let index = trav_gridmap::Index::new(i % a.size().nx, i / a.size().nx);
        labelled += truth
            .pillars
            .cell_at(a.cell_center(index))
            .is_some_and(|c| truth.pillars.classes(c) != 0) as usize;
    }
    if seen > 0 && (labelled as f64) < MIN_LABELLED_SHARE * seen as f64 {
        bail!(
            "only {labelled} of the {seen} cells a map stamped {:.1} s observed were seen by the recording's LiDAR",
            stamp_ns as f64 * 1e-9
        );
    }
    Ok(())
}

/// Least share of a map's observed cells that the recording's labelled LiDAR saw.
const MIN_LABELLED_SHARE: f64 = 0.5;

/// "Near" for [`trav_eval::ErrorPlaces`]: half a window, so that a window centred on
/// the cell reaches the edge or the boundary.
pub fn error_reach(config: &TravConfig) -> usize {
    config.traversability.window / 2
}

#[derive(serde::Serialize)]
struct Output<'a> {
    bag: &'a PathBuf,
    maps: &'a Path,
    scored_maps: usize,
    results: &'a [MethodResult],
    /// Where each method's errors lie in the last map.
    error_places: &'a [MethodErrors],
}

#[derive(serde::Serialize)]
struct MethodErrors {
    method: &'static str,
    #[serde(flatten)]
    places: trav_eval::ErrorPlaces,
}

/// The cell size of the first readable map of the maps bag, or an error that names the
/// damage first when there is damage (it is why there is no map).
fn first_resolution(reader: &BagReader, maps: &Path) -> Result<f64> {
    let mut resolution = None;
    let first = reader.try_for_each::<trav_rosbag::BagError>(Some(&[TOPIC_GRID_MAP]), None, |m| {
        resolution = m.decode::<GridMapMsg>().ok().map(|msg| msg.info.resolution);
        Ok(ControlFlow::Break(()))
    });
    if let Some(resolution) = resolution {
        return Ok(resolution);
    }
    let damage = match &first {
        Ok(report) => report.warnings.join("; "),
        Err(e) => e.to_string(),
    };
    if !damage.is_empty() {
        bail!(
            "{}: the maps bag is damaged before its first readable {TOPIC_GRID_MAP} message: {damage}",
            maps.display()
        );
    }
    bail!(
        "{}: no readable {TOPIC_GRID_MAP} message to score (is it the output of `trav run`?)",
        maps.display()
    );
}

pub fn run(o: Options) -> Result<()> {
    let config = match &o.config {
        Some(path) => TravConfig::load(path)?,
        None => TravConfig::default(),
    };
    let maps = if o.maps.join("maps").is_dir() {
        o.maps.join("maps")
    } else {
        o.maps.clone()
    };
    let reader = BagReader::open(&maps)
        .with_context(|| format!("cannot open the maps {}", maps.display()))?
        .order(ReadOrder::File)
        .strict(o.strict);
    // The truth is built at the maps' cell size, known from the first map; then the
    // maps are scored one by one as they are read.
    let resolution = first_resolution(&reader, &maps)?;
    let mut options = truth_options(&config, resolution);
    options.strict = o.strict;
    let truth = ground_truth_from_bag(&o.bag, &options)?;
    for w in &truth.bag_damage {
        eprintln!("warning: the recording is damaged, its ground truth misses what was lost: {w}");
    }
    let mut evaluator = Evaluator::new(&truth, config.traversability.tau, 0.0);
    let experience = evaluator.add_method("experience");
    let geometric = evaluator.add_method(GEOMETRIC);
    let mut scored = 0usize;
    // The last map scored and its geometric verdict, for where the errors lie.
    let mut last: Option<(u64, GridMap, Vec<f32>)> = None;
    let report = reader.try_for_each(
        Some(&[TOPIC_GRID_MAP]),
        None,
        |m| -> Result<ControlFlow<()>> {
            let msg = m.decode::<GridMapMsg>()?;
            let map = GridMap::from_grid_map_msg(&GridMapMsgData::from(&msg))
                .with_context(|| format!("{TOPIC_GRID_MAP} at {} ns", m.log_time_ns))?;
            belongs_to(&map, m.log_time_ns, &truth).with_context(|| {
                format!("{} do not belong to {}", maps.display(), o.bag.display())
            })?;
            let layer = map
                .layer(TRAVERSABILITY)
                .with_context(|| format!("{TOPIC_GRID_MAP} at {} ns", m.log_time_ns))?;
            let observed = observed(&map)
                .with_context(|| format!("{TOPIC_GRID_MAP} at {} ns", m.log_time_ns))?;
            evaluator.observe(experience, m.log_time_ns, &map, layer.data(), observed)?;
            let geo = geometric_verdict(&map, &config.geometric)?;
            evaluator.observe(geometric, m.log_time_ns, &map, &geo, observed)?;
            scored += 1;
            last = Some((m.log_time_ns, map, geo));
            Ok(ControlFlow::Continue(()))
        },
    )?;
    for w in &report.warnings {
        eprintln!("warning: the maps bag is damaged, some maps are missing: {w}");
    }
    let results = evaluator.results();
    let mut error_places = Vec::new();
    if let Some((stamp, map, geo)) = &last {
        let observed = observed(map)?;
        let reach = error_reach(&config);
        for (method, values) in [
            ("experience", map.layer(TRAVERSABILITY)?.data()),
            (GEOMETRIC, &geo[..]),
        ] {
            let places = evaluator.error_places(*stamp, map, values, observed, reach)?;
            error_places.push(MethodErrors { method, places });
        }
    }
    print_results(&o, &config, &maps, scored, &results, &error_places)?;
    Ok(())
}

/// The scores on stdout: JSON with `--json`, else the tables.
fn print_results(
    o: &Options,
    config: &TravConfig,
    maps: &Path,
    scored: usize,
    results: &[MethodResult],
    error_places: &[MethodErrors],
) -> Result<()> {
    if o.json {
        let out = Output {
            bag: &o.bag,
            maps,
            scored_maps: scored,
            results,
            error_places,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        let mut out = std::io::stdout().lock();
        let rows: Vec<(&str, trav_eval::ErrorPlaces)> =
            error_places.iter().map(|e| (e.method, e.places)).collect();
        writeln!(
            out,
            "{} maps of {} scored against {} (τ = {}):\n\nf0.5 at the end of each stage of the driven set:\n\n{}\nAt the end:\n\n{}\nTime to adapt:\n\n{}\nWhere the errors lie at the end (within {} cells, half a window, of the edge of the observed cells, of a class boundary, or elsewhere):\n\n{}",
            scored,
            maps.display(),
            o.bag.display(),
            config.traversability.tau,
            checkpoint_table(results, &[]),
            final_table(results),
            adaptation_table(results),
            error_reach(config),
            error_places_table(&rows)
        )?;
    }
    Ok(())
}
