//! The cell search (queries that lie near a leaf scored against that leaf's list of
//! blocks, without bounds), its 8-bit scores (where the CPU has AVX-512 VNNI) and the
//! scan of every block (where balls prune little) answer as the exhaustive search, on
//! every kernel, and as the branch and bound does without them. (One test in its own
//! binary: forcing a kernel or switching the cells off is process-wide.)

mod common;

use trav_birch::nearest;
use trav_birch::simd::{self, Kernel};
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

#[test]
fn cells_answer_as_the_exhaustive_search() {
    // Overlapping blobs: a query's nearest centre often lies in a neighbouring blob,
    // so a cell must list the blocks of other leaves too.
    let dim = 16;
    let mut rng = Rng::new(11);
    let blobs = blob_centers(&mut rng, 30, dim, 1.5);
    let samples = blob_samples(&mut rng, &blobs, dim, 8_000, 0.5);
    let mut queries = blob_samples(&mut rng, &blobs, dim, 3_000, 0.5);
    queries.extend(blob_samples(&mut rng, &blobs, dim, 2_000, 1.0));
    for i in 0..500 {
        let (a, b) = (i % 30, (i * 7 + 3) % 30);
        let w = (i % 11) as f64 / 10.0;
        queries.extend(
            (0..dim).map(|k| (blobs[a * dim + k] * w + blobs[b * dim + k] * (1.0 - w)) as f32),
        );
    }
    let params = BirchParams {
        threshold: 0.7,
        branching_factor: 16,
        ..BirchParams::default()
    };
    let mut m = Birch::new(dim, params).unwrap();
    m.insert_batch(&samples).unwrap();
    queries.extend(m.centers().iter().take(dim * 300).map(|&c| c as f32 + 1e-6));
    let index = m.index();
    assert!(index.groups() > 1, "{} leaves in one group", index.leaves());
    if nearest::int8_supported() {
        assert!(
            index.quantized_cells() * 2 > index.leaves_taking_queries(),
            "{} of {} cells quantized",
            index.quantized_cells(),
            index.leaves_taking_queries()
        );
    } else {
        assert_eq!(
            index.quantized_cells(),
            0,
            "codes built for a CPU without VNNI"
        );
    }
    assert!(
        index.leaves_taking_queries() * 4 > index.leaves(),
        "only {} of {} leaves take queries",
        index.leaves_taking_queries(),
        index.leaves()
    );

    // Many small leaves in 2-D, queries anywhere: in few dimensions a query at the rim
    // of a leaf's reach does have its nearest centre up to 2R + d from the leaf's
    // centre (in 16 the bound is rarely approached).
    let mut flat = Birch::new(
        2,
        BirchParams {
            threshold: 0.02,
            branching_factor: 3,
            ..BirchParams::default()
        },
    )
    .unwrap();
    let data: Vec<f32> = (0..3000u32)
        .flat_map(|i| {
            let h = i.wrapping_mul(2_654_435_761);
            [(h % 1000) as f32 * 0.01, ((h / 1000) % 1000) as f32 * 0.01]
        })
        .collect();
    flat.insert_batch(&data).unwrap();
    assert!(flat.index().leaves_taking_queries() * 4 > flat.index().leaves());
    let flat_queries: Vec<f32> = (0..8000u32)
        .map(|i| (i.wrapping_mul(40_503) % 10_007) as f32 * 0.001)
        .collect();

    // Uniform in 32-d: the balls prune little, so the queries no cell takes score every
    // block (scan.rs) instead of the branch and bound.
    let uniform = |n: usize, rng: &mut Rng| -> Vec<f32> {
        (0..n * 32).map(|_| rng.uniform() as f32).collect()
    };
    let mut spread = Birch::new(
        32,
        BirchParams {
            threshold: 0.9,
            ..BirchParams::default()
        },
    )
    .unwrap();
    spread.insert_batch(&uniform(4_000, &mut rng)).unwrap();
    assert!(
        spread.index().scans_every_block(),
        "{} subclusters",
        spread.len()
    );
    assert!(!m.index().scans_every_block());
    let spread_queries = uniform(1_000, &mut rng);

    // The flat data at two scales: the cells of the far, scaled copy are too large for
    // 8-bit codes (their f32 bounds would overflow), so queries meet 8-bit and f32
    // cells in one tile, and where the 8-bit cells check places from codes, the f32
    // cells still take theirs from f32 scores (at the rims, as above).
    let scaled = |v: &[f32]| -> Vec<f32> { v.iter().map(|&x| x * 1e16 + 1e17).collect() };
    let mut mixed = Birch::new(
        2,
        BirchParams {
            threshold: 0.02,
            branching_factor: 3,
            ..BirchParams::default()
        },
    )
    .unwrap();
    mixed.insert_batch(&data).unwrap();
    mixed.insert_batch(&scaled(&data)).unwrap();
    let mut mixed_queries = flat_queries.clone();
    mixed_queries.extend(scaled(&flat_queries));
    if nearest::int8_supported() {
        let index = mixed.index();
        assert!(
            index.quantized_cells() > 0 && index.quantized_cells() < index.leaves_taking_queries(),
            "{} of {} cells quantized",
            index.quantized_cells(),
            index.leaves_taking_queries()
        );
    }

    // Well separated blobs in 32-d (the bench's kind of data): the leaves are guessed
    // from coordinates (route.rs) for almost every query, and the few it fails (here
    // also queries between blobs) take the bf16 choice.
    let far = blob_centers(&mut rng, 12, 32, 3.0);
    let mut apart = Birch::new(
        32,
        BirchParams {
            threshold: 1.67,
            ..BirchParams::default()
        },
    )
    .unwrap();
    apart
        .insert_batch(&blob_samples(&mut rng, &far, 32, 6_000, 0.3))
        .unwrap();
    let mut apart_queries = blob_samples(&mut rng, &far, 32, 3_000, 0.3);
    apart_queries.extend(blob_samples(&mut rng, &far, 32, 1_000, 1.5));
    // Then queries unlike any centre, tiles of them: most guesses fail, and a tile
    // stops guessing after its first queries.
    apart_queries.extend((0..3_000 * 32).map(|_| (rng.uniform() * 20.0 - 10.0) as f32));
    if nearest::int8_supported() {
        assert!(
            apart.index().route_depth() > 0,
            "no leaf guessing over {} leaves",
            apart.index().leaves()
        );
    }

    let cases = [
        ("blobs", &m, &queries),
        ("blobs apart", &apart, &apart_queries),
        ("flat", &flat, &flat_queries),
        ("uniform", &spread, &spread_queries),
        ("two scales", &mixed, &mixed_queries),
    ];
    for (name, m, queries) in cases {
        let mut reference = None;
        for kernel in [Kernel::Auto, Kernel::Avx2, Kernel::Portable] {
            simd::force(kernel);
            // The 8-bit scores run only with AVX-512 (VNNI), which Auto picks where
            // the CPU has it.
            let int8s: &[bool] = if kernel == Kernel::Auto {
                &[true, false]
            } else {
                &[true]
            };
            // With 8-bit cells, the leaf is guessed from coordinates (route.rs), then
            // chosen from bf16 scores where the CPU has AVX-512 BF16, or from f32 ones.
            let paths = int8s.iter().flat_map(|&int8| {
                [true, false]
                    .into_iter()
                    .flat_map(move |route| [(int8, route, true), (int8, route, false)])
                    .take(1 + 3 * usize::from(int8))
            });
            for (int8, route, bf16) in paths {
                nearest::use_int8(int8);
                nearest::use_route(route);
                nearest::use_bf16(bf16);
                for (cells, scan) in [(true, true), (false, true), (true, false), (false, false)] {
                    nearest::use_cells(cells);
                    nearest::use_scan(scan);
                    let what = format!(
                        "{name}, {kernel:?}, int8 {int8}, route {route}, bf16 {bf16}, \
                         cells {cells}, scan {scan}"
                    );
                    let answers = common::assert_nearest_exact(&what, m, queries);
                    // The same answers, bit for bit, whichever path and kernel.
                    let reference = reference.get_or_insert_with(|| answers.clone());
                    assert_eq!(&answers, reference, "{what}");
                }
            }
        }
    }
    nearest::use_cells(true);
    nearest::use_scan(true);
    nearest::use_int8(true);
    nearest::use_route(true);
    nearest::use_bf16(true);
    simd::force(Kernel::Auto);
}
