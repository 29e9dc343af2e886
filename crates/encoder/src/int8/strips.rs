//! The first layer's input in a layout whose im2col rows overlap in memory, so the
//! GEMM reads them in place (no im2col copy).
//!
//! Why: the first convolution (kernel 4, stride 2, padding 1, 4 channels) has 64 output
//! positions per patch, and its im2col built each 64-byte row from four 16-byte pieces,
//! with padding cases: 256 small copies per patch, the largest share of the encoder's
//! own time once AMX does the products.
//!
//! The layout: pad the 16 × 16 patch to 18 × 18 (zeros around it) and cut it into
//! *blocks* of 4 rows × 2 columns × 4 channels = 32 bytes, block `(by, bx)` covering
//! padded rows `2·by … 2·by + 3` and columns `2·bx, 2·bx + 1`; 8 block rows × 9 block
//! columns, row-major, each padded row stored in two neighbouring block rows. The taps
//! of output `(oy, ox)` are then blocks `(oy, ox)` and `(oy, ox + 1)`: 64 bytes that
//! start at block `oy · 9 + ox`. So im2col row `r` is at byte `32 · r`, a GEMM with row
//! stride 32 reads them all; rows with `ox = 8` read the next block row's first block
//! and are left out (72 rows per patch, 64 used).

use crate::{PATCH_CHANNELS, PATCH_SIZE};

/// Output side of the first layer.
pub const OUT_SIDE: usize = PATCH_SIZE / 2;
/// Blocks per block row (one more than outputs: the last output's second block).
const BLOCK_COLS: usize = OUT_SIDE + 1;
/// Bytes of one block: 4 rows × 2 columns × the channels.
pub const BLOCK: usize = 8 * PATCH_CHANNELS;
/// GEMM rows per patch (`OUT_SIDE` of each block row are outputs).
pub const ROWS_PER_PATCH: usize = OUT_SIDE * BLOCK_COLS;
/// Bytes of one patch's strips.
pub const PATCH_BYTES: usize = ROWS_PER_PATCH * BLOCK;
/// Bytes a buffer of strips needs past its last patch: the last row's second block.
pub const TAIL: usize = BLOCK;

/// The GEMM row of output `(oy, ox)` within its patch.
#[inline(always)]
pub fn row(oy: usize, ox: usize) -> usize {
    oy * BLOCK_COLS + ox
}

/// The kernel tap `(ky, kx, channel)` that byte `k` of a row multiplies, to order the
/// first layer's weights as the rows are (`k` = block · 32 + sub-row · 8 + column · 4
/// + channel).
pub fn tap(k: usize) -> (usize, usize, usize) {
    let (block, within) = (k / BLOCK, k % BLOCK);
    let (sub_row, px) = (within / (2 * PATCH_CHANNELS), within % (2 * PATCH_CHANNELS));
    let (col, channel) = (px / PATCH_CHANNELS, px % PATCH_CHANNELS);
    (sub_row, 2 * block + col, channel)
}

/// One patch's pixels (each its 4 channel codes as one little-endian `u32`, a zero
/// pixel either side of each row) into its strips. Bytes that hold the padding rows
/// are never written: `dst` must have been zeroed once.
#[inline(always)]
pub fn write(pixels: &[[u32; PATCH_SIZE + 2]; PATCH_SIZE], dst: &mut [u8]) {
    let dst = &mut dst[..PATCH_BYTES];
    for (y, px) in pixels.iter().enumerate() {
        let padded = y + 1;
        let (lower, sub_row) = (padded / 2, padded % 2);
        // The padded row's two homes: sub-row `padded % 2` of block row `padded / 2`
        // and sub-row `padded % 2 + 2` of the block row above, where they exist.
        for (by, sub_row) in [(Some(lower), sub_row), (lower.checked_sub(1), sub_row + 2)] {
            let Some(by) = by.filter(|&b| b < OUT_SIDE) else {
                continue;
            };
            let block_row = &mut dst[by * BLOCK_COLS * BLOCK..(by + 1) * BLOCK_COLS * BLOCK];
            for bx in 0..BLOCK_COLS {
                let two = u64::from(px[2 * bx]) | u64::from(px[2 * bx + 1]) << 32;
                let at = bx * BLOCK + sub_row * 2 * PATCH_CHANNELS;
                block_row[at..at + 8].copy_from_slice(&two.to_le_bytes());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every row's 64 bytes are the im2col of its output: the padded input under the
    /// taps `tap` names.
    #[test]
    fn rows_are_the_im2col_rows() {
        let mut pixels = [[0u32; PATCH_SIZE + 2]; PATCH_SIZE];
        let code = |y: usize, x: usize, c: usize| (1 + (y * 16 + x) * 4 + c) as u8 % 251 + 1;
        for (y, row) in pixels.iter_mut().enumerate() {
            for x in 0..PATCH_SIZE {
                row[x + 1] = u32::from_le_bytes(std::array::from_fn(|c| code(y, x, c)));
            }
        }
        let mut strips = vec![0u8; PATCH_BYTES + TAIL];
        write(&pixels, &mut strips);
        for oy in 0..OUT_SIDE {
            for ox in 0..OUT_SIDE {
                let at = row(oy, ox) * BLOCK;
                for (k, &got) in strips[at..at + 2 * BLOCK].iter().enumerate() {
                    let (ky, kx, c) = tap(k);
                    let (iy, ix) = ((2 * oy + ky) as isize - 1, (2 * ox + kx) as isize - 1);
                    let inside = (0..16).contains(&iy) && (0..16).contains(&ix);
                    let want = if inside {
                        code(iy as usize, ix as usize, c)
                    } else {
                        0
                    };
                    assert_eq!(got, want, "output ({oy}, {ox}) byte {k}");
                }
            }
        }
    }

    #[test]
    fn taps_cover_the_kernel_once() {
        let mut seen = [[[false; PATCH_CHANNELS]; 4]; 4];
        for k in 0..2 * BLOCK {
            let (ky, kx, c) = tap(k);
            assert!(!seen[ky][kx][c], "tap ({ky}, {kx}, {c}) twice");
            seen[ky][kx][c] = true;
        }
    }
}
