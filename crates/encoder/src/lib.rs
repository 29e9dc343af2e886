//! Patch encoders: turn 4-channel 16×16 sub-maps into feature vectors (docs/architecture.md, step 2).
//!
//! # The patch contract
//! A patch is `PATCH_LEN` = 4 × 16 × 16 `f32`, channel-major (the layout of
//! `trav_gridmap::PatchReader`): `r`, `g`, `b` in [0, 1], then `elevation` in metres
//! (any offset: every encoder works on the height *relative to the patch's mean*, so a
//! patch means the same on a hill top and in a valley). Within a channel, row `y` (map
//! `iy`) then column `x` (map `ix`).
//!
//! # Unknown cells
//! Encoders need complete patches. A patch with any non-finite value (NaN = unknown
//! cell, or ±Inf) encodes to a row of NaN: it is never silently turned into a
//! plausible-looking vector, and the rest of the batch is unaffected. Filling a few
//! unknown cells before encoding is the caller's policy (the traversability layer does
//! it, docs/architecture.md step 4).
//!
//! # Encoders
//! - [`VaeEncoder`]: the encoder half of a small VAE (3 convolutions, kernel 4, stride 2,
//!   padding 1, BatchNorm folded in at load time, ReLU, linear to the latent mean),
//!   run by a hand-written im2col + GEMM kernel; [`VaeEncoder::default_model`] loads
//!   the shipped weights.
//! - [`HandcraftedEncoder`]: colour, gradient and height statistics — fast, explainable.
//!
//! Inference only: training lives in `trav-encoder-train` (candle, with autodiff), which
//! writes the same safetensors file [`VaeWeights`] reads. [`synthetic`] draws the
//! procedural patches the int8 engine calibrates on.

mod arch;
mod error;
mod handcrafted;
mod int8;
mod patch;
pub mod synthetic;
mod vae;
mod weights;

pub use arch::{VaeArch, HEIGHT_SCALE_M, RGB_MEAN, RGB_SCALE};
pub use error::{EncodeError, WeightsError};
pub use handcrafted::{HandcraftedEncoder, HANDCRAFTED_EPSILON, HANDCRAFTED_FEATURES};
pub use int8::{calibration_text, Kernel, QuantisedVae, CALIBRATION_PATCHES, HEIGHT_STEP_M};
pub use patch::{
    normalise_patch, patch_is_finite, relative_height, turned_source, PATCH_CHANNELS, PATCH_LEN,
    PATCH_SIZE,
};
pub use vae::{BuiltinVae, VaeEncoder, CHUNK_PATCHES, VAE_EPSILON};
pub use weights::{write_weights, NamedTensor, VaeWeights, WEIGHTS_FORMAT, WEIGHTS_VERSION};

/// Something that turns patches into fixed-length feature vectors.
///
/// Implementations are deterministic and batch-invariant: a patch encodes to the same
/// bits whatever else is in the batch and however many threads run, so cached
/// encodings can be mixed with fresh ones (the incremental traversability update
/// relies on it).
pub trait Encoder: Send + Sync {
    /// Length of one feature vector.
    fn dim(&self) -> usize;

    /// A short name for reports and configuration (`vae`, `handcrafted`).
    fn name(&self) -> &str;

    /// ε: the latent distance at which a window's score reaches 0, on this encoder's
    /// own scale (each encoder spreads its latents differently). The traversability
    /// layer uses it unless the configuration sets one. The built-in encoders' values
    /// were chosen on held-out worlds (`data/worlds/tuning/`).
    fn epsilon(&self) -> f32;

    /// Encodes `patches.len() / PATCH_LEN` patches into `out` (`dim()` values each,
    /// patch-major). An empty batch is fine and does nothing.
    fn encode_into(&self, patches: &[f32], out: &mut [f32]) -> Result<(), EncodeError>;

    /// The bytes this encoder's output for `patch` is a function of, written into
    /// `codes` ([`PATCH_LEN`] of them), when it has such a form: the int8 engine's 8-bit
    /// input codes. Two patches with equal codes encode to the same bits, so a cache can
    /// keep a latent whose patch changed only below the codes' steps (a 3 mm change of a
    /// height read in 1 cm steps). `false` (the default): no such form, `codes` untouched.
    fn input_codes(&self, patch: &[f32], codes: &mut [u8]) -> bool {
        let _ = (patch, codes);
        false
    }

    /// Convenience wrapper around [`Encoder::encode_into`] that allocates the output.
    fn encode(&self, patches: &[f32]) -> Result<Vec<f32>, EncodeError> {
        let n = check_batch(patches, &[], 0)?;
        let mut out = vec![0.0; n * self.dim()];
        self.encode_into(patches, &mut out)?;
        Ok(out)
    }
}

/// Validates a batch's slice lengths; returns the number of patches. With `dim == 0`
/// only the input is checked.
pub(crate) fn check_batch(patches: &[f32], out: &[f32], dim: usize) -> Result<usize, EncodeError> {
    if !patches.len().is_multiple_of(PATCH_LEN) {
        return Err(EncodeError::RaggedBatch { len: patches.len() });
    }
    let n = patches.len() / PATCH_LEN;
    if dim > 0 && out.len() != n * dim {
        return Err(EncodeError::OutputSize {
            patches: n,
            dim,
            len: out.len(),
        });
    }
    Ok(n)
}
