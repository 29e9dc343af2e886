use trav_birch::synthetic::*;
use trav_birch::*;
fn main() {
    let mut rng = Rng::new(0);
    let c = blob_centers(&mut rng, 20, 32, 3.0);
    let x = blob_samples(&mut rng, &c, 32, 20000, 0.3);
    for _ in 0..20 {
        for t in [0.5, 1.35, 1.67] {
            let mut m = Birch::new(
                32,
                BirchParams {
                    threshold: t,
                    ..Default::default()
                },
            )
            .unwrap();
            m.insert_batch(&x).unwrap();
            std::hint::black_box(m.len());
        }
    }
}
