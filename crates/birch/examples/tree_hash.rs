//! Prints a hash of the trees BIRCH builds, and of the nearest answers it gives, for a
//! fixed set of thresholds and branching factors on seeded blob data.
//!
//! Why: a change meant to make insertion or search faster without changing a single
//! decision is checked by running this on the build before and after it: every line
//! must match. (Each hash covers every subcluster's count, linear sum, squared sum,
//! centroid and squared norm, bit for bit, and the index and f32 distance of 10 000
//! nearest answers.)
//!
//! `cargo run --release -p trav-birch --example tree_hash`

use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn eat(&mut self, word: u64) {
        self.0 ^= word;
        self.0 = self.0.wrapping_mul(0x100_0000_01b3);
    }
}

fn main() -> Result<(), trav_birch::BirchError> {
    let dim = 32;
    let mut rng = Rng::new(0);
    let centers = blob_centers(&mut rng, 20, dim, 3.0);
    let samples = blob_samples(&mut rng, &centers, dim, 20_000, 0.3);
    let queries = blob_samples(&mut rng, &centers, dim, 10_000, 0.3);
    for threshold in [0.5, 1.0, 1.35, 1.67, 3.0] {
        for (branching_factor, n) in [(50usize, 20_000usize), (7, 5_000), (3, 3_000)] {
            let params = BirchParams {
                threshold,
                branching_factor,
                ..BirchParams::default()
            };
            let mut model = Birch::new(dim, params)?;
            model.insert_batch(&samples[..n * dim])?;
            let mut hash = Fnv(0xcbf2_9ce4_8422_2325);
            for cf in model.subclusters() {
                hash.eat(cf.n);
                for v in cf.linear_sum.iter().chain(cf.centroid()) {
                    hash.eat(v.to_bits());
                }
                hash.eat(cf.squared_sum.to_bits());
                hash.eat(cf.sq_norm.to_bits());
            }
            for (index, distance) in model.nearest_batch(&queries)? {
                hash.eat(u64::from(index));
                hash.eat(u64::from(distance.to_bits()));
            }
            println!(
                "threshold {threshold}, branching factor {branching_factor}, {n} samples: \
                 {} subclusters, hash {:016x}",
                model.len(),
                hash.0
            );
        }
    }
    Ok(())
}
