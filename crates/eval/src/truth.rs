//! The ground truth of docs/architecture.md step 6, in map space: which classes each cell's vertical
//! pillar of labelled LiDAR points holds, and which ground classes the robot has driven
//! so far. A cell is traversable when it holds points, none of an obstacle class, and
//! every ground class in it has been driven: mixed cells are conservatively not.
//!
//! One departure from a pure pillar, documented because it changes scores under trees:
//! points more than `clearance` above the ground (a canopy, a lamp's head) are left out
//! of the pillar, since the robot drives beneath them. The paper's NEGS-UGV maps project
//! whole pillars; `clearance = f64::INFINITY` reproduces that.

use serde::{Deserialize, Serialize};
use trav_gridmap::iter::PolygonIter;
use trav_gridmap::{GridGeometry, GridMap, Size};
use trav_mapping::transform::Isometry;

use crate::EvalError;

/// The most classes a legend may have: a cell's classes are one 64-bit mask.
pub const MAX_CLASSES: usize = 64;

/// One semantic class of the world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassInfo {
    pub id: u16,
    pub name: String,
    /// Trunks, rocks, walls: never traversable.
    pub obstacle: bool,
}

/// The classes, as the simulator's `/sim/class_legend` JSON lists them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Legend {
    #[serde(default)]
    pub world: String,
    pub classes: Vec<ClassInfo>,
}

impl Legend {
    pub fn from_json(text: &str) -> Result<Self, EvalError> {
        let legend: Legend = serde_json::from_str(text)
            .map_err(|e| EvalError::Truth(format!("class legend: {e}")))?;
        if legend.classes.len() > MAX_CLASSES {
            return Err(EvalError::Truth(format!(
                "class legend: {} classes, at most {MAX_CLASSES} are supported",
                legend.classes.len()
            )));
        }
        if let Some(c) = legend.classes.iter().find(|c| c.id as usize >= MAX_CLASSES) {
            return Err(EvalError::Truth(format!(
                "class legend: class `{}` has id {}, ids must be below {MAX_CLASSES}",
                c.name, c.id
            )));
        }
        Ok(legend)
    }

    pub fn obstacle_mask(&self) -> u64 {
        self.classes
            .iter()
            .filter(|c| c.obstacle)
            .fold(0, |m, c| m | 1 << c.id)
    }

    pub fn name(&self, id: u16) -> &str {
        self.classes
            .iter()
            .find(|c| c.id == id)
            .map_or("?", |c| c.name.as_str())
    }

    /// The names of the classes in `mask`, in id order.
    pub fn names(&self, mask: u64) -> Vec<String> {
        (0..MAX_CLASSES as u16)
            .filter(|id| mask >> id & 1 == 1)
            .map(|id| self.name(id).to_owned())
            .collect()
    }
}

/// Per cell: the mask of classes among its pillar's points.
#[derive(Clone, Debug)]
pub struct PillarMap {
    geometry: GridGeometry,
    classes: Vec<u64>,
    obstacle_mask: u64,
}

impl PillarMap {
    pub fn new(geometry: GridGeometry, legend: &Legend) -> Self {
        let n = geometry.size().nx * geometry.size().ny;
        PillarMap {
            geometry,
            classes: vec![0; n],
            obstacle_mask: legend.obstacle_mask(),
        }
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// A labelled point in the map frame; points outside the map or of a class id
    /// beyond the mask are ignored.
    pub fn add(&mut self, position: [f64; 2], class: u16) {
        if class as usize >= MAX_CLASSES {
            return;
        }
        if let Some(i) = self.cell_at(position) {
            self.classes[i] |= 1 << class;
        }
    }

    /// The cell (row-major index) holding a map-frame position, if inside.
    pub fn cell_at(&self, position: [f64; 2]) -> Option<usize> {
        self.geometry
            .index_of(position)
            .and_then(|i| self.geometry.linear(i))
    }

    /// The classes seen in cell `i` (row-major, as the grid map's layers).
    pub fn classes(&self, i: usize) -> u64 {
        self.classes[i]
    }

    /// The label of cell `i` when `driven` classes count as traversable: `None` for a
    /// cell with no points.
    pub fn label(&self, i: usize, driven: u64) -> Option<bool> {
        let c = self.classes[i];
        (c != 0).then_some(c & self.obstacle_mask == 0 && c & !driven == 0)
    }

    pub fn observed_cells(&self) -> usize {
        self.classes.iter().filter(|c| **c != 0).count()
    }
}

/// The ground classes under the robot's footprint, swept over the ground-truth class
/// map along the poses. A class counts as driven once the robot has covered
/// `min_area` m² of it: a wheel brushing the border of the lawn beside a path is not
/// "driving on grass".
#[derive(Clone, Debug)]
pub struct DrivenTracker {
    class_map: GridMap,
    swept: Vec<bool>,
    area: Vec<f64>,
    min_area: f64,
    obstacle_mask: u64,
    driven: u64,
    /// (stamp, mask after the change) each time the driven set grows.
    changes: Vec<(u64, u64)>,
}

impl DrivenTracker {
    /// `class_map` has a `class` layer of class ids (NaN unknown).
    pub fn new(class_map: GridMap, legend: &Legend, min_area: f64) -> Result<Self, EvalError> {
        if !class_map.has_layer(CLASS_LAYER) {
            return Err(EvalError::Truth(format!(
                "the ground-truth map has no `{CLASS_LAYER}` layer"
            )));
        }
        let n = class_map.size().nx * class_map.size().ny;
        Ok(DrivenTracker {
            class_map,
            swept: vec![false; n],
            area: vec![0.0; MAX_CLASSES],
            min_area,
            obstacle_mask: legend.obstacle_mask(),
            driven: 0,
            changes: Vec::new(),
        })
    }

    /// The robot at `base_to_map` at `stamp_ns`, footprint `polygon` in `base_link`.
    pub fn update(&mut self, stamp_ns: u64, base_to_map: &Isometry, polygon: &[[f64; 2]]) {
        let corners: Vec<[f64; 2]> = polygon
            .iter()
            .map(|p| {
                let q = base_to_map.apply([p[0], p[1], 0.0]);
                [q[0], q[1]]
            })
            .collect();
        let geometry = *self.class_map.geometry();
        let cell_area = geometry.resolution() * geometry.resolution();
        let Ok(layer) = self.class_map.layer(CLASS_LAYER) else {
            return;
        };
        let data = layer.data();
        let mut grown = false;
        for index in PolygonIter::new(&geometry, &corners) {
            let Some(i) = geometry.linear(index) else {
                continue;
            };
            if std::mem::replace(&mut self.swept[i], true) {
                continue;
            }
            let v = data[i];
            if !(v >= 0.0 && (v as usize) < MAX_CLASSES) {
                continue;
            }
            let class = v as usize;
            if self.obstacle_mask >> class & 1 == 1 {
                continue;
            }
            self.area[class] += cell_area;
            if self.driven >> class & 1 == 0 && self.area[class] >= self.min_area {
                self.driven |= 1 << class;
                grown = true;
            }
        }
        if grown {
            self.changes.push((stamp_ns, self.driven));
        }
    }

    pub fn driven(&self) -> u64 {
        self.driven
    }

    pub fn into_timeline(self) -> DrivenTimeline {
        DrivenTimeline {
            changes: self.changes,
        }
    }
}

/// The layer of class ids in the simulator's ground-truth GridMap.
pub const CLASS_LAYER: &str = "class";
/// Its ground height layer.
pub const ELEVATION_LAYER: &str = "elevation";

/// When the set of driven classes grew, and to what.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DrivenTimeline {
    pub changes: Vec<(u64, u64)>,
}

impl DrivenTimeline {
    /// The driven set at `stamp_ns` (empty before the first drive).
    pub fn at(&self, stamp_ns: u64) -> u64 {
        self.stage(stamp_ns).map_or(0, |s| self.changes[s].1)
    }

    /// Which stage (index of the last change at or before `stamp_ns`).
    pub fn stage(&self, stamp_ns: u64) -> Option<usize> {
        self.changes
            .partition_point(|(t, _)| *t <= stamp_ns)
            .checked_sub(1)
    }

    /// The class first driven at each change, with its stamp (one class per change;
    /// several classes reached at once are listed one by one).
    pub fn first_drives(&self) -> Vec<(u64, u16)> {
        let mut before = 0u64;
        let mut out = Vec::new();
        for &(t, mask) in &self.changes {
            let new = mask & !before;
            for id in 0..MAX_CLASSES as u16 {
                if new >> id & 1 == 1 {
                    out.push((t, id));
                }
            }
            before = mask;
        }
        out
    }
}

/// The ground truth of one recording at one cell size.
#[derive(Clone, Debug)]
pub struct GroundTruth {
    pub legend: Legend,
    pub pillars: PillarMap,
    pub timeline: DrivenTimeline,
    /// Stamp of the first and the last message of the recording.
    pub span_ns: (u64, u64),
    /// What the bag reader could not read of the recording (the truth misses it).
    pub bag_damage: Vec<String>,
}

/// A geometry of cell size `resolution` over the same area as `like`.
pub fn geometry_like(like: &GridGeometry, resolution: f64) -> Result<GridGeometry, EvalError> {
    let len = like.length();
    let size = Size {
        nx: (len[0] / resolution).round().max(1.0) as usize,
        ny: (len[1] / resolution).round().max(1.0) as usize,
    };
    GridGeometry::new(resolution, size, like.origin())
        .map_err(|e| EvalError::Truth(format!("ground-truth grid at {resolution} m: {e}")))
}
