use std::time::Instant;
use trav_birch::{Birch, BirchParams};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let bytes = std::fs::read(format!("{}/samples.f32", args[1])).unwrap();
    let s: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let t: f64 = args[2].parse().unwrap();
    let reps: usize = args[3].parse().unwrap();
    let mut times = vec![];
    let keep: Vec<f32> = vec![1.0; 64 << 20]; // keeps glibc from trimming the heap between fits
    for _ in 0..reps {
        let st = Instant::now();
        let mut m = Birch::new(
            32,
            BirchParams {
                threshold: t,
                ..BirchParams::default()
            },
        )
        .unwrap();
        m.insert_batch(&s).unwrap();
        std::hint::black_box(&m);
        drop(m);
        times.push(st.elapsed().as_secs_f64());
    }
    std::hint::black_box(&keep);
    times.sort_by(f64::total_cmp);
    println!("t{t}: median {:.2} ms", times[reps / 2] * 1e3);
}
