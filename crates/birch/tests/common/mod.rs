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

/// Every answer of `m.nearest_batch(queries)` is the exhaustive f64 search's nearest (or
/// one exactly as near, on a tie), at its distance, and `m.predict(queries)` gives the
/// same indices; returns the answers. `what` names the case in a failure.
pub fn assert_nearest_exact(what: &str, m: &trav_birch::Birch, queries: &[f32]) -> Vec<(u32, f32)> {
    let (dim, centers) = (m.dim(), m.centers());
    let answers = m.nearest_batch(queries).unwrap();
    let labels = m.predict(queries).unwrap();
    assert!(
        labels.iter().zip(&answers).all(|(&l, &(i, _))| l == i) && labels.len() == answers.len(),
        "{what}: predict differs from nearest_batch"
    );
    for (q, &(i, d)) in queries.chunks(dim).zip(&answers) {
        let (bi, bd) = brute_nearest(&centers, dim, q);
        let got = &centers[i as usize * dim..(i as usize + 1) * dim];
        let (_, got) = brute_nearest(got, dim, q);
        assert!(
            i as usize == bi || got == bd,
            "{what}: query {q:?}: got {i} at {got}, nearest is {bi} at {bd}"
        );
        assert!(
            (f64::from(d) - bd.sqrt()).abs() <= 1e-5 * (1.0 + bd.sqrt()),
            "{what}: distance"
        );
    }
    answers
}
