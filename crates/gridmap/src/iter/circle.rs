use crate::geometry::{GridGeometry, Index};

use super::RegionIter;

/// Cells whose centre lies within `radius` of a point (distance ≤ radius).
#[derive(Debug, Clone)]
pub struct CircleIter {
    geometry: GridGeometry,
    center: [f64; 2],
    radius_sq: f64,
    cells: Option<RegionIter>,
}

impl CircleIter {
    pub fn new(geometry: &GridGeometry, center: [f64; 2], radius: f64) -> Self {
        let valid = radius.is_finite() && radius >= 0.0 && center.iter().all(|c| c.is_finite());
        let cells = valid
            .then(|| {
                geometry.bounding_region(
                    [center[0] - radius, center[1] - radius],
                    [center[0] + radius, center[1] + radius],
                )
            })
            .flatten()
            .map(|r| r.iter());
        Self {
            geometry: *geometry,
            center,
            radius_sq: radius * radius,
            cells,
        }
    }
}

impl Iterator for CircleIter {
    type Item = Index;

    fn next(&mut self) -> Option<Index> {
        let (geometry, center, radius_sq) = (&self.geometry, self.center, self.radius_sq);
        self.cells.as_mut()?.find(|&index| {
            let c = geometry.cell_center(index);
            let (dx, dy) = (c[0] - center[0], c[1] - center[1]);
            dx * dx + dy * dy <= radius_sq
        })
    }
}
