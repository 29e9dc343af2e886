use crate::common;
#[path = "../../../fuzz/mutate.rs"]
mod mutate;

use proptest::prelude::*;
use trav_birch::{Birch, BirchError, BirchParams};

fn params(threshold: f64, branching_factor: usize) -> BirchParams {
    BirchParams {
        threshold,
        branching_factor,
        ..BirchParams::default()
    }
}

/// Samples of `dim` dimensions around a few centres, plus uniform noise.
fn dataset(dim: usize, max_n: usize) -> impl Strategy<Value = Vec<f32>> {
    (
        1..max_n,
        prop::collection::vec(-3.0f32..3.0, dim * 4),
        any::<u64>(),
    )
        .prop_map(move |(n, centers, seed)| {
            let mut state = seed | 1;
            let mut next = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f32 / (1u64 << 53) as f32
            };
            let mut out = Vec::with_capacity(n * dim);
            for _ in 0..n {
                let c = (next() * 4.0) as usize % 4;
                let noise = if next() < 0.2 { 3.0 } else { 0.3 };
                for k in 0..dim {
                    out.push(centers[c * dim + k] + (next() - 0.5) * 2.0 * noise);
                }
            }
            out
        })
}

fn brute_nearest(model: &Birch, q: &[f32]) -> (usize, f64) {
    common::brute_nearest(&model.centers(), model.dim(), q)
}

fn sums(model: &Birch) -> (u64, Vec<f64>) {
    let mut ls = vec![0.0; model.dim()];
    let mut n = 0;
    for cf in model.subclusters() {
        n += cf.n;
        for (a, b) in ls.iter_mut().zip(&cf.linear_sum) {
            *a += b;
        }
    }
    (n, ls)
}

fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("trav-birch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn bad_samples_are_refused_and_change_nothing() {
    let mut m = Birch::new(3, BirchParams::default()).unwrap();
    m.insert(&[1.0, 2.0, 3.0]).unwrap();
    let before = m.clone();
    assert!(matches!(
        m.insert(&[1.0, 2.0]),
        Err(BirchError::WrongDimension {
            expected: 3,
            got: 2
        })
    ));
    assert!(matches!(
        m.insert(&[1.0, f32::NAN, 0.0]),
        Err(BirchError::NonFinite { index: 1, .. })
    ));
    assert!(m
        .insert_batch(&[0.0, 0.0, 0.0, 1.0, f32::INFINITY, 0.0])
        .is_err());
    assert!(m.insert_batch(&[0.0; 4]).is_err());
    assert_eq!(m, before, "a refused batch inserts nothing");
    assert!(m.nearest(&[0.0, f32::NAN, 0.0]).is_err());
    assert!(m.nearest_batch(&[0.0; 5]).is_err());
    // A bad row deep in a batch of many tiles (each tile checks its own rows), and a
    // finite row whose squared norm overflows f32, which is a valid query.
    let mut batch = vec![0.5f32; 3 * 9000];
    batch[3 * 8321 + 2] = f32::NAN;
    assert!(matches!(
        m.nearest_batch(&batch),
        Err(BirchError::NonFinite { index: 2, .. })
    ));
    batch[3 * 8321 + 2] = f32::NEG_INFINITY;
    assert!(m.nearest_batch(&batch).is_err());
    batch[3 * 8321 + 2] = 3e19;
    let answers = m.nearest_batch(&batch).unwrap();
    assert!(answers.iter().all(|&(i, _)| i == 0));
    assert!(answers[8321].1 > 2.9e19);
    assert!(Birch::new(0, BirchParams::default()).is_err());
    assert!(Birch::new(2, params(0.0, 50)).is_err());
    assert!(Birch::new(2, params(0.5, 1)).is_err());
    // A branching factor so large that every node would reserve gigabytes.
    let huge = Birch::new(2, params(0.5, trav_birch::MAX_BRANCHING_FACTOR + 1));
    assert!(huge.is_err_and(|e| e.to_string().contains("branching_factor")));
    assert!(Birch::new(2, params(0.5, trav_birch::MAX_BRANCHING_FACTOR)).is_ok());
    assert!(Birch::new(
        2,
        BirchParams {
            max_subclusters: Some(0),
            ..BirchParams::default()
        }
    )
    .is_err());
    let empty = Birch::new(2, BirchParams::default()).unwrap();
    assert_eq!(empty.nearest(&[0.0, 0.0]).unwrap(), None);
    assert!(empty.nearest_batch(&[0.0, 0.0]).is_err());
    assert_eq!(empty.nearest_batch(&[]).unwrap(), vec![]);
}

#[test]
fn bad_queries_deep_in_a_batch_are_found() {
    use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
    let dim = 32;
    let mut rng = Rng::new(5);
    let blobs = blob_centers(&mut rng, 12, dim, 3.0);
    let mut m = Birch::new(dim, params(1.5, 50)).unwrap();
    m.insert_batch(&blob_samples(&mut rng, &blobs, dim, 6_000, 0.3))
        .unwrap();
    let mut batch = blob_samples(&mut rng, &blobs, dim, 20_000, 0.3);
    let row = 13_457;
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        batch[row * dim + 7] = bad;
        assert!(
            matches!(
                m.nearest_batch(&batch),
                Err(BirchError::NonFinite { index: 7, .. })
            ),
            "{bad} in row {row}"
        );
    }
    // Finite, far from every cell, its squared norm past f32: a valid query.
    batch[row * dim + 7] = 3e19;
    let answers = m.nearest_batch(&batch).unwrap();
    let (i, d) = m
        .nearest(&batch[row * dim..(row + 1) * dim])
        .unwrap()
        .unwrap();
    assert_eq!(answers[row], (i as u32, d));
    assert!(answers[row].1 > 2.9e19);
}

#[test]
fn damaged_files_are_clear_errors() {
    let mut m = Birch::new(4, BirchParams::default()).unwrap();
    m.insert_batch(&(0..400).map(|i| (i % 37) as f32 * 0.1).collect::<Vec<_>>())
        .unwrap();
    let path = temp_path("model.birch");
    m.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let check = |data: &[u8], needle: &str| {
        let p = temp_path("damaged.birch");
        std::fs::write(&p, data).unwrap();
        let err = Birch::load(&p).unwrap_err().to_string();
        assert!(
            err.contains(needle) && err.contains("damaged.birch"),
            "`{err}` should mention `{needle}`"
        );
    };
    check(&bytes[..10], "truncated");
    check(&bytes[..bytes.len() - 3], "truncated");
    let mut flipped = bytes.clone();
    let mid = bytes.len() / 2;
    flipped[mid] ^= 0x40;
    check(&flipped, "checksum");
    let mut version = bytes.clone();
    version[8] = 9;
    check(&version, "format version 9");
    check(b"not a model at all, just some text", "magic");
    let err = Birch::load_with_dim(&path, 32).unwrap_err().to_string();
    assert!(err.contains("dimension 4, expected 32"), "{err}");
    let err = Birch::load(temp_path("missing.birch"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.birch"), "{err}");
    let err = m
        .save(temp_path("no/such/dir/m.birch"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no/such/dir"), "{err}");
    assert_eq!(Birch::load(&path).unwrap(), m, "the good file still loads");
}

/// The bytes of a model file stay those of format version 1, whatever the tree holds
/// in memory (singletons' centroids, say, which are not held apart from their sums):
/// the payload's length and checksum were taken from the build before that change.
#[test]
fn file_bytes_of_format_version_1_do_not_drift() {
    let mut m = Birch::new(4, params(0.3, 3)).unwrap();
    // 40 samples in four tight groups, then 20 far apart.
    let samples: Vec<f32> = (0..60usize)
        .flat_map(|j| {
            (0..4usize).map(move |k| match j < 40 {
                true => (j % 4) as f32 * 2.0 + ((j * 7 + k * 3) % 5) as f32 * 0.01,
                false => 10.0 + (j * (k + 1)) as f32 * 1.7,
            })
        })
        .collect();
    m.insert_batch(&samples).unwrap();
    assert!(m.sizes().contains(&1) && m.sizes().iter().any(|&n| n > 1));
    let bytes = m.to_bytes();
    let length = u64::from_le_bytes(bytes[12..20].try_into().unwrap());
    let crc = u32::from_le_bytes(bytes[20..24].try_into().unwrap());
    println!("payload {length} bytes, crc {crc:#010x}");
    assert_eq!((length, crc), (3945, 0x7f4be6d2));
}

#[test]
fn memory_bound_rebuilds_with_a_larger_threshold() {
    let bound = BirchParams {
        threshold: 0.05,
        max_subclusters: Some(40),
        ..BirchParams::default()
    };
    let mut m = Birch::new(2, bound).unwrap();
    let data: Vec<f32> = (0..2000)
        .flat_map(|i| [(i % 50) as f32 * 0.37, (i / 50) as f32 * 0.29])
        .collect();
    for row in data.chunks(2) {
        m.insert(row).unwrap();
        assert!(m.len() <= 40);
    }
    assert!(m.rebuilds() > 0 && m.threshold() > 0.05);
    let (n, ls) = sums(&m);
    assert_eq!(n, 1000 * 2);
    let x: f64 = data.chunks(2).map(|r| f64::from(r[0])).sum();
    assert!(
        (ls[0] - x).abs() < 1e-6 * x.abs().max(1.0),
        "no sample lost in rebuilds"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn a_new_sample_is_within_threshold_of_a_centre(a in prop::collection::vec(-5.0f32..5.0, 6), b in prop::collection::vec(-5.0f32..5.0, 6), t in 0.01f64..4.0) {
        let mut m = Birch::new(6, params(t, 50)).unwrap();
        m.insert(&a).unwrap();
        prop_assert_eq!(m.len(), 1);
        m.insert(&b).unwrap();
        let (_, d) = m.nearest(&b).unwrap().unwrap();
        prop_assert!(f64::from(d) <= t * (1.0 + 1e-6), "distance {} > threshold {}", d, t);
    }

    #[test]
    fn subclusters_keep_every_sample_within_radius(data in dataset(5, 400), t in 0.05f64..2.0, bf in 2usize..12) {
        let mut m = Birch::new(5, params(t, bf)).unwrap();
        m.insert_batch(&data).unwrap();
        let (n, ls) = sums(&m);
        prop_assert_eq!(n as usize, data.len() / 5);
        prop_assert_eq!(m.samples_seen(), n);
        for k in 0..5 {
            let want: f64 = data.chunks(5).map(|r| f64::from(r[k])).sum();
            prop_assert!((ls[k] - want).abs() < 1e-9 * (1.0 + want.abs()) * n as f64);
        }
        for cf in m.subclusters() {
            prop_assert!(cf.radius() <= t * (1.0 + 1e-9) + 1e-12, "radius {} > {}", cf.radius(), t);
        }
    }

    #[test]
    fn nearest_equals_exhaustive_f64_search(data in dataset(32, 600), queries in dataset(32, 60), t in 0.2f64..3.0) {
        let mut m = Birch::new(32, params(t, 8)).unwrap();
        m.insert_batch(&data).unwrap();
        let batch = m.nearest_batch(&queries).unwrap();
        for (q, &(i, d)) in queries.chunks(32).zip(&batch) {
            let (bi, bd) = brute_nearest(&m, q);
            prop_assert_eq!(i as usize, bi);
            prop_assert!((f64::from(d) - bd.sqrt()).abs() <= 1e-5 * (1.0 + bd.sqrt()));
        }
    }

    #[test]
    fn merge_adds_counts_and_linear_sums(a in dataset(4, 300), b in dataset(4, 300), t in 0.1f64..2.0) {
        let mut ma = Birch::new(4, params(t, 10)).unwrap();
        ma.insert_batch(&a).unwrap();
        let mut mb = Birch::new(4, params(t, 10)).unwrap();
        mb.insert_batch(&b).unwrap();
        let (na, la) = sums(&ma);
        let (nb, lb) = sums(&mb);
        ma.merge(&mb).unwrap();
        let (n, l) = sums(&ma);
        prop_assert_eq!(n, na + nb);
        prop_assert_eq!(ma.samples_seen(), na + nb);
        for k in 0..4 {
            prop_assert!((l[k] - la[k] - lb[k]).abs() < 1e-9 * (1.0 + l[k].abs()));
        }
        let other_dim = Birch::new(3, params(t, 10)).unwrap();
        prop_assert!(ma.merge(&other_dim).is_err());
    }

    #[test]
    fn save_load_round_trip_is_identical(data in dataset(8, 300), more in dataset(8, 100), t in 0.1f64..2.0) {
        let mut m = Birch::new(8, params(t, 6)).unwrap();
        m.insert_batch(&data).unwrap();
        let path = temp_path(&format!("rt-{}.birch", data.len()));
        m.save(&path).unwrap();
        let mut loaded = Birch::load_with_dim(&path, 8).unwrap();
        prop_assert_eq!(&loaded, &m);
        // Continuing after a reload ends where never saving would.
        m.insert_batch(&more).unwrap();
        loaded.insert_batch(&more).unwrap();
        prop_assert_eq!(loaded.centers(), m.centers());
        prop_assert_eq!(loaded.to_bytes(), m.to_bytes());
    }
}

/// Every answer of `nearest_batch` is the exhaustive f64 search's (the same subcluster,
/// or one exactly as near), with its distance.
fn assert_nearest_exact(m: &Birch, queries: &[f32]) {
    common::assert_nearest_exact("", m, queries);
}

/// Many small leaves in 2-D: queries near leaf borders need the branch-and-bound to
/// open the right neighbours.
#[test]
fn nearest_is_exact_across_leaf_borders() {
    let mut m = Birch::new(2, params(0.02, 3)).unwrap();
    let data: Vec<f32> = (0..3000u32)
        .flat_map(|i| {
            let h = i.wrapping_mul(2_654_435_761);
            [(h % 1000) as f32 * 0.01, ((h / 1000) % 1000) as f32 * 0.01]
        })
        .collect();
    m.insert_batch(&data).unwrap();
    let queries: Vec<f32> = (0..4000u32)
        .map(|i| (i.wrapping_mul(40_503) % 10_007) as f32 * 0.001)
        .collect();
    assert_nearest_exact(&m, &queries);
}

/// Enough leaves for the search to put them in groups (blobs in 32-d, as latents are):
/// queries in the blobs, between two blobs, far outside all of them and exactly at
/// centres get the exhaustive search's answer (every kernel: tests/kernels.rs).
#[test]
fn nearest_is_exact_with_grouped_leaves() {
    use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
    let dim = 32;
    let mut rng = Rng::new(7);
    let blobs = blob_centers(&mut rng, 20, dim, 3.0);
    let samples = blob_samples(&mut rng, &blobs, dim, 6_000, 0.3);
    let mut queries = blob_samples(&mut rng, &blobs, dim, 3_000, 0.3);
    for i in 0..400 {
        let (a, b) = (i % 20, (i * 7 + 3) % 20);
        let w = (i % 11) as f64 / 10.0;
        queries.extend(
            (0..dim).map(|k| (blobs[a * dim + k] * w + blobs[b * dim + k] * (1.0 - w)) as f32),
        );
        queries.extend((0..dim).map(|_| (rng.normal() * 30.0) as f32));
    }
    let mut m = Birch::new(dim, params(1.35, 50)).unwrap();
    m.insert_batch(&samples).unwrap();
    queries.extend(m.centers().iter().take(dim * 300).map(|&c| c as f32));
    assert_nearest_exact(&m, &queries);
}

/// Subclusters along a line, so that a group of leaves is long and its neighbours'
/// leaves are short: a query at a centre on a group's rim has a tight upper bound from
/// the next group, and a group ball 20 % too small drops the centre itself. (Near
/// the origin: the f32 rounding margin grows with the norms.)
#[test]
fn nearest_is_exact_at_group_rims() {
    let mut m = Birch::new(2, params(0.0003, 3)).unwrap();
    let data: Vec<f32> = (0..4000u32)
        .flat_map(|i| {
            let jitter = (i.wrapping_mul(2_654_435_761) % 1000) as f32 * 2e-7;
            [(i as f32 - 2000.0) * 0.001 + jitter, 0.05]
        })
        .collect();
    m.insert_batch(&data).unwrap();
    let queries: Vec<f32> = m.centers().iter().map(|&c| c as f32 + 1e-6).collect();
    assert_nearest_exact(&m, &queries);
}

/// One wide leaf of points at doubling distances: the search's index splits it once per
/// point, and still answers as the exhaustive search.
#[test]
fn nearest_is_exact_in_a_leaf_of_doubling_distances() {
    let mut m = Birch::new(2, params(1e-3, 1000)).unwrap();
    let data: Vec<f32> = (0..50).flat_map(|i| [2f32.powi(i), 1.0]).collect();
    m.insert_batch(&data).unwrap();
    assert_eq!(m.len(), 50);
    let queries: Vec<f32> = data.iter().map(|x| x * 1.01).collect();
    for (q, (i, _)) in queries.chunks(2).zip(m.nearest_batch(&queries).unwrap()) {
        let (bi, _) = brute_nearest(&m, q);
        assert_eq!(i as usize, bi, "query {q:?}");
    }
}

/// Centres so large that their squared norms overflow f32: the f32 scores carry no
/// information, and the search must still answer as the exhaustive f64 search (every
/// centre becomes a candidate), with grouped leaves.
#[test]
fn nearest_is_exact_past_the_f32_range() {
    let mut m = Birch::new(2, params(1e17, 3)).unwrap();
    let data: Vec<f32> = (0..2000u32)
        .flat_map(|i| {
            let h = i.wrapping_mul(2_654_435_761);
            [(h % 1000) as f32 * 1e18, ((h / 1000) % 1000) as f32 * 1e18]
        })
        .collect();
    m.insert_batch(&data).unwrap();
    let queries: Vec<f32> = (0..600u32)
        .map(|i| (i.wrapping_mul(40_503) % 10_007) as f32 * 1e17)
        .collect();
    assert_nearest_exact(&m, &queries);
}

/// A file whose checksum is right but whose sums cannot come from samples (NaN, ∞, a
/// squared sum below what its linear sum allows) is refused with the reason: loaded, it
/// would answer every query with NaN and be saved again.
#[test]
fn poisoned_files_with_a_valid_checksum_are_refused() {
    let mut m = Birch::new(2, params(0.3, 3)).unwrap();
    m.insert(&[3.0, 4.0]).unwrap();
    let bytes = m.to_bytes();
    // Replaces the `nth` occurrence of `from` in the payload (the wire order is n,
    // linear sum, squared sum, centroid, squared norm) and fixes the checksum.
    let poison = |from: f64, nth: usize, to: f64| -> Vec<u8> {
        let mut b = bytes.clone();
        let (from, to) = (from.to_le_bytes(), to.to_le_bytes());
        let at = (24..b.len() - 8)
            .filter(|&i| b[i..i + 8] == from)
            .nth(nth)
            .expect("the value is in the payload");
        b[at..at + 8].copy_from_slice(&to);
        let crc = crc32fast::hash(&b[24..]);
        b[20..24].copy_from_slice(&crc.to_le_bytes());
        b
    };
    let path = std::path::Path::new("poisoned.birch");
    assert!(Birch::from_bytes(&bytes, path).is_ok());
    for (from, nth, to, why) in [
        (3.0, 0, f64::NAN, "NaN or infinite"),
        (3.0, 1, f64::INFINITY, "NaN or infinite"),
        (25.0, 0, 1.0, "squared sum"),
        (4.0, 1, 40.0, "centre disagrees"),
        (25.0, 1, 2.0, "centre disagrees"),
    ] {
        match Birch::from_bytes(&poison(from, nth, to), path) {
            Err(BirchError::BadFile { reason, .. }) => assert!(reason.contains(why), "{reason}"),
            other => panic!("{from} → {to}: {other:?}"),
        }
    }
}

/// Saving onto a symbolic link replaces the file it points to and keeps the link; an
/// existing file keeps its permissions; a temporary file a killed save left is removed.
#[cfg(unix)]
#[test]
fn saves_write_through_links_keep_permissions_and_clear_stale_temporaries() {
    use std::os::unix::fs::{symlink, PermissionsExt};
    let dir = temp_path("links");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("store")).unwrap();
    let target = dir.join("store/experience.birch");
    let link = dir.join("experience.birch");
    let mut m = Birch::new(2, params(0.3, 3)).unwrap();
    m.insert(&[1.0, 2.0]).unwrap();
    m.save(&target).unwrap();
    std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o600)).unwrap();
    symlink("store/experience.birch", &link).unwrap();
    // A process id that cannot be running (above Linux's pid_max).
    let stale = dir.join("store/.experience.birch.tmp-4294967295");
    std::fs::write(&stale, b"half a model").unwrap();
    m.insert(&[5.0, 5.0]).unwrap();
    m.save(&link).unwrap();
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(Birch::load(&target).unwrap(), m);
    let mode = std::fs::metadata(&target).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o600);
    assert!(!stale.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The experience loader on damaged copies of a real model file, half of them with the
/// checksum made right so that the damage reaches the decoder and the checks behind
/// it: an error, or a model that answers queries with finite distances.
#[test]
fn the_loader_survives_damaged_model_files() {
    let mut m = Birch::new(3, params(0.2, 4)).unwrap();
    let data: Vec<f32> = (0..300u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) % 1000) as f32 / 250.0)
        .collect();
    m.insert_batch(&data).unwrap();
    let seeds = vec![
        m.to_bytes(),
        Birch::new(3, params(0.2, 4)).unwrap().to_bytes(),
    ];
    let path = std::path::Path::new("fuzzed.birch");
    let mut fixed = false;
    let cases = mutate::fuzz("experience_file", &seeds, |input| {
        let mut bytes = input.to_vec();
        fixed = !fixed;
        if fixed && bytes.len() >= 24 {
            let crc = crc32fast::hash(&bytes[24..]);
            bytes[20..24].copy_from_slice(&crc.to_le_bytes());
        }
        if let Ok(model) = Birch::from_bytes(&bytes, path) {
            let query = vec![0.5; model.dim()];
            if let Some((_, d2)) = model.nearest(&query).unwrap() {
                assert!(d2.is_finite(), "a loaded model answered {d2}");
            }
        }
    });
    assert!(cases > 1000, "{cases} cases");
}
