//! The VAE encoder in 8-bit integers: the default engine of the traversability layer.
//!
//! Why: the encoder runs on every window of every map update (≈ 58 000 windows for a
//! 50 m map), 1.2 M multiply–adds each. In `f32` that is ≈ 1 s on two cores; as `u8`
//! activations × `i8` weights with `i32` accumulation it runs on Intel AMX tiles at
//! ≈ 30× the rate, and on any other CPU through a portable loop that gives the *same
//! integers* (integer sums are exact), so a model's latents do not depend on the
//! machine.
//!
//! # Quantisation (post-training, no retraining)
//! - Input: colour as its 8-bit code `k` (the map stores colour in 1/255 steps, so this
//!   is exact); relative height in 1 cm steps, clipped to ±1.27 m (the training relief
//!   spans about ±1 m). Padding is code 0 and its effect on the zero points is a
//!   per-position constant, so the products stay exact.
//! - Weights: per output channel, symmetric, 127 levels, after folding batch norm and
//!   the scale of each *input channel* into them.
//! - Activations (after ReLU): per channel, `u8`, the scale set so that the largest
//!   value met on a calibration set maps to 255 (larger values saturate). The
//!   calibration set is [`CALIBRATION_PATCHES`] procedural patches of the training
//!   generator (stripes, dots, grids, noise with synthesised relief): generic, never a
//!   deployment scene, and the same on every machine. Its activations are computed in
//!   a fixed order of IEEE operations (`VaeEncoder::activation_maxima`), not by the
//!   `f32` engine's CPU-dependent GEMM, so the scales are the same bits everywhere
//!   (one caveat: the generator calls the platform's `exp`, `sin`, `cos` and `powf`;
//!   a libm that rounds those differently could still move a scale).
//! - Between layers: `q = round(acc · mul + add)` clamped to 0–255, one `f32` formula
//!   written once for both kernels.
//!
//! The error against the `f32` encoder is measured in the crate README.

mod amx;
mod avx2;
mod gemm;
mod vnni;

use rayon::prelude::*;

pub use gemm::Kernel;
use gemm::{PackedB, Session, M_BLOCK};

use crate::patch::PLANE;
use crate::synthetic::{draw_procedural_patch, Augment};
use crate::vae::FoldedConv;
use crate::{
    check_batch, patch_is_finite, BuiltinVae, EncodeError, Encoder, VaeArch, VaeEncoder,
    HEIGHT_SCALE_M, PATCH_CHANNELS, PATCH_LEN, RGB_SCALE,
};

/// Patches per chunk (as the `f32` engine: fixed shapes make results batch-invariant).
const CHUNK: usize = 64;
const TAPS: usize = 16;
/// Procedural patches the activation scales are calibrated on.
pub const CALIBRATION_PATCHES: usize = 4096;
/// Metres of relative height per input step.
pub const HEIGHT_STEP_M: f32 = 0.01;

/// Input zero points: colour code 127.5 is the normalised value 0 (`(k/255 − 0.5)/0.25`),
/// height code 128 is the patch's mean.
const INPUT_ZERO: [f32; PATCH_CHANNELS] = [127.5, 127.5, 127.5, 128.0];

/// One quantised convolution (kernel 4, stride 2, padding 1) with its requantisation.
#[derive(Clone, Debug)]
struct QuantisedConv {
    cin: usize,
    cout: usize,
    in_side: usize,
    weight: PackedB,
    /// `q_out = round((acc − offset[pos][co]) · mul[co] + add[co])`.
    mul: Vec<f32>,
    add: Vec<f32>,
    /// Per output position × channel: the zero points' share of the sum (the first
    /// layer only; empty where every zero point is 0).
    offset: Vec<f32>,
}

impl QuantisedConv {
    fn out_side(&self) -> usize {
        self.in_side / 2
    }
}

/// The VAE encoder quantised to `u8` × `i8` (see the module docs).
#[derive(Debug)]
pub struct QuantisedVae {
    arch: VaeArch,
    kernel: Kernel,
    convs: [QuantisedConv; 3],
    head: PackedB,
    head_mul: Vec<f32>,
    head_bias: Vec<f32>,
    epsilon: f32,
    /// Scratch buffers (≈ 1.3 MiB each) kept between calls: rayon starts a job per
    /// split, and fresh zeroed buffers for each cost more than the encoding.
    pool: std::sync::Mutex<Vec<Scratch>>,
}

impl Clone for QuantisedVae {
    fn clone(&self) -> Self {
        QuantisedVae {
            arch: self.arch,
            kernel: self.kernel,
            convs: self.convs.clone(),
            head: self.head.clone(),
            head_mul: self.head_mul.clone(),
            head_bias: self.head_bias.clone(),
            epsilon: self.epsilon,
            pool: std::sync::Mutex::new(Vec::new()),
        }
    }
}

/// A scratch buffer on loan from the pool, returned when dropped.
struct Loan<'a> {
    scratch: Option<Scratch>,
    pool: &'a std::sync::Mutex<Vec<Scratch>>,
}

impl Drop for Loan<'_> {
    fn drop(&mut self) {
        if let (Some(s), Ok(mut pool)) = (self.scratch.take(), self.pool.lock()) {
            pool.push(s);
        }
    }
}

impl QuantisedVae {
    /// Quantises `f32`'s weights, calibrating the activation scales on the procedural
    /// calibration set (≈ 5 G multiply–adds in a fixed order, once per process for the
    /// shipped model); runs on the fastest kernel of this machine.
    pub fn new(f32_encoder: &VaeEncoder) -> Self {
        Self::with_maxima(f32_encoder, &calibration_maxima(f32_encoder))
    }

    /// Quantises with activation maxima already measured (the shipped model's, kept
    /// beside its weights).
    fn with_maxima(f32_encoder: &VaeEncoder, maxima: &[Vec<f32>; 3]) -> Self {
        let act_scale: Vec<Vec<f32>> = maxima
            .iter()
            .map(|m| {
                m.iter()
                    .map(|&v| if v > 0.0 { v / 255.0 } else { 1.0 })
                    .collect()
            })
            .collect();
        let input_scale = vec![
            1.0 / (255.0 * RGB_SCALE),
            1.0 / (255.0 * RGB_SCALE),
            1.0 / (255.0 * RGB_SCALE),
            HEIGHT_STEP_M / HEIGHT_SCALE_M,
        ];
        let convs: [QuantisedConv; 3] = std::array::from_fn(|i| {
            let in_scale = if i == 0 {
                &input_scale
            } else {
                &act_scale[i - 1]
            };
            let zero = if i == 0 { &INPUT_ZERO[..] } else { &[][..] };
            quantise_conv(&f32_encoder.convs[i], in_scale, zero, &act_scale[i])
        });
        let arch = f32_encoder.arch();
        let (flat, latent, c2) = (arch.flat(), arch.latent, arch.channels[2]);
        let scaled: Vec<f32> = (0..flat * latent)
            .map(|i| f32_encoder.head_weight[i] * act_scale[2][(i / latent) % c2])
            .collect();
        let (q, head_mul) = quantise_columns(&scaled, flat, latent);
        QuantisedVae {
            arch,
            kernel: Kernel::detect(),
            convs,
            head: PackedB::new(&q, flat, latent),
            head_mul,
            head_bias: f32_encoder.head_bias.clone(),
            epsilon: f32_encoder.epsilon(),
            pool: std::sync::Mutex::new(Vec::new()),
        }
    }

    fn loan(&self) -> Loan<'_> {
        let pooled = self.pool.lock().ok().and_then(|mut p| p.pop());
        Loan {
            scratch: Some(pooled.unwrap_or_else(|| Scratch::new(self))),
            pool: &self.pool,
        }
    }

    /// The paper's VAE as shipped, quantised (once per process).
    pub fn default_model() -> Result<Self, crate::WeightsError> {
        Self::builtin(BuiltinVae::Paper)
    }

    /// A shipped model, quantised with its kept calibration (once per process).
    pub fn builtin(which: BuiltinVae) -> Result<Self, crate::WeightsError> {
        static MODELS: [std::sync::OnceLock<QuantisedVae>; 2] =
            [std::sync::OnceLock::new(), std::sync::OnceLock::new()];
        let slot = &MODELS[which as usize];
        if let Some(m) = slot.get() {
            return Ok(m.clone());
        }
        let f32_encoder = VaeEncoder::builtin(which)?;
        let maxima =
            parse_calibration(which.calibration(), f32_encoder.arch()).map_err(|reason| {
                crate::WeightsError::BadArchitecture {
                    what: format!(
                        "the built-in calibration weights/{}.calibration",
                        which.file()
                    ),
                    reason,
                }
            })?;
        let model = QuantisedVae::with_maxima(&f32_encoder, &maxima);
        Ok(slot.get_or_init(|| model).clone())
    }

    /// The same model on another kernel (tests compare them; benchmarks time them);
    /// `None` when this machine cannot run that kernel.
    pub fn with_kernel(mut self, kernel: Kernel) -> Option<Self> {
        Kernel::available().contains(&kernel).then(|| {
            self.kernel = kernel;
            self
        })
    }

    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    pub fn arch(&self) -> VaeArch {
        self.arch
    }

    /// Encodes one chunk, compiled for the widest vector unit this CPU has: the
    /// requantisation and im2col loops are most of the work once AMX does the products,
    /// and the same scalar code vectorises 16 lanes wide under AVX-512. (Same IEEE
    /// operations in the same order at every width: the bits do not change.)
    fn encode_chunk(&self, patches: &[f32], out: &mut [f32], s: &mut Scratch) {
        #[cfg(target_arch = "x86_64")]
        {
            if simd::avx512() {
                // SAFETY: the CPU reported AVX-512 F/BW/VL/DQ.
                return unsafe { self.encode_chunk_avx512(patches, out, s) };
            }
            if simd::avx2() {
                // SAFETY: the CPU reported AVX2.
                return unsafe { self.encode_chunk_avx2(patches, out, s) };
            }
        }
        self.encode_chunk_body(patches, out, s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512dq,avx2")]
    unsafe fn encode_chunk_avx512(&self, patches: &[f32], out: &mut [f32], s: &mut Scratch) {
        self.encode_chunk_body(patches, out, s)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn encode_chunk_avx2(&self, patches: &[f32], out: &mut [f32], s: &mut Scratch) {
        self.encode_chunk_body(patches, out, s)
    }

    #[inline(always)]
    fn encode_chunk_body(&self, patches: &[f32], out: &mut [f32], s: &mut Scratch) {
        let n = patches.len() / PATCH_LEN;
        let latent = self.arch.latent;
        // Patches computed: `n` rounded up to whole GEMM blocks (a learner's batch of
        // two costs a block of 32, not a chunk of 64).
        let count = n.next_multiple_of(M_BLOCK).clamp(M_BLOCK, CHUNK);
        let mut finite = [true; CHUNK];
        for (p, dst) in s.input.chunks_exact_mut(PATCH_LEN).take(count).enumerate() {
            match patches.get(p * PATCH_LEN..(p + 1) * PATCH_LEN) {
                Some(patch) if patch_is_finite(patch) => quantise_input(patch, dst),
                Some(_) => {
                    finite[p] = false;
                    dst.fill(0);
                }
                None => dst.fill(0),
            }
        }
        let session = Session::begin(self.kernel);
        let [c0, c1, c2] = &self.convs;
        conv(
            &session,
            c0,
            count,
            &s.input,
            &mut s.cols,
            &mut s.acc,
            &mut s.act0,
        );
        conv(
            &session,
            c1,
            count,
            &s.act0,
            &mut s.cols,
            &mut s.acc,
            &mut s.act1,
        );
        conv(
            &session,
            c2,
            count,
            &s.act1,
            &mut s.cols,
            &mut s.acc,
            &mut s.act2,
        );
        let flat = self.arch.flat();
        let a = if self.head.k_pad == flat {
            &s.act2[..]
        } else {
            for p in 0..count {
                let row = &mut s.cols[p * self.head.k_pad..(p + 1) * self.head.k_pad];
                row[..flat].copy_from_slice(&s.act2[p * flat..(p + 1) * flat]);
                row[flat..].fill(0);
            }
            &s.cols[..]
        };
        session.gemm(count, a, &self.head, &mut s.acc);
        let n_pad = self.head.n_pad;
        for p in 0..n {
            let dst = &mut out[p * latent..(p + 1) * latent];
            if finite[p] {
                let acc = &s.acc[p * n_pad..p * n_pad + latent];
                for (((d, &a), &m), &b) in dst
                    .iter_mut()
                    .zip(acc)
                    .zip(&self.head_mul)
                    .zip(&self.head_bias)
                {
                    *d = a as f32 * m + b;
                }
            } else {
                dst.fill(f32::NAN);
            }
        }
    }
}

/// Output rows per GEMM: im2col, multiply and requantise this many rows at a time, so
/// the im2col block stays in L1/L2 while the tile unit still gets GEMMs long enough to
/// overlap its accumulators (one block per 32 rows measured slower).
const ROWS_PER_GEMM: usize = 256;

/// Rows of one GEMM for a layer of `positions` outputs per patch: whole patches (a
/// power of two of them, dividing CHUNK: `positions` is a power of two too).
fn group_rows(positions: usize) -> usize {
    (ROWS_PER_GEMM / positions).clamp(1, CHUNK) * positions
}

/// One convolution over the first `count` patches of a chunk (a multiple of
/// [`M_BLOCK`]), a group of patches at a time: im2col of the group's output rows, one
/// GEMM, requantisation.
#[inline(always)]
fn conv(
    session: &Session,
    conv: &QuantisedConv,
    count: usize,
    input: &[u8],
    cols: &mut [u8],
    acc: &mut [i32],
    out: &mut [u8],
) {
    let (cin, side, oside) = (conv.cin, conv.in_side, conv.out_side());
    let (k, k_pad) = (TAPS * cin, conv.weight.k_pad);
    let (cout, n_pad) = (conv.cout, conv.weight.n_pad);
    let positions = oside * oside;
    let rows = group_rows(positions);
    let group = rows / positions;
    let image = side * side * cin;
    let span = 4 * cin;
    for (g, images) in input[..count * image].chunks(group * image).enumerate() {
        // The last group is short when `count` is: still whole blocks of rows.
        let full_rows = rows;
        let rows = images.len() / image * positions;
        let mut rows_out = cols.chunks_exact_mut(k_pad);
        for img in images.chunks_exact(image) {
            for oy in 0..oside {
                for ox in 0..oside {
                    let Some(row) = rows_out.next() else {
                        return;
                    };
                    // The four taps of a kernel row are four neighbouring pixels: one
                    // copy per kernel row, less the columns that fall in the padding.
                    let ix0 = 2 * ox as isize - 1;
                    let kx0 = usize::from(ix0 < 0);
                    let kx1 = if ix0 + 4 > side as isize { 3 } else { 4 };
                    for ky in 0..4 {
                        let iy = (2 * oy + ky) as isize - 1;
                        let dst = &mut row[ky * span..(ky + 1) * span];
                        if iy < 0 || iy >= side as isize {
                            if let Ok(d) = <&mut [u8; 16]>::try_from(&mut *dst) {
                                *d = [0; 16];
                            } else {
                                dst.fill(0);
                            }
                            continue;
                        }
                        // First and one-past-last pixel of the taps inside the image.
                        let at = (iy as usize * side) as isize + ix0;
                        let (from, to) =
                            ((at + kx0 as isize) as usize, (at + kx1 as isize) as usize);
                        let src = &img[from * cin..to * cin];
                        if kx0 == 0 && kx1 == 4 {
                            copy_span(dst, src);
                        } else {
                            copy_partial(dst, src, kx0 * cin);
                        }
                    }
                    if k < k_pad {
                        row[k..].fill(0);
                    }
                }
            }
        }
        session.gemm(rows, cols, &conv.weight, acc);
        let out = &mut out[g * full_rows * cout..][..rows * cout];
        let rows = acc
            .chunks_exact(n_pad)
            .zip(out.chunks_exact_mut(cout))
            .take(rows);
        if conv.offset.is_empty() {
            for (a, o) in rows {
                requantise(&a[..cout], None, &conv.mul, &conv.add, o);
            }
        } else {
            for ((a, o), off) in rows.zip(conv.offset.chunks_exact(cout).cycle()) {
                requantise(&a[..cout], Some(off), &conv.mul, &conv.add, o);
            }
        }
    }
}

/// A kernel row's bytes, as one fixed-size move for the default widths' rows (16, 128
/// and 256 bytes: a `memcpy` call per row costs as much as the copy).
#[inline(always)]
fn copy_span(dst: &mut [u8], src: &[u8]) {
    fn fixed<const N: usize>(dst: &mut [u8], src: &[u8]) -> bool {
        match (<&mut [u8; N]>::try_from(dst), <&[u8; N]>::try_from(src)) {
            (Ok(d), Ok(s)) => {
                *d = *s;
                true
            }
            _ => false,
        }
    }
    if !(fixed::<16>(dst, src) || fixed::<128>(dst, src) || fixed::<256>(dst, src)) {
        dst.copy_from_slice(src);
    }
}

/// A kernel row that runs into the padding: the pixels inside, zeros around them.
#[inline(always)]
fn copy_partial(dst: &mut [u8], src: &[u8], before: usize) {
    if let Ok(d) = <&mut [u8; 16]>::try_from(&mut *dst) {
        // The first layer (4 channels): 16 bytes, built whole.
        let mut row = [0u8; 16];
        row[before..before + src.len()].copy_from_slice(src);
        *d = row;
    } else {
        dst[..before].fill(0);
        dst[before..before + src.len()].copy_from_slice(src);
        dst[before + src.len()..].fill(0);
    }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    pub fn avx512() -> bool {
        static YES: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *YES.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx512dq")
        })
    }

    pub fn avx2() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }
}

/// `round((acc − offset) · mul + add)` clamped to 0–255 (halves round up).
#[inline(always)]
fn requantise(acc: &[i32], offset: Option<&[f32]>, mul: &[f32], add: &[f32], out: &mut [u8]) {
    match offset {
        None => {
            for (((o, &a), &m), &b) in out.iter_mut().zip(acc).zip(mul).zip(add) {
                *o = to_code(a as f32 * m + b);
            }
        }
        Some(off) => {
            for ((((o, &a), &z), &m), &b) in out.iter_mut().zip(acc).zip(off).zip(mul).zip(add) {
                *o = to_code((a as f32 - z) * m + b);
            }
        }
    }
}

/// Nearest code in 0–255 (halves round up; NaN would give 0).
#[inline(always)]
fn to_code(v: f32) -> u8 {
    // `max` and `min` return the other operand for NaN, so `w` is finite and in
    // [0.5, 255.5]: the truncating conversion is in range (and, unlike `as`, free of
    // the saturation checks that keep the compiler from vectorising it).
    #[allow(clippy::manual_clamp)] // `clamp` keeps NaN, which the cast below must not see
    let w = v.max(0.0).min(255.0) + 0.5;
    // SAFETY: `w` is finite and within i32's range (see above).
    unsafe { w.to_int_unchecked::<i32>() as u8 }
}

/// One patch (channel-major `f32`) → NHWC input codes: colour `round(255 v)`, height
/// `128 + round((h − mean) / 1 cm)` clipped to 1–255 (halves round up).
#[inline(always)]
fn quantise_input(patch: &[f32], dst: &mut [u8]) {
    let h0 = mean_height(patch);
    let (rgb, h) = patch.split_at(3 * PLANE);
    let (r, gb) = rgb.split_at(PLANE);
    let (g, b) = gb.split_at(PLANE);
    for ((((px, &r), &g), &b), &h) in dst
        .chunks_exact_mut(PATCH_CHANNELS)
        .zip(r)
        .zip(g)
        .zip(b)
        .zip(h)
    {
        px[0] = to_code(r * 255.0);
        px[1] = to_code(g * 255.0);
        px[2] = to_code(b * 255.0);
        px[3] = to_code(((h - h0) / HEIGHT_STEP_M).clamp(-127.0, 127.0) + 128.0);
    }
}

/// The patch's mean height, in f64 (absolute heights are hundreds of metres) with
/// eight running sums, so that it vectorises; at 1 cm steps its last bits never
/// matter (the `f32` engine's [`crate::relative_height`] sums in one sequence).
#[inline(always)]
fn mean_height(patch: &[f32]) -> f32 {
    let mut acc = [0.0f64; 8];
    for h in patch[3 * PLANE..].chunks_exact(8) {
        for (a, &v) in acc.iter_mut().zip(h) {
            *a += v as f64;
        }
    }
    let sum = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    (sum / PLANE as f64) as f32
}

/// Per-column symmetric int8 quantisation of a row-major `rows × cols` matrix:
/// the codes and each column's scale.
fn quantise_columns(w: &[f32], rows: usize, cols: usize) -> (Vec<i8>, Vec<f32>) {
    let mut scale = vec![0.0f32; cols];
    for r in 0..rows {
        for c in 0..cols {
            scale[c] = scale[c].max(w[r * cols + c].abs());
        }
    }
    for s in &mut scale {
        *s = if *s > 0.0 { *s / 127.0 } else { 1.0 };
    }
    let q = w
        .iter()
        .enumerate()
        .map(|(i, &v)| (v / scale[i % cols]).round().clamp(-127.0, 127.0) as i8)
        .collect();
    (q, scale)
}

fn quantise_conv(
    conv: &FoldedConv,
    in_scale: &[f32],
    zero: &[f32],
    out_scale: &[f32],
) -> QuantisedConv {
    let (cin, cout) = (conv.cin, conv.cout);
    let k = TAPS * cin;
    let scaled: Vec<f32> = (0..k * cout)
        .map(|i| conv.weight[i] * in_scale[(i / cout) % cin])
        .collect();
    let (q, w_scale) = quantise_columns(&scaled, k, cout);
    let mul = (0..cout).map(|c| w_scale[c] / out_scale[c]).collect();
    let add = (0..cout).map(|c| conv.bias[c] / out_scale[c]).collect();
    let oside = conv.out_side();
    let mut offset = Vec::new();
    if zero.iter().any(|&z| z != 0.0) {
        offset = vec![0.0f32; oside * oside * cout];
        for oy in 0..oside {
            for ox in 0..oside {
                let pos = oy * oside + ox;
                for ky in 0..4 {
                    for kx in 0..4 {
                        let (iy, ix) = ((2 * oy + ky) as isize - 1, (2 * ox + kx) as isize - 1);
                        let side = conv.in_side as isize;
                        if iy < 0 || ix < 0 || iy >= side || ix >= side {
                            continue;
                        }
                        for ci in 0..cin {
                            for co in 0..cout {
                                let w = q[((ky * 4 + kx) * cin + ci) * cout + co] as f32;
                                offset[pos * cout + co] += w * zero[ci];
                            }
                        }
                    }
                }
            }
        }
    }
    QuantisedConv {
        cin,
        cout,
        in_side: conv.in_side,
        weight: PackedB::new(&q, k, cout),
        mul,
        add,
        offset,
    }
}

/// Each conv layer's per-channel maximum activation over the calibration set.
fn calibration_maxima(f32_encoder: &VaeEncoder) -> [Vec<f32>; 3] {
    f32_encoder.activation_maxima(&calibration_patches())
}

/// The calibration of `f32_encoder`, as text: a comment line, then one line per conv
/// layer of its channels' maxima as the hexadecimal bits of an `f32` (exact, and
/// readable by any language).
pub fn calibration_text(f32_encoder: &VaeEncoder) -> String {
    let mut text = String::from(
        "# trav VAE int8 calibration: per conv layer, each channel's largest activation on the calibration set (f32 bits, hex)\n",
    );
    for layer in calibration_maxima(f32_encoder) {
        let words: Vec<String> = layer
            .iter()
            .map(|v| format!("{:08x}", v.to_bits()))
            .collect();
        text.push_str(&words.join(" "));
        text.push('\n');
    }
    text
}

/// Reads [`calibration_text`]'s format, checking it against `arch`'s channels.
fn parse_calibration(text: &str, arch: VaeArch) -> Result<[Vec<f32>; 3], String> {
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .collect();
    if lines.len() != 3 {
        return Err(format!("{} layers, expected 3", lines.len()));
    }
    let mut maxima: [Vec<f32>; 3] = Default::default();
    for (i, (line, out)) in lines.iter().zip(&mut maxima).enumerate() {
        *out = line
            .split_whitespace()
            .map(|w| u32::from_str_radix(w, 16).map(f32::from_bits))
            .collect::<Result<_, _>>()
            .map_err(|e| format!("layer {i}: {e}"))?;
        if out.len() != arch.channels[i] || out.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(format!(
                "layer {i}: {} values, expected {} finite non-negative ones",
                out.len(),
                arch.channels[i]
            ));
        }
    }
    Ok(maxima)
}

/// The calibration set: procedural patches with relief, seeded, machine-independent.
fn calibration_patches() -> Vec<f32> {
    let aug = Augment::default();
    let mut patches = vec![0.0; CALIBRATION_PATCHES * PATCH_LEN];
    patches
        .par_chunks_mut(PATCH_LEN)
        .enumerate()
        .for_each(|(i, p)| draw_procedural_patch(&aug, 0x7ca1_1b7a_7e00 + i as u64, p));
    patches
}

/// Per-worker buffers.
#[derive(Debug)]
struct Scratch {
    input: Vec<u8>,
    cols: Vec<u8>,
    acc: Vec<i32>,
    act0: Vec<u8>,
    act1: Vec<u8>,
    act2: Vec<u8>,
}

impl Scratch {
    fn new(enc: &QuantisedVae) -> Self {
        // The largest GEMM operand of any layer: its rows × the padded `k` or `n`.
        let largest = |width: fn(&PackedB) -> usize| {
            let rows = |c: &QuantisedConv| group_rows(c.out_side() * c.out_side());
            enc.convs
                .iter()
                .map(|c| rows(c) * width(&c.weight))
                .chain([CHUNK * width(&enc.head)])
                .max()
                .unwrap_or(0)
        };
        let (cols, acc) = (largest(|b| b.k_pad), largest(|b| b.n_pad));
        let act = |c: &QuantisedConv| CHUNK * c.out_side() * c.out_side() * c.cout;
        Scratch {
            input: vec![0; CHUNK * PATCH_LEN],
            cols: vec![0; cols],
            acc: vec![0; acc],
            act0: vec![0; act(&enc.convs[0])],
            act1: vec![0; act(&enc.convs[1])],
            act2: vec![0; act(&enc.convs[2])],
        }
    }
}

impl Encoder for QuantisedVae {
    fn dim(&self) -> usize {
        self.arch.latent
    }

    fn name(&self) -> &str {
        "vae-int8"
    }

    /// The `f32` model's: the int8 latents are its, to within the quantisation.
    fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// The codes `encode_chunk_body` quantises a finite patch to (a patch with a NaN
    /// encodes to NaN whatever its other values: no codes).
    fn input_codes(&self, patch: &[f32], codes: &mut [u8]) -> bool {
        if patch.len() != PATCH_LEN || codes.len() != PATCH_LEN || !patch_is_finite(patch) {
            return false;
        }
        quantise_input(patch, codes);
        true
    }

    fn encode_into(&self, patches: &[f32], out: &mut [f32]) -> Result<(), EncodeError> {
        let latent = self.arch.latent;
        check_batch(patches, out, latent)?;
        patches
            .par_chunks(CHUNK * PATCH_LEN)
            .zip(out.par_chunks_mut(CHUNK * latent))
            .for_each_init(
                || self.loan(),
                |loan, (p, o)| {
                    if let Some(s) = loan.scratch.as_mut() {
                        self.encode_chunk(p, o, s);
                    }
                },
            );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The kept calibration is what measuring gives, bit for bit (run the `calibrate`
    /// example after retraining the shipped model), so the shipped model quantises as
    /// `QuantisedVae::new` would.
    #[test]
    fn the_shipped_calibrations_are_the_shipped_weights_calibrations() {
        for which in BuiltinVae::ALL {
            check_shipped_calibration(which);
        }
    }

    fn check_shipped_calibration(which: BuiltinVae) {
        let f32_encoder = VaeEncoder::builtin(which).unwrap();
        assert_eq!(
            which.calibration(),
            calibration_text(&f32_encoder),
            "weights/{0}.calibration is stale: cargo run --release -p trav-encoder \
             --example calibrate crates/encoder/weights/{0}.safetensors \
             > crates/encoder/weights/{0}.calibration",
            which.file()
        );
        let measured = QuantisedVae::new(&f32_encoder);
        let shipped = QuantisedVae::builtin(which).unwrap();
        let mut batch = vec![0.0; 40 * PATCH_LEN];
        for (i, p) in batch.chunks_exact_mut(PATCH_LEN).enumerate() {
            draw_procedural_patch(&Augment::default(), i as u64, p);
        }
        let bits = |q: &QuantisedVae| -> Vec<u32> {
            q.encode(&batch)
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&measured), bits(&shipped));
    }

    #[test]
    fn a_malformed_calibration_is_refused_with_the_reason() {
        let arch = VaeEncoder::default_model().unwrap().arch();
        let good = calibration_text(&VaeEncoder::default_model().unwrap());
        assert!(parse_calibration(&good, arch).is_ok());
        let two_layers: String = good.lines().take(3).map(|l| format!("{l}\n")).collect();
        assert!(parse_calibration(&two_layers, arch)
            .unwrap_err()
            .contains("2 layers"));
        let not_hex = good.replace('\n', " x\n");
        assert!(parse_calibration(&not_hex, arch)
            .unwrap_err()
            .contains("layer 0"));
        // One more value (−1) in front of the first layer's.
        let extra = good.replacen("\n", "\nbf800000 ", 1);
        assert!(parse_calibration(&extra, arch)
            .unwrap_err()
            .contains("expected 32"));
    }

    /// What `input_codes` promises: patches with equal codes encode to the same bits,
    /// whatever else differs (here heights moved by less than their 1 cm step).
    #[test]
    fn patches_with_equal_input_codes_encode_to_the_same_bits() {
        let q = QuantisedVae::default_model().unwrap();
        let mut batch = vec![0.0; 3 * PATCH_LEN];
        draw_procedural_patch(&Augment::default(), 5, &mut batch[..PATCH_LEN]);
        let (first, rest) = batch.split_at_mut(PATCH_LEN);
        rest[..PATCH_LEN].copy_from_slice(first);
        rest[PATCH_LEN..].copy_from_slice(first);
        // Second patch: heights nudged by 0.1 mm (same codes); third: one cell 5 cm up.
        for h in &mut rest[3 * PLANE..PATCH_LEN] {
            *h += 1e-4;
        }
        rest[PATCH_LEN + 3 * PLANE + 40] += 0.05;
        let codes: Vec<Vec<u8>> = batch
            .chunks_exact(PATCH_LEN)
            .map(|p| {
                let mut c = vec![0u8; PATCH_LEN];
                assert!(q.input_codes(p, &mut c));
                c
            })
            .collect();
        assert_eq!(codes[0], codes[1]);
        assert_ne!(codes[0], codes[2]);
        let latents = q.encode(&batch).unwrap();
        let bits = |i: usize| -> Vec<u32> {
            latents[i * q.dim()..(i + 1) * q.dim()]
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(0), bits(1));
        assert_ne!(bits(0), bits(2));
        let mut nan = batch[..PATCH_LEN].to_vec();
        nan[7] = f32::NAN;
        assert!(!q.input_codes(&nan, &mut vec![0u8; PATCH_LEN]));
    }

    /// A chunk computes only the GEMM blocks its patches need (32 or 64 patches): a
    /// patch's bits do not depend on how many came with it, on every kernel here.
    #[test]
    fn a_patch_encodes_to_the_same_bits_in_any_batch_size() {
        let mut batch = vec![0.0; 150 * PATCH_LEN];
        for (i, p) in batch.chunks_exact_mut(PATCH_LEN).enumerate() {
            draw_procedural_patch(&Augment::default(), 40 + i as u64, p);
        }
        for kernel in Kernel::available() {
            let q = QuantisedVae::default_model()
                .unwrap()
                .with_kernel(kernel)
                .unwrap();
            let d = q.dim();
            let full = q.encode(&batch).unwrap();
            for (start, len) in [(0, 1), (5, 2), (31, 32), (64, 33), (100, 50), (149, 1)] {
                let part = q
                    .encode(&batch[start * PATCH_LEN..(start + len) * PATCH_LEN])
                    .unwrap();
                assert_eq!(
                    part,
                    full[start * d..(start + len) * d],
                    "{kernel:?}: patches {start}..{}",
                    start + len
                );
            }
        }
    }

    /// The chunk code compiled for AVX-512, AVX2 and the baseline gives the same bits
    /// (same IEEE operations in the same order at every vector width), with NaN
    /// patches and a short last chunk.
    #[test]
    fn every_vector_width_gives_the_same_bits() {
        let q = QuantisedVae::default_model().unwrap();
        let mut patches = calibration_patches();
        patches.truncate(50 * PATCH_LEN);
        patches[7 * PATCH_LEN + 5] = f32::NAN;
        let run = |path: u8| {
            let mut out = vec![0.0f32; 50 * 32];
            let mut s = Scratch::new(&q);
            match path {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: only called after the matching feature check below.
                1 => unsafe { q.encode_chunk_avx2(&patches, &mut out, &mut s) },
                #[cfg(target_arch = "x86_64")]
                // SAFETY: as above.
                2 => unsafe { q.encode_chunk_avx512(&patches, &mut out, &mut s) },
                _ => q.encode_chunk_body(&patches, &mut out, &mut s),
            }
            out.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
        };
        let base = run(0);
        assert!(base[7 * 32..8 * 32]
            .iter()
            .all(|&b| f32::from_bits(b).is_nan()));
        assert!(base[..7 * 32]
            .iter()
            .all(|&b| f32::from_bits(b).is_finite()));
        #[cfg(target_arch = "x86_64")]
        {
            if simd::avx2() {
                assert_eq!(run(1), base, "AVX2");
            }
            if simd::avx512() {
                assert_eq!(run(2), base, "AVX-512");
            }
        }
    }
}
