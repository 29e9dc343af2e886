//! The one TOML configuration file: every field has a documented default, unknown keys
//! are errors, and impossible values are refused with the field's name.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use trav_gridmap::{EdgePolicy, GridGeometry};

/// Everything `trav` can be configured with. Sections are added by the issues that
/// build their parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TravConfig {
    pub map: MapConfig,
    pub windows: WindowConfig,
}

/// The grid map the sensors are fused into.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    /// Metres per cell.
    pub resolution: f64,
    /// Side lengths in metres (x, y).
    pub length: [f64; 2],
    /// Frame the map is published in.
    pub frame_id: String,
    /// Keep the map centred on the robot (moving window) instead of fixed in place.
    pub follow_robot: bool,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            resolution: 0.1,
            length: [40.0, 40.0],
            frame_id: "map".into(),
            follow_robot: true,
        }
    }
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
    (
        "map",
        "resolution",
        "metres per cell (the paper's best: 0.10)",
    ),
    ("map", "length", "side lengths [x, y] in metres"),
    ("map", "frame_id", "frame the map is published in"),
    (
        "map",
        "follow_robot",
        "true: the map moves with the robot; false: fixed in place",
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
        let m = &self.map;
        GridGeometry::from_center([0.0, 0.0], m.length, m.resolution)
            .map_err(|e| anyhow::anyhow!("[map] resolution/length: {e}"))?;
        if m.frame_id.is_empty() {
            bail!("[map] frame_id must not be empty");
        }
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
        let partial = TravConfig::parse("[map]\nresolution = 0.2\n").unwrap();
        assert_eq!(partial.map.resolution, 0.2);
        assert_eq!(partial.windows, WindowConfig::default());
    }
}
