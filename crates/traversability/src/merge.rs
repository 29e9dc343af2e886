//! The max-merge of every window's kernel-spread score, kept between updates and
//! recomputed only where it can have changed.
//!
//! Why: merging all ≈ 58 000 windows of a 50 m map touches 15 M cells, 4–5 ms on two
//! cores, while a scan changes the scores of a few hundred windows. Two cases:
//! * a window's score rose, or it is new (cells new to the map start at `-∞`: only new
//!   windows reach them): the max is monotone, so merging the new score into the
//!   cells gives what a full merge gives;
//! * a window's score fell, or it lost its score or left the lattice: the cells under
//!   it are recomputed from every window over them, in square tiles.
//!
//! The max is order-free, so either way the values are a full merge's, bit for bit.

use rayon::prelude::*;

use std::ops::Range;

use crate::lattice::{Bounds, Lattice};

/// Cells per side of a tile, the unit of recomputation: small enough that a scan's
/// change stays local, large enough that a full merge loses little to clipping.
const TILE: usize = 16;

/// How windows lie on the map: n × n cells, window `(wx, wy)`'s min cell at
/// `(wx · step − offset.0, wy · step − offset.1)` (`offset`: the global index of the
/// map's min cell).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub offset: (i64, i64),
    pub nx: usize,
    pub ny: usize,
    pub window: usize,
    pub step: usize,
}

impl Placement {
    /// Map-local min cell of window `(wx, wy)`.
    fn min_cell(&self, wx: i64, wy: i64) -> (i64, i64) {
        let s = self.step as i64;
        (wx * s - self.offset.0, wy * s - self.offset.1)
    }
}

/// The tiles of a map to recompute.
pub struct DirtyTiles {
    at: Placement,
    tx: usize,
    flags: Vec<bool>,
    all: bool,
    /// Windows `(wx, wy)` whose score only rose: merged into the cells as they are.
    raised: Vec<(i64, i64)>,
}

impl DirtyTiles {
    fn new(at: Placement, all: bool) -> Self {
        let tx = at.nx.div_ceil(TILE);
        DirtyTiles {
            at,
            tx,
            flags: vec![all; tx * at.ny.div_ceil(TILE)],
            all,
            raised: Vec::new(),
        }
    }

    /// Window `(wx, wy)` now merges `now` where it merged `before` (`-∞` or NaN:
    /// nothing).
    pub fn score_changed(&mut self, wx: i64, wy: i64, before: f32, now: f32) {
        let merges = |v: f32| v > f32::NEG_INFINITY;
        if !merges(before) {
            if merges(now) && !self.all {
                self.raised.push((wx, wy));
            }
        } else if merges(now) && now >= before {
            if !self.all {
                self.raised.push((wx, wy));
            }
        } else {
            self.mark_windows(wx..wx + 1, wy);
        }
    }

    /// Marks the cells of windows `wx` of lattice row `wy`.
    pub fn mark_windows(&mut self, wx: Range<i64>, wy: i64) {
        if wx.is_empty() {
            return;
        }
        let n = self.at.window as i64;
        let (x0, y0) = self.at.min_cell(wx.start, wy);
        let x1 = self.at.min_cell(wx.end - 1, wy).0 + n;
        self.mark_cells(x0, y0, x1, y0 + n);
    }

    /// Marks the cells of the windows of `before` that `now` no longer holds: their
    /// scores leave the cells still in the map.
    pub fn mark_left(&mut self, before: Bounds, now: Bounds) {
        for wy in before.y0..before.y0 + before.h as i64 {
            let row = before.x0..before.x0 + before.w as i64;
            if (now.y0..now.y0 + now.h as i64).contains(&wy) {
                self.mark_windows(row.start..row.end.min(now.x0), wy);
                self.mark_windows(row.start.max(now.x0 + now.w as i64)..row.end, wy);
            } else {
                self.mark_windows(row, wy);
            }
        }
    }

    /// Marks the tiles holding a cell of `[x0, x1) × [y0, y1)` (map-local; the part
    /// outside the map is ignored).
    pub fn mark_cells(&mut self, x0: i64, y0: i64, x1: i64, y1: i64) {
        let clip = |v: i64, n: usize| v.clamp(0, n as i64) as usize;
        let (x0, x1) = (clip(x0, self.at.nx), clip(x1, self.at.nx));
        let (y0, y1) = (clip(y0, self.at.ny), clip(y1, self.at.ny));
        if x0 >= x1 || y0 >= y1 {
            return;
        }
        for ty in y0 / TILE..=(y1 - 1) / TILE {
            self.flags[ty * self.tx + x0 / TILE..=ty * self.tx + (x1 - 1) / TILE].fill(true);
        }
    }

    pub fn count(&self) -> usize {
        self.flags.iter().filter(|&&f| f).count()
    }
}

/// The merged layer of the previous update (`-∞` where no window reaches).
#[derive(Default)]
pub struct MergedLayer {
    placement: Option<Placement>,
    values: Vec<f32>,
    /// The previous placement's buffer, reused when the map moves.
    spare: Vec<f32>,
}

impl MergedLayer {
    /// Forgets the values: the next update merges every window.
    pub fn reset(&mut self) {
        self.placement = None;
    }

    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Moves the values to the map placed `at`, keeping the cells both placements
    /// share (the others start at `-∞`), and returns the tiles to recompute so far:
    /// none, or all of them after a reset or a change of size or of window lattice.
    pub fn follow(&mut self, at: Placement) -> DirtyTiles {
        let (offset, nx, ny) = (at.offset, at.nx, at.ny);
        let previous = self.placement.replace(at);
        let same_grid =
            |p: &Placement| (p.nx, p.ny, p.window, p.step) == (nx, ny, at.window, at.step);
        let Some(p) = previous.filter(same_grid) else {
            self.values.clear();
            self.values.resize(nx * ny, f32::NEG_INFINITY);
            return DirtyTiles::new(at, true);
        };
        let dirty = DirtyTiles::new(at, false);
        let (dx, dy) = (offset.0 - p.offset.0, offset.1 - p.offset.1);
        if (dx, dy) == (0, 0) {
            return dirty;
        }
        // Local cell (ix, iy) now was (ix + dx, iy + dy) before.
        let (lo_x, hi_x) = (
            (-dx).clamp(0, nx as i64),
            (nx as i64 - dx).clamp(0, nx as i64),
        );
        let (lo_y, hi_y) = (
            (-dy).clamp(0, ny as i64),
            (ny as i64 - dy).clamp(0, ny as i64),
        );
        let mut next_values = std::mem::take(&mut self.spare);
        next_values.clear();
        next_values.resize(nx * ny, f32::NEG_INFINITY);
        if lo_x < hi_x {
            let len = (hi_x - lo_x) as usize;
            for iy in lo_y..hi_y {
                let to = iy as usize * nx + lo_x as usize;
                let from = ((iy + dy) as usize) * nx + (lo_x + dx) as usize;
                next_values[to..to + len].copy_from_slice(&self.values[from..from + len]);
            }
        }
        self.spare = std::mem::replace(&mut self.values, next_values);
        dirty
    }

    /// Recomputes the `dirty` tiles from the scores the lattice's windows merge
    /// (`lattice.merged`), each window spread with `kernel` (n × n, row-major) over
    /// its cells, then merges the raised windows into the cells as they are.
    pub fn recompute(&mut self, dirty: &DirtyTiles, lattice: &Lattice, kernel: &[f32]) {
        let Placement {
            offset,
            nx,
            ny,
            window: n,
            step,
        } = dirty.at;
        debug_assert_eq!(self.values.len(), nx * ny);
        debug_assert_eq!(kernel.len(), n * n);
        let s = step as i64;
        // Lattice indices `k` whose window's first cell `(origin + k) · s − off` lies in
        // `(lo − n, hi)`, i.e. whose cells meet `[lo, hi)`.
        let meeting = |lo: usize, hi: usize, origin: i64, off: i64, len: usize| {
            let ceil_div = |a: i64| -(-a).div_euclid(s);
            let first = ceil_div(lo as i64 - n as i64 + 1 + off) - origin;
            let end = ceil_div(hi as i64 + off) - origin;
            (first.clamp(0, len as i64) as usize)..(end.clamp(0, len as i64) as usize)
        };
        self.values
            .par_chunks_mut(TILE * nx)
            .enumerate()
            .for_each(|(ty, band)| {
                let (y0, y1) = (ty * TILE, (ty * TILE + TILE).min(ny));
                for tx in 0..dirty.tx {
                    if !dirty.flags[ty * dirty.tx + tx] {
                        continue;
                    }
                    let (x0, x1) = (tx * TILE, (tx * TILE + TILE).min(nx));
                    for row in band.chunks_exact_mut(nx) {
                        row[x0..x1].fill(f32::NEG_INFINITY);
                    }
                    let cols = meeting(x0, x1, lattice.x0, offset.0, lattice.w);
                    for row_w in meeting(y0, y1, lattice.y0, offset.1, lattice.h) {
                        let iy = ((lattice.y0 + row_w as i64) * s - offset.1) as usize;
                        let scores = &lattice.merged[row_w * lattice.w..(row_w + 1) * lattice.w];
                        for col in cols.clone() {
                            let sc = scores[col];
                            if sc == f32::NEG_INFINITY {
                                continue;
                            }
                            let ix = ((lattice.x0 + col as i64) * s - offset.0) as usize;
                            let clip = Clip {
                                x: x0..x1,
                                y: y0..y1,
                            };
                            spread(band, nx, &clip, sc, kernel, n, (ix, iy));
                        }
                    }
                }
            });
        let whole = Clip { x: 0..nx, y: 0..ny };
        for &(wx, wy) in &dirty.raised {
            let sc = lattice.merged[lattice.index(wx, wy)];
            let (ix, iy) = dirty.at.min_cell(wx, wy);
            spread(
                &mut self.values,
                nx,
                &whole,
                sc,
                kernel,
                n,
                (ix as usize, iy as usize),
            );
        }
    }
}

/// The map cells an update may write: columns `x`, rows `y`.
struct Clip {
    x: Range<usize>,
    y: Range<usize>,
}

/// Max-merges `score · kernel` of the window whose min cell is `(ix, iy)` into the cells
/// of `rows` (`nx` a row, its first row map row `clip.y.start`) that `clip` holds.
fn spread(
    rows: &mut [f32],
    nx: usize,
    clip: &Clip,
    score: f32,
    kernel: &[f32],
    n: usize,
    (ix, iy): (usize, usize),
) {
    let (x0, x1) = (ix.max(clip.x.start), (ix + n).min(clip.x.end));
    for y in iy.max(clip.y.start)..(iy + n).min(clip.y.end) {
        let k = &kernel[(y - iy) * n + x0 - ix..(y - iy) * n + x1 - ix];
        let row = (y - clip.y.start) * nx;
        for (d, k) in rows[row + x0..row + x1].iter_mut().zip(k) {
            *d = d.max(score * k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::centre_kernel;

    const N: usize = 16;
    const S: usize = 2;

    /// The lattice of windows inside a map placed at `offset` (as the layer builds it).
    fn lattice_at(before: Lattice, offset: (i64, i64), nx: usize, ny: usize) -> Lattice {
        let (n, s) = (N as i64, S as i64);
        let first = |o: i64| o.div_euclid(s) + i64::from(o.rem_euclid(s) != 0);
        let last = |o: i64, len: usize| (o + len as i64 - n).div_euclid(s);
        before.moved_to(
            first(offset.0),
            first(offset.1),
            last(offset.0, nx),
            last(offset.1, ny),
            1,
        )
    }

    /// Every window's score spread over its cells and max-merged, cell by cell.
    fn merge_everything(lattice: &Lattice, kernel: &[f32], at: Placement) -> Vec<f32> {
        let mut out = vec![f32::NEG_INFINITY; at.nx * at.ny];
        for i in 0..lattice.len() {
            let (wx, wy) = lattice.position(i);
            let (ix, iy) = at.min_cell(wx, wy);
            for y in 0..N {
                for x in 0..N {
                    let c = (iy as usize + y) * at.nx + ix as usize + x;
                    out[c] = out[c].max(lattice.merged[i] * kernel[y * N + x]);
                }
            }
        }
        out
    }

    /// Moves in every direction, scores that change, appear and vanish: the tiles
    /// recomputed leave the layer equal, bit for bit, to merging everything.
    #[test]
    fn recomputing_dirty_tiles_equals_merging_everything() {
        let kernel = centre_kernel(N, 0.3);
        let (nx, ny) = (230, 170);
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        let mut merged = MergedLayer::default();
        let mut lattice = Lattice::default();
        let mut offset = (3i64, -4i64);
        for (step, (dx, dy)) in [
            (0, 0),
            (1, 0),
            (5, 2),
            (-7, 1),
            (0, -3),
            (3, 2),
            (40, 9),
            (-1, -1),
            (0, 0),
        ]
        .into_iter()
        .enumerate()
        {
            offset = (offset.0 + dx, offset.1 + dy);
            let at = Placement {
                offset,
                nx,
                ny,
                window: N,
                step: S,
            };
            let mut dirty = merged.follow(at);
            let old = lattice.bounds();
            lattice = lattice_at(lattice, offset, nx, ny);
            dirty.mark_left(old, lattice.bounds());
            for i in 0..lattice.len() {
                // New windows get a score at every other step (at the others they stay
                // unscored, as unknown ground is); a few kept ones change or lose theirs.
                let fresh =
                    step % 2 == 0 && lattice.merged[i] == f32::NEG_INFINITY && next() % 4 != 0;
                let touched = next() % 400 == 0;
                if fresh || touched {
                    let before = lattice.merged[i];
                    lattice.merged[i] = match next() % 5 {
                        0 => f32::NEG_INFINITY,
                        _ => (next() % 1000) as f32 / 999.0,
                    };
                    let (wx, wy) = lattice.position(i);
                    dirty.score_changed(wx, wy, before, lattice.merged[i]);
                }
            }
            merged.recompute(&dirty, &lattice, &kernel);
            let want = merge_everything(&lattice, &kernel, at);
            let same = merged
                .values()
                .iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "step {step}: {} of {} tiles recomputed",
                dirty.count(),
                dirty.flags.len()
            );
        }
    }
}
