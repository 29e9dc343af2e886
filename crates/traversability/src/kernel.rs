//! The score of a window and the centre-weighted kernel that spreads it.

/// `max(0, 1 − d / ε)`: 1 for a window on a learned subcluster, 0 from ε on.
#[inline]
pub fn score(d: f32, epsilon: f32) -> f32 {
    (1.0 - d / epsilon).clamp(0.0, 1.0)
}

/// An n × n Gaussian of σ = `sigma_frac` · n cells, 1 at the centre (row-major).
pub fn centre_kernel(n: usize, sigma_frac: f64) -> Vec<f32> {
    let c = (n as f64 - 1.0) / 2.0;
    let s2 = 2.0 * (sigma_frac * n as f64).powi(2);
    let mut k = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let r2 = (i as f64 - c).powi(2) + (j as f64 - c).powi(2);
            k.push((-r2 / s2).exp() as f32);
        }
    }
    let top = k.iter().copied().fold(0.0f32, f32::max);
    k.iter_mut().for_each(|v| *v /= top);
    k
}
