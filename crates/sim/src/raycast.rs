//! Ray casting against the ground surface and the obstacles.
//!
//! The ground is sampled once into a raster (height and class at every vertex) with
//! max-height levels over squares of 128, 16 and 4 cells; a ray skips, at the coarsest
//! level it can, every square it passes above, and elsewhere strides as far as the
//! ground's slope bound in its [`BLOCK`] × [`BLOCK`] block allows (at least a cell),
//! the hit refined linearly between the last two samples. Neighbouring rays from one
//! viewpoint can be cast as chains ([`Sight::cast_lanes_after`]): each begins its march
//! where the one before found the ground still beneath it ([`Clearance`]).

use rayon::prelude::*;

use crate::horizon::Horizon;
use crate::obstacles::{Primitive, Ray};
use crate::scene::Scene;

/// Cells per side of a max-height block.
pub const BLOCK: usize = 16;

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f64,
    pub point: [f64; 3],
    pub normal: [f64; 3],
    pub class: u16,
    /// Obstacle instance (0 for the ground).
    pub instance: u32,
    /// Index of the obstacle part hit (trunk 0, canopy 1, …); 0 for the ground.
    pub part: u16,
    /// Material index for ground hits, `None` for obstacles and water.
    pub material: Option<usize>,
}

/// The ground surface, sampled for fast ray casting.
#[derive(Clone, Debug)]
pub struct SurfaceRaster {
    origin: [f64; 2],
    resolution: f64,
    inv_resolution: f64,
    /// Vertices per side (cells + 1).
    nx: usize,
    ny: usize,
    vertices: Vertices,
    bx: usize,
    by: usize,
    /// Bound on the ground's gradient (rise per metre) inside each block: how fast a
    /// ray can close on the ground, so it can stride safely (sphere tracing on a
    /// height field).
    block_slope: Vec<f32>,
    /// The highest ground anywhere: a ray above it going up hits no ground.
    global_max: f64,
    /// The largest of the block slopes: a bound on the ground's gradient anywhere,
    /// for comparing the ground under two neighbouring rays ([`Clearance`]).
    max_slope: f64,
    /// Max-height levels, coarsest first: a ray high above the ground (a camera's
    /// far rows, a LiDAR's upper beams) skips 6.4 m at a time, one grazing rough
    /// ground 0.2 m at a time.
    levels: Vec<MaxLevel>,
}

/// Raster cells per side of the squares of each max-height level, coarsest first.
/// (Powers of two, so a square is found by a shift.)
pub(crate) const LEVEL_CELLS: [usize; 3] = [BLOCK * 8, BLOCK, 4];
const _: () = assert!(
    LEVEL_CELLS[0].is_power_of_two()
        && LEVEL_CELLS[1].is_power_of_two()
        && LEVEL_CELLS[2].is_power_of_two()
        && LEVEL_CELLS[1] == BLOCK
);

/// A grid of squares of `side` metres from `origin`, with an upper bound per square:
/// a max-height level (the highest ground in it, its cells' vertices and borders
/// included), or the blocks' slope bounds.
#[derive(Clone, Copy)]
pub(crate) struct Squares<'a> {
    pub origin: [f64; 2],
    pub side: f64,
    pub nx: usize,
    pub ny: usize,
    pub max: &'a [f32],
}

impl Squares<'_> {
    /// The bound of square (i, j).
    pub fn top(&self, i: usize, j: usize) -> f64 {
        self.max[j * self.nx + i] as f64
    }

    /// The corners of square (i, j).
    pub fn rect(&self, i: usize, j: usize) -> ([f64; 2], [f64; 2]) {
        let lo = [
            self.origin[0] + i as f64 * self.side,
            self.origin[1] + j as f64 * self.side,
        ];
        (lo, [lo[0] + self.side, lo[1] + self.side])
    }

    /// The square holding (x, y), if inside.
    pub fn index(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let u = (x - self.origin[0]) / self.side;
        let v = (y - self.origin[1]) / self.side;
        (u >= 0.0 && v >= 0.0 && (u as usize) < self.nx && (v as usize) < self.ny)
            .then_some((u as usize, v as usize))
    }

    /// The largest bound of any square meeting the rectangle lo–hi; `None` when the
    /// rectangle lies outside the grid (no ground there).
    pub fn max_over(&self, lo: [f64; 2], hi: [f64; 2]) -> Option<f64> {
        let first = |v: f64, o: f64| ((v - o) / self.side).floor().max(0.0);
        let last = |v: f64, o: f64, n: usize| ((v - o) / self.side).floor().min(n as f64 - 1.0);
        let (i0, i1) = (
            first(lo[0], self.origin[0]),
            last(hi[0], self.origin[0], self.nx),
        );
        let (j0, j1) = (
            first(lo[1], self.origin[1]),
            last(hi[1], self.origin[1], self.ny),
        );
        if i0 > i1 || j0 > j1 {
            return None;
        }
        let mut top = f32::NEG_INFINITY;
        for j in j0 as usize..=j1 as usize {
            let row = &self.max[j * self.nx..][i0 as usize..=i1 as usize];
            top = row.iter().copied().fold(top, f32::max);
        }
        Some(top as f64)
    }
}

/// Vertices per side of a [`Vertices`] tile.
const TILE: usize = 4;

/// 4 × 4 vertices: their heights in one cache line, their class and material codes
/// (class in the low 16 bits, material in the high 16, u16::MAX for water) in the
/// next; the pair is aligned so that the CPU's adjacent-line prefetch brings the codes
/// of a hit with the heights it was found in.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(128))]
struct Tile {
    height: [f32; TILE * TILE],
    code: [u32; TILE * TILE],
}

/// The raster's vertices, stored in 4 × 4 tiles instead of rows. Why: a ray's
/// successive samples and the four corners of a bilinear lookup are neighbours in both
/// directions; in rows, the two rows of a lookup lie a raster row (kilobytes) apart
/// and a ray heading across the rows touches two new cache lines at every step.
#[derive(Clone, Debug)]
struct Vertices {
    tiles_x: usize,
    tiles: Vec<Tile>,
}

impl Vertices {
    /// From row-major heights and codes, `nx` per row.
    fn from_rows(height: &[f32], code: &[u32], nx: usize, ny: usize) -> Self {
        let (tiles_x, tiles_y) = (nx.div_ceil(TILE), ny.div_ceil(TILE));
        let empty = Tile {
            height: [0.0; TILE * TILE],
            code: [0; TILE * TILE],
        };
        let mut v = Vertices {
            tiles_x,
            tiles: vec![empty; tiles_x * tiles_y],
        };
        for j in 0..ny {
            for i in 0..nx {
                let (tile, at) = v.locate(i, j);
                v.tiles[tile].height[at] = height[j * nx + i];
                v.tiles[tile].code[at] = code[j * nx + i];
            }
        }
        v
    }

    #[inline(always)]
    fn locate(&self, i: usize, j: usize) -> (usize, usize) {
        (
            (j / TILE) * self.tiles_x + i / TILE,
            (j % TILE) * TILE + i % TILE,
        )
    }

    #[inline(always)]
    fn height(&self, i: usize, j: usize) -> f32 {
        let (tile, at) = self.locate(i, j);
        self.tiles[tile].height[at]
    }

    #[inline(always)]
    fn code(&self, i: usize, j: usize) -> u32 {
        let (tile, at) = self.locate(i, j);
        self.tiles[tile].code[at]
    }
}

/// The highest vertex of every `cells` × `cells` square of the raster.
#[derive(Clone, Debug)]
struct MaxLevel {
    cells: usize,
    /// log2(cells): square index = cell index >> shift.
    shift: u32,
    nx: usize,
    ny: usize,
    max: Vec<f32>,
}

impl MaxLevel {
    /// From the vertex heights (a vertex bounds every square it is a corner of).
    fn from_vertices(height: &[f32], nx: usize, ny: usize, cells: usize) -> Self {
        let (bx, by) = ((nx - 1).div_ceil(cells), (ny - 1).div_ceil(cells));
        let mut max = vec![f32::NEG_INFINITY; bx * by];
        for j in 0..ny {
            for i in 0..nx {
                let v = height[j * nx + i];
                for (bi, bj) in [
                    (i / cells, j / cells),
                    (i.saturating_sub(1) / cells, j / cells),
                    (i / cells, j.saturating_sub(1) / cells),
                    (i.saturating_sub(1) / cells, j.saturating_sub(1) / cells),
                ] {
                    if bi < bx && bj < by {
                        let b = &mut max[bj * bx + bi];
                        *b = b.max(v);
                    }
                }
            }
        }
        MaxLevel {
            cells,
            shift: cells.trailing_zeros(),
            nx: bx,
            ny: by,
            max,
        }
    }

    /// A coarser level whose squares are `k` × `k` of this one's.
    fn coarser(&self, k: usize) -> Self {
        let (bx, by) = (self.nx.div_ceil(k), self.ny.div_ceil(k));
        let mut max = vec![f32::NEG_INFINITY; bx * by];
        for j in 0..self.ny {
            for i in 0..self.nx {
                let b = &mut max[(j / k) * bx + i / k];
                *b = b.max(self.max[j * self.nx + i]);
            }
        }
        MaxLevel {
            cells: self.cells * k,
            shift: (self.cells * k).trailing_zeros(),
            nx: bx,
            ny: by,
            max,
        }
    }
}

impl SurfaceRaster {
    /// Samples the scene's ground every `resolution` metres over its extent.
    pub fn new(scene: &Scene, resolution: f64) -> Self {
        let e = scene.spec().extent;
        let nx = ((e.max[0] - e.min[0]) / resolution).ceil() as usize + 1;
        let ny = ((e.max[1] - e.min[1]) / resolution).ceil() as usize + 1;
        let rows: Vec<(Vec<f32>, Vec<u32>)> = (0..ny)
            .into_par_iter()
            .map(|j| {
                let mut h = Vec::with_capacity(nx);
                let mut code = Vec::with_capacity(nx);
                for i in 0..nx {
                    let p = [
                        e.min[0] + i as f64 * resolution,
                        e.min[1] + j as f64 * resolution,
                    ];
                    let s = scene.ground.surface(p);
                    h.push(s.height as f32);
                    let material = if s.water.is_some() {
                        u16::MAX
                    } else {
                        s.material as u16
                    };
                    code.push(s.class as u32 | (material as u32) << 16);
                }
                (h, code)
            })
            .collect();
        let mut height = Vec::with_capacity(nx * ny);
        let mut codes = Vec::with_capacity(nx * ny);
        for (h, c) in rows {
            height.extend(h);
            codes.extend(c);
        }
        let (bx, by) = ((nx - 1).div_ceil(BLOCK), (ny - 1).div_ceil(BLOCK));
        let mut block_slope = vec![0.0f32; bx * by];
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let h = |a: usize, b: usize| height[b * nx + a];
                let edge = [
                    (h(i + 1, j) - h(i, j)).abs(),
                    (h(i, j + 1) - h(i, j)).abs(),
                    (h(i + 1, j + 1) - h(i + 1, j)).abs(),
                    (h(i + 1, j + 1) - h(i, j + 1)).abs(),
                ]
                .into_iter()
                .fold(0.0f32, f32::max);
                // A bilinear cell's gradient is at most √2 × its steepest edge; 1.5 for margin.
                let g = 1.5 * edge / resolution as f32;
                let b = &mut block_slope[(j / BLOCK) * bx + i / BLOCK];
                *b = b.max(g);
            }
        }
        let fine = MaxLevel::from_vertices(&height, nx, ny, LEVEL_CELLS[2]);
        let mid = fine.coarser(LEVEL_CELLS[1] / LEVEL_CELLS[2]);
        let coarse = mid.coarser(LEVEL_CELLS[0] / LEVEL_CELLS[1]);
        let global_max = coarse.max.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
        let max_slope = block_slope.iter().copied().fold(0.0f32, f32::max) as f64;
        SurfaceRaster {
            origin: e.min,
            levels: vec![coarse, mid, fine],
            resolution,
            inv_resolution: 1.0 / resolution,
            nx,
            ny,
            vertices: Vertices::from_rows(&height, &codes, nx, ny),
            bx,
            by,
            global_max,
            max_slope,
            block_slope,
        }
    }

    /// The highest ground anywhere.
    pub(crate) fn global_max(&self) -> f64 {
        self.global_max
    }

    /// The max-height squares of `cells` × `cells` raster cells (one of
    /// [`LEVEL_CELLS`]), for bounds computed outside the march.
    pub(crate) fn squares(&self, cells: usize) -> Squares<'_> {
        let level = self
            .levels
            .iter()
            .find(|l| l.cells == cells)
            .expect("a max-height level of that size");
        Squares {
            origin: self.origin,
            side: cells as f64 * self.resolution,
            nx: level.nx,
            ny: level.ny,
            max: &level.max,
        }
    }

    /// A bound on the ground's gradient (rise per metre) over the rectangle lo–hi: the
    /// largest of its blocks' bounds (0 outside the raster, where there is no ground).
    pub(crate) fn slope_bound_over(&self, lo: [f64; 2], hi: [f64; 2]) -> f64 {
        let blocks = Squares {
            origin: self.origin,
            side: BLOCK as f64 * self.resolution,
            nx: self.bx,
            ny: self.by,
            max: &self.block_slope,
        };
        // The bounds are ≥ 0, and outside the raster there is no ground: 0.
        blocks.max_over(lo, hi).unwrap_or(0.0)
    }

    /// Whether [`cast`](Self::cast) would find ground, for a ray known to pass above
    /// all ground from `t_clear` on: the same march, stopped there (its later samples
    /// would all lie above the ground).
    pub(crate) fn hits_before(&self, ray: &Ray, t_max: f64, t_clear: f64) -> bool {
        let Some(mut march) = self.march(ray, t_max, 0.0) else {
            return false;
        };
        loop {
            if march.t >= t_clear {
                return false;
            }
            if let Some(result) = self.step(&mut march) {
                return result.is_some();
            }
        }
    }

    /// Vertices per side (x, y).
    pub fn vertex_counts(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Spacing of the vertices (m).
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Where vertex (i, j) lies (x, y).
    pub fn vertex_position(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + i as f64 * self.resolution,
            self.origin[1] + j as f64 * self.resolution,
        ]
    }

    /// The ground's height at vertex (i, j).
    pub fn vertex_height(&self, i: usize, j: usize) -> f64 {
        self.vertices.height(i, j) as f64
    }

    /// The cell under (x, y), as [`height_at`](Self::height_at) finds it: its lower
    /// corner's vertex and the point's place in it (each in [0, 1]); `None` outside.
    #[inline(always)]
    pub fn cell_at(&self, x: f64, y: f64) -> Option<(usize, usize, f64, f64)> {
        let u = (x - self.origin[0]) * self.inv_resolution;
        let v = (y - self.origin[1]) * self.inv_resolution;
        if !(u >= 0.0 && v >= 0.0 && u <= (self.nx - 1) as f64 && v <= (self.ny - 1) as f64) {
            return None;
        }
        let (i, j) = ((u as usize).min(self.nx - 2), (v as usize).min(self.ny - 2));
        Some((i, j, u - i as f64, v - j as f64))
    }

    /// Bilinear height; `None` outside the raster.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        self.bilinear(x, y)
    }

    /// [`height_at`](Self::height_at), always inlined: where a hit's normal takes four
    /// heights around it, the calls and their bounds checks were a sizeable share of
    /// a frame (`height_at` ≈ 16 % of a `forest` recording's perf samples).
    #[inline(always)]
    fn bilinear(&self, x: f64, y: f64) -> Option<f64> {
        let (i, j, fu, fv) = self.cell_at(x, y)?;
        let at = |a: usize, b: usize| self.vertices.height(a, b) as f64;
        Some(
            (at(i, j) * (1.0 - fu) + at(i + 1, j) * fu) * (1.0 - fv)
                + (at(i, j + 1) * (1.0 - fu) + at(i + 1, j + 1) * fu) * fv,
        )
    }

    /// Class and material (u16::MAX: water) of the vertex nearest to (x, y).
    fn surface_of(&self, x: f64, y: f64) -> (u16, u16) {
        // `+ 0.5` then truncation rounds (negative values saturate to 0, as `round`
        // then `as usize` did) without a call into libm's `round`.
        let i = (((x - self.origin[0]) * self.inv_resolution + 0.5) as usize).min(self.nx - 1);
        let j = (((y - self.origin[1]) * self.inv_resolution + 0.5) as usize).min(self.ny - 1);
        let code = self.vertices.code(i, j);
        (code as u16, (code >> 16) as u16)
    }

    /// First ground hit along the ray within `t_max`.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let mut march = self.march(ray, t_max, 0.0)?;
        loop {
            if let Some(result) = self.step(&mut march) {
                return result;
            }
        }
    }

    /// [`cast`](Self::cast) of `N` rays at once, with the same results. Why: a march
    /// is a chain of dependent steps (each waits on the last one's loads and
    /// comparisons, ≈ 100 cycles a step); independent chains interleaved keep the
    /// core busy while each waits. Lanes not `active` are not marched and give `None`.
    pub fn cast_lanes<const N: usize>(
        &self,
        rays: &[Ray; N],
        active: [bool; N],
        t_max: f64,
    ) -> [Option<Hit>; N] {
        self.trace_lanes(rays, active, [0.0; N], t_max)
            .map(|(hit, _)| hit)
    }

    /// [`cast_lanes`](Self::cast_lanes), each lane's march begun at ray length
    /// `starts[k]` (where the ray is known to lie above all ground: a [`Clearance`]),
    /// and reporting with each result how far along the ray the march found it above
    /// the ground (0 for a lane not marched).
    pub(crate) fn trace_lanes<const N: usize>(
        &self,
        rays: &[Ray; N],
        active: [bool; N],
        starts: [f64; N],
        t_max: f64,
    ) -> [(Option<Hit>, f64); N] {
        let mut out = [(None, 0.0); N];
        let mut lanes: [Option<March>; N] = std::array::from_fn(|k| {
            if active[k] {
                let march = self.march(&rays[k], t_max, starts[k]);
                if march.is_none() {
                    // Past its start the ray leaves the raster or its length: it lies
                    // above the ground wherever there is ground under it.
                    out[k].1 = self.raster_exit(&rays[k]).min(t_max);
                }
                march
            } else {
                None
            }
        });
        while lanes.iter().any(Option::is_some) {
            for (lane, out) in lanes.iter_mut().zip(&mut out) {
                if let Some(march) = lane {
                    if let Some(result) = self.step(march) {
                        *out = (result, march.above);
                        *lane = None;
                    }
                }
            }
        }
        // A clearance compares the ground under two tracks from the viewpoint on;
        // from a viewpoint off the raster there is none to compare near it.
        for (ray, out) in rays.iter().zip(&mut out) {
            if !self.over_raster(ray.origin) {
                out.1 = 0.0;
            }
        }
        out
    }

    /// Where a ray along `dir` from the viewpoint of `prev` can begin its march: the
    /// ray length up to which it surely lies above the ground, or 0.
    ///
    /// Why it holds: at horizontal distance s the two rays' tracks lie at most
    /// s·|a − b| apart (a, b their unit horizontal directions), so the ground under
    /// this one is at most `max_slope`·s·|a − b| higher than under `prev`; if this ray
    /// descends more gently (or climbs more steeply) than `prev` by at least that much
    /// per metre, it is above `prev` by more than the ground can differ, wherever
    /// `prev` was above the ground. (The image row below, the beam below in a LiDAR
    /// column: nearly the same azimuth, a steeper descent; the march then skips the
    /// stretch the neighbour already crossed.)
    pub(crate) fn start_after(&self, prev: &Clearance, dir: &[f64; 3]) -> f64 {
        let hp = (prev.dir[0] * prev.dir[0] + prev.dir[1] * prev.dir[1]).sqrt();
        let hn = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
        if hp < 1e-9 || hn < 1e-9 || prev.t <= 0.0 {
            return 0.0;
        }
        let chord = ((prev.dir[0] / hp - dir[0] / hn).powi(2)
            + (prev.dir[1] / hp - dir[1] / hn).powi(2))
        .sqrt();
        let gentler = dir[2] / hn - prev.dir[2] / hp;
        if gentler < self.max_slope * chord + CLEARANCE_MARGIN {
            return 0.0;
        }
        // The same horizontal distance along this ray, less a margin for rounding.
        (prev.t * hp / hn - CLEARANCE_MARGIN).max(0.0)
    }

    /// The raster's corners.
    fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let lo = self.origin;
        let hi = [
            lo[0] + (self.nx - 1) as f64 * self.resolution,
            lo[1] + (self.ny - 1) as f64 * self.resolution,
        ];
        (lo, hi)
    }

    fn over_raster(&self, p: [f64; 3]) -> bool {
        let (lo, hi) = self.bounds();
        (0..2).all(|k| p[k] >= lo[k] && p[k] <= hi[k])
    }

    /// The ray length at which the ray's track leaves the raster (0 if it never
    /// crosses it).
    fn raster_exit(&self, ray: &Ray) -> f64 {
        let (lo, hi) = self.bounds();
        match track_in_rect(ray, lo, hi) {
            Some((t0, t1)) if t0 <= t1 => t1,
            _ => 0.0,
        }
    }

    /// A march along `ray` clipped to the raster, begun no earlier than `start`;
    /// `None` if the ray misses it.
    #[inline(always)]
    fn march(&self, ray: &Ray, t_max: f64, start: f64) -> Option<March> {
        let (lo, hi) = self.bounds();
        let (t0, t1) = track_in_rect(ray, lo, hi)?;
        let t0 = greater(t0, start);
        let t1 = t1.min(t_max);
        if t0 >= t1 {
            return None;
        }
        // Divisions are hoisted out of the steps (reciprocals per ray, shifts per
        // level): they were most of a ray's cost.
        Some(March {
            ray: *ray,
            t: t0,
            t1,
            above: t0,
            prev: None,
            inv_dir: [recip(ray.dir[0]), recip(ray.dir[1])],
            inv_down: if ray.dir[2] < 0.0 {
                -1.0 / ray.dir[2]
            } else {
                f64::INFINITY
            },
            horizontal: (ray.dir[0] * ray.dir[0] + ray.dir[1] * ray.dir[1]).sqrt(),
        })
    }

    /// One step of a march, skipping squares that lie below the ray: `Some(result)`
    /// when the march is over (a hit, or `None`: no ground), `None` to go on.
    #[inline(always)]
    fn step(&self, m: &mut March) -> Option<Option<Hit>> {
        let (ray, t) = (&m.ray, m.t);
        if t > m.t1 {
            return Some(None);
        }
        let step = self.resolution;
        let inv_res = self.inv_resolution;
        let p = ray.at(t);
        if ray.dir[2] >= 0.0 && p[2] > self.global_max {
            return Some(None); // above all the ground and not coming down
        }
        let u = (p[0] - self.origin[0]) * inv_res;
        let v = (p[1] - self.origin[1]) * inv_res;
        if !(u >= 0.0 && v >= 0.0) {
            return Some(None); // left the raster (clipping rounds at its edge)
        }
        let (ui, vi) = (u as usize, v as usize);
        // Skip, at the coarsest level whose square lies below the ray, to where the
        // ray leaves that square or drops to its top.
        for level in &self.levels {
            let (bi, bj) = (ui >> level.shift, vi >> level.shift);
            if bi >= level.nx || bj >= level.ny {
                break;
            }
            let top = level.max[bj * level.nx + bi] as f64;
            if p[2] > top + 1e-6 {
                let t_exit = self.square_exit(ray, &m.inv_dir, t, bi, bj, level.cells);
                let t_drop = t + (p[2] - top) * m.inv_down;
                let next = greater(lesser(lesser(t_exit, m.t1), t_drop), t + 1e-9);
                if next > t + step {
                    m.prev = None;
                    m.t = next;
                    m.above = next;
                    return None;
                }
            }
        }
        let Some(g) = self.height_at(p[0], p[1]) else {
            return Some(None);
        };
        let f = p[2] - g;
        if f <= 0.0 {
            let t_hit = match m.prev {
                Some((tp, fp)) if fp > 0.0 => tp + (t - tp) * fp / (fp - f),
                _ => t,
            };
            let q = ray.at(t_hit);
            let (class, material) = self.surface_of(q[0], q[1]);
            let gz = self.height_at(q[0], q[1]).unwrap_or(q[2]);
            return Some(Some(Hit {
                t: t_hit,
                point: [q[0], q[1], gz],
                normal: self.normal_at(q[0], q[1]),
                class,
                instance: 0,
                part: 0,
                material: (material != u16::MAX).then_some(material as usize),
            }));
        }
        m.prev = Some((t, f));
        m.above = t;
        // Stride as far as the ground can rise to meet the ray (never past the block,
        // whose bound is local), at least a cell.
        let (bi, bj) = (ui / BLOCK, vi / BLOCK);
        let (slope, exit) = if bi < self.bx && bj < self.by {
            (
                self.block_slope[bj * self.bx + bi] as f64,
                self.square_exit(ray, &m.inv_dir, t, bi, bj, BLOCK) - t,
            )
        } else {
            (10.0, step)
        };
        let closing = slope * m.horizontal - ray.dir[2];
        let safe = if closing > 1e-12 {
            f / closing
        } else {
            f64::INFINITY
        };
        m.t = t + greater(lesser(safe, exit), step);
        None
    }

    /// Where the ray, at `t`, leaves square (bi, bj) of `cells` × `cells` raster cells
    /// (`inv_dir`: reciprocals of its horizontal direction).
    fn square_exit(
        &self,
        ray: &Ray,
        inv_dir: &[f64; 2],
        t: f64,
        bi: usize,
        bj: usize,
        cells: usize,
    ) -> f64 {
        let side = cells as f64 * self.resolution;
        let lo = [
            self.origin[0] + bi as f64 * side,
            self.origin[1] + bj as f64 * side,
        ];
        let mut exit = f64::INFINITY;
        for k in 0..2 {
            let d = ray.dir[k];
            if inv_dir[k].is_finite() {
                let edge = if d > 0.0 { lo[k] + side } else { lo[k] };
                exit = lesser(exit, (edge - ray.origin[k]) * inv_dir[k]);
            }
        }
        greater(exit, t) + 1e-9
    }

    /// Upward normal from the raster's central differences.
    pub fn normal_at(&self, x: f64, y: f64) -> [f64; 3] {
        let e = self.resolution;
        let h = |a: f64, b: f64| self.bilinear(a, b);
        let (Some(xp), Some(xm), Some(yp), Some(ym)) =
            (h(x + e, y), h(x - e, y), h(x, y + e), h(x, y - e))
        else {
            return [0.0, 0.0, 1.0];
        };
        let (gx, gy) = ((xp - xm) / (2.0 * e), (yp - ym) / (2.0 * e));
        let n = (gx * gx + gy * gy + 1.0).sqrt();
        [-gx / n, -gy / n, 1.0 / n]
    }
}

/// What a chained cast ([`Sight::cast_lanes_after`]) hands the next ray of its chain:
/// a ray's direction, and the ray length up to which its ground march found it above
/// the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clearance {
    dir: [f64; 3],
    t: f64,
}

/// Slack in [`SurfaceRaster::start_after`]'s comparison of descents (per metre) and in
/// the start it gives (m): far above the rounding of the arithmetic.
const CLEARANCE_MARGIN: f64 = 1e-6;

/// Rays whose ground marches [`cast_lanes`] interleaves, for the camera and the
/// LiDAR (8 measured faster than 2 and 4, by 2–4 % and 0–4 %).
pub const LANES: usize = 8;

/// A ray's march over the ground raster, between steps.
#[derive(Clone, Copy, Debug)]
struct March {
    ray: Ray,
    t: f64,
    t1: f64,
    /// How far along the ray it is known to lie above the ground: where the last skip
    /// landed or the last sample found it above.
    above: f64,
    /// (t, ray z − ground) at the last sample, to refine a hit between the two.
    prev: Option<(f64, f64)>,
    /// Reciprocals of the horizontal direction, and of the descent rate.
    inv_dir: [f64; 2],
    inv_down: f64,
    horizontal: f64,
}

/// A part in the obstacle grid, with what a hit reports and its bounding circle.
#[derive(Clone, Copy)]
struct GridPart<'a> {
    shape: &'a Primitive,
    class: u16,
    instance: u32,
    part: u16,
    center: [f64; 2],
    radius: f64,
    /// Its lowest and highest points.
    bottom: f64,
    top: f64,
    /// Listed in more than one cell: a ray walking the grid may meet it again.
    spans_cells: bool,
}

/// The parts spanning several cells that one ray has already tested (a canopy covers
/// up to a dozen cells; a ray crossing it would test it in each). Testing a part again
/// cannot change the answer: its hit, if any, is the same distance as before, and the
/// best hit only gets nearer, while intersections are strict in their upper limit. So
/// skipping repeats is exact; the last few are remembered, older ones merely retested.
struct Tested {
    ids: [u32; 8],
    next: usize,
}

impl Tested {
    fn new() -> Self {
        Self {
            ids: [u32::MAX; 8],
            next: 0,
        }
    }

    /// True if `id` was tested already; else remembers it.
    fn check(&mut self, id: u32) -> bool {
        if self.ids.contains(&id) {
            return true;
        }
        self.ids[self.next] = id;
        self.next = (self.next + 1) % self.ids.len();
        false
    }
}

/// Side of the cells of the obstacle grid (m).
const PART_CELL: f64 = 2.0;

/// Obstacle parts near a sensor, in a 2-D grid, for a scan's worth of rays: a ray
/// tests only the parts in the cells it crosses, nearest first, and stops once a hit
/// is nearer than the next cell.
pub struct NearbyParts<'a> {
    parts: Vec<GridPart<'a>>,
    origin: [f64; 2],
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
    /// The highest point of any part in each cell: a ray whose lowest point inside a
    /// cell is above it passes the cell untested. (A camera's sky rows walk dozens of
    /// cells under tree-top height: testing every part there was a third of a frame.)
    tops: Vec<f64>,
    /// The lowest point of any part in each cell: a ray whose highest point inside a
    /// cell is below it passes the cell untested (a camera's ground rows under the
    /// canopies of a wood).
    bottoms: Vec<f64>,
    /// The highest point of any gathered part: a rising ray above it hits nothing.
    ceiling: f64,
    /// The horizontal bounds of every gathered part: past them a ray meets nothing
    /// (a LiDAR's upper beams would otherwise walk empty cells out to 120 m, far beyond
    /// the world's edge).
    extent: ([f64; 2], [f64; 2]),
}

impl<'a> NearbyParts<'a> {
    /// Parts whose bounds come within `range` of `at` (horizontal).
    pub fn gather(scene: &'a Scene, at: [f64; 2], range: f64) -> Self {
        let origin = [at[0] - range, at[1] - range];
        let n = ((2.0 * range) / PART_CELL).ceil().max(1.0) as usize;
        let mut grid = NearbyParts {
            parts: Vec::new(),
            origin,
            nx: n,
            ny: n,
            cells: vec![Vec::new(); n * n],
            tops: vec![f64::NEG_INFINITY; n * n],
            bottoms: vec![f64::INFINITY; n * n],
            ceiling: f64::NEG_INFINITY,
            extent: ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        };
        for o in &scene.obstacles {
            for (part, p) in o.parts.iter().enumerate() {
                let (lo, hi, top) = p.bounds();
                let bottom = p.bottom();
                let to_cell = |v: f64, k: usize| ((v - origin[k]) / PART_CELL).floor();
                let (x0, x1) = (
                    to_cell(lo[0], 0).max(0.0),
                    to_cell(hi[0], 0).min(n as f64 - 1.0),
                );
                let (y0, y1) = (
                    to_cell(lo[1], 1).max(0.0),
                    to_cell(hi[1], 1).min(n as f64 - 1.0),
                );
                if x0 > x1 || y0 > y1 {
                    continue;
                }
                grid.ceiling = grid.ceiling.max(top);
                for k in 0..2 {
                    grid.extent.0[k] = grid.extent.0[k].min(lo[k]);
                    grid.extent.1[k] = grid.extent.1[k].max(hi[k]);
                }
                let id = grid.parts.len() as u32;
                let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
                let r = (hi[0] - lo[0]).hypot(hi[1] - lo[1]) / 2.0;
                grid.parts.push(GridPart {
                    shape: p,
                    class: o.class,
                    instance: o.instance,
                    part: part as u16,
                    center: c,
                    radius: r,
                    bottom,
                    top,
                    spans_cells: x0 < x1 || y0 < y1,
                });
                for cy in y0 as usize..=y1 as usize {
                    for cx in x0 as usize..=x1 as usize {
                        grid.cells[cy * n + cx].push(id);
                        grid.tops[cy * n + cx] = grid.tops[cy * n + cx].max(top);
                        grid.bottoms[cy * n + cx] = grid.bottoms[cy * n + cx].min(bottom);
                    }
                }
            }
        }
        grid
    }

    /// Tests the parts of `cell` that the ray, between heights `z_span` while inside
    /// the cell, could meet there. Why the heights: a ray under the canopies (a
    /// camera's ground rows in a wood) passes every canopy's circle; below a part's
    /// bottom it cannot meet the part in this cell, and a part spanning cells is then
    /// tested (and only then remembered as tested) in the cell where the ray reaches
    /// its heights — where its nearest hit, if any, lies.
    fn test_cell(
        &self,
        cell: usize,
        ray: &Ray,
        best: &mut Option<Hit>,
        t_max: f64,
        tested: &mut Tested,
        z_span: (f64, f64),
    ) {
        let h2 = ray.dir[0] * ray.dir[0] + ray.dir[1] * ray.dir[1];
        for &id in &self.cells[cell] {
            let GridPart {
                shape: p,
                class,
                instance,
                part,
                center: c,
                radius: r,
                bottom,
                top,
                spans_cells,
            } = self.parts[id as usize];
            if z_span.1 < bottom - 1e-9 || z_span.0 > top + 1e-9 {
                continue;
            }
            // Cheap reject: the ray's line passes farther than the bounding circle.
            let (ox, oy) = (c[0] - ray.origin[0], c[1] - ray.origin[1]);
            let cross = ox * ray.dir[1] - oy * ray.dir[0];
            if h2 > 1e-18 && cross * cross > r * r * h2 {
                continue;
            }
            if spans_cells && tested.check(id) {
                continue;
            }
            let limit = best.map_or(t_max, |b| b.t);
            if let Some((t, normal)) = p.intersect(ray, 1e-6, limit) {
                *best = Some(Hit {
                    t,
                    point: ray.at(t),
                    normal,
                    class,
                    instance,
                    part,
                    material: None,
                });
            }
        }
    }

    /// Where the ray's horizontal track leaves the parts' extent for good (−∞ if it
    /// never meets it, +∞ if it never leaves).
    fn leaves_extent(&self, ray: &Ray) -> f64 {
        let (lo, hi) = self.extent;
        match track_in_rect(ray, lo, hi) {
            Some((t0, t1)) if t0 <= t1 => t1,
            _ => f64::NEG_INFINITY,
        }
    }

    /// Nearest obstacle hit within `t_max`.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let u = (ray.origin[0] - self.origin[0]) / PART_CELL;
        let v = (ray.origin[1] - self.origin[1]) / PART_CELL;
        if u < 0.0 || v < 0.0 || u >= self.nx as f64 || v >= self.ny as f64 {
            return None; // rays start at the sensor, inside the grid
        }
        let (mut cx, mut cy) = (u as i64, v as i64);
        // Not `hypot`: a libm call, and a sizeable share of a whole camera frame.
        let horizontal = (ray.dir[0] * ray.dir[0] + ray.dir[1] * ray.dir[1]).sqrt();
        if horizontal < 1e-9 {
            let cell = cy as usize * self.nx + cx as usize;
            let ends = [ray.origin[2], ray.origin[2] + ray.dir[2] * t_max];
            let z_span = (lesser(ends[0], ends[1]), greater(ends[0], ends[1]));
            self.test_cell(cell, ray, &mut best, t_max, &mut Tested::new(), z_span);
            return best;
        }
        // Amanatides–Woo traversal in units of the 3-D ray parameter t.
        let (dx, dy) = (ray.dir[0], ray.dir[1]);
        let step_x = if dx > 0.0 { 1 } else { -1 };
        let step_y = if dy > 0.0 { 1 } else { -1 };
        let next_edge = |c: i64, s: i64, o: f64| self_edge(c, s) * PART_CELL + o;
        let mut t_x = if dx.abs() > 1e-15 {
            (next_edge(cx, step_x, self.origin[0]) - ray.origin[0]) / dx
        } else {
            f64::INFINITY
        };
        let mut t_y = if dy.abs() > 1e-15 {
            (next_edge(cy, step_y, self.origin[1]) - ray.origin[1]) / dy
        } else {
            f64::INFINITY
        };
        let (dt_x, dt_y) = (
            PART_CELL / dx.abs().max(1e-15),
            PART_CELL / dy.abs().max(1e-15),
        );
        // A rising ray is above every part once it passes the ceiling.
        let t_ceiling = if ray.dir[2] > 1e-12 {
            (self.ceiling - ray.origin[2]) / ray.dir[2]
        } else {
            f64::INFINITY
        };
        let t_stop = t_max.min(t_ceiling.max(0.0)).min(self.leaves_extent(ray));
        let mut t_in = 0.0;
        let mut tested = Tested::new();
        loop {
            let cell = cy as usize * self.nx + cx as usize;
            let t_next = lesser(t_x, t_y);
            // The ray is lowest where it enters the cell if rising, where it leaves
            // (or ends) if falling.
            let t_out = lesser(t_next, t_max);
            let (t_low, t_high) = if ray.dir[2] > 0.0 {
                (t_in, t_out)
            } else {
                (t_out, t_in)
            };
            let z_low = ray.origin[2] + ray.dir[2] * t_low;
            let z_high = ray.origin[2] + ray.dir[2] * t_high;
            if z_low <= self.tops[cell] + 1e-9 && z_high >= self.bottoms[cell] - 1e-9 {
                self.test_cell(cell, ray, &mut best, t_max, &mut tested, (z_low, z_high));
            }
            if best.is_some_and(|b| b.t <= t_next) || t_next > t_stop {
                return best;
            }
            t_in = t_next;
            if t_x < t_y {
                cx += step_x;
                t_x += dt_x;
            } else {
                cy += step_y;
                t_y += dt_y;
            }
            if cx < 0 || cy < 0 || cx >= self.nx as i64 || cy >= self.ny as i64 {
                return best;
            }
        }
    }
}

/// Where (t ≥ 0) the ray's horizontal track enters and leaves the rectangle lo–hi:
/// `(t0, t1)`, empty when t0 > t1; `None` when the track runs parallel to a side and
/// outside it.
fn track_in_rect(ray: &Ray, lo: [f64; 2], hi: [f64; 2]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..2 {
        let d = ray.dir[k];
        if d.abs() < 1e-15 {
            if ray.origin[k] < lo[k] || ray.origin[k] > hi[k] {
                return None;
            }
        } else {
            let (a, b) = ((lo[k] - ray.origin[k]) / d, (hi[k] - ray.origin[k]) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    Some((t0, t1))
}

/// The smaller of two numbers that are never NaN here. Why not `f64::min`: its NaN
/// rule costs four more instructions, in the chain every march step waits on (the
/// interleaved march's share of perf samples fell by ≈ 6 % without them).
#[inline(always)]
fn lesser(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// The larger of two numbers that are never NaN here (see [`lesser`]).
#[inline(always)]
fn greater(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// 1/d, or infinity for a direction component too small to cross a cell edge.
fn recip(d: f64) -> f64 {
    if d.abs() > 1e-15 {
        1.0 / d
    } else {
        f64::INFINITY
    }
}

/// Index of the cell edge a ray stepping by `s` from cell `c` crosses next.
fn self_edge(c: i64, s: i64) -> f64 {
    if s > 0 {
        (c + 1) as f64
    } else {
        c as f64
    }
}

/// Nearest hit of ground or obstacle. A ray going down meets the ground soon, so the
/// ground is cast first and bounds the obstacle search; a ray going up rarely meets
/// the ground at all, so obstacles go first.
pub fn cast(surface: &SurfaceRaster, parts: &NearbyParts, ray: &Ray, t_max: f64) -> Option<Hit> {
    cast_from(surface, parts, None, ray, t_max)
}

/// [`cast`] of `N` rays (neighbouring pixels, beams of a column), with the same
/// results: the falling rays' ground marches run interleaved
/// ([`SurfaceRaster::cast_lanes`]), the rest as in [`cast`].
pub fn cast_lanes<const N: usize>(
    surface: &SurfaceRaster,
    parts: &NearbyParts,
    rays: &[Ray; N],
    t_max: f64,
) -> [Option<Hit>; N] {
    cast_lanes_from(surface, parts, None, rays, &[None; N], t_max).map(|(hit, _)| hit)
}

/// [`cast`], where a rising ray the horizon clears skips the ground march (it would
/// find nothing).
fn cast_from(
    surface: &SurfaceRaster,
    parts: &NearbyParts,
    horizon: Option<&Horizon>,
    ray: &Ray,
    t_max: f64,
) -> Option<Hit> {
    if ray.dir[2] < 0.0 {
        let ground = surface.cast(ray, t_max);
        nearer(ground, parts.cast(ray, ground.map_or(t_max, |h| h.t)))
    } else {
        rising(surface, parts, horizon, ray, 0.0, t_max).0
    }
}

/// A rising ray's cast ([`cast_from`]'s): obstacles first, then the ground up to the
/// nearest of them, its march begun at `start`; with the ray's [`Clearance`] when the
/// ground was marched.
fn rising(
    surface: &SurfaceRaster,
    parts: &NearbyParts,
    horizon: Option<&Horizon>,
    ray: &Ray,
    start: f64,
    t_max: f64,
) -> (Option<Hit>, Option<Clearance>) {
    let obstacle = parts.cast(ray, t_max);
    if horizon.is_some_and(|h| h.clears(&ray.dir)) {
        return (obstacle, None);
    }
    let limit = obstacle.map_or(t_max, |h| h.t);
    let [(ground, clear)] = surface.trace_lanes(&[*ray], [true], [start], limit);
    let clearance = Clearance {
        dir: ray.dir,
        t: clear,
    };
    (nearer(ground, obstacle), Some(clearance))
}

/// [`cast_lanes`] with [`cast_from`]'s horizon; a ray with a [`Clearance`] from its
/// neighbour begins its ground march where that allows, and every ray whose ground
/// was marched reports its own.
fn cast_lanes_from<const N: usize>(
    surface: &SurfaceRaster,
    parts: &NearbyParts,
    horizon: Option<&Horizon>,
    rays: &[Ray; N],
    after: &[Option<Clearance>; N],
    t_max: f64,
) -> [(Option<Hit>, Option<Clearance>); N] {
    let falling = rays.each_ref().map(|r| r.dir[2] < 0.0);
    let starts: [f64; N] = std::array::from_fn(|k| match after[k] {
        Some(c) => surface.start_after(&c, &rays[k].dir),
        None => 0.0,
    });
    let ground = surface.trace_lanes(rays, falling, starts, t_max);
    std::array::from_fn(|k| {
        if falling[k] {
            let (hit, clear) = ground[k];
            let obstacle = parts.cast(&rays[k], hit.map_or(t_max, |h| h.t));
            let clearance = Clearance {
                dir: rays[k].dir,
                t: clear,
            };
            (nearer(hit, obstacle), Some(clearance))
        } else {
            rising(surface, parts, horizon, &rays[k], starts[k], t_max)
        }
    })
}

/// What a sensor sees from one place: the ground, the obstacles gathered around it, and
/// the [`Horizon`] there, which spares the rays that climb above all ground their
/// march. Rays cast through it must start at the viewpoint; the results are exactly
/// [`cast`]'s.
pub struct Sight<'a> {
    surface: &'a SurfaceRaster,
    parts: &'a NearbyParts<'a>,
    horizon: Horizon,
}

impl<'a> Sight<'a> {
    /// The view from `at`.
    pub fn new(surface: &'a SurfaceRaster, parts: &'a NearbyParts<'a>, at: [f64; 3]) -> Self {
        Sight {
            surface,
            parts,
            horizon: Horizon::around(surface, at),
        }
    }

    /// [`cast`] of a ray from the viewpoint.
    pub fn cast(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        debug_assert_eq!(ray.origin, self.horizon.viewpoint());
        cast_from(self.surface, self.parts, Some(&self.horizon), ray, t_max)
    }

    /// [`cast_lanes`] of rays from the viewpoint.
    pub fn cast_lanes<const N: usize>(&self, rays: &[Ray; N], t_max: f64) -> [Option<Hit>; N] {
        self.cast_lanes_after(rays, &[None; N], t_max)
            .map(|(hit, _)| hit)
    }

    /// [`cast_lanes`](Self::cast_lanes) of chains of rays: each ray given the
    /// [`Clearance`] of the ray before it in its chain (a pixel's neighbour one row
    /// down, a beam's neighbour one step lower) skips the ground that one found it
    /// above, and returns its own for the next. The hits are the ground's first under
    /// the ray, as the march from the viewpoint finds it, but marched from another
    /// start: they can differ from [`cast`]'s by the march's own sampling (by
    /// micrometres as a rule; rarely by more, where one march or the other steps over
    /// a ridge thinner than its stride — `tests/raycast.rs` measures both).
    pub fn cast_lanes_after<const N: usize>(
        &self,
        rays: &[Ray; N],
        after: &[Option<Clearance>; N],
        t_max: f64,
    ) -> [(Option<Hit>, Option<Clearance>); N] {
        debug_assert!(rays.iter().all(|r| r.origin == self.horizon.viewpoint()));
        let horizon = Some(&self.horizon);
        cast_lanes_from(self.surface, self.parts, horizon, rays, after, t_max)
    }
}

/// The nearer of a ground and an obstacle hit (the ground on a tie).
#[inline(always)]
fn nearer(ground: Option<Hit>, obstacle: Option<Hit>) -> Option<Hit> {
    match (ground, obstacle) {
        (Some(g), Some(o)) => Some(if g.t <= o.t { g } else { o }),
        (g, o) => g.or(o),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiled_vertices_hold_what_the_rows_held() {
        // Sides that are not multiples of the tile, so partial tiles are covered.
        let (nx, ny) = (11, 6);
        let height: Vec<f32> = (0..nx * ny).map(|k| k as f32 * 0.5 - 3.0).collect();
        let code: Vec<u32> = (0..nx * ny).map(|k| (k as u32) << 16 | 7).collect();
        let v = Vertices::from_rows(&height, &code, nx, ny);
        for j in 0..ny {
            for i in 0..nx {
                assert_eq!(v.height(i, j), height[j * nx + i], "height ({i}, {j})");
                assert_eq!(v.code(i, j), code[j * nx + i], "code ({i}, {j})");
            }
        }
        assert_eq!(std::mem::align_of::<Tile>(), 128);
    }
}
