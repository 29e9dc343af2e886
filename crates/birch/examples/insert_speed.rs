//! Times insertion alone on the bench's samples (or seeded blobs), one threshold at a
//! time, so that a profiler (or another allocator, by `LD_PRELOAD`) sees only it.
//!
//! `cargo run --release -p trav-birch --example insert_speed -- [DIR] [THRESHOLD] [REPEATS]`

use std::time::Instant;
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let dim = 32;
    let samples = match args.get(1).filter(|a| a.as_str() != "-") {
        Some(dir) => {
            let path = std::path::Path::new(dir).join("samples.f32");
            let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect()
        }
        None => {
            let mut rng = Rng::new(0);
            let centers = blob_centers(&mut rng, 20, dim, 3.0);
            blob_samples(&mut rng, &centers, dim, 20_000, 0.3)
        }
    };
    let threshold: f64 = args.get(2).map_or(Ok(0.5), |a| a.parse())?;
    let repeats: usize = args.get(3).map_or(Ok(20), |a| a.parse())?.max(1);
    let params = BirchParams {
        threshold,
        ..BirchParams::default()
    };
    let mut times = Vec::new();
    let mut subclusters = 0;
    for _ in 0..repeats {
        let t = Instant::now();
        let mut model = Birch::new(dim, params)?;
        model.insert_batch(&samples)?;
        subclusters = model.len();
        drop(model);
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let n = samples.len() / dim;
    println!(
        "threshold {threshold}: {n} samples into {subclusters} subclusters: median {:.2} ms ({:.3e} /s), min {:.2} ms",
        median * 1e3,
        n as f64 / median,
        times[0] * 1e3
    );
    Ok(())
}
