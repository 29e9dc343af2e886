//! `trav`: learn where an outdoor robot can drive from where it has driven.
#![forbid(unsafe_code)]

mod bag_info;
mod bench;
mod demo;
mod eval;
mod figures;
mod interrupt;
mod node;
mod plot;
mod run;
mod seeds;
mod sim;
mod train_encoder;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

use trav_runtime::TravConfig;

#[derive(Parser)]
#[command(name = "trav", version, about = "Experience-based traversability for outdoor robots", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the built-in worlds, run every method, evaluate, and write a report.
    Demo(Box<demo::Options>),
    /// Record a rosbag2 (MCAP) of a simulated world with ground truth.
    Sim(sim::Options),
    /// Process a rosbag2 recording into maps and a learned experience model.
    Run(run::Options),
    /// Score the maps of `trav run` against a bag's ground truth.
    Eval(eval::Options),
    /// Run as a live ROS 2 node over DDS (no ROS installation needed): sensor topics in, GridMap and Nav2 OccupancyGrid out.
    Node(node::Options),
    /// Publish a bag over DDS at its own pace, as `ros2 bag play` does (no ROS needed).
    Play(node::PlayArgs),
    /// Train the patch VAE on a folder of texture images.
    TrainEncoder(train_encoder::Options),
    /// Measure the performance figures quoted in the READMEs on this machine.
    Bench {
        /// Print machine-readable JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Map side in cells for the grid map workloads.
        #[arg(long, default_value_t = 1000)]
        cells: usize,
        /// Timed repetitions per workload (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Run one group of workloads only.
        #[arg(long, value_enum)]
        only: Option<BenchGroup>,
        /// Folder written by scripts/peers/birch_bench.py: time BIRCH on its data.
        #[arg(long, value_name = "DIR")]
        birch_data: Option<PathBuf>,
        /// Folder written by scripts/peers/encoder_bench.py: time the encoders on its
        /// patches (and weights) and write the VAE's latents there.
        #[arg(long, value_name = "DIR")]
        encoder_data: Option<PathBuf>,
    },
    /// Inspect rosbag2 recordings.
    Bag {
        #[command(subcommand)]
        command: BagCommand,
    },
    /// Show or check the configuration.
    Config {
        /// Print the default configuration as commented TOML.
        #[arg(long)]
        print_defaults: bool,
        /// Check a configuration file and print it with defaults filled in.
        #[arg(long, value_name = "FILE")]
        check: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum BagCommand {
    /// Topics, types, message counts and time span, like `ros2 bag info`.
    Info {
        /// Bag folder or .mcap file.
        bag: PathBuf,
        /// Print machine-readable JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BenchGroup {
    Gridmap,
    Birch,
    Encoder,
    Mapping,
    Traversability,
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Demo(options) => {
            demo::run(*options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Sim(options) => {
            sim::run(options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(options) => {
            run::run(options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Node(options) => {
            node::run(options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Play(options) => {
            node::play_bag(options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(options) => {
            eval::run(options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::TrainEncoder(options) => {
            train_encoder::run(options)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            json,
            cells,
            repeats,
            only,
            birch_data,
            encoder_data,
        } => {
            anyhow::ensure!(
                cells >= 16,
                "--cells must be at least 16 (one 16×16 window), got {cells}"
            );
            anyhow::ensure!(repeats >= 1, "--repeats must be at least 1");
            let mut results = Vec::new();
            let wanted = |g| only.is_none() || only == Some(g);
            if wanted(BenchGroup::Gridmap) {
                results.extend(bench::gridmap(cells, repeats)?);
            }
            if wanted(BenchGroup::Birch) {
                results.extend(bench::birch(birch_data.as_deref(), repeats)?);
            }
            if wanted(BenchGroup::Encoder) {
                results.extend(bench::encoder(encoder_data.as_deref(), repeats)?);
            }
            if wanted(BenchGroup::Mapping) {
                results.extend(bench::mapping(repeats)?);
            }
            if wanted(BenchGroup::Traversability) {
                results.extend(bench::traversability(repeats)?);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&results)?);
            } else {
                for r in &results {
                    let size = r
                        .subclusters
                        .map(|k| format!(", {k} subclusters"))
                        .unwrap_or_default();
                    println!(
                        "{:<60} {:>12.3e} {}/s  (median {:.4} s of {}{size})",
                        r.name, r.per_s, r.unit, r.median_s, r.repeats
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bag {
            command: BagCommand::Info { bag, json },
        } => {
            bag_info::run(&bag, json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Config {
            print_defaults,
            check,
        } => {
            if let Some(path) = check {
                let config = TravConfig::load(&path)?;
                print!("{}", toml::to_string(&config)?);
                eprintln!("{}: ok", path.display());
            } else if print_defaults {
                print!("{}", TravConfig::defaults_toml()?);
            } else {
                anyhow::bail!("trav config: give --print-defaults or --check FILE");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// RustDDS's log on stderr when `TRAV_DDS_LOG` names a level (`error` … `trace`):
/// discovery and matching problems with other DDS implementations show there first.
struct DdsLog;

impl log::Log for DdsLog {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        metadata.target().starts_with("rustdds")
    }

    fn log(&self, record: &log::Record) {
        if self.enabled(record.metadata()) {
            eprintln!(
                "[dds {} {}] {}",
                record.level(),
                record.target(),
                record.args()
            );
        }
    }

    fn flush(&self) {}
}

fn init_dds_log() {
    let Ok(level) = std::env::var("TRAV_DDS_LOG") else {
        return;
    };
    match level.parse::<log::LevelFilter>() {
        Ok(filter) => {
            if log::set_logger(&DdsLog).is_ok() {
                log::set_max_level(filter);
            }
        }
        Err(_) => eprintln!(
            "warning: TRAV_DDS_LOG={level:?} is not a log level (error, warn, info, debug, trace): ignored"
        ),
    }
}

/// mimalloc rather than the system allocator: BIRCH insertion allocates and frees per
/// subcluster (glibc's malloc and free were ≈ 14 % of an insertion, and page faults 5 %).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    init_dds_log();
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
