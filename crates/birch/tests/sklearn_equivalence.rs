//! Same decisions as scikit-learn's Birch: fixtures written by
//! `scripts/peers/birch_fixtures.py` (committed under tests/fixtures, and regenerated
//! live by CI into `$TRAV_BIRCH_FIXTURES` against the installed scikit-learn).
//!
//! The *order* of scikit-learn's subclusters is not a property of the algorithm: each
//! node split starts from the farthest pair (i, j), found as the first maximum of a
//! distance matrix that is symmetric in exact arithmetic, so whether i or j seeds the
//! first half is decided by BLAS rounding (seen: dist[1][0] > dist[0][1] by 1e-13).
//! The two halves then swap places in the leaf chain. So the subclusters are compared
//! as a set — same number, each centre within 1e-6 of exactly one of scikit-learn's —
//! and labels and predictions are compared through that matching.

use std::path::PathBuf;

use serde_json::Value;
use trav_birch::{Birch, BirchParams};

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn flat_f32(rows: &[Vec<f64>]) -> Vec<f32> {
    rows.iter()
        .flatten()
        .map(|&x| {
            let v = x as f32;
            assert_eq!(f64::from(v), x, "fixture values must be f32-representable");
            v
        })
        .collect()
}

fn ints(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect()
}

#[test]
fn matches_scikit_learn_on_every_fixture() {
    let dir = std::env::var_os("TRAV_BIRCH_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures"));
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("fixture folder {}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 10,
        "expected the fixture set in {}, found {}",
        dir.display(),
        files.len()
    );
    let (mut cases, mut in_order) = (0, 0);
    for path in files {
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let name = doc["name"].as_str().unwrap();
        let dim = doc["dim"].as_u64().unwrap() as usize;
        let params = BirchParams {
            threshold: doc["threshold"].as_f64().unwrap(),
            branching_factor: doc["branching_factor"].as_u64().unwrap() as usize,
            ..BirchParams::default()
        };
        let samples = flat_f32(&rows(&doc["samples"]));
        let mut model = Birch::new(dim, params).unwrap();
        model.insert_batch(&samples).unwrap();

        let expected = rows(&doc["centers"]);
        assert_eq!(model.len(), expected.len(), "{name}: number of subclusters");
        let centers = model.centers();
        // ours[i] = the scikit-learn subcluster our subcluster i is.
        let mut ours_to_theirs = vec![usize::MAX; model.len()];
        let mut taken = vec![false; expected.len()];
        for (i, got) in centers.chunks(dim).enumerate() {
            let close = |w: &Vec<f64>| w.iter().zip(got).all(|(a, b)| (a - b).abs() <= 1e-6);
            let matches: Vec<usize> = (0..expected.len())
                .filter(|&j| close(&expected[j]))
                .collect();
            let j = *matches.iter().find(|&&j| !taken[j]).unwrap_or_else(|| {
                panic!("{name}: our centre {i} matches no unused scikit-learn centre")
            });
            taken[j] = true;
            ours_to_theirs[i] = j;
        }
        in_order += usize::from(ours_to_theirs.iter().enumerate().all(|(i, &j)| i == j));
        assert_eq!(
            model.sizes().iter().sum::<u64>() as usize,
            samples.len() / dim,
            "{name}: sizes"
        );

        let theirs = |pairs: Vec<(u32, f32)>| -> Vec<u32> {
            pairs
                .iter()
                .map(|p| ours_to_theirs[p.0 as usize] as u32)
                .collect()
        };
        let labels = theirs(model.nearest_batch(&samples).unwrap());
        assert_eq!(
            labels,
            ints(&doc["labels"]),
            "{name}: labels_ of the training samples"
        );
        let queries = flat_f32(&rows(&doc["queries"]));
        let predicted = theirs(model.nearest_batch(&queries).unwrap());
        assert_eq!(predicted, ints(&doc["predict"]), "{name}: predict");
        let labels_only: Vec<u32> = model.predict(&queries).unwrap();
        let labels_only: Vec<u32> = labels_only
            .iter()
            .map(|&i| ours_to_theirs[i as usize] as u32)
            .collect();
        assert_eq!(labels_only, predicted, "{name}: predict (indices only)");
        // The single-query path agrees with the batch path.
        for (q, want) in queries.chunks(dim).zip(&predicted).take(20) {
            let (i, _) = model.nearest(q).unwrap().unwrap();
            assert_eq!(ours_to_theirs[i] as u32, *want, "{name}: nearest");
        }
        cases += 1;
    }
    eprintln!("{cases} cases match scikit-learn; {in_order} of them also in scikit-learn's order");
}
