//! How many cells of a window are flagged (changed since the last update, unknown), in
//! O(1) per window: a summed-area table of per-cell flags, built once per update.

use rayon::prelude::*;
use trav_encoder::PATCH_SIZE;

/// `(nx + 1) × (ny + 1)` running sums with a zero first row and column.
pub struct CellCounts {
    sums: Vec<u32>,
    w: usize,
}

impl CellCounts {
    /// The table of `flags` (`nx × ny`, row-major, 0 or 1). Rows are summed along x on
    /// all cores; the sums down the columns are one vector addition per row.
    pub fn from_flags(nx: usize, ny: usize, flags: &[u8]) -> Self {
        debug_assert_eq!(flags.len(), nx * ny);
        let w = nx + 1;
        let mut sums = vec![0u32; w * (ny + 1)];
        if nx == 0 {
            return CellCounts { sums, w };
        }
        sums[w..]
            .par_chunks_mut(w)
            .zip(flags.par_chunks(nx))
            .for_each(|(row, flags)| {
                let mut run = 0u32;
                for (s, &f) in row[1..].iter_mut().zip(flags) {
                    run += u32::from(f);
                    *s = run;
                }
            });
        for iy in 1..ny {
            let (above, row) = sums[iy * w..(iy + 2) * w].split_at_mut(w);
            for (s, a) in row.iter_mut().zip(&*above) {
                *s += a;
            }
        }
        CellCounts { sums, w }
    }

    /// Flagged cells of the window (the encoders' patch size) whose min cell is
    /// (ix, iy).
    pub fn in_window(&self, ix: usize, iy: usize) -> u32 {
        let (n, w) = (PATCH_SIZE, self.w);
        self.sums[(iy + n) * w + ix + n] + self.sums[iy * w + ix]
            - self.sums[iy * w + ix + n]
            - self.sums[(iy + n) * w + ix]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_counts_equal_counting_the_cells() {
        let (nx, ny) = (37, 29);
        let flags: Vec<u8> = (0..nx * ny)
            .map(|i| u8::from((i * 7919) % 5 == 0))
            .collect();
        let counts = CellCounts::from_flags(nx, ny, &flags);
        for iy in 0..=ny - PATCH_SIZE {
            for ix in 0..=nx - PATCH_SIZE {
                let want: u32 = (iy..iy + PATCH_SIZE)
                    .flat_map(|y| (ix..ix + PATCH_SIZE).map(move |x| (x, y)))
                    .map(|(x, y)| u32::from(flags[y * nx + x]))
                    .sum();
                assert_eq!(counts.in_window(ix, iy), want, "window at ({ix}, {iy})");
            }
        }
    }
}
