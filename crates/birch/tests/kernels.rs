//! Every instruction-set path gives the same trees and exact nearest subclusters.
//! (One test in its own binary: forcing a kernel is process-wide.)

mod common;

use trav_birch::simd::{self, Kernel};
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

#[test]
fn all_kernels_agree_with_brute_force() {
    let mut rng = Rng::new(7);
    let dim = 19; // not a multiple of any lane count: exercises the remainders
    let centers = blob_centers(&mut rng, 6, dim, 3.0);
    let samples = blob_samples(&mut rng, &centers, dim, 3000, 0.4);
    let queries = blob_samples(&mut rng, &centers, dim, 700, 0.6);
    let build = || {
        let mut m = Birch::new(
            dim,
            BirchParams {
                threshold: 0.9,
                branching_factor: 20,
                ..BirchParams::default()
            },
        )
        .unwrap();
        m.insert_batch(&samples).unwrap();
        m
    };
    simd::force(Kernel::Auto);
    // Enough leaves (many small blobs, small leaves) that the search groups them.
    let many_blobs = blob_centers(&mut rng, 40, dim, 3.0);
    let grouped_samples = blob_samples(&mut rng, &many_blobs, dim, 4000, 0.3);
    let grouped_queries = blob_samples(&mut rng, &many_blobs, dim, 1500, 0.5);
    let grouped = {
        let mut m = Birch::new(
            dim,
            BirchParams {
                threshold: 0.6,
                branching_factor: 12,
                ..BirchParams::default()
            },
        )
        .unwrap();
        m.insert_batch(&grouped_samples).unwrap();
        m
    };
    assert!(grouped.index().groups() > 1);
    let reference = build();
    assert!(reference.len() > 100 && reference.index().leaves() > 5);
    for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Avx512] {
        simd::force(kernel);
        let model = build();
        assert_eq!(
            model.centers(),
            reference.centers(),
            "{kernel:?} (selected {:?}) builds another tree",
            simd::selected()
        );
        let centers = model.centers();
        for (q, (i, d)) in queries
            .chunks(dim)
            .zip(model.nearest_batch(&queries).unwrap())
        {
            let (bi, bd) = common::brute_nearest(&centers, dim, q);
            assert_eq!(i as usize, bi, "{kernel:?}: wrong nearest");
            assert!(
                (f64::from(d) - bd.sqrt()).abs() < 1e-4,
                "{kernel:?}: wrong distance"
            );
        }
        let centers = grouped.centers();
        for (q, (i, d)) in grouped_queries
            .chunks(dim)
            .zip(grouped.nearest_batch(&grouped_queries).unwrap())
        {
            let (bi, bd) = common::brute_nearest(&centers, dim, q);
            assert_eq!(i as usize, bi, "{kernel:?}: wrong nearest among groups");
            assert!(
                (f64::from(d) - bd.sqrt()).abs() < 1e-4,
                "{kernel:?}: wrong distance"
            );
        }
    }
    simd::force(Kernel::Auto);
}
