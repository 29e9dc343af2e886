//! Multi-layer 2.5-D grid maps: the Rust counterpart of ANYbotics' grid_map core,
//! laid out so that the common mistakes cannot be made.
//!
//! # Layout and axes
//!
//! A map lies in its frame (REP 103: x forward/east, y left/north, seen from above)
//! with its **min corner at `origin`**. Cell `(ix, iy)` is the `ix`-th cell along +x and
//! the `iy`-th along +y. Layers are stored **row-major, one row per y**, starting at
//! the min corner, exactly as `nav_msgs/OccupancyGrid` stores its data:
//!
//! ```text
//!        y ▲
//!          │  ┌────────┬────────┬────────┬────────┐ ← origin.y + ny·r (outside)
//!  iy = 2  │  │ data[8]│ data[9]│data[10]│data[11]│
//!          │  ├────────┼────────┼────────┼────────┤
//!  iy = 1  │  │ data[4]│ data[5]│ data[6]│ data[7]│
//!          │  ├────────┼────────┼────────┼────────┤
//!  iy = 0  │  │ data[0]│ data[1]│ data[2]│ data[3]│
//!          │  └────────┴────────┴────────┴────────┘
//!          │  ▲ origin   ix = 1   ix = 2   ix = 3  ↑ origin.x + nx·r (outside)
//!          └──┼─────────────────────────────────────────▶ x
//!             (origin.x, origin.y) = min corner, outer corner of cell (0, 0)
//!
//!   offset of cell (ix, iy) = iy · nx + ix
//! ```
//!
//! Cells are half-open, `[origin + i·r, origin + (i+1)·r)` along each axis: **a point
//! on a border between two cells belongs to the cell with the larger index**, and a
//! point on the max-x or max-y edge of the map is outside it. Points within
//! [`BORDER_TOLERANCE_CELLS`] of a border count as on it, so positions computed as
//! `origin + k·r` always land in cell `k`.
//!
//! Differences from grid_map, on purpose: the map is placed by its min corner (its
//! centre is [`GridGeometry::center`]); index (0, 0) is at min x, min y rather than max
//! x, max y; there is no circular buffer, so an index means the same cell before and
//! after [`GridMap::move_to`]; with no basic layers a cell is valid when all layers are
//! finite; [`GridMap::to_grid_map_msg`] and [`GridMap::from_grid_map_msg`] translate to
//! and from grid_map's own layout, start indices included.
//!
//! Unknown is NaN. Colour layers hold values in [0, 1] (sRGB-encoded, as a camera
//! delivers them, divided by 255).
#![forbid(unsafe_code)]

pub mod convert;
mod error;
mod export;
mod geometry;
pub mod iter;
mod map;
mod patch;
mod shift;
mod submap;

pub use error::GridMapError;
pub use export::ColorMap;
pub use geometry::{
    ClippedRegion, GridGeometry, Index, Region, SignedRegion, Size, BORDER_TOLERANCE_CELLS,
};
pub use iter::{EdgePolicy, Window, WindowSpec};
pub use map::{GridMap, LayerMut, LayerRef};
pub use patch::PatchReader;
pub use shift::MoveResult;
pub use submap::SubMapView;

impl GridGeometry {
    /// Every cell, in memory order.
    pub fn cells(&self) -> iter::RegionIter {
        self.full_region().iter()
    }

    /// Cells whose centre is within `radius` metres of `center`.
    pub fn circle(&self, center: [f64; 2], radius: f64) -> iter::CircleIter {
        iter::CircleIter::new(self, center, radius)
    }

    /// Cells whose centre is inside the polygon.
    pub fn polygon(&self, vertices: &[[f64; 2]]) -> iter::PolygonIter {
        iter::PolygonIter::new(self, vertices)
    }

    /// Cells on the Bresenham line between the cells holding two positions.
    pub fn line(&self, from: [f64; 2], to: [f64; 2]) -> iter::LineIter {
        iter::LineIter::between_positions(self, from, to)
    }

    /// Sliding windows over the whole map.
    pub fn sliding_windows(&self, spec: WindowSpec) -> Result<iter::SlidingWindows, GridMapError> {
        iter::SlidingWindows::new(self, spec)
    }
}
