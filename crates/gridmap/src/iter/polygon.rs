use crate::geometry::{GridGeometry, Index};

use super::RegionIter;

/// The signed area of a polygon (shoelace; positive counter-clockwise, the last edge
/// closing back to the first vertex).
pub fn polygon_area(vertices: &[[f64; 2]]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Cells whose centre lies inside a polygon (even-odd rule; vertices in the map frame,
/// in either winding order, the last edge closing back to the first vertex).
#[derive(Debug, Clone)]
pub struct PolygonIter {
    geometry: GridGeometry,
    vertices: Vec<[f64; 2]>,
    cells: Option<RegionIter>,
}

impl PolygonIter {
    pub fn new(geometry: &GridGeometry, vertices: &[[f64; 2]]) -> Self {
        let finite = vertices
            .iter()
            .all(|v| v[0].is_finite() && v[1].is_finite());
        let cells = (finite && vertices.len() >= 3)
            .then(|| {
                let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
                for v in vertices {
                    for a in 0..2 {
                        lo[a] = lo[a].min(v[a]);
                        hi[a] = hi[a].max(v[a]);
                    }
                }
                geometry.bounding_region(lo, hi)
            })
            .flatten()
            .map(|r| r.iter());
        Self {
            geometry: *geometry,
            vertices: vertices.to_vec(),
            cells,
        }
    }
}

/// Crossing-number test: a ray towards +x crosses the boundary an odd number of times.
pub(crate) fn point_in_polygon(p: [f64; 2], vertices: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let mut j = vertices.len() - 1;
    for i in 0..vertices.len() {
        let (a, b) = (vertices[i], vertices[j]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

impl Iterator for PolygonIter {
    type Item = Index;

    fn next(&mut self) -> Option<Index> {
        let (geometry, vertices) = (&self.geometry, &self.vertices);
        self.cells
            .as_mut()?
            .find(|&index| point_in_polygon(geometry.cell_center(index), vertices))
    }
}
