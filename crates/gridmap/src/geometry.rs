//! Where cells are: resolution, size, origin, and the position ↔ index rule.

use crate::error::GridMapError;

/// Points closer than this (in cells) to a cell border are treated as lying on it.
///
/// Positions computed as `origin + k · resolution` carry rounding error of a few ulps;
/// without this tolerance a point computed to sit on a border could fall into either
/// neighbour depending on how it was computed. 1e-9 cells is far above f64 rounding
/// for any map below 10⁶ cells a side and far below any physical distance.
pub const BORDER_TOLERANCE_CELLS: f64 = 1e-9;

/// A cell index: `ix` counts cells along +x from the map's min-x edge, `iy` along +y
/// from its min-y edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Index {
    pub ix: usize,
    pub iy: usize,
}

impl Index {
    pub const fn new(ix: usize, iy: usize) -> Self {
        Self { ix, iy }
    }
}

/// A size in cells: `nx` along x (columns), `ny` along y (rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Size {
    pub nx: usize,
    pub ny: usize,
}

impl Size {
    pub const fn new(nx: usize, ny: usize) -> Self {
        Self { nx, ny }
    }

    pub const fn square(n: usize) -> Self {
        Self { nx: n, ny: n }
    }

    pub const fn cells(&self) -> usize {
        self.nx * self.ny
    }

    pub const fn is_empty(&self) -> bool {
        self.nx == 0 || self.ny == 0
    }
}

/// A rectangle of cells that lies inside its map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Region {
    pub start: Index,
    pub size: Size,
}

impl Region {
    pub const fn new(start: Index, size: Size) -> Self {
        Self { start, size }
    }

    /// One past the last index along each axis.
    pub const fn end(&self) -> Index {
        Index::new(self.start.ix + self.size.nx, self.start.iy + self.size.ny)
    }

    pub const fn contains(&self, index: Index) -> bool {
        index.ix >= self.start.ix
            && index.iy >= self.start.iy
            && index.ix < self.start.ix + self.size.nx
            && index.iy < self.start.iy + self.size.ny
    }

    /// Cells of the region, rows of increasing y, each row in increasing x.
    pub fn iter(&self) -> crate::iter::RegionIter {
        crate::iter::RegionIter::new(*self)
    }
}

/// A rectangle of cells that may reach beyond the map (negative or too large indices).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct SignedRegion {
    pub start_x: i64,
    pub start_y: i64,
    pub size: Size,
}

/// The part of a [`SignedRegion`] inside the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ClippedRegion {
    /// What was asked for.
    pub requested: SignedRegion,
    /// The cells of `requested` that are inside the map.
    pub region: Region,
    /// Where `region` starts inside `requested` (non-zero when clipped at the min edges).
    pub offset: Index,
}

impl ClippedRegion {
    /// True when part of the requested rectangle fell outside the map.
    pub fn was_clipped(&self) -> bool {
        self.region.size != self.requested.size
    }
}

/// Placement of a grid in its frame.
///
/// The grid covers `[origin.x, origin.x + nx·resolution) × [origin.y, origin.y + ny·resolution)`.
/// Cell `(ix, iy)` covers `[origin.x + ix·r, origin.x + (ix+1)·r) × [origin.y + iy·r, …)`:
/// intervals are half-open, so **a point on the border between two cells belongs to
/// the cell with the larger index**, and a point on the map's max-x or max-y edge is
/// outside the map. Points within [`BORDER_TOLERANCE_CELLS`] of a border count as on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridGeometry {
    resolution: f64,
    size: Size,
    origin: [f64; 2],
}

impl GridGeometry {
    /// A grid whose min corner (the outer corner of cell (0, 0)) is at `origin`.
    pub fn new(resolution: f64, size: Size, origin: [f64; 2]) -> Result<Self, GridMapError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GridMapError::InvalidGeometry(format!(
                "resolution must be a positive finite number of metres, got {resolution}"
            )));
        }
        if size.is_empty() {
            return Err(GridMapError::InvalidGeometry(format!(
                "size must be at least 1×1 cells, got {}×{}",
                size.nx, size.ny
            )));
        }
        if size.nx.checked_mul(size.ny).is_none_or(|c| c > (1 << 31)) {
            return Err(GridMapError::InvalidGeometry(format!(
                "size {}×{} cells is too large (at most 2³¹ cells)",
                size.nx, size.ny
            )));
        }
        if !(origin[0].is_finite() && origin[1].is_finite()) {
            return Err(GridMapError::InvalidGeometry(format!(
                "origin must be finite, got ({}, {})",
                origin[0], origin[1]
            )));
        }
        Ok(Self {
            resolution,
            size,
            origin,
        })
    }

    /// A grid of `length` metres centred on `center`, as grid_map's `setGeometry` makes it.
    ///
    /// The number of cells is `length / resolution` rounded to the nearest integer, so
    /// the actual length may differ from the one asked for by up to half a cell.
    pub fn from_center(
        center: [f64; 2],
        length: [f64; 2],
        resolution: f64,
    ) -> Result<Self, GridMapError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GridMapError::InvalidGeometry(format!(
                "resolution must be a positive finite number of metres, got {resolution}"
            )));
        }
        let cells = |l: f64, axis: &str| -> Result<usize, GridMapError> {
            let n = (l / resolution).round();
            if !(l.is_finite() && n >= 1.0 && n <= (1u64 << 31) as f64) {
                return Err(GridMapError::InvalidGeometry(format!(
                    "length along {axis} must give at least one cell at resolution {resolution}, got {l} m"
                )));
            }
            Ok(n as usize)
        };
        let size = Size::new(cells(length[0], "x")?, cells(length[1], "y")?);
        let origin = [
            center[0] - size.nx as f64 * resolution / 2.0,
            center[1] - size.ny as f64 * resolution / 2.0,
        ];
        Self::new(resolution, size, origin)
    }

    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    pub fn size(&self) -> Size {
        self.size
    }

    /// The min corner of the map (outer corner of cell (0, 0)).
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Side lengths in metres.
    pub fn length(&self) -> [f64; 2] {
        [
            self.size.nx as f64 * self.resolution,
            self.size.ny as f64 * self.resolution,
        ]
    }

    /// The centre of the map (grid_map's "position").
    pub fn center(&self) -> [f64; 2] {
        let l = self.length();
        [self.origin[0] + l[0] / 2.0, self.origin[1] + l[1] / 2.0]
    }

    /// The region of all cells.
    pub fn full_region(&self) -> Region {
        Region::new(Index::new(0, 0), self.size)
    }

    /// Row-major offset of a cell in a layer's data.
    pub fn linear(&self, index: Index) -> Option<usize> {
        (index.ix < self.size.nx && index.iy < self.size.ny)
            .then(|| index.iy * self.size.nx + index.ix)
    }

    /// The inverse of [`linear`](Self::linear).
    pub fn index_of_linear(&self, offset: usize) -> Option<Index> {
        (offset < self.size.cells())
            .then(|| Index::new(offset % self.size.nx, offset / self.size.nx))
    }

    pub fn contains_index(&self, index: Index) -> bool {
        index.ix < self.size.nx && index.iy < self.size.ny
    }

    /// Index of the cell containing `coordinate` along one axis, without bounds.
    fn axis_index(&self, coordinate: f64, axis: usize) -> i64 {
        let t = (coordinate - self.origin[axis]) / self.resolution;
        let nearest = t.round();
        let cell = if (t - nearest).abs() <= BORDER_TOLERANCE_CELLS {
            nearest
        } else {
            t.floor()
        };
        // Saturating float→int conversion: far-away points stay far away.
        cell as i64
    }

    /// Index of the cell containing `position`, possibly outside the map (negative or
    /// beyond the size). Non-finite positions give `None`.
    pub fn signed_index_of(&self, position: [f64; 2]) -> Option<(i64, i64)> {
        (position[0].is_finite() && position[1].is_finite()).then(|| {
            (
                self.axis_index(position[0], 0),
                self.axis_index(position[1], 1),
            )
        })
    }

    /// Index of the cell containing `position`, `None` when it is outside the map.
    pub fn index_of(&self, position: [f64; 2]) -> Option<Index> {
        let (x, y) = self.signed_index_of(position)?;
        self.index_from_signed(x, y)
    }

    /// Converts a signed index into an [`Index`] when it is inside the map.
    pub fn index_from_signed(&self, x: i64, y: i64) -> Option<Index> {
        let inside = x >= 0
            && y >= 0
            && (x as u64) < self.size.nx as u64
            && (y as u64) < self.size.ny as u64;
        inside.then(|| Index::new(x as usize, y as usize))
    }

    pub fn is_inside(&self, position: [f64; 2]) -> bool {
        self.index_of(position).is_some()
    }

    /// Centre of a cell in the map frame (the cell need not be inside the map).
    pub fn cell_center_signed(&self, x: i64, y: i64) -> [f64; 2] {
        [
            self.origin[0] + (x as f64 + 0.5) * self.resolution,
            self.origin[1] + (y as f64 + 0.5) * self.resolution,
        ]
    }

    /// Centre of a cell in the map frame.
    pub fn cell_center(&self, index: Index) -> [f64; 2] {
        self.cell_center_signed(index.ix as i64, index.iy as i64)
    }

    /// The min corner of a cell: the point that the border rule assigns to it.
    pub fn cell_min_corner(&self, index: Index) -> [f64; 2] {
        [
            self.origin[0] + index.ix as f64 * self.resolution,
            self.origin[1] + index.iy as f64 * self.resolution,
        ]
    }

    /// The part of `requested` inside the map, `None` when nothing is.
    pub fn clip(&self, requested: SignedRegion) -> Option<ClippedRegion> {
        let clip_axis = |start: i64, len: usize, n: usize| -> Option<(usize, usize, usize)> {
            let lo = start.max(0);
            let hi = start.saturating_add(len as i64).min(n as i64);
            (hi > lo).then(|| (lo as usize, (hi - lo) as usize, (lo - start) as usize))
        };
        let (x0, nx, ox) = clip_axis(requested.start_x, requested.size.nx, self.size.nx)?;
        let (y0, ny, oy) = clip_axis(requested.start_y, requested.size.ny, self.size.ny)?;
        Some(ClippedRegion {
            requested,
            region: Region::new(Index::new(x0, y0), Size::new(nx, ny)),
            offset: Index::new(ox, oy),
        })
    }

    /// The cells inside the map whose indices lie between the cells holding two corner
    /// positions (inclusive); `None` when that box misses the map or a corner is not finite.
    pub fn bounding_region(&self, lo: [f64; 2], hi: [f64; 2]) -> Option<Region> {
        let lo = self.signed_index_of(lo)?;
        let hi = self.signed_index_of(hi)?;
        let axis = |a: i64, b: i64, n: usize| -> Option<(usize, usize)> {
            let first = a.max(0);
            let last = b.min(n as i64 - 1);
            (last >= first).then(|| (first as usize, (last - first + 1) as usize))
        };
        let (x0, nx) = axis(lo.0, hi.0, self.size.nx)?;
        let (y0, ny) = axis(lo.1, hi.1, self.size.ny)?;
        Some(Region::new(Index::new(x0, y0), Size::new(nx, ny)))
    }

    /// The window of `length` metres (rounded to whole cells) centred on `center`,
    /// clipped to the map. `None` when the window misses the map or has no cells.
    ///
    /// When the window's min edge lies on a cell border the window is exactly the cells
    /// between its edges; otherwise it starts at the cell holding the point half a cell
    /// inside its min edge, so a window never shifts by more than half a cell.
    pub fn region_around(&self, center: [f64; 2], length: [f64; 2]) -> Option<ClippedRegion> {
        if !(length[0].is_finite() && length[1].is_finite()) || length[0] < 0.0 || length[1] < 0.0 {
            return None;
        }
        let r = self.resolution;
        let nx = (length[0] / r).round() as usize;
        let ny = (length[1] / r).round() as usize;
        if nx == 0 || ny == 0 {
            return None;
        }
        let probe = [
            center[0] - nx as f64 * r / 2.0 + r / 2.0,
            center[1] - ny as f64 * r / 2.0 + r / 2.0,
        ];
        let (sx, sy) = self.signed_index_of(probe)?;
        self.clip(SignedRegion {
            start_x: sx,
            start_y: sy,
            size: Size::new(nx, ny),
        })
    }

    /// The same grid moved by whole cells.
    pub(crate) fn shifted(&self, dx: i64, dy: i64) -> Self {
        Self {
            origin: [
                self.origin[0] + dx as f64 * self.resolution,
                self.origin[1] + dy as f64 * self.resolution,
            ],
            ..*self
        }
    }

    /// The geometry of a sub-map covering `region` of this grid.
    pub fn sub_geometry(&self, region: Region) -> Self {
        Self {
            resolution: self.resolution,
            size: region.size,
            origin: self.cell_min_corner(region.start),
        }
    }

    /// Cells between two positions along each axis, rounded to the nearest whole cell.
    pub fn cells_between(&self, from: [f64; 2], to: [f64; 2]) -> (i64, i64) {
        (
            ((to[0] - from[0]) / self.resolution).round() as i64,
            ((to[1] - from[1]) / self.resolution).round() as i64,
        )
    }
}
