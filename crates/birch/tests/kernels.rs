//! Every instruction-set path gives the same trees and exact nearest subclusters.
//! (One test in its own binary: forcing a kernel is process-wide.)

use crate::common;

use trav_birch::simd::{self, Kernel};
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

/// A model of `samples` with the given threshold and branching factor.
fn fit(dim: usize, samples: &[f32], threshold: f64, branching_factor: usize) -> Birch {
    let params = BirchParams {
        threshold,
        branching_factor,
        ..BirchParams::default()
    };
    let mut m = Birch::new(dim, params).unwrap();
    m.insert_batch(samples).unwrap();
    m
}

/// Every subcluster's count, linear sum and squared sum, as bits.
fn features(model: &Birch) -> Vec<(u64, Vec<u64>, u64)> {
    model
        .subclusters()
        .map(|cf| {
            let sum = cf.linear_sum.iter().map(|v| v.to_bits()).collect();
            (cf.n, sum, cf.squared_sum.to_bits())
        })
        .collect()
}

#[test]
fn all_kernels_agree_with_brute_force() {
    let mut rng = Rng::new(7);
    let dim = 19; // not a multiple of any lane count: exercises the remainders
    let centers = blob_centers(&mut rng, 6, dim, 3.0);
    let samples = blob_samples(&mut rng, &centers, dim, 3000, 0.4);
    let queries = blob_samples(&mut rng, &centers, dim, 700, 0.6);
    let build = || fit(dim, &samples, 0.9, 20);
    simd::force(Kernel::Auto);
    // Enough leaves (many small blobs, small leaves) that the search groups them.
    let many_blobs = blob_centers(&mut rng, 40, dim, 3.0);
    let grouped_samples = blob_samples(&mut rng, &many_blobs, dim, 4000, 0.3);
    let grouped_queries = blob_samples(&mut rng, &many_blobs, dim, 1500, 0.5);
    let grouped = fit(dim, &grouped_samples, 0.6, 12);
    let reference = build();
    assert!(reference.len() > 100);
    for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Avx512] {
        simd::force(kernel);
        let model = build();
        assert_eq!(
            model.centers(),
            reference.centers(),
            "{kernel:?} (selected {:?}) builds another tree",
            simd::selected()
        );
        // Each instruction set's copy of the insertion sums the same bits too.
        assert_eq!(
            features(&model),
            features(&reference),
            "{kernel:?}: other sums"
        );
        common::assert_nearest_exact(&format!("{kernel:?}"), &model, &queries);
        common::assert_nearest_exact(&format!("{kernel:?}"), &grouped, &grouped_queries);
    }
    simd::force(Kernel::Auto);
}
