//! How many cells of a window are flagged (changed since the last update, unknown), in
//! O(1) per window: a summed-area table of per-cell flags, built once per update.

use trav_encoder::PATCH_SIZE;

/// `(nx + 1) × (ny + 1)` running sums with a zero first row and column.
pub struct CellCounts {
    sums: Vec<u32>,
    w: usize,
}

impl CellCounts {
    /// `flag_row(iy, flags)` sets the `nx` flags of row `iy`; `flags` comes in all
    /// false.
    pub fn build(nx: usize, ny: usize, mut flag_row: impl FnMut(usize, &mut [bool])) -> Self {
        let w = nx + 1;
        let mut sums = vec![0u32; w * (ny + 1)];
        let mut flags = vec![false; nx];
        for iy in 0..ny {
            flags.fill(false);
            flag_row(iy, &mut flags);
            let mut row = 0u32;
            for (ix, &f) in flags.iter().enumerate() {
                row += u32::from(f);
                sums[(iy + 1) * w + ix + 1] = sums[iy * w + ix + 1] + row;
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
