//! The one TOML configuration file: every field has a documented default, unknown keys
//! are errors, and impossible values are refused with the field's name.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::node_config::NodeConfig;
use trav_mapping::{FootprintConfig, FusionConfig, MapSpec};
use trav_traversability::{check_learning_spans, GeometricLimits, LayerConfig, LearningGate};

/// Everything `trav` can be configured with: one section per part of the pipeline, and
/// the node's, the evaluation's and the limits'.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TravConfig {
    pub topics: TopicsConfig,
    pub map: MapSpec,
    pub fusion: FusionConfig,
    pub footprint: FootprintConfig,
    pub experience: ExperienceConfig,
    pub traversability: LayerConfig,
    pub output: OutputConfig,
    pub geometric: GeometricLimits,
    pub safety: SafetyConfig,
    pub evaluation: EvaluationConfig,
    pub node: NodeConfig,
    pub limits: LimitsConfig,
}

/// What a run may plan to use, checked before anything is allocated.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Most memory the map may take (MiB); 0: half of the machine's memory.
    pub max_memory_mib: u64,
}

/// Memory a map takes per cell, all layers and the layer's caches included. A run's
/// peak resident memory grew by ≈ 300 B per cell of `[map]` between 40 m and 120 m or
/// 200 m maps (`/usr/bin/time trav run` of 10 s of park), and by ≈ 420 B per cell at
/// 1 km; the estimate takes the larger.
pub const MAP_BYTES_PER_CELL: u64 = 420;

impl LimitsConfig {
    /// The limit in bytes: the configured one, or half of `MemTotal`; `None` where
    /// neither is known.
    pub fn max_bytes(&self) -> Option<u64> {
        if self.max_memory_mib > 0 {
            return Some(self.max_memory_mib << 20);
        }
        let meminfo = std::fs::read_to_string("/proc/meminfo").ok()?;
        let kib: u64 = meminfo
            .lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))?
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()?;
        Some(kib * 1024 / 2)
    }

    /// Refuses a plan that would take `planned` bytes, more than the limit, before
    /// anything is allocated: "`what` needs about … MiB (`rate`), more than the … MiB
    /// allowed: `remedy`". Every size check of trav (map, training batch, simulated
    /// world) words its refusal through here.
    pub fn check(&self, planned: u64, what: &str, rate: &str, remedy: &str) -> Result<()> {
        if let Some(limit) = self.max_bytes().filter(|l| planned > *l) {
            let whose = if self.max_memory_mib > 0 {
                ""
            } else {
                " (half of this machine's memory)"
            };
            bail!(
                "{what} needs about {} MiB ({rate}), more than the {} MiB allowed{whose}: {remedy}",
                planned >> 20,
                limit >> 20
            );
        }
        Ok(())
    }
}

/// The optional geometric safety veto on the learned layer.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Cells whose slope, step or roughness exceed `[geometric]` are set to 0.
    pub veto: bool,
}

/// How `trav eval` and `trav demo` score maps against a simulated ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationConfig {
    /// Points higher than this above the ground are left out of the ground truth's
    /// pillars: the robot drives beneath canopies (m; `inf`: whole pillars).
    pub clearance: f64,
    /// Area of a class the footprint must cover before the class counts as driven (m²).
    pub min_driven_area: f64,
    /// Seconds of recording between two scored maps.
    pub sample_period: f64,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        EvaluationConfig {
            clearance: 2.0,
            min_driven_area: 0.5,
            sample_period: 1.0,
        }
    }
}

/// Which topics of a recording feed the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsConfig {
    /// `sensor_msgs/PointCloud2` topics; empty: every PointCloud2 topic of the bag.
    pub clouds: Vec<String>,
    /// `std_msgs/Bool` learning flag (used when `learning = "teleop"`).
    pub teleop: String,
    /// When the robot learns: "always" (the whole recording), "teleop", "joy" or "spans".
    pub learning: LearningGate,
    /// `sensor_msgs/Joy` topic (used when `learning = "joy"`).
    pub joy: String,
    /// The dead-man button's index in `buttons`: learning while it is held.
    pub joy_button: usize,
    /// `[start, end)` seconds after the recording's first message (`learning = "spans"`).
    pub spans: Vec<[f64; 2]>,
    /// `nav_msgs/Odometry` topic whose poses become the odom → base transform ("" =
    /// the robot broadcasts it on /tf).
    pub odometry: String,
}

impl Default for TopicsConfig {
    fn default() -> Self {
        TopicsConfig {
            clouds: Vec::new(),
            teleop: "/teleop".into(),
            learning: LearningGate::Always,
            joy: "/joy".into(),
            joy_button: 0,
            spans: Vec::new(),
            odometry: String::new(),
        }
    }
}

/// The experience model and the encoder that feeds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperienceConfig {
    /// "vae" (the paper's VAE), "invariant" (the same VAE trained to be invariant to
    /// the view) or "handcrafted".
    pub encoder: EncoderKind,
    /// VAE weights file for "vae" or "invariant"; empty: the shipped model.
    pub weights: String,
    /// "int8" (default: the quantised engine, AMX where the CPU has it) or "f32".
    pub precision: Precision,
    /// BIRCH threshold (radius of a subcluster in latent space).
    pub threshold: f64,
    /// BIRCH branching factor.
    pub branching_factor: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EncoderKind {
    /// The paper's patch VAE (reconstruction + KL).
    Vae,
    /// The same VAE architecture trained also to give two views of one ground the
    /// same latent (`trav train-encoder --invariance`).
    Invariant,
    /// Fifteen colour, texture and relief statistics.
    Handcrafted,
}

impl EncoderKind {
    /// The shipped weights of a learned encoder.
    pub fn builtin(self) -> Option<trav_encoder::BuiltinVae> {
        match self {
            EncoderKind::Vae => Some(trav_encoder::BuiltinVae::Paper),
            EncoderKind::Invariant => Some(trav_encoder::BuiltinVae::Invariant),
            EncoderKind::Handcrafted => None,
        }
    }
}

/// The arithmetic the VAE runs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// `u8` activations × `i8` weights (`trav_encoder::QuantisedVae`): the same bits on
    /// every machine, ≈ 7× faster with Intel AMX.
    Int8,
    /// The reference `f32` engine (`trav_encoder::VaeEncoder`).
    F32,
}

impl ExperienceConfig {
    /// The BIRCH parameters these settings give (the rest at their defaults); their
    /// `validate` is the config's check.
    pub fn birch_params(&self) -> trav_birch::BirchParams {
        trav_birch::BirchParams {
            threshold: self.threshold,
            branching_factor: self.branching_factor,
            ..trav_birch::BirchParams::default()
        }
    }
}

impl Default for ExperienceConfig {
    /// The invariant VAE: of the learned encoders, the best on the held-out worlds of
    /// `data/worlds/tuning/` (`scripts/tune.sh`, mean f0.5 over every observed cell of
    /// their six checkpoints: invariant VAE 0.884, the paper's VAE 0.839; the
    /// hand-crafted encoder, not learned, 0.904).
    fn default() -> Self {
        ExperienceConfig {
            encoder: EncoderKind::Invariant,
            weights: String::new(),
            precision: Precision::Int8,
            threshold: 0.3,
            branching_factor: 50,
        }
    }
}

/// What `trav run` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Clouds between two updates of the traversability layer (10: once a second
    /// for a 10 Hz LiDAR; every cloud is still fused and learned from).
    pub update_every: usize,
    /// Seconds between two `grid_map_msgs/GridMap` messages in the output bag (every
    /// layer update also writes a `nav_msgs/OccupancyGrid`).
    pub grid_map_period: f64,
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            update_every: 10,
            grid_map_period: 1.0,
        }
    }
}

/// Comments printed above each key by `trav config --print-defaults`.
const KEY_DOCS: &[(&str, &str, &str)] = &[
    ("node", "domain_id", "DDS domain (ROS_DOMAIN_ID), 0–232"),
    (
        "node",
        "input_reliability",
        "sensor subscriptions: \"best_effort\" (ROS 2 sensor-data QoS, matches every publisher) or \"reliable\"",
    ),
    ("node", "occupancy_topic", "nav_msgs/OccupancyGrid for Nav2 (transient local), after every layer update: trav's decision, 0 free, 100 lethal, -1 unknown"),
    ("node", "cost_topic", "the graded cost grid (transient local): 100 below tau, 0-99 above, -1 unknown; for StaticLayer with trinary_costmap: false"),
    ("node", "grid_map_topic", "grid_map_msgs/GridMap with every layer (transient local)"),
    ("node", "grid_map_period", "seconds between two GridMaps (0: every layer update)"),
    ("node", "diagnostics_topic", "diagnostic_msgs/DiagnosticArray: model size, latency, drops"),
    ("node", "diagnostics_period", "seconds between two diagnostics messages"),
    (
        "node",
        "control_prefix",
        "PREFIX/learning (std_msgs/Bool) switches learning; PREFIX/save, PREFIX/load (std_msgs/String, a file or \"\") save and load the experience",
    ),
    (
        "node",
        "experience",
        "experience file: loaded at start if it exists, saved atomically on shutdown, every autosave_period and on PREFIX/save",
    ),
    ("node", "autosave_period", "seconds between automatic saves (0: on shutdown and on request only)"),
    (
        "node",
        "fleet_topic",
        "trav_msgs/Experience topic on which robots share what they learn (\"\": no fleet learning)",
    ),
    ("node", "fleet_period", "seconds between two fleet messages"),
    ("node", "robot_id", "this robot's name in fleet messages (\"\": host name and process id)"),
    (
        "node",
        "sensor_queue",
        "clouds and images when processing falls behind: \"newest\" (a newer one replaces the waiting one, counted as dropped) or \"all\" (every one waits, up to the bounds: replaying a recording)",
    ),
    ("node", "max_queued_messages", "bound of the receive queue (messages): the oldest are dropped past it"),
    ("node", "max_queued_mib", "bound of the receive queue (MiB)"),
    ("map", "frame_id", "fixed frame the map lives in and is published in"),
    (
        "map",
        "resolution",
        "metres per cell (the paper's best: 0.10)",
    ),
    ("map", "length", "side lengths [x, y] in metres"),
    (
        "map",
        "follow_robot",
        "true: the map moves with the robot; false: fixed, centred on `center`",
    ),
    ("map", "center", "centre [x, y] of a fixed map, metres in frame_id"),
    (
        "fusion",
        "base_frame",
        "the robot's body frame (body box, height band, centre of a following map)",
    ),
    ("fusion", "min_range", "points nearer to the sensor are dropped (m)"),
    ("fusion", "max_range", "points farther from the sensor are dropped (m)"),
    (
        "fusion",
        "body_box",
        "[min corner, max corner] in base_frame: points inside are the robot itself",
    ),
    (
        "fusion",
        "min_height",
        "points lower than this in base_frame are dropped (m)",
    ),
    (
        "fusion",
        "max_height",
        "points higher than this in base_frame are dropped: overhangs, canopies (m)",
    ),
    (
        "fusion",
        "estimator",
        "cell elevation: \"kalman\" (elevation_mapping's), \"mean\" or \"max\"",
    ),
    (
        "fusion",
        "noise",
        "height noise of a point at range r: σ = base + per_m · r (m)",
    ),
    (
        "fusion",
        "mahalanobis_threshold",
        "kalman: a point this many σ off the estimate is an outlier",
    ),
    (
        "fusion",
        "multi_height_noise",
        "kalman: variance added per outlier from a later cloud, so lasting changes are taken up (m²)",
    ),
    ("fusion", "min_variance", "floor of a cell's variance (m²)"),
    (
        "fusion",
        "image_tolerance",
        "an image colours a cloud up to this far apart in time (s)",
    ),
    (
        "fusion",
        "use_cloud_colour",
        "use a cloud's own rgb/rgba field when it has one",
    ),
    (
        "fusion",
        "cameras",
        "cameras that colour points: [{ name = \"/camera/image_raw\", frame = \"…\" (optional), time_offset = 0.0 }]",
    ),
    (
        "footprint",
        "polygon",
        "the robot's footprint in base_frame, corners in order (default: a Husky, 0.99 × 0.67 m)",
    ),
    (
        "footprint",
        "every",
        "metres driven between two takes of the windows under the robot",
    ),
    (
        "footprint",
        "window_spacing",
        "spacing of the learner's window centres inside the footprint (m): 0.3 takes nine under a Husky",
    ),
    (
        "topics",
        "clouds",
        "PointCloud2 topics to fuse; [] = every PointCloud2 topic of the bag",
    ),
    ("topics", "teleop", "std_msgs/Bool topic: learning on while true"),
    (
        "topics",
        "learning",
        "when the robot learns: \"always\" (the whole recording), \"teleop\" (the Bool), \"joy\" (the dead-man button) or \"spans\"",
    ),
    ("topics", "joy", "sensor_msgs/Joy topic (learning = \"joy\")"),
    (
        "topics",
        "odometry",
        "nav_msgs/Odometry topic whose poses become the odom → base transform, for robots that do not broadcast it on /tf (\"\" = /tf only)",
    ),
    (
        "topics",
        "joy_button",
        "index of the dead-man button in Joy.buttons: learning while it is held",
    ),
    (
        "topics",
        "spans",
        "[[start, end], …] seconds after the first message during which the robot learns (learning = \"spans\")",
    ),
    (
        "limits",
        "max_memory_mib",
        "most memory the map may take (MiB), checked before anything is allocated; 0: half of the machine's memory",
    ),
    (
        "safety",
        "veto",
        "true: cells beyond the [geometric] limits are never traversable (off: comparable with the paper)",
    ),
    (
        "experience",
        "encoder",
        "patch encoder: \"vae\" (the paper's), \"invariant\" (the same VAE trained to be invariant to the view) or \"handcrafted\" (15 features)",
    ),
    (
        "experience",
        "weights",
        "weights file of a learned encoder (trav train-encoder); \"\" = the shipped model",
    ),
    (
        "experience",
        "precision",
        "VAE arithmetic: \"int8\" (quantised, the same on every CPU, Intel AMX when present) or \"f32\" (the reference engine)",
    ),
    (
        "experience",
        "threshold",
        "BIRCH threshold: a subcluster's radius in latent space",
    ),
    ("experience", "branching_factor", "BIRCH branching factor"),
    (
        "traversability",
        "window",
        "window side n in cells (the encoders' 16×16 patch)",
    ),
    (
        "traversability",
        "step",
        "cells between window positions s, 1 ≤ s < n",
    ),
    (
        "traversability",
        "epsilon",
        "latent distance at which a window's score reaches 0: score = max(0, 1 − d/ε); unset: the encoder's own (vae 3, handcrafted 0.75)",
    ),
    (
        "traversability",
        "kernel_sigma",
        "centre-weighted kernel: a Gaussian of σ = kernel_sigma · n cells, 1 at the centre",
    ),
    (
        "traversability",
        "max_unknown",
        "share of a window's cells that may be unknown after filling (filled with the window's mean)",
    ),
    (
        "traversability",
        "fill_reach",
        "gaps of the map are filled from known neighbours up to this many cells before windows are read (0: off)",
    ),
    (
        "traversability",
        "min_observed",
        "least share of a window's cells observed before the fill for it to be judged",
    ),
    (
        "traversability",
        "learn_symmetries",
        "the learner also inserts each window's rotations and mirror images",
    ),
    (
        "traversability",
        "learn_sparse_views",
        "the learner also inserts this many views of each window thinned to LiDAR-ring bands and filled, as the ground looks a few metres away",
    ),

    (
        "traversability",
        "tau",
        "cells scoring at least τ are traversable (binary map, Nav2 map)",
    ),
    (
        "output",
        "update_every",
        "clouds between two updates of the traversability layer",
    ),
    (
        "output",
        "grid_map_period",
        "seconds between GridMap messages in the output bag",
    ),
    (
        "geometric",
        "radius",
        "half-side of the square each cell's plane is fitted over (m)",
    ),
    ("geometric", "max_slope_deg", "steepest traversable slope (degrees)"),
    (
        "geometric",
        "max_step",
        "highest traversable step between neighbouring cells (m)",
    ),
    (
        "geometric",
        "max_roughness",
        "largest traversable RMS deviation from the fitted plane (m)",
    ),
    (
        "geometric",
        "min_known",
        "least share of the square's cells that must be known to judge a cell",
    ),
    (
        "evaluation",
        "clearance",
        "points higher than this above the ground are left out of the truth's pillars (m)",
    ),
    (
        "evaluation",
        "min_driven_area",
        "area of a class the footprint must cover before it counts as driven (m²)",
    ),
    (
        "evaluation",
        "sample_period",
        "seconds of recording between two scored maps",
    ),
];

const SECTION_DOCS: &[(&str, &str)] = &[
    (
        "node",
        "`trav node`: the live ROS 2 node over DDS (no ROS installation needed).",
    ),
    (
        "map",
        "The multi-layer grid map the LiDAR and camera are fused into.",
    ),
    (
        "fusion",
        "How point clouds and camera images become cells (as elevation_mapping does it).",
    ),
    (
        "footprint",
        "The robot's footprint: the `traversed` layer and the learner's windows under it.",
    ),
    (
        "topics",
        "Which topics of a recording feed the pipeline (cameras: [fusion] cameras, or every image topic with a camera_info beside it).",
    ),
    (
        "experience",
        "The experience: the patch encoder and the BIRCH model of the ground driven on.",
    ),
    (
        "traversability",
        "The traversability layer (the paper's Algorithm 1).",
    ),
    ("output", "What `trav run` writes and how often."),
    (
        "geometric",
        "The geometric baseline of `trav eval` / `trav demo`: slope, step and roughness limits of the robot.",
    ),
    (
        "safety",
        "An optional safety veto: experience never overrides the robot's geometric limits.",
    ),
    (
        "evaluation",
        "How `trav eval` / `trav demo` score maps against a simulated ground truth.",
    ),
    (
        "limits",
        "What a run may plan to use: refused with the estimate before it allocates.",
    ),
];

impl TravConfig {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read configuration file {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("in configuration file {}", path.display()))
    }

    pub fn parse(text: &str) -> Result<Self> {
        let config: Self =
            toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
        config.validate()?;
        Ok(config)
    }

    /// Refuses values no part of trav can work with, naming the field.
    pub fn validate(&self) -> Result<()> {
        self.map.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        self.fusion.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        self.footprint
            .validate()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        self.traversability
            .validate()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        check_learning_spans(self.topics.learning, &self.topics.spans)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        self.node.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        self.geometric
            .validate("geometric")
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let v = &self.evaluation;
        if v.clearance.is_nan()
            || v.clearance <= 0.0
            || !(v.min_driven_area >= 0.0 && v.min_driven_area.is_finite())
            || !(v.sample_period >= 0.0 && v.sample_period.is_finite())
        {
            bail!("[evaluation] clearance must be positive, min_driven_area and sample_period ≥ 0");
        }
        if let Err(e) = self.experience.birch_params().validate() {
            bail!("[experience] {e}");
        }
        let o = &self.output;
        if o.update_every == 0 || !(o.grid_map_period >= 0.0 && o.grid_map_period.is_finite()) {
            bail!("[output] update_every must be at least 1 and grid_map_period ≥ 0 s");
        }
        let cells = self
            .map
            .length
            .map(|l| (l / self.map.resolution).round() as usize);
        if cells[0] < self.traversability.window || cells[1] < self.traversability.window {
            bail!(
                "[map] a {}×{}-cell map cannot hold one {}-cell window of [traversability]",
                cells[0],
                cells[1],
                self.traversability.window
            );
        }
        let planned = (cells[0] as u64)
            .saturating_mul(cells[1] as u64)
            .saturating_mul(MAP_BYTES_PER_CELL);
        self.limits.check(
            planned,
            &format!("[map] a {}×{}-cell map", cells[0], cells[1]),
            &format!("{MAP_BYTES_PER_CELL} B per cell"),
            "lower [map] length or raise resolution, or raise [limits] max_memory_mib",
        )
    }

    /// The defaults as commented TOML; the values come from `Default`, so they cannot
    /// drift from what the code uses.
    pub fn defaults_toml() -> Result<String> {
        let value = toml::Value::try_from(Self::default())?;
        let table = value.as_table().context("configuration is not a table")?;
        let mut out = String::from(
            "# trav configuration: every key is optional and shows its default.\n# Unknown keys are errors.\n",
        );
        for (section, body) in table {
            let doc = SECTION_DOCS
                .iter()
                .find(|(s, _)| s == section)
                .map(|(_, d)| *d);
            out.push('\n');
            if let Some(doc) = doc {
                out.push_str(&format!("# {doc}\n"));
            }
            out.push_str(&format!("[{section}]\n"));
            let fields = body.as_table().context("section is not a table")?;
            for (key, v) in fields {
                let doc = KEY_DOCS
                    .iter()
                    .find(|(s, k, _)| s == section && k == key)
                    .map(|(_, _, d)| *d)
                    .with_context(|| format!("[{section}] {key} has no documentation"))?;
                out.push_str(&format!("# {doc}\n{key} = {v}\n"));
            }
        }
        Ok(out)
    }
}

/// The fuzzer `cargo test` runs on the configuration loader.
#[cfg(test)]
#[path = "../../../fuzz/mutate.rs"]
mod mutate;

#[cfg(test)]
mod tests {
    use super::*;

    /// The configuration loader on damaged copies of the printed defaults: byte damage,
    /// and a number replaced by a value that breaks arithmetic. Each parses or is
    /// refused; none panics, and none that parses holds a value validation forbids.
    #[test]
    fn the_loader_survives_damaged_configurations() {
        const BAD: [&str; 10] = [
            "0",
            "-1",
            "1e308",
            "-1e308",
            "nan",
            "inf",
            "-inf",
            "1e-300",
            "4294967296",
            "-0.0",
        ];
        let text = TravConfig::defaults_toml().unwrap();
        let numbers: Vec<(usize, usize)> = text
            .match_indices(|c: char| c.is_ascii_digit())
            .filter(|(at, _)| {
                !text[..*at].ends_with(|c: char| c.is_ascii_alphanumeric() || ".-_".contains(c))
            })
            .map(|(at, _)| {
                let end = text[at..]
                    .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                    .map_or(text.len(), |n| at + n);
                (at, end)
            })
            .collect();
        let mut k = 0usize;
        let cases = mutate::fuzz("config", &[text.clone().into_bytes()], |input| {
            k += 1;
            let candidate = if k.is_multiple_of(2) {
                String::from_utf8_lossy(input).into_owned()
            } else {
                let (at, end) = numbers[(k / 2 * 7919) % numbers.len()];
                format!("{}{}{}", &text[..at], BAD[k / 2 % BAD.len()], &text[end..])
            };
            if let Ok(config) = TravConfig::parse(&candidate) {
                config.validate().unwrap();
            }
        });
        assert!(cases > 200, "{cases} cases");
    }

    #[test]
    fn printed_defaults_parse_back_to_the_defaults() {
        let text = TravConfig::defaults_toml().unwrap();
        assert_eq!(TravConfig::parse(&text).unwrap(), TravConfig::default());
        assert!(text.contains("resolution = 0.1"));
        assert!(text.contains("# metres per cell"));
    }

    #[test]
    fn unknown_keys_and_impossible_values_are_errors() {
        let err = TravConfig::parse("[map]\nresolutoin = 0.2\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("resolutoin"), "{err}");
        let err = TravConfig::parse("[mapp]\n").unwrap_err().to_string();
        assert!(err.contains("mapp"), "{err}");
        // A 1 km map: 10⁸ cells, ≈ 40 GB. Refused with the estimate and the keys.
        let err = TravConfig::parse(
            "[map]\nlength = [1000.0, 1000.0]\n[limits]\nmax_memory_mib = 8192\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("40054 MiB") && err.contains("8192 MiB") && err.contains("max_memory_mib"),
            "{err}"
        );
        assert!(TravConfig::parse(
            "[map]\nlength = [100.0, 100.0]\n[limits]\nmax_memory_mib = 8192\n"
        )
        .is_ok());
        let err = TravConfig::parse("[map]\nresolution = -0.1\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("[map]"), "{err}");
        let err = TravConfig::parse("[traversability]\nstep = 16\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("step"), "{err}");
        let err = TravConfig::parse("[experience]\nbranching_factor = 100000000\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("branching_factor"), "{err}");
        let err = TravConfig::parse("[traversability]\nepsilon = 0.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("epsilon"), "{err}");
        let err = TravConfig::parse("[topics]\nlearning = \"sometimes\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("sometimes"), "{err}");
        let err = TravConfig::parse("[topics]\nlearning = \"spans\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("spans"), "{err}");
        let err = TravConfig::parse("[topics]\nlearning = \"spans\"\nspans = [[5.0, 1.0]]\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("start < end"), "{err}");
        let ok = TravConfig::parse(
            "[topics]\nlearning = \"joy\"\njoy = \"/joy\"\njoy_button = 4\n[safety]\nveto = true\n",
        )
        .unwrap();
        assert_eq!(ok.topics.joy_button, 4);
        assert!(ok.safety.veto);
        let err = TravConfig::parse("[geometric]\nmax_step = -1.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("[geometric]"), "{err}");
        let err = TravConfig::parse("[evaluation]\nclearance = 0.0\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("[evaluation]"), "{err}");
        let err = TravConfig::parse("[map]\nlength = [1.0, 1.0]\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("window"), "{err}");
        let err = TravConfig::parse("[fusion]\nestimator = \"median\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("median"), "{err}");
        let err = TravConfig::parse("[fusion]\nmin_range = 5.0\nmax_range = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("[fusion]") && err.contains("min_range"),
            "{err}"
        );
        let err = TravConfig::parse("[footprint]\npolygon = [[0.0, 0.0]]\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("[footprint]"), "{err}");
        let cams =
            TravConfig::parse("[fusion]\ncameras = [{ name = \"/cam\", time_offset = 0.02 }]\n")
                .unwrap();
        assert_eq!(cams.fusion.cameras[0].time_offset, 0.02);
        let partial = TravConfig::parse("[map]\nresolution = 0.2\n").unwrap();
        assert_eq!(partial.map.resolution, 0.2);
        assert_eq!(partial.traversability, LayerConfig::default());
    }
}
