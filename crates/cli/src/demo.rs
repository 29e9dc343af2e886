//! `trav demo`: for each built-in scenario, simulate the drive (a bag with ground
//! truth), run every method through the same pipeline and metric — the geometric
//! baseline, experience with the hand-crafted encoder, experience with the VAE (the
//! paper) — and write a paper-style report with figures and f0.5-over-time plots.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use plotters::style::RGBColor;
use serde::Serialize;
use trav_eval::report::{
    adaptation_table, checkpoint_table, class_errors_table, error_places_table, final_table,
    judged_table,
};
use trav_eval::{
    coverage_near_drive, ground_truth_from_bag, ErrorPlaces, Evaluator, GroundTruth, MethodResult,
};
use trav_gridmap::GridMap;
use trav_mapping::elevation::{BLUE, ELEVATION, GREEN, RED, TRAVERSED};
use trav_rosbag::mcap_bag::BagReader;
use trav_sim::{record, scenario, RecordOptions, WorldSpec, SCENARIOS};
use trav_traversability::{apply_veto, geometric_verdict, TRAVERSABILITY};

use crate::eval::{error_reach, observed, truth_options, GEOMETRIC};
use crate::figures::scenario_figure;
use crate::plot::{line_plot, Series};
use crate::seeds::{
    adaptation_summary_table, summarise, summarise_adaptation, summary_table, AdaptationSummary,
    CheckpointSummary,
};
use trav_runtime::config::{EncoderKind, TravConfig};
use trav_runtime::{build_pipeline, replay, resolve_topics, ReplayHooks};

#[derive(clap::Args)]
pub struct Options {
    /// One scenario name (`trav sim --list`), or `all`.
    #[arg(long, default_value = "all")]
    scenario: String,
    /// A world file of your own, or a folder of them (repeatable): run instead of the
    /// built-in scenarios, through the same pipeline, methods and report.
    #[arg(long)]
    world: Vec<PathBuf>,
    /// World seeds per scenario: sensor noise and scattered obstacles vary with the
    /// seed, the layout does not. The report gives the mean and range.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Folder for report.md, report.json, figures and the simulated bags.
    #[arg(long, default_value = "trav-demo")]
    out: PathBuf,
    /// Also run the VAE method at 0.05 m and 0.20 m cells (the paper's ablation) and
    /// score it against whole pillars (canopies included), on the first seed.
    #[arg(long)]
    ablation: bool,
    /// Simulate at most this many seconds of each drive (a quick look).
    #[arg(long)]
    duration: Option<f64>,
    /// Record the bags again even when an identical one is in OUT.
    #[arg(long)]
    fresh: bool,
    /// A configuration whose settings every method starts from (the map's placement and
    /// the encoder are the scenario's; the hand-crafted encoder keeps its own ε).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(skip)]
    base: TravConfig,
}

pub const HANDCRAFTED: &str = "hand-crafted";
pub const VAE: &str = "VAE";
pub const INVARIANT: &str = "invariant VAE";

/// The experience methods every scenario runs, one per encoder.
const LEARNED: [EncoderKind; 3] = [
    EncoderKind::Handcrafted,
    EncoderKind::Vae,
    EncoderKind::Invariant,
];

/// A learned method's name in the report.
pub fn method_name(kind: EncoderKind) -> &'static str {
    match kind {
        EncoderKind::Handcrafted => HANDCRAFTED,
        EncoderKind::Vae => VAE,
        EncoderKind::Invariant => INVARIANT,
    }
}

/// The default method under the safety veto.
fn veto_name(kind: EncoderKind) -> String {
    format!("{} + veto", method_name(kind))
}

const RESOLUTION: f64 = 0.1;
/// The ablation's runs of the VAE method: (cell size, ground-truth clearance): the
/// paper's cell sizes, and the truth from whole pillars (canopies included).
const ABLATION: [(f64, f64); 3] = [(0.05, 2.0), (0.2, 2.0), (0.1, f64::INFINITY)];

/// One ablation run: f0.5 over every observed cell at the end.
#[derive(Serialize)]
struct AblationRun {
    resolution: f64,
    /// Points above this are left out of the truth's pillars (m); `null`: none are.
    clearance: Option<f64>,
    f05_observed: Option<f64>,
}

/// The VAE method over `bag` at each of [`ABLATION`]'s settings, two at a time.
fn run_ablation(spec: &WorldSpec, bag: &Path, o: &Options, tau: f32) -> Result<Vec<AblationRun>> {
    let runs: Vec<Result<AblationRun>> = std::thread::scope(|scope| {
        let handles: Vec<_> = ABLATION
            .iter()
            .map(|&(resolution, clearance)| {
                scope.spawn(move || -> Result<AblationRun> {
                    let mut config = config_for(&o.base, spec, resolution, EncoderKind::Vae);
                    config.evaluation.clearance = clearance;
                    let truth = ground_truth_from_bag(bag, &truth_options(&config, resolution))?;
                    let mut evaluator =
                        Evaluator::new(&truth, tau, config.evaluation.sample_period);
                    let m = evaluator.add_method(VAE);
                    run_method(bag, &config, &mut evaluator, m, None)?;
                    let r = evaluator.results().pop().context("ablation result")?;
                    Ok(AblationRun {
                        resolution,
                        clearance: clearance.is_finite().then_some(clearance),
                        f05_observed: r.last.as_ref().and_then(|s| s.scores.f05),
                    })
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("an ablation run panicked")))
            })
            .collect()
    });
    runs.into_iter().collect()
}
/// "Near the drive", for the coverage figure (m).
pub const NEAR_DRIVE: f64 = 12.0;

/// The share of the observed cells within [`NEAR_DRIVE`] of the drive that `map`'s
/// layer judged: of all of them, and of those the camera also saw (an appearance
/// encoder cannot judge a cell only the LiDAR saw); and the share the camera saw.
fn near_drive(map: &GridMap) -> Result<NearDrive> {
    let (nx, radius) = (map.size().nx, NEAR_DRIVE / map.geometry().resolution());
    let (values, driven) = (
        map.layer(TRAVERSABILITY)?.data(),
        map.layer(TRAVERSED)?.data(),
    );
    let elevation = observed(map)?;
    let red = map.layer(RED)?.data();
    let both: Vec<f32> = elevation
        .iter()
        .zip(red)
        .map(|(e, r)| if r.is_nan() { f32::NAN } else { *e })
        .collect();
    let coloured: Vec<f32> = both
        .iter()
        .map(|v| if v.is_nan() { f32::NAN } else { 0.0 })
        .collect();
    Ok(NearDrive {
        judged: coverage_near_drive(nx, elevation, values, driven, radius),
        judged_camera_seen: coverage_near_drive(nx, &both, values, driven, radius),
        camera_seen: coverage_near_drive(nx, elevation, &coloured, driven, radius),
    })
}

/// Coverage near the drive ([`near_drive`]).
#[derive(Clone, Copy, Debug, Serialize)]
struct NearDrive {
    judged: Option<f64>,
    judged_camera_seen: Option<f64>,
    camera_seen: Option<f64>,
}

/// The paper's f0.5 per checkpoint (its Tables 2 and 4): NEGS-UGV Park, Hill (and the
/// trajectory over the slopes), Forest, Lake; campus S1 pathway → pathway + grass, S2
/// sidewalk → sidewalk + crosswalk.
fn paper_targets(name: &str) -> &'static [f64] {
    match name {
        "park" => &[0.97],
        "hill" => &[0.20],
        "hill-steep" => &[0.757],
        "forest" => &[0.475],
        "lake" => &[0.919],
        "campus-grass" => &[0.72, 0.92],
        "campus-crossing" => &[0.63, 0.63],
        _ => &[],
    }
}

/// Targets laid on `rows` checkpoints: a single target is the end's; two are the first
/// stage's and the end's.
fn targets_for(name: &str, rows: usize) -> Vec<Option<f64>> {
    let t = paper_targets(name);
    let mut out = vec![None; rows];
    if rows == 0 {
        return out;
    }
    if let Some(last) = t.last() {
        out[rows - 1] = Some(*last);
    }
    if t.len() == 2 && rows >= 2 {
        out[0] = Some(t[0]);
    }
    out
}

#[derive(Serialize)]
struct Timing {
    simulate: f64,
    truth: f64,
    methods: Vec<(String, f64)>,
    recording: f64,
}

#[derive(Serialize)]
struct TargetCheck {
    checkpoint: String,
    paper: f64,
    vae: Option<f64>,
    met: bool,
}

#[derive(Serialize)]
struct ScenarioResult {
    scenario: String,
    /// The world seed of this run.
    seed: u64,
    description: String,
    classes: Vec<String>,
    /// The method `trav run` uses with this configuration (its encoder).
    default_method: String,
    results: Vec<MethodResult>,
    targets: Vec<TargetCheck>,
    ablation: Vec<AblationRun>,
    /// Per encoder: the share of the observed cells within [`NEAR_DRIVE`] m of the
    /// drive that the layer judged, at the end.
    coverage_near_drive: Vec<(String, Option<f64>)>,
    /// The same of the cells the camera also saw, and the share the camera saw.
    coverage_near_drive_camera: Vec<(String, Option<f64>)>,
    camera_seen_near_drive: Option<f64>,
    /// Per method, where its errors lie at the end.
    error_places: Vec<(String, ErrorPlaces)>,
    timing: Timing,
}

/// A bag of `spec`'s drive in `dir`, recorded unless an identical one is there.
fn simulate(spec: &WorldSpec, dir: &Path, options: &Options) -> Result<(PathBuf, f64)> {
    let bag = dir.join("bag");
    let key_path = dir.join("bag.key.json");
    let key = serde_json::to_string(&(spec, options.duration))?;
    if !options.fresh && bag.is_dir() && std::fs::read_to_string(&key_path).is_ok_and(|k| k == key)
    {
        return Ok((bag, 0.0));
    }
    if bag.exists() {
        std::fs::remove_dir_all(&bag)
            .with_context(|| format!("cannot replace {}", bag.display()))?;
    }
    let _ = std::fs::remove_file(&key_path);
    let started = Instant::now();
    let record_options = RecordOptions {
        duration: options.duration,
        ..RecordOptions::default()
    };
    crate::sim::check_memory(spec, &record_options)?;
    record(spec, &bag, &record_options, &mut |_, _| {})?;
    std::fs::write(&key_path, key)?;
    Ok((bag, started.elapsed().as_secs_f64()))
}

/// The configuration of every method: a fixed map over the whole world at `resolution`.
fn config_for(
    base: &TravConfig,
    spec: &WorldSpec,
    resolution: f64,
    encoder: EncoderKind,
) -> TravConfig {
    let mut config = base.clone();
    let (lo, hi) = (spec.extent.min, spec.extent.max);
    config.map.follow_robot = false;
    config.map.resolution = resolution;
    config.map.center = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    config.map.length = [hi[0] - lo[0], hi[1] - lo[1]];
    config.experience.encoder = encoder;
    config
}

/// The layers a figure needs, copied from the final map.
fn keep_layers(map: &GridMap) -> Result<GridMap> {
    let mut kept = GridMap::new(*map.geometry(), map.frame_id());
    for layer in [TRAVERSABILITY, ELEVATION, RED, GREEN, BLUE, TRAVERSED] {
        kept.insert_layer(layer, map.layer(layer)?.data().to_vec())?;
    }
    Ok(kept)
}

/// Runs one experience method over the bag, scoring its maps (and, with `baselines`,
/// the geometric baseline and the method under the safety veto, on the same maps) as
/// they come; returns the final map and the seconds it took.
fn run_method(
    bag: &Path,
    config: &TravConfig,
    evaluator: &mut Evaluator,
    method: usize,
    baselines: Option<(usize, usize)>,
) -> Result<(GridMap, f64)> {
    let started = Instant::now();
    let mut config = config.clone();
    let reader = BagReader::open(bag)?;
    let mut inputs = resolve_topics(bag, &reader, &mut config)?;
    let mut pipeline = build_pipeline(&config, None, &mut inputs)?;
    let limits = config.geometric.clone();
    let mut last_t = None;
    let score = |map: &GridMap, t: u64, evaluator: &mut Evaluator| -> Result<()> {
        let cover = observed(map)?;
        evaluator.observe(method, t, map, map.layer(TRAVERSABILITY)?.data(), cover)?;
        if let Some((g, v)) = baselines {
            let geo = geometric_verdict(map, &limits)?;
            evaluator.observe(g, t, map, &geo, cover)?;
            // What `[safety] veto = true` publishes: the layer is rewritten whole at
            // every update, so the veto is this post-processing, exactly.
            let mut vetoed = map.layer(TRAVERSABILITY)?.data().to_vec();
            apply_veto(&mut vetoed, &geo);
            evaluator.observe(v, t, map, &vetoed, cover)?;
        }
        Ok(())
    };
    let hooks = ReplayHooks {
        stop: &crate::interrupt::requested,
        ..ReplayHooks::default()
    };
    let end = replay(
        &reader,
        &inputs,
        &mut pipeline,
        &hooks,
        &mut |pipeline, t| {
            if evaluator.due(method, t) {
                score(pipeline.map(), t, evaluator)?;
                last_t = Some(t);
            }
            Ok(())
        },
    )?;
    if let Some(e) = end.failure {
        return Err(e.context(format!("running {}", bag.display())));
    }
    // The end of the recording is always scored.
    if let Some((_, t_end)) = end.span {
        if last_t.is_none_or(|t| t < t_end) {
            score(pipeline.map(), t_end, evaluator)?;
        }
    }
    Ok((
        keep_layers(pipeline.map())?,
        started.elapsed().as_secs_f64(),
    ))
}

fn colour(method: &str) -> RGBColor {
    match method {
        GEOMETRIC => RGBColor(120, 120, 120),
        HANDCRAFTED => RGBColor(230, 140, 20),
        VAE => RGBColor(30, 100, 200),
        INVARIANT => RGBColor(20, 150, 80),
        _ => RGBColor(150, 40, 160),
    }
}

/// The experience methods' runs over one bag, with the geometric baseline and the
/// veto scored on the default method's maps (the fused map is the same in every run).
struct LearnedRuns {
    geometric: MethodResult,
    /// Per learned method: its name, result, final map and seconds.
    learned: Vec<(&'static str, MethodResult, GridMap, f64)>,
    veto: MethodResult,
}

/// Runs every encoder of [`LEARNED`] over `bag`, each on its own thread scoring into
/// its own evaluator.
fn run_learned(
    bag: &Path,
    truth: &GroundTruth,
    o: &Options,
    spec: &WorldSpec,
    tau: f32,
    period: f64,
) -> Result<LearnedRuns> {
    let default = o.base.experience.encoder;
    type Outcome = Result<(Vec<MethodResult>, GridMap, f64)>;
    let outcomes: Vec<Outcome> = std::thread::scope(|scope| {
        let handles: Vec<_> = LEARNED
            .iter()
            .map(|&kind| {
                scope.spawn(move || -> Outcome {
                    let config = config_for(&o.base, spec, RESOLUTION, kind);
                    let mut evaluator = Evaluator::new(truth, tau, period);
                    let (method, baselines) = if kind == default {
                        let g = evaluator.add_method(GEOMETRIC);
                        let m = evaluator.add_method(method_name(kind));
                        let v = evaluator.add_method(&veto_name(kind));
                        (m, Some((g, v)))
                    } else {
                        (evaluator.add_method(method_name(kind)), None)
                    };
                    let (map, s) = run_method(bag, &config, &mut evaluator, method, baselines)?;
                    Ok((evaluator.results(), map, s))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a method's run panicked")))
            })
            .collect()
    });
    let (mut geometric, mut veto, mut learned) = (None, None, Vec::new());
    for (&kind, outcome) in LEARNED.iter().zip(outcomes) {
        // The default method's evaluator holds [geometric, method, veto].
        let (mut results, map, seconds) = outcome?;
        if kind == default {
            veto = results.pop();
        }
        let own = results.pop().context("a method's result")?;
        if kind == default {
            geometric = results.pop();
        }
        learned.push((method_name(kind), own, map, seconds));
    }
    Ok(LearnedRuns {
        geometric: geometric.context("the geometric baseline's result")?,
        learned,
        veto: veto.context("the veto's result")?,
    })
}

/// A world to run: a built-in scenario or a user's file.
#[derive(Clone)]
struct World {
    name: String,
    description: String,
    spec: WorldSpec,
}

/// A scenario's bag for one seed, simulated ahead on another thread.
struct Simulated {
    name: String,
    description: String,
    /// The run's index among the scenario's seeds, and the world seed it used.
    k: u64,
    seed: u64,
    spec: WorldSpec,
    bag: PathBuf,
    seconds: f64,
    truth: GroundTruth,
    truth_seconds: f64,
}

/// The offset added to a world's seed for its `k`-th run (0 keeps the file's seed).
const SEED_STRIDE: u64 = 1_000;

fn simulate_scenario(world: &World, k: u64, o: &Options) -> Result<Simulated> {
    let name = &world.name;
    let mut spec = world.spec.clone();
    spec.seed = spec.seed.wrapping_add(k * SEED_STRIDE);
    let dir = seed_dir(o, name, k);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    eprintln!(
        "{name} (seed {}): simulating and building the ground truth…",
        spec.seed
    );
    let (bag, seconds) = simulate(&spec, &dir, o)?;
    let started = Instant::now();
    let config = config_for(&o.base, &spec, RESOLUTION, EncoderKind::Vae);
    let truth = ground_truth_from_bag(&bag, &truth_options(&config, RESOLUTION))?;
    Ok(Simulated {
        name: name.clone(),
        description: world.description.clone(),
        k,
        seed: spec.seed,
        spec,
        bag,
        seconds,
        truth,
        truth_seconds: started.elapsed().as_secs_f64(),
    })
}

/// Where run `k` of scenario `name` keeps its bag and figures.
fn seed_dir(o: &Options, name: &str, k: u64) -> PathBuf {
    if k == 0 {
        o.out.join(name)
    } else {
        o.out.join(name).join(format!("seed-{k}"))
    }
}

fn run_scenario(sim: Simulated, o: &Options) -> Result<ScenarioResult> {
    let Simulated {
        name,
        description,
        k,
        seed,
        spec,
        bag,
        seconds: simulate_s,
        truth,
        truth_seconds: truth_s,
    } = sim;
    let dir = bag
        .parent()
        .map_or_else(|| o.out.join(&name), Path::to_path_buf);
    let default = o.base.experience.encoder;
    let default_config = config_for(&o.base, &spec, RESOLUTION, default);
    let tau = default_config.traversability.tau;
    let period = default_config.evaluation.sample_period;
    let methods: Vec<&str> = LEARNED.iter().map(|k| method_name(*k)).collect();
    eprintln!(
        "{name}: the {} encoders (and the geometric baseline)…",
        methods.join(", ")
    );
    let runs = run_learned(&bag, &truth, o, &spec, tau, period)?;
    let mut results = vec![runs.geometric];
    let mut maps = Vec::new();
    let mut seconds = Vec::new();
    for (method, result, map, s) in runs.learned {
        results.push(result);
        maps.push((method, map));
        seconds.push((method.to_string(), s));
    }
    results.push(runs.veto);
    let default_map = &maps
        .iter()
        .find(|(m, _)| *m == method_name(default))
        .context("the default method's map")?
        .1;

    let error_places = figure_and_error_places(
        &dir,
        &default_config,
        default_map,
        &truth,
        &maps,
        &results,
        veto_name(default),
    )?;
    f05_plot(&dir.join("f05.png"), &name, &results)?;

    let ablation = if o.ablation && k == 0 {
        eprintln!("{name}: the VAE at other cell sizes and on whole pillars…");
        run_ablation(&spec, &bag, o, tau)?
    } else {
        Vec::new()
    };
    let targets = checks_against_paper(&name, &results)?;
    let near = maps
        .iter()
        .map(|(m, map)| Ok((m.to_string(), near_drive(map)?)))
        .collect::<Result<Vec<_>>>()?;
    let recording = truth.span_ns.1.saturating_sub(truth.span_ns.0) as f64 * 1e-9;
    Ok(ScenarioResult {
        scenario: name,
        seed,
        description,
        classes: truth
            .legend
            .classes
            .iter()
            .map(|c| c.name.clone())
            .collect(),
        default_method: method_name(default).to_string(),
        results,
        targets,
        ablation,
        coverage_near_drive: near.iter().map(|(m, n)| (m.clone(), n.judged)).collect(),
        coverage_near_drive_camera: near
            .iter()
            .map(|(m, n)| (m.clone(), n.judged_camera_seen))
            .collect(),
        camera_seen_near_drive: near.first().and_then(|(_, n)| n.camera_seen),
        error_places,
        timing: Timing {
            simulate: simulate_s,
            truth: truth_s,
            methods: seconds,
            recording,
        },
    })
}

/// The scenario's figure (`maps.png`), and where each method's errors lie in the last
/// scored map (the default method's map carries the geometric verdict and the veto).
fn figure_and_error_places(
    dir: &Path,
    default_config: &TravConfig,
    default_map: &GridMap,
    truth: &GroundTruth,
    maps: &[(&str, GridMap)],
    results: &[MethodResult],
    veto: String,
) -> Result<Vec<(String, ErrorPlaces)>> {
    let tau = default_config.traversability.tau;
    let geo = geometric_verdict(default_map, &default_config.geometric)?;
    let cover = observed(default_map)?;
    let mut vetoed = default_map.layer(TRAVERSABILITY)?.data().to_vec();
    apply_veto(&mut vetoed, &geo);
    let mut verdicts: Vec<(&str, &[f32])> = vec![(GEOMETRIC, &geo)];
    for (method, map) in maps {
        verdicts.push((method, map.layer(TRAVERSABILITY)?.data()));
    }
    let mut named: Vec<(String, &[f32])> =
        verdicts.iter().map(|&(n, v)| (n.to_string(), v)).collect();
    named.push((veto, &vetoed));
    let error_places = errors_by_place(
        results[0].last.as_ref().map(|s| s.stamp_ns),
        truth,
        default_config,
        default_map,
        &named,
        cover,
    )?;
    scenario_figure(
        &dir.join("maps.png"),
        default_map,
        truth,
        cover,
        &verdicts,
        tau,
    )?;
    Ok(error_places)
}

/// Where each method's errors lie in the last scored map (at `stamp`), on the cells
/// all were scored on.
fn errors_by_place(
    stamp: Option<u64>,
    truth: &GroundTruth,
    config: &TravConfig,
    map: &GridMap,
    verdicts: &[(String, &[f32])],
    cover: &[f32],
) -> Result<Vec<(String, ErrorPlaces)>> {
    let Some(stamp) = stamp else {
        return Ok(Vec::new());
    };
    let reach = error_reach(config);
    let places = Evaluator::new(
        truth,
        config.traversability.tau,
        config.evaluation.sample_period,
    );
    verdicts
        .iter()
        .map(|(name, values)| {
            let at = places.error_places(stamp, map, values, cover, reach)?;
            Ok((name.clone(), at))
        })
        .collect()
}

/// Every method's f0.5 over the recording, as a PNG (when any was scored).
fn f05_plot(png: &Path, name: &str, results: &[MethodResult]) -> Result<()> {
    let series: Vec<Series> = results
        .iter()
        .map(|r| Series {
            name: &r.method,
            points: r
                .curve
                .iter()
                .filter_map(|s| Some((s.t, s.scores.f05?)))
                .collect(),
            colour: colour(&r.method),
        })
        .collect();
    if series.iter().any(|s| !s.points.is_empty()) {
        line_plot(
            png,
            &format!("{name}: f0.5 over time"),
            "time (s)",
            "f0.5",
            &series,
            false,
        )?;
    }
    Ok(())
}

/// The VAE's f0.5 at each checkpoint against the paper's figure for its scene.
fn checks_against_paper(name: &str, results: &[MethodResult]) -> Result<Vec<TargetCheck>> {
    let vae_result = results
        .iter()
        .find(|r| r.method == VAE)
        .context("the VAE's result")?;
    Ok(targets_for(name, vae_result.checkpoints.len())
        .into_iter()
        .zip(&vae_result.checkpoints)
        .filter_map(|(t, cp)| {
            let paper = t?;
            let vae = cp.scores.f05;
            Some(TargetCheck {
                checkpoint: cp.driven.join(" + "),
                paper,
                vae,
                met: vae.is_some_and(|v| v >= paper),
            })
        })
        .collect())
}

fn vae_value(s: &ScenarioResult) -> Option<f64> {
    s.results
        .iter()
        .find(|r| r.method == VAE)?
        .last
        .as_ref()?
        .scores
        .f05
}

/// The details of one run: judged-only figures, the end, errors by class and place,
/// figures and timing.
fn run_details(md: &mut String, s: &ScenarioResult) {
    md.push_str(&format!("\n### Seed {}\n\n", s.seed));
    let targets = targets_for(&s.scenario, s.results[0].checkpoints.len());
    md.push_str("f0.5 at each checkpoint (best in bold; the paper's value for its own scene):\n\n");
    md.push_str(&checkpoint_table(&s.results, &targets));
    md.push_str("\nOn the judged cells only (f0.5, and the share of observed cells judged):\n\n");
    md.push_str(&judged_table(&s.results));
    let shares = |list: &[(String, Option<f64>)]| {
        list.iter()
            .map(|(m, c)| format!("{m} {}", percent(*c)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    md.push_str(&format!(
        "\nCells judged at the end, of those observed within {NEAR_DRIVE} m of the drive: {}; \
         of those the camera also saw ({} of them): {}.\n",
        shares(&s.coverage_near_drive),
        percent(s.camera_seen_near_drive),
        shares(&s.coverage_near_drive_camera),
    ));
    md.push_str("\nAt the end of the recording (every observed cell):\n\n");
    md.push_str(&final_table(&s.results));
    if let Some(r) = s.results.iter().find(|r| r.method == s.default_method) {
        md.push_str(&format!(
            "\nWhere the {}'s errors lie, by ground class, at each checkpoint:\n\n",
            r.method
        ));
        md.push_str(&class_errors_table(r));
    }
    md.push_str("\nTime to adapt (from first driving onto a class until 80 % of its observed cells are traversable):\n\n");
    md.push_str(&adaptation_table(&s.results));
    if let Some((_, first)) = s.error_places.first() {
        md.push_str(&format!(
            "\nWhere the errors lie at the end: recall and false-alarm rate (false \
             positives / non-traversable cells) of the cells near the edge of the observed \
             cells, near a boundary between two ground classes (within {} cells, half a \
             window: a window centred there is mixed), and elsewhere:\n\n",
            first.reach
        ));
        let rows: Vec<(&str, ErrorPlaces)> = s
            .error_places
            .iter()
            .map(|(m, e)| (m.as_str(), *e))
            .collect();
        md.push_str(&error_places_table(&rows));
    }
    let panels = std::iter::once(GEOMETRIC)
        .chain(LEARNED.iter().map(|k| method_name(*k)))
        .collect::<Vec<_>>()
        .join(" | ");
    md.push_str(&format!(
        "\n![{0}: colour | ground truth | {1}]({0}/maps.png)\n\n\
         Colour of the fused map | ground truth at the end | {1} \
         (green traversable, red not, grey not scored).\n\n![{0}: f0.5 over time]({0}/f05.png)\n\n",
        s.scenario, panels
    ));
    let t = &s.timing;
    md.push_str(&format!(
        "Timing: {:.1} s of recording; simulated in {:.1} s{}, ground truth {:.1} s, {}.\n",
        t.recording,
        t.simulate,
        if t.simulate == 0.0 {
            " (bag reused)"
        } else {
            ""
        },
        t.truth,
        t.methods
            .iter()
            .map(|(m, s)| format!("{m} {s:.1} s"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
}

fn report(scenarios: &[ScenarioRuns], o: &Options, seconds: f64) -> String {
    let default = method_name(o.base.experience.encoder);
    let mut md =
        String::from("# trav demo: experience-based traversability on simulated worlds\n\n");
    md.push_str(&format!(
        "Generated by `trav demo {}{}{} --seeds {}` in {seconds:.0} s. Each scenario is simulated \
         (LiDAR with per-point class labels, camera, poses), then run through the same pipeline \
         and metric with four methods: **geometric** (slope, step and roughness limits of a \
         Husky on the fused elevation — the LiDAR-geometry family NAEX belongs to), experience \
         with the **hand-crafted** encoder, with the **VAE** encoder (the paper's method) and \
         with the **invariant VAE** (the same network trained also to give two views of one \
         ground the same latent); **{default} + veto** is the default method ({default}) under \
         trav's optional safety veto (`[safety] veto`: cells beyond the geometric limits are \
         set to 0), to show what the veto changes. Maps are scored as in the paper: f0.5 in map space, a cell being traversable in \
         the ground truth when every class in its pillar of labelled points has been driven over \
         by the robot *so far* and none is an obstacle. Every method is scored on every cell the \
         fused map observed (it has an elevation); a cell the method left unknown counts as \
         not traversable (Algorithm 1 starts the layer at 0, and a planner treats unknown ground \
         so). Beside the methods: **all traversable**, the trivial predictor, on the same cells, \
         and the share of non-traversable cells; a checkpoint with fewer than 10 % of them is \
         marked recall-only (everything-traversable scores nearly 1 there). The judged-only \
         figures follow in a second table. Checkpoints are the last scored map \
         (one per {} s of recording) before the set of driven classes grows, and the end.\n\n",
        if o.world.is_empty() {
            format!("--scenario {}", o.scenario)
        } else {
            o.world
                .iter()
                .map(|w| format!("--world {}", w.display()))
                .collect::<Vec<_>>()
                .join(" ")
        },
        if o.ablation { " --ablation" } else { "" },
        o.duration
            .map_or(String::new(), |d| format!(" --duration {d}")),
        o.seeds,
        TravConfig::default().evaluation.sample_period,
    ));
    md.push_str(&format!(
        "Each scenario runs with {} world seeds (sensor noise and scattered obstacles vary, the \
         layout does not): the first tables give the mean and [range] over them; the details \
         after them are the first seed's.\n\n",
        o.seeds
    ));
    md.push_str("## Summary: VAE against the paper's f0.5 (mean over the seeds)\n\n| scenario | checkpoint | paper | trav VAE | |\n|---|---|---:|---:|---|\n");
    for s in scenarios {
        let targets = targets_for(&s.scenario, s.summary.len());
        for (t, cp) in targets.iter().zip(&s.summary) {
            let Some(paper) = t else { continue };
            let vae = cp
                .methods
                .iter()
                .find(|m| m.method == VAE)
                .and_then(|m| m.f05_observed)
                .map(|s| s.mean);
            md.push_str(&format!(
                "| {} | {} | {paper:.3} | {} | {} |\n",
                s.scenario,
                cp.driven.join(" + "),
                vae.map_or("–".into(), |v| format!("{v:.3}")),
                match vae {
                    Some(v) if v >= *paper => "met".to_string(),
                    v => format!("missed by {:.3}", paper - v.unwrap_or(0.0)),
                }
            ));
        }
    }
    for s in scenarios {
        md.push_str(&format!("\n## {}\n\n{}\n\n", s.scenario, s.description));
        md.push_str(&format!(
            "f0.5 over every observed cell at each checkpoint, mean [range] over {} seeds:\n\n",
            s.runs.len()
        ));
        md.push_str(&summary_table(&s.summary));
        md.push_str("\nTime to adapt (from first driving onto a class until 80 % of its observed cells are traversable), mean over the seeds where it was reached:\n\n");
        md.push_str(&adaptation_summary_table(&s.adaptation));
        if let Some(first) = s.runs.first() {
            run_details(&mut md, first);
        }
    }
    if o.ablation {
        ablation_table(&mut md, scenarios);
    }
    md
}

/// The ablation (first seed of each scenario): the VAE's f0.5 at the end at each
/// cell size, and with the truth from whole pillars, mean over the scenarios.
fn ablation_table(md: &mut String, scenarios: &[ScenarioRuns]) {
    md.push_str("\n## Ablation (VAE, f0.5 over every observed cell at the end, first seed, mean over scenarios)\n\n| cell size (m) | ground truth | mean f0.5 | scenarios |\n|---:|---|---:|---:|\n");
    let mut rows: Vec<(f64, Option<f64>, Vec<f64>)> = vec![(RESOLUTION, Some(2.0), Vec::new())];
    for (r, c) in ABLATION {
        rows.push((r, c.is_finite().then_some(c), Vec::new()));
    }
    for s in scenarios.iter().filter_map(|s| s.runs.first()) {
        if let Some(v) = vae_value(s) {
            rows[0].2.push(v);
        }
        for a in &s.ablation {
            let row = rows
                .iter_mut()
                .find(|x| x.0 == a.resolution && x.1 == a.clearance);
            if let (Some(row), Some(v)) = (row, a.f05_observed) {
                row.2.push(v);
            }
        }
    }
    for (r, c, values) in rows {
        let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
        md.push_str(&format!(
            "| {r:.2} | {} | {} | {} |\n",
            c.map_or("whole pillars".into(), |c| format!(
                "points ≤ {c} m above ground"
            )),
            if values.is_empty() {
                "–".into()
            } else {
                format!("{mean:.3}")
            },
            values.len()
        ));
    }
}

/// The worlds to run: the user's files (`--world`), else the built-in scenarios.
fn chosen_worlds(o: &Options) -> Result<Vec<World>> {
    if !o.world.is_empty() {
        let mut files = Vec::new();
        for path in &o.world {
            if path.is_dir() {
                let mut found: Vec<PathBuf> = std::fs::read_dir(path)
                    .with_context(|| format!("cannot read the folder {}", path.display()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                    .collect();
                found.sort();
                if found.is_empty() {
                    bail!("{}: no world file (*.toml) in this folder", path.display());
                }
                files.extend(found);
            } else {
                files.push(path.clone());
            }
        }
        return files
            .iter()
            .map(|file| {
                let spec = WorldSpec::load(file)
                    .with_context(|| format!("cannot load the world {}", file.display()))?;
                Ok(World {
                    name: spec.name.clone(),
                    description: format!("a world of yours, {}", file.display()),
                    spec,
                })
            })
            .collect();
    }
    let chosen: Vec<(&str, &str)> = if o.scenario == "all" {
        SCENARIOS.to_vec()
    } else {
        match SCENARIOS.iter().find(|(n, _)| *n == o.scenario) {
            Some(s) => vec![*s],
            None => bail!(
                "no scenario `{}` (built in: {}, or all)",
                o.scenario,
                SCENARIOS.map(|s| s.0).join(", ")
            ),
        }
    };
    chosen
        .into_iter()
        .map(|(name, description)| {
            Ok(World {
                name: name.into(),
                description: description.into(),
                spec: scenario(name)?,
            })
        })
        .collect()
}

/// One scenario's runs over the seeds, and their summary.
#[derive(Serialize)]
struct ScenarioRuns {
    scenario: String,
    description: String,
    /// Per checkpoint and method: mean and range over the seeds.
    summary: Vec<CheckpointSummary>,
    adaptation: Vec<AdaptationSummary>,
    runs: Vec<ScenarioResult>,
}

fn group_by_scenario(results: Vec<ScenarioResult>) -> Vec<ScenarioRuns> {
    let mut out: Vec<ScenarioRuns> = Vec::new();
    for r in results {
        match out.iter_mut().find(|s| s.scenario == r.scenario) {
            Some(s) => s.runs.push(r),
            None => out.push(ScenarioRuns {
                scenario: r.scenario.clone(),
                description: r.description.clone(),
                summary: Vec::new(),
                adaptation: Vec::new(),
                runs: vec![r],
            }),
        }
    }
    for s in &mut out {
        let runs: Vec<&[MethodResult]> = s.runs.iter().map(|r| &r.results[..]).collect();
        s.summary = summarise(&runs);
        s.adaptation = summarise_adaptation(&runs);
    }
    out
}

pub fn run(mut o: Options) -> Result<()> {
    let started = Instant::now();
    if let Some(path) = &o.config {
        o.base = TravConfig::load(path)?;
    }
    if o.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let worlds = chosen_worlds(&o)?;
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    // Bags are simulated one run ahead, on another thread, while the methods run on
    // the previous one: the two overlap on two cores.
    let mut results = Vec::new();
    std::thread::scope(|scope| -> Result<()> {
        let (send, receive) = std::sync::mpsc::sync_channel::<Result<Simulated>>(0);
        let (o, worlds) = (&o, &worlds);
        scope.spawn(move || {
            for world in worlds {
                for k in 0..o.seeds {
                    let sim = simulate_scenario(world, k, o);
                    let failed = sim.is_err();
                    if send.send(sim).is_err() || failed {
                        return;
                    }
                }
            }
        });
        for sim in receive {
            let s = run_scenario(sim?, o)?;
            let scores: Vec<String> = s.results[..s.results.len() - 1]
                .iter()
                .map(|r| format!("{} {}", r.method, fmt_last(r)))
                .collect();
            eprintln!(
                "{} (seed {}): f0.5 {}",
                s.scenario,
                s.seed,
                scores.join(" | ")
            );
            results.push(s);
        }
        Ok(())
    })?;
    let scenarios = group_by_scenario(results);
    let seconds = started.elapsed().as_secs_f64();
    let md = report(&scenarios, &o, seconds);
    std::fs::write(o.out.join("report.md"), &md)?;
    std::fs::write(
        o.out.join("report.json"),
        serde_json::to_string_pretty(&scenarios)?,
    )?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{md}")?;
    writeln!(out, "→ {}", o.out.join("report.md").display())?;
    Ok(())
}

fn percent(share: Option<f64>) -> String {
    share.map_or("–".into(), |c| format!("{:.1} %", 100.0 * c))
}

fn fmt_last(r: &MethodResult) -> String {
    r.last
        .as_ref()
        .and_then(|s| s.scores.f05)
        .map_or("–".into(), |v| format!("{v:.3}"))
}
