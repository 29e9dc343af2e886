//! The one TOML configuration file: every field has a documented default, unknown keys
//! are errors, and impossible values are refused with the field's name.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use trav_gridmap::EdgePolicy;
use trav_mapping::{FootprintConfig, FusionConfig, MapSpec};

/// Everything `trav` can be configured with. Sections are added by the issues that
/// build their parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TravConfig {
    pub map: MapSpec,
    pub fusion: FusionConfig,
    pub footprint: FootprintConfig,
    pub windows: WindowConfig,
}

/// The sliding window of the traversability layer (the paper's n and step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowConfig {
    /// Window side in cells (the encoder's patch size).
    pub size: usize,
    /// Cells between window positions; smaller than `size` so windows overlap.
    pub step: usize,
    /// What windows do at the map edge.
    pub edge: EdgeConfig,
}

impl Default for WindowConfig {
    fn default() -> Self {
        Self {
            size: 16,
            step: 2,
            edge: EdgeConfig::Pad,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EdgeConfig {
    Inside,
    Crop,
    Pad,
}

impl From<EdgeConfig> for EdgePolicy {
    fn from(e: EdgeConfig) -> Self {
        match e {
            EdgeConfig::Inside => EdgePolicy::Inside,
            EdgeConfig::Crop => EdgePolicy::Crop,
            EdgeConfig::Pad => EdgePolicy::Pad,
        }
    }
}

/// Comments printed above each key by `trav config --print-defaults`.
const KEY_DOCS: &[(&str, &str, &str)] = &[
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
        "spacing of learner windows over a footprint larger than one window (m)",
    ),
    (
        "windows",
        "size",
        "window side in cells (the encoder's 16×16 patch)",
    ),
    (
        "windows",
        "step",
        "cells between window positions, 1 ≤ step < size",
    ),
    (
        "windows",
        "edge",
        "windows at the map edge: \"inside\" (skip), \"crop\" or \"pad\" (unknown outside)",
    ),
];

const SECTION_DOCS: &[(&str, &str)] = &[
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
        "windows",
        "The sliding window of the traversability layer (the paper's Algorithm 1).",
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
        let w = &self.windows;
        if w.size < 2 {
            bail!("[windows] size must be at least 2 cells, got {}", w.size);
        }
        if w.step == 0 || w.step >= w.size {
            bail!(
                "[windows] step must satisfy 1 ≤ step < size (= {}), got {}",
                w.size,
                w.step
            );
        }
        Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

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
        let err = TravConfig::parse("[map]\nresolution = -0.1\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("[map]"), "{err}");
        let err = TravConfig::parse("[windows]\nsize = 16\nstep = 16\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("step"), "{err}");
        let err = TravConfig::parse("[windows]\nedge = \"wrap\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("wrap"), "{err}");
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
        assert_eq!(partial.windows, WindowConfig::default());
    }
}
