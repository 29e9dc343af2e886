//! Insertion and nearest search on reference_stack-like data: 20 blobs in 32-d
//! (spread 3, noise 0.3), 20 000 samples, 60 000 queries.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};

const DIM: usize = 32;

fn data() -> (Vec<f32>, Vec<f32>) {
    let mut rng = Rng::new(0);
    let centers = blob_centers(&mut rng, 20, DIM, 3.0);
    (
        blob_samples(&mut rng, &centers, DIM, 20_000, 0.3),
        blob_samples(&mut rng, &centers, DIM, 60_000, 0.3),
    )
}

fn model(samples: &[f32], threshold: f64) -> Birch {
    let mut m = Birch::new(
        DIM,
        BirchParams {
            threshold,
            ..BirchParams::default()
        },
    )
    .unwrap();
    m.insert_batch(samples).unwrap();
    m
}

fn insert(c: &mut Criterion) {
    let (samples, _) = data();
    let mut group = c.benchmark_group("birch_insert_20000x32");
    group.sample_size(10);
    group.throughput(Throughput::Elements(20_000));
    for threshold in [0.5, 1.35, 1.67] {
        group.bench_with_input(
            BenchmarkId::from_parameter(threshold),
            &threshold,
            |b, &t| b.iter(|| black_box(model(&samples, t))),
        );
    }
    group.finish();
}

fn nearest(c: &mut Criterion) {
    let (samples, queries) = data();
    let mut group = c.benchmark_group("birch_nearest_60000x32");
    group.sample_size(10);
    group.throughput(Throughput::Elements(60_000));
    for threshold in [1.67, 1.35] {
        let m = model(&samples, threshold);
        m.centres();
        group.bench_with_input(BenchmarkId::new("subclusters", m.len()), &m, |b, m| {
            b.iter(|| black_box(m.nearest_batch(&queries).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, insert, nearest);
criterion_main!(benches);
