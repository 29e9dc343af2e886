//! Sliding-window patch reads and sub-map copies on a 1000×1000 map with the four
//! layers the encoder reads (r, g, b, elevation).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use trav_gridmap::{EdgePolicy, GridGeometry, GridMap, Index, Region, Size, WindowSpec};

const LAYERS: [&str; 4] = ["r", "g", "b", "elevation"];

fn map_1000() -> GridMap {
    let g = GridGeometry::new(0.1, Size::square(1000), [0.0, 0.0]).unwrap();
    let mut map = GridMap::new(g, "map");
    for (k, name) in LAYERS.iter().enumerate() {
        let data = (0..g.size().cells())
            .map(|i| ((i * (k + 3)) % 97) as f32 / 97.0)
            .collect();
        map.insert_layer(*name, data).unwrap();
    }
    map
}

fn sliding_windows(c: &mut Criterion) {
    let map = map_1000();
    let spec = WindowSpec::square(16, 2, EdgePolicy::Inside);
    let windows = map.geometry().sliding_windows(spec).unwrap().count() as u64;
    let mut group = c.benchmark_group("sliding_window_16x16_step2_1000x1000");
    group.sample_size(10);
    group.throughput(Throughput::Elements(windows * 256));
    group.bench_function("positions", |b| {
        b.iter(|| {
            let mut acc = 0i64;
            for w in map.geometry().sliding_windows(spec).unwrap() {
                acc += w.cells.start_x;
            }
            black_box(acc)
        })
    });
    group.bench_function("read_4_layers", |b| {
        let reader = map.patch_reader(&LAYERS).unwrap();
        let mut patch = vec![0.0f32; 4 * 256];
        b.iter(|| {
            let mut acc = 0.0f32;
            for w in map.geometry().sliding_windows(spec).unwrap() {
                reader.read(&w, &mut patch).unwrap();
                acc += patch[0];
            }
            black_box(acc)
        })
    });
    group.finish();
}

fn submap_copy(c: &mut Criterion) {
    let map = map_1000();
    let mut group = c.benchmark_group("submap_copy_4_layers_1000x1000");
    for n in [16usize, 100, 500] {
        group.throughput(Throughput::Elements((n * n) as u64));
        let region = Region::new(Index::new(250, 250), Size::square(n));
        group.bench_with_input(BenchmarkId::from_parameter(n), &region, |b, r| {
            b.iter(|| black_box(map.submap(*r).unwrap()))
        });
    }
    group.finish();
}

fn move_map(c: &mut Criterion) {
    let mut map = map_1000();
    let mut group = c.benchmark_group("move_4_layers_1000x1000");
    group.throughput(Throughput::Elements(1_000_000));
    let mut flip = 1i64;
    group.bench_function("shift_7x3_cells", |b| {
        b.iter(|| {
            flip = -flip;
            map.shift_by(7 * flip, 3 * flip);
        })
    });
    group.finish();
}

criterion_group!(benches, sliding_windows, submap_copy, move_map);
criterion_main!(benches);
