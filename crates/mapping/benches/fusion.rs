//! Points/s fusing an OS1-64-size cloud (65 536 points) into a 500 × 500 map, without
//! and with one camera: `cargo bench -p trav-mapping`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use trav_mapping::bench_support::{fuser_with_camera, os1_like_cloud};
use trav_mapping::Points;

fn fusion(c: &mut Criterion) {
    let cloud = os1_like_cloud(65_536);
    let mut group = c.benchmark_group("fusion");
    group.throughput(Throughput::Elements(cloud.len() as u64));
    for camera in [false, true] {
        let name = if camera {
            "os1_64_cloud_one_camera"
        } else {
            "os1_64_cloud"
        };
        let (mut fuser, stamp) = fuser_with_camera(camera);
        let mut t = stamp;
        group.bench_function(name, |b| {
            b.iter(|| {
                t += 1;
                fuser
                    .fuse(
                        "/points",
                        t,
                        "lidar",
                        Points {
                            xyz: &cloud,
                            rgb: None,
                        },
                    )
                    .expect("fused")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, fusion);
criterion_main!(benches);
