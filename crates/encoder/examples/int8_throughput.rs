//! Throughput of the int8 VAE engine on this machine, for profiling (`perf record`)
//! and quick comparisons: best of 15 rounds of 3 × 8 192 procedural patches.
//!
//! `cargo run --release -p trav-encoder --example int8_throughput`; cap the kernel with
//! `TRAV_INT8_KERNEL=vnni|portable`, the threads with `RAYON_NUM_THREADS`.

use trav_encoder::synthetic::{draw_procedural_patch, Augment};
use trav_encoder::{Encoder, QuantisedVae, PATCH_LEN};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n = 8192;
    let mut raw = vec![0.0; n * PATCH_LEN];
    for (i, p) in raw.chunks_exact_mut(PATCH_LEN).enumerate() {
        draw_procedural_patch(&Augment::default(), i as u64, p);
    }
    let q = QuantisedVae::default_model()?;
    let mut out = vec![0.0; n * q.dim()];
    let mut best = f64::MAX;
    for _ in 0..15 {
        let t = std::time::Instant::now();
        for _ in 0..3 {
            q.encode_into(&raw, &mut out)?;
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "{}: {:.1} k patches/s ({} threads)",
        q.kernel().name(),
        3.0 * n as f64 / best / 1e3,
        rayon::current_num_threads()
    );
    Ok(())
}
