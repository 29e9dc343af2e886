//! What Nav2 is given: trav's decision, in values that Nav2 reads the way trav means
//! them.
//!
//! Why two grids: Nav2's `StaticLayer` is trinary by default (`trinary_costmap: true`,
//! `lethal_cost_threshold: 100`): only 100 is lethal, every other known value is free.
//! A grid of round(100 · (1 − traversability)) would therefore be free almost
//! everywhere, including where trav judged the ground non-traversable. So:
//!
//! - the **decision grid** holds 0 where the traversability is at least τ, 100 below,
//!   −1 where unknown: every StaticLayer configuration reads it as trav decided;
//! - the **cost grid** keeps the gradation for `trinary_costmap: false`: cells below τ
//!   are 100 (lethal), traversable cells 0–99 rising as the score falls towards τ
//!   (cost 0–251 after the layer's scaling, always below Nav2's inscribed 253), −1
//!   where unknown.
//!
//! Unknown stays unknown only with `track_unknown_space: true` (Nav2 reads −1 as free
//! otherwise); the documented snippets set it.

use trav_gridmap::convert::OccupancyGridData;
use trav_gridmap::{GridMap, GridMapError};

use crate::layer::TRAVERSABILITY;

/// An OccupancyGrid value for free space.
pub const FREE: i8 = 0;
/// An OccupancyGrid value Nav2 reads as lethal (its default `lethal_cost_threshold`).
pub const LETHAL: i8 = 100;
/// An OccupancyGrid value for unknown space.
pub const UNKNOWN: i8 = -1;

/// The decision grid: [`FREE`] where the traversability is ≥ `tau`, [`LETHAL`] below,
/// [`UNKNOWN`] where NaN.
pub fn decision_grid(map: &GridMap, tau: f32) -> Result<OccupancyGridData, GridMapError> {
    grid(map, |t| if t >= tau { FREE } else { LETHAL })
}

/// The graded cost grid: [`LETHAL`] below `tau`; at or above, 0 at traversability 1
/// rising linearly to 99 at τ; [`UNKNOWN`] where NaN.
pub fn cost_grid(map: &GridMap, tau: f32) -> Result<OccupancyGridData, GridMapError> {
    grid(map, |t| {
        if t < tau {
            LETHAL
        } else if tau >= 1.0 {
            FREE
        } else {
            (99.0 * (1.0 - t.min(1.0)) / (1.0 - tau))
                .round()
                .clamp(0.0, 99.0) as i8
        }
    })
}

fn grid(map: &GridMap, value: impl Fn(f32) -> i8) -> Result<OccupancyGridData, GridMapError> {
    // The header, geometry and origin of the plain conversion; the values are ours.
    let mut grid = map.to_occupancy_grid_inverted(TRAVERSABILITY, 0.0, 1.0)?;
    let layer = map.layer(TRAVERSABILITY)?.data();
    for (d, &t) in grid.data.iter_mut().zip(layer) {
        *d = if t.is_nan() { UNKNOWN } else { value(t) };
    }
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trav_gridmap::{GridGeometry, Size};

    fn map(values: &[f32]) -> GridMap {
        let g = GridGeometry::new(0.1, Size::new(values.len(), 1), [0.0, 0.0]).unwrap();
        let mut m = GridMap::new(g, "map");
        m.insert_layer(TRAVERSABILITY, values.to_vec()).unwrap();
        m
    }

    #[test]
    fn the_decision_is_free_lethal_or_unknown_and_the_cost_is_graded_below_lethal() {
        let m = map(&[1.0, 0.75, 0.5, 0.4999, 0.0, f32::NAN]);
        assert_eq!(
            decision_grid(&m, 0.5).unwrap().data,
            [0, 0, 0, 100, 100, -1]
        );
        assert_eq!(cost_grid(&m, 0.5).unwrap().data, [0, 50, 99, 100, 100, -1]);
    }
}
