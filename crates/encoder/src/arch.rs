//! The VAE's architecture and its input normalisation.

use serde::{Deserialize, Serialize};

/// Mean subtracted from r, g and b (values in [0, 1]) before the first convolution.
pub const RGB_MEAN: f32 = 0.5;
/// Scale dividing r, g and b after the mean is removed (≈ their spread in textures).
pub const RGB_SCALE: f32 = 0.25;
/// Metres of relative height that map to one unit of input: 0.1 m, one cell at the
/// paper's best resolution, so a one-cell step is as strong a signal as a colour edge.
pub const HEIGHT_SCALE_M: f32 = 0.1;

/// Channel widths of the three convolutions and the latent size.
///
/// The spatial path is fixed by the paper: 16×16 → 8×8 → 4×4 → 2×2 (kernel 4, stride 2,
/// padding 1), then a linear layer from `channels[2] × 2 × 2` to `latent`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VaeArch {
    pub channels: [usize; 3],
    pub latent: usize,
}

impl Default for VaeArch {
    /// 32/64/128 → 32: see the crate README for the width measurement behind it.
    fn default() -> Self {
        VaeArch {
            channels: [32, 64, 128],
            latent: 32,
        }
    }
}

impl VaeArch {
    /// Input channels of convolution `i` (0, 1, 2).
    pub fn conv_in(&self, i: usize) -> usize {
        if i == 0 {
            crate::PATCH_CHANNELS
        } else {
            self.channels[i - 1]
        }
    }

    /// Spatial side of convolution `i`'s output: 8, 4, 2.
    pub fn conv_out_side(i: usize) -> usize {
        crate::PATCH_SIZE >> (i + 1)
    }

    /// Length of the flattened feature map the latent heads read.
    pub fn flat(&self) -> usize {
        self.channels[2] * 4
    }

    /// Rejects architectures that cannot be built (zero widths, absurd sizes).
    pub fn validate(&self) -> Result<(), String> {
        if self.channels.contains(&0) || self.latent == 0 {
            return Err(format!(
                "channel widths and latent size must be positive: {self:?}"
            ));
        }
        if self.channels.iter().any(|&c| c > 4096) || self.latent > 4096 {
            return Err(format!("widths above 4096 are not supported: {self:?}"));
        }
        Ok(())
    }

    /// Multiply–accumulates per patch of the encoder (for cost comparisons).
    pub fn encoder_macs(&self) -> usize {
        (0..3)
            .map(|i| {
                let side = Self::conv_out_side(i);
                side * side * self.channels[i] * self.conv_in(i) * 16
            })
            .sum::<usize>()
            + self.flat() * self.latent
    }
}
