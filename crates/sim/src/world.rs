//! The world description file (TOML): what a user writes to make a world.
//!
//! Every field has a default except the materials and the trajectory; unknown keys are
//! errors. Distances in metres, angles in degrees (files are written by people),
//! positions in the `map` frame (x east, y north, z up).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::shapes::{Area, P2};

/// A whole world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    pub name: String,
    /// Seed of every random choice (relief noise, scattered obstacles, sensor noise).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The world's rectangle: min and max corners.
    pub extent: Extent,
    #[serde(default)]
    pub terrain: TerrainSpec,
    /// Semantic classes, in the order their ids are numbered (0, 1, …).
    pub classes: Vec<ClassSpec>,
    pub materials: Vec<MaterialSpec>,
    /// Where each material lies; later entries paint over earlier ones.
    pub regions: Vec<RegionSpec>,
    #[serde(default)]
    pub water: Vec<WaterSpec>,
    #[serde(default)]
    pub scatter: Vec<ScatterSpec>,
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    #[serde(default)]
    pub sun: SunSpec,
    /// The platform and its sensor mounts (default: a Husky).
    #[serde(default)]
    pub robot: crate::trajectory::RobotSpec,
    /// Where the robot drives (needed to record a bag).
    #[serde(default)]
    pub trajectory: Option<crate::trajectory::TrajectorySpec>,
    /// What it records (default: OS1-64-like LiDAR, 640 × 480 camera, 50 Hz odometry).
    #[serde(default)]
    pub sensors: crate::rig::SensorsSpec,
}

fn default_seed() -> u64 {
    1
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extent {
    pub min: P2,
    pub max: P2,
}

/// A semantic class of the ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassSpec {
    pub name: String,
    /// Obstacles (trunks, rocks, walls, water) make a cell non-traversable whatever
    /// the robot has driven (docs/architecture.md step 6).
    #[serde(default)]
    pub obstacle: bool,
    /// Colour of the class in pictures, `[r, g, b]` 0–255.
    #[serde(default = "grey")]
    pub colour: [u8; 3],
}

fn grey() -> [u8; 3] {
    [128, 128, 128]
}

/// A ground material: a texture laid on the terrain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    pub name: String,
    /// Image file, relative to the world file's folder or absolute.
    pub texture: PathBuf,
    /// Metres covered by one repetition of the texture.
    #[serde(default = "default_tile")]
    pub tile_size: f64,
    /// Name of the class its ground belongs to.
    pub class: String,
    /// Relief added by the material (metres RMS, at `roughness_scale` wavelength):
    /// gravel and rock are rough, asphalt is not.
    #[serde(default)]
    pub roughness: f64,
    #[serde(default = "default_roughness_scale")]
    pub roughness_scale: f64,
    /// Raises (or sinks, if negative) the ground under the material: kerbs, ditches.
    #[serde(default)]
    pub height_offset: f64,
}

fn default_blend() -> f64 {
    2.0
}

fn default_tile() -> f64 {
    4.0
}

fn default_roughness_scale() -> f64 {
    0.3
}

// No deny_unknown_fields: serde cannot combine it with `flatten`; the flattened
// `Area` rejects every key it does not know instead.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RegionSpec {
    pub material: String,
    #[serde(flatten)]
    pub area: Area,
}

/// A flat water surface at `level` inside an area; not drivable.
// No deny_unknown_fields: serde cannot combine it with `flatten`; the flattened
// `Area` rejects every key it does not know instead.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WaterSpec {
    pub level: f64,
    /// Class of the water surface (usually an obstacle class named `water`).
    pub class: String,
    #[serde(default = "water_colour")]
    pub colour: [u8; 3],
    #[serde(flatten)]
    pub area: Area,
}

fn water_colour() -> [u8; 3] {
    [52, 86, 110]
}

/// The relief: a base height plus layered noise, hills, planar slopes and flats, or a
/// height raster.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    #[serde(default)]
    pub base_height: f64,
    /// Octaves of smooth noise: amplitude (m) at wavelength (m).
    #[serde(default)]
    pub noise: Vec<NoiseOctave>,
    #[serde(default)]
    pub hills: Vec<HillSpec>,
    #[serde(default)]
    pub slopes: Vec<SlopeSpec>,
    /// Areas levelled to a height (with a soft edge), applied last.
    #[serde(default)]
    pub flats: Vec<FlatSpec>,
    /// A height raster instead of (or under) the procedural relief.
    #[serde(default)]
    pub raster: Option<RasterSpec>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseOctave {
    pub amplitude: f64,
    pub wavelength: f64,
}

/// A smooth (cosine-shaped) hill: `height · (1 + cos(π r / radius)) / 2` within
/// `radius`. Give `max_slope` (degrees) instead of `radius` to get a hill whose steepest
/// flank has that inclination (radius = π · height / (2 · tan max_slope)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HillSpec {
    pub center: P2,
    #[serde(default)]
    pub radius: Option<f64>,
    #[serde(default)]
    pub max_slope: Option<f64>,
    pub height: f64,
}

impl HillSpec {
    /// The radius, given or derived from `max_slope`.
    pub fn effective_radius(&self) -> Option<f64> {
        match (self.radius, self.max_slope) {
            (Some(r), None) if r > 0.0 => Some(r),
            (None, Some(s)) if s > 0.0 && s < 89.0 && self.height != 0.0 => {
                Some(std::f64::consts::PI * self.height.abs() / (2.0 * s.to_radians().tan()))
            }
            _ => None,
        }
    }
}

/// A planar ramp between two contour lines: the ground is at +0 m up to the line
/// through `from` (perpendicular to `from → to`), rises at `inclination` degrees, and
/// stays at the top height beyond the line through `to` — a terrace step without
/// cliffs, extending across the whole world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlopeSpec {
    pub inclination: f64,
    pub from: P2,
    pub to: P2,
}

// No deny_unknown_fields: serde cannot combine it with `flatten`; the flattened
// `Area` rejects every key it does not know instead.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlatSpec {
    pub height: f64,
    #[serde(default = "default_blend")]
    pub blend: f64,
    #[serde(flatten)]
    pub area: Area,
}

/// A 16-bit grey PNG height raster: height = value · `scale` + `offset` (m); pixel
/// (0, 0) is at `origin` and row 0 is the southern (min y) row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RasterSpec {
    pub file: PathBuf,
    pub origin: P2,
    pub resolution: f64,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub offset: f64,
}

fn one() -> f64 {
    1.0
}

/// Obstacles scattered at random inside an area.
// No deny_unknown_fields: serde cannot combine it with `flatten`; the flattened
// `Area` rejects every key it does not know instead.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScatterSpec {
    pub kind: ObstacleKind,
    /// Ground-truth class of the obstacles (default: the kind's name, e.g. `tree`).
    #[serde(default)]
    pub class: Option<String>,
    /// Obstacles per 100 m².
    pub density: f64,
    /// Size multiplier range (1 = the kind's nominal size).
    #[serde(default = "unit_range")]
    pub scale: [f64; 2],
    /// Keep this far (m) from every band region (paths, roads) and from the robot's
    /// drive (measured from the obstacle's centre).
    #[serde(default)]
    pub clearance: f64,
    #[serde(flatten)]
    pub area: Area,
}

fn unit_range() -> [f64; 2] {
    [0.8, 1.25]
}

/// One obstacle at a given place.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub kind: ObstacleKind,
    /// Ground-truth class (default: the kind's name).
    #[serde(default)]
    pub class: Option<String>,
    pub position: P2,
    #[serde(default = "one")]
    pub scale: f64,
    /// Heading of elongated obstacles (fallen trunks, walls), degrees.
    #[serde(default)]
    pub yaw: f64,
    /// Length of walls and buildings along `yaw` (m).
    #[serde(default)]
    pub length: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleKind {
    /// Trunk (cylinder) and canopy (ellipsoid) that casts shadows.
    Tree,
    Bush,
    Rock,
    FallenTrunk,
    LampPost,
    Wall,
    Building,
}

impl ObstacleKind {
    /// The name used in files, and the default class name.
    pub fn name(self) -> &'static str {
        match self {
            ObstacleKind::Tree => "tree",
            ObstacleKind::Bush => "bush",
            ObstacleKind::Rock => "rock",
            ObstacleKind::FallenTrunk => "fallen_trunk",
            ObstacleKind::LampPost => "lamp_post",
            ObstacleKind::Wall => "wall",
            ObstacleKind::Building => "building",
        }
    }
}

/// Where the sun is: shading and cast shadows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunSpec {
    /// Compass direction the light comes from, degrees (0 = +x, 90 = +y).
    pub azimuth: f64,
    /// Height of the sun above the horizon, degrees.
    pub elevation: f64,
    /// Fraction of light that reaches shadowed ground (sky light).
    pub ambient: f64,
}

impl Default for SunSpec {
    fn default() -> Self {
        SunSpec {
            azimuth: 135.0,
            elevation: 45.0,
            ambient: 0.35,
        }
    }
}

/// Why a world file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("cannot read world file {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    #[error("{path}: texture {texture}: {message}")]
    Texture {
        path: String,
        texture: PathBuf,
        message: String,
    },
}

impl WorldSpec {
    /// Parses and validates a world file; relative texture and raster paths are
    /// resolved against the folder of the file given (not of its `base`).
    pub fn load(path: &Path) -> Result<Self, WorldError> {
        let what = path.display().to_string();
        let table = Self::load_table(path, 0)?;
        let mut spec: WorldSpec =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| WorldError::Parse {
                    path: what.clone(),
                    message: e.to_string(),
                })?;
        spec.validate().map_err(|message| WorldError::Invalid {
            path: what.clone(),
            message,
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let missing = |field: String, file: &Path| WorldError::Invalid {
            path: what.clone(),
            message: format!("{field}: no file {}", file.display()),
        };
        for m in &mut spec.materials {
            if m.texture.is_relative() {
                m.texture = base.join(&m.texture);
            }
            if !m.texture.is_file() {
                let field = format!("material `{}`: texture", m.name);
                return Err(missing(field, &m.texture));
            }
        }
        if let Some(r) = &mut spec.terrain.raster {
            if r.file.is_relative() {
                r.file = base.join(&r.file);
            }
            if !r.file.is_file() {
                return Err(missing("terrain.raster: file".into(), &r.file));
            }
        }
        Ok(spec)
    }

    /// A world file's top-level table, with its `base` file (if it names one) under
    /// it: keys of the file replace the base's keys whole (so a scenario can reuse a
    /// world and give it another `trajectory`). Bases may chain, four deep.
    fn load_table(path: &Path, depth: usize) -> Result<toml::Table, WorldError> {
        let what = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| WorldError::Io {
            path: path.to_owned(),
            source,
        })?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| WorldError::Parse {
            path: what.clone(),
            message: e.to_string(),
        })?;
        let Some(base) = table.remove("base") else {
            return Ok(table);
        };
        let Some(base) = base.as_str() else {
            return Err(WorldError::Invalid {
                path: what,
                message: "base: must be the path of another world file".into(),
            });
        };
        if depth >= 4 {
            return Err(WorldError::Invalid {
                path: what,
                message: "base: world files may chain at most four deep".into(),
            });
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut merged = Self::load_table(&dir.join(base), depth + 1)?;
        merged.extend(table);
        Ok(merged)
    }

    /// Parses and validates world TOML; `what` names the source in errors.
    pub fn from_toml(text: &str, what: &str) -> Result<Self, WorldError> {
        let spec: WorldSpec = toml::from_str(text).map_err(|e| WorldError::Parse {
            path: what.to_owned(),
            message: e.to_string(),
        })?;
        spec.validate().map_err(|message| WorldError::Invalid {
            path: what.to_owned(),
            message,
        })?;
        Ok(spec)
    }

    /// Index of a class by name.
    pub fn class_id(&self, name: &str) -> Option<u16> {
        self.classes
            .iter()
            .position(|c| c.name == name)
            .map(|i| i as u16)
    }

    /// Refuses a world no part of the simulator can build, naming the field.
    fn validate(&self) -> Result<(), String> {
        self.validate_extent_and_classes()?;
        self.validate_ground()?;
        self.validate_terrain()?;
        self.validate_drive_and_sensors()
    }

    fn validate_extent_and_classes(&self) -> Result<(), String> {
        let e = &self.extent;
        if !(e.min[0] < e.max[0]
            && e.min[1] < e.max[1]
            && e.min.iter().chain(&e.max).all(|v| v.is_finite()))
        {
            return Err(format!(
                "extent: min {:?} must be below max {:?}",
                e.min, e.max
            ));
        }
        if (e.max[0] - e.min[0]) * (e.max[1] - e.min[1]) > 4.0e6 {
            return Err("extent: worlds larger than 4 km² are not supported".into());
        }
        if self.classes.is_empty() || self.classes.len() > 255 {
            return Err("classes: give between 1 and 255 classes".into());
        }
        for (i, c) in self.classes.iter().enumerate() {
            if self.classes[..i].iter().any(|o| o.name == c.name) {
                return Err(format!("classes: `{}` is listed twice", c.name));
            }
        }
        Ok(())
    }

    /// `what`: an unknown class `name` is an error naming the known ones.
    fn known_class(&self, what: &str, name: &str) -> Result<(), String> {
        self.class_id(name).map(|_| ()).ok_or_else(|| {
            format!(
                "{what}: unknown class `{name}` (classes: {})",
                self.class_names().join(", ")
            )
        })
    }

    /// Materials, regions, water, scattered and placed obstacles.
    fn validate_ground(&self) -> Result<(), String> {
        let class = |what: &str, name: &str| self.known_class(what, name);
        if self.materials.is_empty() {
            return Err("materials: at least one material is needed".into());
        }
        for m in &self.materials {
            class(&format!("material `{}`", m.name), &m.class)?;
            if !(m.tile_size > 0.0 && m.tile_size.is_finite()) {
                return Err(format!("material `{}`: tile_size must be positive", m.name));
            }
            if !(m.roughness >= 0.0 && m.roughness_scale > 0.0 && m.height_offset.is_finite()) {
                return Err(format!(
                    "material `{}`: roughness must be ≥ 0 with a positive scale",
                    m.name
                ));
            }
        }
        if self.regions.is_empty() {
            return Err("regions: at least one region is needed (e.g. `everywhere = true`)".into());
        }
        for (i, r) in self.regions.iter().enumerate() {
            if !self.materials.iter().any(|m| m.name == r.material) {
                return Err(format!("regions[{i}]: unknown material `{}`", r.material));
            }
            r.area
                .validate()
                .map_err(|m| format!("regions[{i}]: {m}"))?;
        }
        for (i, w) in self.water.iter().enumerate() {
            class(&format!("water[{i}]"), &w.class)?;
            w.area.validate().map_err(|m| format!("water[{i}]: {m}"))?;
        }
        for (i, s) in self.scatter.iter().enumerate() {
            s.area
                .validate()
                .map_err(|m| format!("scatter[{i}]: {m}"))?;
            if !(s.density >= 0.0 && s.density <= 1000.0) {
                return Err(format!(
                    "scatter[{i}]: density must be in [0, 1000] per 100 m²"
                ));
            }
            if !(s.scale[0] > 0.0 && s.scale[0] <= s.scale[1]) {
                return Err(format!("scatter[{i}]: scale must be a range 0 < lo ≤ hi"));
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            class(
                &format!("obstacles[{i}]"),
                o.class.as_deref().unwrap_or(o.kind.name()),
            )?;
            if !(o.scale > 0.0 && o.position.iter().all(|v| v.is_finite())) {
                return Err(format!(
                    "obstacles[{i}]: needs a finite position and a positive scale"
                ));
            }
        }
        Ok(())
    }

    fn validate_terrain(&self) -> Result<(), String> {
        let t = &self.terrain;
        for o in &t.noise {
            if !(o.wavelength > 0.0 && o.amplitude.is_finite()) {
                return Err("terrain.noise: wavelengths must be positive".into());
            }
        }
        for h in &t.hills {
            if h.effective_radius().is_none() || !h.height.is_finite() {
                return Err(
                    "terrain.hills: give a positive radius or a max_slope in (0, 89) \
                     degrees (not both) and a non-zero height"
                        .into(),
                );
            }
        }
        for s in &t.slopes {
            let run = (s.to[0] - s.from[0]).hypot(s.to[1] - s.from[1]);
            if !(0.0..89.0).contains(&s.inclination) || run.is_nan() || run <= 0.0 {
                return Err(
                    "terrain.slopes: inclination must be in [0, 89) degrees and `from` \
                     must differ from `to`"
                        .into(),
                );
            }
        }
        for f in &t.flats {
            f.area
                .validate()
                .map_err(|m| format!("terrain.flats: {m}"))?;
        }
        Ok(())
    }

    /// The trajectory (its waypoints inside the extent), the robot, the sensors, the sun.
    fn validate_drive_and_sensors(&self) -> Result<(), String> {
        crate::rig::check_camera_headings(&self.robot)?;
        let e = &self.extent;
        if let Some(t) = &self.trajectory {
            crate::trajectory::Trajectory::new(t)?;
            // Outside the extent there is no ground: the LiDAR would record nothing.
            let outside = t.waypoints.iter().position(|p| {
                !(e.min[0]..=e.max[0]).contains(&p[0]) || !(e.min[1]..=e.max[1]).contains(&p[1])
            });
            if let Some(i) = outside {
                return Err(format!(
                    "trajectory: waypoint {i} {:?} lies outside the extent ({:?} to {:?})",
                    t.waypoints[i], e.min, e.max
                ));
            }
        }
        let r = &self.robot;
        if !(r.length > 0.0 && r.width > 0.0 && r.base_height >= 0.0) {
            return Err("robot: length and width must be positive, base_height ≥ 0".into());
        }
        self.sensors.validate()?;
        let sun = &self.sun;
        if !(0.0..=90.0).contains(&sun.elevation) || !(0.0..=1.0).contains(&sun.ambient) {
            return Err("sun: elevation must be in [0, 90] degrees and ambient in [0, 1]".into());
        }
        Ok(())
    }

    pub fn class_names(&self) -> Vec<String> {
        self.classes.iter().map(|c| c.name.clone()).collect()
    }
}
