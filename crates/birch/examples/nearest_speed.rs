//! Times the batched nearest search on the bench's data files (or seeded blobs), one
//! threshold at a time, so a profiler sees only the search.
//!
//! `cargo run --release -p trav-birch --example nearest_speed -- [DIR] [THRESHOLD] [REPEATS]`

use std::time::Instant;
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

type Error = Box<dyn std::error::Error>;

fn read_f32(path: &std::path::Path) -> Result<Vec<f32>, Error> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let dim = 32;
    let (samples, queries) = match args.get(1).filter(|a| a.as_str() != "-") {
        Some(dir) => {
            let dir = std::path::Path::new(dir);
            (
                read_f32(&dir.join("samples.f32"))?,
                read_f32(&dir.join("queries.f32"))?,
            )
        }
        None => {
            let mut rng = Rng::new(0);
            let centers = blob_centers(&mut rng, 20, dim, 3.0);
            let s = blob_samples(&mut rng, &centers, dim, 20_000, 0.3);
            let q = blob_samples(&mut rng, &centers, dim, 60_000, 0.3);
            (s, q)
        }
    };
    let threshold: f64 = args.get(2).map_or(Ok(1.35), |a| a.parse())?;
    let repeats: usize = args.get(3).map_or(Ok(20), |a| a.parse())?.max(1);
    let params = BirchParams {
        threshold,
        ..BirchParams::default()
    };
    // TRAV_NO_INT8=1: the f32 cell scores, for comparison with the 8-bit ones.
    if std::env::var_os("TRAV_NO_INT8").is_some() {
        trav_birch::nearest::use_int8(false);
    }
    let mut model = Birch::new(dim, params)?;
    model.insert_batch(&samples)?;
    let started = Instant::now();
    model.index();
    let build_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut times = Vec::new();
    // TRAV_PREDICT=1: `predict` (indices only) instead of `nearest_batch`.
    let predict = std::env::var_os("TRAV_PREDICT").is_some();
    let (mut check, mut labels) = (0u64, 0u64);
    let hash = |h: u64, x: u64| (h ^ x).wrapping_mul(0x100_0000_01b3);
    for _ in 0..repeats {
        let t = Instant::now();
        if predict {
            let out = model.predict(&queries)?;
            times.push(t.elapsed().as_secs_f64());
            labels = out.iter().fold(0, |h, &i| hash(h, u64::from(i)));
        } else {
            let out = model.nearest_batch(&queries)?;
            times.push(t.elapsed().as_secs_f64());
            check = out.iter().fold(0, |h, &(i, d)| {
                hash(h, u64::from(i) ^ u64::from(d.to_bits()) << 32)
            });
            labels = out.iter().fold(0, |h, &(i, _)| hash(h, u64::from(i)));
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "threshold {threshold}: {} subclusters, {} leaves in {} groups ({} cells quantized, scan {}, route depth {}), {} queries: median {:.2} ms ({:.3e} /s), answers {check:016x}, labels {labels:016x}, index built in {build_ms:.2} ms",
        model.len(),
        model.index().leaves(),
        model.index().groups(),
        model.index().quantized_cells(),
        model.index().scans_every_block(),
        model.index().route_depth(),
        queries.len() / dim,
        median * 1e3,
        (queries.len() / dim) as f64 / median
    );
    Ok(())
}
