//! The patch layout shared by every encoder (see the crate docs).

/// Cells along one side of a patch.
pub const PATCH_SIZE: usize = 16;
/// Channels of a patch: r, g, b, elevation.
pub const PATCH_CHANNELS: usize = 4;
/// Values in one patch.
pub const PATCH_LEN: usize = PATCH_CHANNELS * PATCH_SIZE * PATCH_SIZE;

pub(crate) const PLANE: usize = PATCH_SIZE * PATCH_SIZE;

/// The cell of a patch plane that a symmetry of the square puts at (`row`, `col`): the
/// plane mirrored across its columns when `mirror`, then turned by `quarter_turns`.
/// One mapping for every use (the training views, the learner's symmetries), so "the
/// same ground at another heading" means the same thing everywhere.
#[inline]
pub fn turned_source(row: usize, col: usize, quarter_turns: u8, mirror: bool) -> (usize, usize) {
    let n = PATCH_SIZE;
    let col = if mirror { n - 1 - col } else { col };
    match quarter_turns % 4 {
        0 => (row, col),
        1 => (col, n - 1 - row),
        2 => (n - 1 - row, n - 1 - col),
        _ => (n - 1 - col, row),
    }
}

/// Whether every value of a patch is finite (encoders map other patches to NaN rows).
#[inline]
pub fn patch_is_finite(patch: &[f32]) -> bool {
    // On the bits: a value is finite when its magnitude's bits are below infinity's;
    // one integer max over the patch, which vectorises (no early exit: patches are
    // small and almost always finite).
    let largest = patch
        .iter()
        .fold(0u32, |m, v| m.max(v.to_bits() & 0x7fff_ffff));
    largest < f32::INFINITY.to_bits()
}

/// The mean elevation of a patch: encoders see `elevation − relative_height(patch)`.
#[inline]
pub fn relative_height(patch: &[f32]) -> f32 {
    let h = &patch[3 * PLANE..4 * PLANE];
    // f64 sum: heights are absolute (hundreds of metres) and 256 f32 additions would
    // lose the centimetres that matter.
    (h.iter().map(|&v| v as f64).sum::<f64>() / PLANE as f64) as f32
}

/// The network's input for one patch, channel-major (NCHW), as training feeds it:
/// r, g, b → (v − RGB_MEAN) / RGB_SCALE; elevation → (h − mean h) / HEIGHT_SCALE_M.
/// Inference writes the same values in NHWC order (`vae.rs`).
pub fn normalise_patch(patch: &[f32], dst: &mut [f32]) {
    let h0 = relative_height(patch);
    for (i, (d, &v)) in dst.iter_mut().zip(patch).enumerate() {
        *d = normalised(i / PLANE, v, h0);
    }
}

/// One input value of channel `channel` (0–2 colour, 3 elevation) for a patch whose
/// mean elevation is `h0`: the single definition training and inference share.
#[inline(always)]
pub(crate) fn normalised(channel: usize, v: f32, h0: f32) -> f32 {
    use crate::arch::{HEIGHT_SCALE_M, RGB_MEAN, RGB_SCALE};
    if channel < 3 {
        (v - RGB_MEAN) / RGB_SCALE
    } else {
        (v - h0) / HEIGHT_SCALE_M
    }
}
