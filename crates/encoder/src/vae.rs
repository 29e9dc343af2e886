//! VAE encoder inference: folded batch norm, im2col + GEMM, rayon over fixed chunks.
//!
//! Why hand-written: the encoder runs on every window of every map update (docs/architecture.md
//! step 4), so it is the system's hot loop. Folding batch norm into the convolutions
//! and running each layer as one GEMM over a chunk of patches (NHWC activations, so
//! the output of one layer *is* the next layer's input without a transpose) beats
//! candle on the same weights (figures in the README).
//!
//! Why fixed chunks: every chunk of [`CHUNK_PATCHES`] patches (the last one padded)
//! goes through GEMMs of exactly the same shapes, so a patch's encoding does not depend
//! on the batch it came in or on the thread count: bit-identical, tested.

use rayon::prelude::*;

use crate::patch::{normalised, PLANE};
use crate::{
    check_batch, patch_is_finite, relative_height, EncodeError, Encoder, VaeArch, VaeWeights,
    WeightsError, PATCH_LEN, PATCH_SIZE,
};

/// Patches per GEMM chunk: big enough to amortise the GEMM set-up, small enough that a
/// chunk's activations (≈ 1.3 MB at the default widths) stay in L2/L3.
pub const CHUNK_PATCHES: usize = 64;

const KERNEL: usize = 4;
const TAPS: usize = KERNEL * KERNEL;

/// One convolution with its batch norm folded in.
#[derive(Clone, Debug)]
pub(crate) struct FoldedConv {
    pub(crate) cin: usize,
    pub(crate) cout: usize,
    pub(crate) in_side: usize,
    /// `[(ky·4 + kx)·cin + ci][co]`: the im2col column order × output channels.
    pub(crate) weight: Vec<f32>,
    pub(crate) bias: Vec<f32>,
}

impl FoldedConv {
    pub(crate) fn out_side(&self) -> usize {
        self.in_side / 2
    }
}

/// The encoder half of the trav VAE, ready to run.
#[derive(Clone, Debug)]
pub struct VaeEncoder {
    arch: VaeArch,
    pub(crate) convs: [FoldedConv; 3],
    /// `[flat][latent]` with `flat` in NHWC order `(y·2 + x)·c₂ + c`.
    pub(crate) head_weight: Vec<f32>,
    pub(crate) head_bias: Vec<f32>,
    epsilon: f32,
}

/// ε of a weights file that does not say ([`VaeWeights`] metadata `epsilon`): the
/// shipped paper VAE's, chosen on the held-out meadow world
/// (`data/worlds/tuning/meadow.toml`, `scripts/tune.sh`, BIRCH threshold 0.3): f0.5
/// after driving the road / after also crossing the meadow 0.948/0.636 at ε = 1.5,
/// 0.963/0.694 at 2, 0.952/0.915 at 3, 0.759/0.956 at 4 and 0.551/0.962 at 5.
pub const VAE_EPSILON: f32 = 3.0;

/// The models trained and shipped with trav (see `weights/MODEL_CARD.md`): one
/// architecture, two objectives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BuiltinVae {
    /// The paper's VAE: reconstruction + KL (`weights/vae-default.safetensors`).
    Paper,
    /// The same VAE trained also to give two views of one ground (another place,
    /// heading, scale, exposure, white balance, range noise) the same µ
    /// (`weights/vae-invariant.safetensors`).
    Invariant,
}

impl BuiltinVae {
    pub const ALL: [BuiltinVae; 2] = [BuiltinVae::Paper, BuiltinVae::Invariant];

    /// The weights file's bytes.
    pub fn weights(self) -> &'static [u8] {
        match self {
            BuiltinVae::Paper => include_bytes!("../weights/vae-default.safetensors"),
            BuiltinVae::Invariant => include_bytes!("../weights/vae-invariant.safetensors"),
        }
    }

    /// The int8 engine's activation maxima on the calibration set
    /// ([`crate::calibration_text`]: `cargo run -p trav-encoder --example calibrate`).
    /// Why kept rather than measured at start-up: measuring takes ≈ 0.3 s of two cores
    /// in every process, and the kept bits do not depend on this machine's
    /// `exp`/`sin`/`cos`. A test checks they are what measuring gives.
    pub fn calibration(self) -> &'static str {
        match self {
            BuiltinVae::Paper => include_str!("../weights/vae-default.calibration"),
            BuiltinVae::Invariant => include_str!("../weights/vae-invariant.calibration"),
        }
    }

    /// The file name of its weights under `crates/encoder/weights/`.
    pub fn file(self) -> &'static str {
        match self {
            BuiltinVae::Paper => "vae-default",
            BuiltinVae::Invariant => "vae-invariant",
        }
    }
}

impl VaeEncoder {
    /// The paper's VAE as trained and shipped with trav.
    pub fn default_model() -> Result<Self, WeightsError> {
        Self::builtin(BuiltinVae::Paper)
    }

    /// A model shipped with trav.
    pub fn builtin(model: BuiltinVae) -> Result<Self, WeightsError> {
        Self::from_weights(&VaeWeights::from_bytes(
            model.weights(),
            &format!("the built-in weights {}.safetensors", model.file()),
        )?)
    }

    /// Builds the encoder from a validated weights file, folding each batch norm into
    /// the convolution before it.
    pub fn from_weights(w: &VaeWeights) -> Result<Self, WeightsError> {
        let arch = w.arch();
        let mut convs = Vec::with_capacity(3);
        for i in 0..3 {
            let (cin, cout) = (arch.conv_in(i), arch.channels[i]);
            let raw = w.get(&format!("enc.conv{i}.weight"), &[cout, cin, KERNEL, KERNEL])?;
            let gamma = w.get(&format!("enc.bn{i}.weight"), &[cout])?;
            let beta = w.get(&format!("enc.bn{i}.bias"), &[cout])?;
            let mean = w.get(&format!("enc.bn{i}.running_mean"), &[cout])?;
            let var = w.get(&format!("enc.bn{i}.running_var"), &[cout])?;
            let scale: Vec<f32> = (0..cout)
                .map(|c| gamma[c] / (var[c] + w.bn_eps()).sqrt())
                .collect();
            let mut weight = vec![0.0; TAPS * cin * cout];
            for co in 0..cout {
                for ci in 0..cin {
                    for tap in 0..TAPS {
                        weight[(tap * cin + ci) * cout + co] =
                            raw[(co * cin + ci) * TAPS + tap] * scale[co];
                    }
                }
            }
            let bias = (0..cout).map(|c| beta[c] - mean[c] * scale[c]).collect();
            convs.push(FoldedConv {
                cin,
                cout,
                in_side: PATCH_SIZE >> i,
                weight,
                bias,
            });
        }
        let (c2, latent) = (arch.channels[2], arch.latent);
        let raw = w.get("enc.mu.weight", &[latent, arch.flat()])?;
        let mut head_weight = vec![0.0; arch.flat() * latent];
        for l in 0..latent {
            for c in 0..c2 {
                for pos in 0..4 {
                    head_weight[(pos * c2 + c) * latent + l] = raw[l * arch.flat() + c * 4 + pos];
                }
            }
        }
        let head_bias = w.get("enc.mu.bias", &[latent])?.to_vec();
        let convs: [FoldedConv; 3] = convs.try_into().expect("three convolutions were built");
        let epsilon = match w.metadata().get("epsilon") {
            None => VAE_EPSILON,
            Some(text) => text
                .parse::<f32>()
                .ok()
                .filter(|e| *e > 0.0 && e.is_finite())
                .ok_or_else(|| WeightsError::BadArchitecture {
                    what: w.what().to_owned(),
                    reason: format!("metadata `epsilon` = {text:?} is not a positive number"),
                })?,
        };
        Ok(VaeEncoder {
            arch,
            convs,
            head_weight,
            head_bias,
            epsilon,
        })
    }

    pub fn arch(&self) -> VaeArch {
        self.arch
    }

    /// The largest activation of each channel of the three convolutions (after ReLU)
    /// over `patches`: what the int8 engine calibrates its scales on.
    ///
    /// Computed with [`Products::Reference`], so that the maxima — and with them every
    /// int8 latent — are the same bits on every CPU: the fast GEMM picks its kernel by
    /// CPU, and an AVX-512 and an AVX2 machine round differently (seen: latents a few
    /// ulps apart, a golden test failing on AMD EPYC against fixtures from Sapphire
    /// Rapids). Chunks run in parallel; a maximum does not depend on their order.
    pub(crate) fn activation_maxima(&self, patches: &[f32]) -> [Vec<f32>; 3] {
        let channels = self.arch.channels;
        let empty = || std::array::from_fn::<Vec<f32>, 3, _>(|i| vec![0.0; channels[i]]);
        let larger = |mut a: [Vec<f32>; 3], b: [Vec<f32>; 3]| {
            for (a, b) in a.iter_mut().zip(&b) {
                for (a, &b) in a.iter_mut().zip(b) {
                    *a = a.max(b);
                }
            }
            a
        };
        patches
            .par_chunks(CHUNK_PATCHES * PATCH_LEN)
            .map_init(
                || {
                    (
                        Scratch::new(self),
                        vec![0.0; CHUNK_PATCHES * self.arch.latent],
                    )
                },
                |(s, out), chunk| {
                    let n = chunk.len() / PATCH_LEN;
                    self.encode_chunk(
                        chunk,
                        &mut out[..n * self.arch.latent],
                        s,
                        Products::Reference,
                    );
                    let mut maxima = empty();
                    for (layer, act) in [&s.act0, &s.act1, &s.act2].into_iter().enumerate() {
                        let side = VaeArch::conv_out_side(layer);
                        let len = n * side * side * channels[layer];
                        for px in act[..len].chunks_exact(channels[layer]) {
                            for (m, &v) in maxima[layer].iter_mut().zip(px) {
                                *m = m.max(v);
                            }
                        }
                    }
                    maxima
                },
            )
            .reduce(empty, larger)
    }

    /// Encodes one chunk (≤ CHUNK_PATCHES patches) with caller-owned scratch.
    fn encode_chunk(&self, patches: &[f32], out: &mut [f32], s: &mut Scratch, products: Products) {
        let n = patches.len() / PATCH_LEN;
        let latent = self.arch.latent;
        s.input.fill(0.0);
        let mut finite = [true; CHUNK_PATCHES];
        for (p, patch) in patches.chunks_exact(PATCH_LEN).enumerate() {
            finite[p] = patch_is_finite(patch);
            if finite[p] {
                write_nhwc(patch, &mut s.input[p * PATCH_LEN..(p + 1) * PATCH_LEN]);
            }
        }
        let [c0, c1, c2] = &self.convs;
        conv_layer(c0, &s.input, &mut s.cols, &mut s.act0, products);
        conv_layer(c1, &s.act0, &mut s.cols, &mut s.act1, products);
        conv_layer(c2, &s.act1, &mut s.cols, &mut s.act2, products);
        // The head: [CHUNK × flat] · [flat × latent]; act2 is already NHWC-flat per patch.
        let flat = self.arch.flat();
        for row in s.head.chunks_exact_mut(latent) {
            row.copy_from_slice(&self.head_bias);
        }
        products.gemm_acc(
            CHUNK_PATCHES,
            latent,
            flat,
            &s.act2,
            &self.head_weight,
            &mut s.head,
        );
        for p in 0..n {
            let dst = &mut out[p * latent..(p + 1) * latent];
            if finite[p] {
                dst.copy_from_slice(&s.head[p * latent..(p + 1) * latent]);
            } else {
                dst.fill(f32::NAN);
            }
        }
    }
}

/// Normalises one channel-major patch into NHWC input.
fn write_nhwc(patch: &[f32], dst: &mut [f32]) {
    let h0 = relative_height(patch);
    for cell in 0..PLANE {
        for (c, v) in dst[cell * 4..cell * 4 + 4].iter_mut().enumerate() {
            *v = normalised(c, patch[c * PLANE + cell], h0);
        }
    }
}

/// im2col (kernel 4, stride 2, padding 1) of a chunk, then GEMM + bias + ReLU.
fn conv_layer(
    conv: &FoldedConv,
    input: &[f32],
    cols: &mut [f32],
    out: &mut [f32],
    products: Products,
) {
    let (cin, side, oside) = (conv.cin, conv.in_side, conv.out_side());
    let k = TAPS * cin;
    let rows = CHUNK_PATCHES * oside * oside;
    let cols = &mut cols[..rows * k];
    for p in 0..CHUNK_PATCHES {
        let img = &input[p * side * side * cin..(p + 1) * side * side * cin];
        for oy in 0..oside {
            for ox in 0..oside {
                let row = ((p * oside + oy) * oside + ox) * k;
                for ky in 0..KERNEL {
                    let iy = (2 * oy + ky) as isize - 1;
                    for kx in 0..KERNEL {
                        let ix = (2 * ox + kx) as isize - 1;
                        let dst = &mut cols[row + (ky * KERNEL + kx) * cin..][..cin];
                        if iy < 0 || ix < 0 || iy >= side as isize || ix >= side as isize {
                            dst.fill(0.0);
                        } else {
                            let src = (iy as usize * side + ix as usize) * cin;
                            dst.copy_from_slice(&img[src..src + cin]);
                        }
                    }
                }
            }
        }
    }
    let out = &mut out[..rows * conv.cout];
    for row in out.chunks_exact_mut(conv.cout) {
        row.copy_from_slice(&conv.bias);
    }
    products.gemm_acc(rows, conv.cout, k, cols, &conv.weight, out);
    for v in out.iter_mut() {
        *v = v.max(0.0);
    }
}

/// How a chunk's products are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Products {
    /// The `gemm` crate: the fastest kernel of this CPU (its rounding is the CPU's).
    Fast,
    /// A fixed order of IEEE multiplications and additions (no fused multiply–add):
    /// the same bits on every CPU, several times slower.
    Reference,
}

impl Products {
    /// `c += a · b` for row-major `a` (m × k), `b` (k × n), `c` (m × n).
    #[inline]
    fn gemm_acc(self, m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
        match self {
            Products::Fast => gemm_acc(m, n, k, a, b, c),
            Products::Reference => reference_gemm_acc(m, n, k, a, b, c),
        }
    }
}

/// `c += a · b`, each `c[i][j]` summed over `k` in order, one product at a time. The
/// compiler vectorises across `j`, which changes no element's operations; on AVX2 the
/// same loop runs 8 lanes wide.
fn reference_gemm_acc(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU reported AVX2.
            return unsafe { reference_gemm_acc_avx2(m, n, k, a, b, c) };
        }
    }
    reference_gemm_acc_body(m, n, k, a, b, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reference_gemm_acc_avx2(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
) {
    reference_gemm_acc_body(m, n, k, a, b, c)
}

#[inline(always)]
fn reference_gemm_acc_body(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    for (row, out) in a.chunks_exact(k).zip(c.chunks_exact_mut(n)).take(m) {
        for (kk, &av) in row.iter().enumerate() {
            for (o, &bv) in out.iter_mut().zip(&b[kk * n..(kk + 1) * n]) {
                *o += av * bv;
            }
        }
    }
}

/// `c += a · b` for row-major `a` (m × k), `b` (k × n), `c` (m × n), single-threaded:
/// parallelism is across chunks, which keeps results independent of the thread count.
fn gemm_acc(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    // SAFETY: the slices are at least as long as the row-major matrices the strides
    // describe (checked above), and `c` does not alias `a` or `b` (borrow rules).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            true,
            a.as_ptr(),
            1,
            k as isize,
            b.as_ptr(),
            1,
            n as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Per-worker buffers, allocated once per rayon split, never per patch.
struct Scratch {
    input: Vec<f32>,
    cols: Vec<f32>,
    act0: Vec<f32>,
    act1: Vec<f32>,
    act2: Vec<f32>,
    head: Vec<f32>,
}

impl Scratch {
    fn new(enc: &VaeEncoder) -> Self {
        let a = enc.arch;
        let cols = (0..3)
            .map(|i| {
                let side = VaeArch::conv_out_side(i);
                side * side * TAPS * a.conv_in(i)
            })
            .max()
            .unwrap_or(0);
        let act = |i: usize| {
            let side = VaeArch::conv_out_side(i);
            CHUNK_PATCHES * side * side * a.channels[i]
        };
        Scratch {
            input: vec![0.0; CHUNK_PATCHES * PATCH_LEN],
            cols: vec![0.0; CHUNK_PATCHES * cols],
            act0: vec![0.0; act(0)],
            act1: vec![0.0; act(1)],
            act2: vec![0.0; act(2)],
            head: vec![0.0; CHUNK_PATCHES * a.latent],
        }
    }
}

impl Encoder for VaeEncoder {
    fn dim(&self) -> usize {
        self.arch.latent
    }

    fn name(&self) -> &str {
        "vae"
    }

    /// The weights file's `epsilon` metadata, else [`VAE_EPSILON`].
    fn epsilon(&self) -> f32 {
        self.epsilon
    }

    fn encode_into(&self, patches: &[f32], out: &mut [f32]) -> Result<(), EncodeError> {
        let latent = self.arch.latent;
        check_batch(patches, out, latent)?;
        patches
            .par_chunks(CHUNK_PATCHES * PATCH_LEN)
            .zip(out.par_chunks_mut(CHUNK_PATCHES * latent))
            .for_each_init(
                || Scratch::new(self),
                |s, (p, o)| self.encode_chunk(p, o, s, Products::Fast),
            );
        Ok(())
    }
}
