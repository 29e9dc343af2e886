//! Helpers shared by the BIRCH tests.

/// The nearest of row-major `centers` to `q` by exhaustive f64 search: (index, squared
/// distance), the first index on ties.
pub fn brute_nearest(centers: &[f64], dim: usize, q: &[f32]) -> (usize, f64) {
    centers
        .chunks(dim)
        .enumerate()
        .map(|(i, c)| {
            (
                i,
                c.iter()
                    .zip(q)
                    .map(|(a, &b)| (a - f64::from(b)).powi(2))
                    .sum::<f64>(),
            )
        })
        .fold((usize::MAX, f64::INFINITY), |best, (i, d)| {
            if d < best.1 {
                (i, d)
            } else {
                best
            }
        })
}
