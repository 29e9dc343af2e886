//! How Nav2 reads what trav publishes, written from Nav2's documentation, so that a
//! test can check that every documented configuration reads trav's decision.
//!
//! - `nav2_costmap_2d::StaticLayer` (docs.nav2.org, Configuration Guide → Costmap 2D →
//!   Static Layer; `StaticLayer::interpretValue`): an OccupancyGrid value, taken as an
//!   unsigned byte (−1 is 255), is unknown (`NO_INFORMATION`, 255) when it equals
//!   `unknown_cost_value` (default −1) and `track_unknown_space` is true, free when it
//!   equals it and `track_unknown_space` is false; otherwise lethal (254) when it is at
//!   least `lethal_cost_threshold` (default 100); otherwise free when
//!   `trinary_costmap` (default true), else scaled: value / threshold · 254.
//!   `track_unknown_space` is the costmap's parameter (default false: "treats unknown
//!   space as free space").
//! - `nav2_map_server` (docs.nav2.org, Map Server → map YAML; `map_io` loader): a pixel
//!   of lightness p (0–255) has shade p / 255 and occupancy `negate ? shade : 1 −
//!   shade`. `trinary`: occupied (100) above `occupied_thresh`, free (0) below
//!   `free_thresh`, unknown (−1) between. `scale`: the same ends, between them
//!   `round(99 · (occ − free) / (occupied − free))`. `raw`: the pixel value itself
//!   when 0–100, −1 otherwise.

/// Nav2's costmap values.
pub const FREE_SPACE: u8 = 0;
pub const INSCRIBED: u8 = 253;
pub const LETHAL_OBSTACLE: u8 = 254;
pub const NO_INFORMATION: u8 = 255;

/// A StaticLayer configuration, with its documented defaults.
#[derive(Clone, Copy, Debug)]
pub struct StaticLayer {
    pub trinary_costmap: bool,
    pub lethal_cost_threshold: i32,
    pub unknown_cost_value: i32,
    pub track_unknown_space: bool,
}

impl Default for StaticLayer {
    fn default() -> Self {
        StaticLayer {
            trinary_costmap: true,
            lethal_cost_threshold: 100,
            unknown_cost_value: -1,
            track_unknown_space: false,
        }
    }
}

impl StaticLayer {
    /// The costmap value of an OccupancyGrid cell.
    pub fn cost(&self, value: i8) -> u8 {
        let v = value as u8;
        let unknown = self.unknown_cost_value as u8;
        let lethal = self.lethal_cost_threshold.clamp(0, 100) as u8;
        if v == unknown {
            return if self.track_unknown_space {
                NO_INFORMATION
            } else {
                FREE_SPACE
            };
        }
        if v >= lethal {
            LETHAL_OBSTACLE
        } else if self.trinary_costmap {
            FREE_SPACE
        } else {
            (f64::from(v) / f64::from(lethal) * f64::from(LETHAL_OBSTACLE)) as u8
        }
    }
}

/// A map YAML's reading rules.
#[derive(Clone, Debug)]
pub struct MapYaml {
    pub mode: String,
    pub negate: bool,
    pub occupied_thresh: f64,
    pub free_thresh: f64,
}

impl MapYaml {
    /// The keys of a map YAML that decide how pixels are read.
    pub fn parse(text: &str) -> MapYaml {
        let get = |key: &str| -> String {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("{key}:")))
                .map(|v| v.trim().to_owned())
                .unwrap_or_else(|| panic!("map.yaml has no {key}"))
        };
        MapYaml {
            mode: get("mode"),
            negate: get("negate") == "1" || get("negate") == "true",
            occupied_thresh: get("occupied_thresh").parse().unwrap(),
            free_thresh: get("free_thresh").parse().unwrap(),
        }
    }

    /// The OccupancyGrid value map_server loads for a pixel of lightness `p`.
    pub fn load(&self, p: u8) -> i8 {
        let shade = f64::from(p) / 255.0;
        let occ = if self.negate { shade } else { 1.0 - shade };
        match self.mode.as_str() {
            "raw" => {
                if p <= 100 {
                    p as i8
                } else {
                    -1
                }
            }
            mode => {
                if occ > self.occupied_thresh {
                    100
                } else if occ < self.free_thresh {
                    0
                } else if mode == "trinary" {
                    -1
                } else {
                    (99.0 * (occ - self.free_thresh) / (self.occupied_thresh - self.free_thresh))
                        .round() as i8
                }
            }
        }
    }
}
