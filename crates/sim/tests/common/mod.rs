//! Helpers shared by the ray-casting tests.

/// Uniform numbers in [0, 1) from a seeded xorshift: the same rays on every run.
pub fn uniform_from(mut state: u64) -> impl FnMut() -> f64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}
