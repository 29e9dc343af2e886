use trav_birch::synthetic::*;
use trav_birch::*;
fn main() {
    let mut rng = Rng::new(0);
    let c = blob_centers(&mut rng, 20, 32, 3.0);
    let x = blob_samples(&mut rng, &c, 32, 20000, 0.3);
    let q = blob_samples(
        &mut rng,
        &c,
        32,
        std::env::var("NQ")
            .map(|v| v.parse().unwrap())
            .unwrap_or(60000),
        0.3,
    );
    for t in [1.67, 1.35] {
        let mut m = Birch::new(
            32,
            BirchParams {
                threshold: t,
                ..Default::default()
            },
        )
        .unwrap();
        m.insert_batch(&x).unwrap();
        let idx = m.index();
        println!("t {t} subclusters {} leaves {}", m.len(), idx.leaves());
        let t0 = std::time::Instant::now();
        let r = m.nearest_batch(&q).unwrap();
        println!(
            "  nearest {:?} mean d {}",
            t0.elapsed(),
            r.iter().map(|p| p.1 as f64).sum::<f64>() / r.len() as f64
        );
        let mut order: Vec<usize> = (0..r.len()).collect();
        order.sort_by_key(|&i| r[i].0);
        let qs: Vec<f32> = order
            .iter()
            .flat_map(|&i| q[i * 32..(i + 1) * 32].iter().copied())
            .collect();
        let t0 = std::time::Instant::now();
        let _ = m.nearest_batch(&qs).unwrap();
        println!("  sorted queries {:?}", t0.elapsed());
    }
}
#[allow(dead_code)]
fn sorted_probe() {}
