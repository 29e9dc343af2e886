use crate::geometry::{Index, Region};

/// Cells of a region, rows of increasing y, each row in increasing x (memory order).
#[derive(Debug, Clone)]
pub struct RegionIter {
    region: Region,
    next: Option<Index>,
}

impl RegionIter {
    pub fn new(region: Region) -> Self {
        let next = (!region.size.is_empty()).then_some(region.start);
        Self { region, next }
    }
}

impl Iterator for RegionIter {
    type Item = Index;

    fn next(&mut self) -> Option<Index> {
        let current = self.next?;
        let end = self.region.end();
        self.next = if current.ix + 1 < end.ix {
            Some(Index::new(current.ix + 1, current.iy))
        } else if current.iy + 1 < end.iy {
            Some(Index::new(self.region.start.ix, current.iy + 1))
        } else {
            None
        };
        Some(current)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = match self.next {
            None => 0,
            Some(c) => {
                let end = self.region.end();
                (end.ix - c.ix) + (end.iy - c.iy - 1) * self.region.size.nx
            }
        };
        (n, Some(n))
    }
}

impl ExactSizeIterator for RegionIter {}
