//! A small mutation fuzzer that `cargo test` runs: the properties of the cargo-fuzz
//! targets, checked on damaged copies of valid inputs for a bounded time. It is not
//! coverage-guided (run cargo-fuzz for depth); it checks what a damaged real file does.
//! The time per target is `TRAV_FUZZ_SECONDS` (default 4 s).

use std::time::{Duration, Instant};

/// xorshift64*: reproducible damage from a seed.
pub struct Mutator(u64);

/// Values that break length fields and counters.
const INTERESTING: [u64; 8] = [
    0,
    1,
    0x7F,
    0xFF,
    0x7FFF_FFFF,
    0xFFFF_FFFF,
    0x7FFF_FFFF_FFFF_FFFF,
    u64::MAX,
];

impl Mutator {
    pub fn new(seed: u64) -> Self {
        Mutator(seed.max(1))
    }

    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// A copy of `input` with one to four pieces of damage.
    pub fn mutate(&mut self, input: &[u8]) -> Vec<u8> {
        let mut out = input.to_vec();
        for _ in 0..1 + self.below(4) {
            if out.is_empty() {
                out.push(self.next() as u8);
                continue;
            }
            let at = self.below(out.len());
            match self.below(6) {
                0 => out[at] ^= 1 << self.below(8),
                1 => out[at] = self.next() as u8,
                2 => {
                    let value = INTERESTING[self.below(INTERESTING.len())].to_le_bytes();
                    let width = [1, 2, 4, 8][self.below(4)];
                    let end = (at + width).min(out.len());
                    out[at..end].copy_from_slice(&value[..end - at]);
                }
                3 => {
                    let end = (at + 1 + self.below(64)).min(out.len());
                    out.drain(at..end);
                }
                4 => {
                    let end = (at + 1 + self.below(64)).min(out.len());
                    let piece = out[at..end].to_vec();
                    let to = self.below(out.len());
                    out.splice(to..to, piece);
                }
                _ => out.truncate(at),
            }
        }
        out
    }
}

/// Runs `check` on damaged copies of `seeds` until the time budget is spent; returns
/// how many inputs were checked. A panic is re-raised naming the file the input that
/// caused it was saved to.
pub fn fuzz(name: &str, seeds: &[Vec<u8>], mut check: impl FnMut(&[u8])) -> usize {
    let seconds: f64 = std::env::var("TRAV_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4.0);
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let mut mutator = Mutator::new(0x5EED ^ name.len() as u64);
    let mut cases = 0;
    while Instant::now() < deadline {
        let seed = &seeds[mutator.below(seeds.len())];
        let input = mutator.mutate(seed);
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&input)));
        if outcome.is_err() {
            let path = std::env::temp_dir().join(format!("trav-fuzz-{name}-{cases}.bin"));
            let _ = std::fs::write(&path, &input);
            panic!(
                "{name}: case {cases} panicked; its input is in {}",
                path.display()
            );
        }
        cases += 1;
    }
    eprintln!("fuzz {name}: {cases} damaged inputs in {seconds} s, none panicked");
    cases
}
