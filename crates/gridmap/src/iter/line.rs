use crate::geometry::{GridGeometry, Index};

/// Cells on the Bresenham line between two cells (both ends included), skipping the
/// cells that fall outside the map. Ends may lie outside the map.
#[derive(Debug, Clone)]
pub struct LineIter {
    geometry: GridGeometry,
    current: (i64, i64),
    end: (i64, i64),
    delta: (i64, i64),
    step: (i64, i64),
    error: i64,
    done: bool,
}

impl LineIter {
    /// A line between two signed cell indices.
    pub fn between_indices(geometry: &GridGeometry, from: (i64, i64), to: (i64, i64)) -> Self {
        let delta = ((to.0 - from.0).abs(), -(to.1 - from.1).abs());
        Self {
            geometry: *geometry,
            current: from,
            end: to,
            delta,
            step: ((to.0 - from.0).signum(), (to.1 - from.1).signum()),
            error: delta.0 + delta.1,
            done: false,
        }
    }

    /// A line between the cells holding two positions (empty if either is not finite).
    pub fn between_positions(geometry: &GridGeometry, from: [f64; 2], to: [f64; 2]) -> Self {
        match (geometry.signed_index_of(from), geometry.signed_index_of(to)) {
            (Some(a), Some(b)) => Self::between_indices(geometry, a, b),
            _ => {
                let mut it = Self::between_indices(geometry, (0, 0), (0, 0));
                it.done = true;
                it
            }
        }
    }

    fn advance(&mut self) -> Option<(i64, i64)> {
        if self.done {
            return None;
        }
        let here = self.current;
        if here == self.end {
            self.done = true;
            return Some(here);
        }
        let e2 = 2 * self.error;
        if e2 >= self.delta.1 {
            self.error += self.delta.1;
            self.current.0 += self.step.0;
        }
        if e2 <= self.delta.0 {
            self.error += self.delta.0;
            self.current.1 += self.step.1;
        }
        Some(here)
    }
}

impl Iterator for LineIter {
    type Item = Index;

    fn next(&mut self) -> Option<Index> {
        while let Some((x, y)) = self.advance() {
            if let Some(index) = self.geometry.index_from_signed(x, y) {
                return Some(index);
            }
        }
        None
    }
}
