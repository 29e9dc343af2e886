//! `trav sim`: record a simulated world (a file or a built-in scenario) as a rosbag2.

use std::path::PathBuf;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use trav_sim::{record, scenario, worlds_dir, RecordOptions, WorldSpec, SCENARIOS};

use trav_runtime::config::LimitsConfig;

#[derive(clap::Args)]
pub struct Options {
    /// World description (TOML).
    #[arg(long, conflicts_with = "scenario")]
    world: Option<PathBuf>,
    /// A built-in scenario (`--list` shows them).
    #[arg(long)]
    scenario: Option<String>,
    /// Output bag folder (must not exist yet).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds to record (default: the whole drive).
    #[arg(long)]
    duration: Option<f64>,
    /// Record LiDAR, odometry and ground truth only.
    #[arg(long)]
    no_camera: bool,
    /// Cell size of the ground-truth class map (m).
    #[arg(long, default_value_t = 0.1)]
    truth_resolution: f64,
    /// Sampling of the ground for ray casting (m): finer shows more relief detail,
    /// coarser records faster.
    #[arg(long, default_value_t = 0.05)]
    surface_resolution: f64,
    /// Override the world's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Write a picture (camera view with LiDAR overlay, class map) instead of a bag.
    #[arg(long, value_name = "PNG", conflicts_with = "out")]
    preview: Option<PathBuf>,
    /// Moment of the drive the picture shows (s).
    #[arg(long, default_value_t = 20.0)]
    preview_time: f64,
    /// List the built-in scenarios.
    #[arg(long)]
    list: bool,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

/// Memory a recording takes per sample of the ground surface (the world's extent over
/// `surface_resolution`²): a park world's peak resident memory grew by ≈ 24 B per
/// sample from 160 × 160 m to 320 × 320 m at 0.05 m (`/usr/bin/time -v trav sim …
/// --duration 0.5`, 340 MB → 1 058 MB); the estimate keeps a margin.
const SIM_BYTES_PER_SAMPLE: f64 = 28.0;

/// Refuses a world too big to simulate on this machine, with the estimate, before
/// anything is allocated.
pub fn check_memory(spec: &WorldSpec, options: &RecordOptions) -> Result<()> {
    let (lo, hi) = (spec.extent.min, spec.extent.max);
    let area = (hi[0] - lo[0]).abs() * (hi[1] - lo[1]).abs();
    let samples = area / (options.surface_resolution * options.surface_resolution);
    LimitsConfig::default().check(
        // Saturates at u64::MAX for an absurd extent or resolution.
        (samples * SIM_BYTES_PER_SAMPLE) as u64,
        &format!(
            "world `{}`: a {:.0} × {:.0} m extent sampled every {} m",
            spec.name,
            hi[0] - lo[0],
            hi[1] - lo[1],
            options.surface_resolution
        ),
        &format!("{SIM_BYTES_PER_SAMPLE} B per surface sample"),
        "shrink its extent or coarsen --surface-resolution",
    )
}

pub fn run(o: Options) -> Result<()> {
    if o.list {
        let dir = worlds_dir();
        for (name, what) in SCENARIOS {
            println!("{name:<16} {what}");
        }
        println!(
            "\nWorld files: {} (copy one as a start for your own; `trav demo --world FILE`)",
            dir.join("<name>.toml").display()
        );
        return Ok(());
    }
    let mut spec: WorldSpec = match (&o.world, &o.scenario) {
        (Some(path), _) => WorldSpec::load(path)?,
        (None, Some(name)) => scenario(name)?,
        (None, None) => anyhow::bail!("trav sim: give --world FILE or --scenario NAME (--list)"),
    };
    if let Some(seed) = o.seed {
        spec.seed = seed;
    }
    if let Some(png) = &o.preview {
        let picture = trav_sim::preview(&spec, o.preview_time, 360)?;
        picture
            .save(png)
            .with_context(|| format!("cannot write {}", png.display()))?;
        eprintln!("{}: wrote {}", spec.name, png.display());
        return Ok(());
    }
    let out = o
        .out
        .context("trav sim: give --out BAG (a folder that does not exist yet)")?;
    let options = RecordOptions {
        duration: o.duration,
        ground_truth_resolution: o.truth_resolution,
        surface_resolution: o.surface_resolution,
        no_camera: o.no_camera,
        // SIGINT or SIGTERM ends the drive early with a whole, shorter bag.
        stop: Some(crate::interrupt::flag()?),
        ..RecordOptions::default()
    };
    check_memory(&spec, &options)?;
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) && !o.json {
        ProgressBar::new(1000)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({elapsed} / ~{duration})")?
            .progress_chars("=> "),
    );
    bar.set_message(format!("recording {}", spec.name));
    let summary = record(&spec, &out, &options, &mut |t, total| {
        if total > 0.0 {
            bar.set_position((1000.0 * t / total) as u64);
        }
    })?;
    bar.finish_and_clear();
    if o.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{}: {:.1} s of drive → {} ({} scans, {} points, {} images, {} odometry) in {:.1} s \
             (setup {:.1}, sensing {:.1}, writer busy {:.1} alongside)",
            summary.world,
            summary.duration_s,
            summary.bag.display(),
            summary.scans,
            summary.points,
            summary.images,
            summary.odometry,
            summary.seconds_total,
            summary.seconds_setup,
            summary.seconds_sensing,
            summary.seconds_write
        );
    }
    anyhow::ensure!(
        !summary.interrupted,
        "interrupted (SIGINT or SIGTERM): {} holds the first {:.1} s of the drive, finished and readable",
        summary.bag.display(),
        summary.duration_s
    );
    Ok(())
}
