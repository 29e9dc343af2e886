//! Seeded synthetic data of the kind the benchmarks use: latent-like vectors drawn
//! from a mixture of Gaussian blobs (as `shared/peers/reference_stack.py` makes them),
//! so benches and examples need no data files.

/// xorshift64* with Box–Muller: small, seeded, the same on every platform.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(f64::MIN_POSITIVE);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// Blob centres: `k × dim`, each coordinate ~ N(0, spread²).
pub fn blob_centers(rng: &mut Rng, k: usize, dim: usize, spread: f64) -> Vec<f64> {
    (0..k * dim).map(|_| rng.normal() * spread).collect()
}

/// `n` samples (row-major, `n × dim`) around random centres with N(0, noise²) noise.
pub fn blob_samples(rng: &mut Rng, centers: &[f64], dim: usize, n: usize, noise: f64) -> Vec<f32> {
    let k = centers.len() / dim;
    let mut out = Vec::with_capacity(n * dim);
    for _ in 0..n {
        let c = (rng.next_u64() % k as u64) as usize;
        for d in 0..dim {
            out.push((centers[c * dim + d] + rng.normal() * noise) as f32);
        }
    }
    out
}
