use crate::error::GridMapError;
use crate::geometry::{GridGeometry, Index, Region, SignedRegion, Size};

/// What a sliding window does at the map's edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum EdgePolicy {
    /// Only windows entirely inside the map. When `(N − n)` is not a multiple of the
    /// step, the last `(N − n) mod step` rows/columns are covered by no window.
    #[default]
    Inside,
    /// Windows that overlap the edge are cut to their part inside the map (smaller
    /// windows at the edges). Every cell is covered.
    Crop,
    /// Windows keep their full size and reach beyond the map; cells outside read as
    /// NaN (unknown). Every cell is covered.
    Pad,
}

/// Window size, step and edge policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct WindowSpec {
    pub size: Size,
    pub step: usize,
    pub edge: EdgePolicy,
}

impl WindowSpec {
    pub fn square(n: usize, step: usize, edge: EdgePolicy) -> Self {
        Self {
            size: Size::square(n),
            step,
            edge,
        }
    }
}

/// One window position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Window {
    /// Position in the window lattice: the window starts at cell `lattice · step`.
    pub lattice: (i64, i64),
    /// The window's cells (beyond the map only with [`EdgePolicy::Pad`]).
    pub cells: SignedRegion,
    /// The part of `cells` inside the map.
    pub inside: Region,
    /// Where `inside` starts within `cells`.
    pub offset: Index,
}

impl Window {
    /// True when the whole window lies inside the map.
    pub fn is_complete(&self) -> bool {
        self.inside.size == self.cells.size
    }

    /// The cell at the window's centre (for even sizes, the cell just above and right of
    /// the geometric centre), as a signed index of the map.
    pub fn center_cell(&self) -> (i64, i64) {
        (
            self.cells.start_x + (self.cells.size.nx / 2) as i64,
            self.cells.start_y + (self.cells.size.ny / 2) as i64,
        )
    }
}

/// The range of lattice positions `k` (window start `k·step`) along one axis.
fn lattice_range(n_map: usize, n_win: usize, step: usize, edge: EdgePolicy) -> (i64, i64) {
    let (n_map, n_win, step) = (n_map as i64, n_win as i64, step as i64);
    match edge {
        // k·s + n ≤ N
        EdgePolicy::Inside if n_win > n_map => (0, -1),
        EdgePolicy::Inside => (0, (n_map - n_win) / step),
        // k·s > −n  and  k·s < N
        EdgePolicy::Crop | EdgePolicy::Pad => (-((n_win - 1) / step), (n_map - 1) / step),
    }
}

/// Window positions over a map, rows of increasing y, each in increasing x.
#[derive(Debug, Clone)]
pub struct SlidingWindows {
    geometry: GridGeometry,
    spec: WindowSpec,
    kx: (i64, i64),
    ky: (i64, i64),
    next: (i64, i64),
}

impl SlidingWindows {
    pub fn new(geometry: &GridGeometry, spec: WindowSpec) -> Result<Self, GridMapError> {
        if spec.step == 0 || spec.size.is_empty() {
            return Err(GridMapError::InvalidArgument(format!(
                "sliding window needs a size of at least 1×1 and a step ≥ 1, got {}×{} step {}",
                spec.size.nx, spec.size.ny, spec.step
            )));
        }
        let size = geometry.size();
        let kx = lattice_range(size.nx, spec.size.nx, spec.step, spec.edge);
        let ky = lattice_range(size.ny, spec.size.ny, spec.step, spec.edge);
        Ok(Self {
            geometry: *geometry,
            spec,
            kx,
            ky,
            next: (kx.0, ky.0),
        })
    }

    /// Number of windows along x and y.
    pub fn grid_size(&self) -> (usize, usize) {
        let count = |(a, b): (i64, i64)| (b - a + 1).max(0) as usize;
        (count(self.kx), count(self.ky))
    }

    fn window_at(&self, k: (i64, i64)) -> Option<Window> {
        let s = self.spec.step as i64;
        let full = SignedRegion {
            start_x: k.0 * s,
            start_y: k.1 * s,
            size: self.spec.size,
        };
        let clipped = self.geometry.clip(full)?;
        let (cells, offset) = match self.spec.edge {
            EdgePolicy::Crop => (
                SignedRegion {
                    start_x: clipped.region.start.ix as i64,
                    start_y: clipped.region.start.iy as i64,
                    size: clipped.region.size,
                },
                Index::new(0, 0),
            ),
            EdgePolicy::Inside | EdgePolicy::Pad => (full, clipped.offset),
        };
        Some(Window {
            lattice: k,
            cells,
            inside: clipped.region,
            offset,
        })
    }
}

impl Iterator for SlidingWindows {
    type Item = Window;

    fn next(&mut self) -> Option<Window> {
        while self.next.1 <= self.ky.1 && self.kx.0 <= self.kx.1 {
            let k = self.next;
            self.next = if k.0 < self.kx.1 {
                (k.0 + 1, k.1)
            } else {
                (self.kx.0, k.1 + 1)
            };
            if let Some(w) = self.window_at(k) {
                return Some(w);
            }
        }
        None
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let (nx, ny) = self.grid_size();
        let done =
            (self.next.1 - self.ky.0).max(0) as usize * nx + (self.next.0 - self.kx.0) as usize;
        let left = (nx * ny).saturating_sub(done);
        (left, Some(left))
    }
}
