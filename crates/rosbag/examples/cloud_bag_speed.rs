//! Writes a rosbag2 MCAP bag of synthetic LiDAR clouds, then times reading it back:
//! decoding every PointCloud2 and summing its finite x, y, z.
//!
//! `cargo run --release -p trav-rosbag --example cloud_bag_speed -- OUT_DIR [MEGABYTES]`

use std::time::Instant;

use trav_rosbag::mcap_bag::{BagReader, BagWriter};
use trav_rosbag::msg::{Header, PointCloud2, PointField, Time};
use trav_rosbag::pointcloud::build_cloud;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .get(1)
        .ok_or("usage: cloud_bag_speed OUT_DIR [MEGABYTES]")?;
    let megabytes: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1024);
    // An OS1-64-like scan: 64 × 1024 points of x, y, z, intensity (f32), ring (u16).
    let fields = [
        ("x", PointField::FLOAT32),
        ("y", PointField::FLOAT32),
        ("z", PointField::FLOAT32),
        ("intensity", PointField::FLOAT32),
        ("ring", PointField::UINT16),
    ];
    let mut values = Vec::with_capacity(65_536 * 5);
    for ring in 0..64 {
        for col in 0..1024 {
            let a = col as f64 / 1024.0 * std::f64::consts::TAU;
            let r = 5.0 + 20.0 * ((ring * 7 + col * 13) % 97) as f64 / 97.0;
            let el = (ring as f64 - 32.0) * 0.0077;
            values.extend_from_slice(&[
                r * a.cos(),
                r * a.sin(),
                r * el.sin(),
                ((col * 31) % 255) as f64,
                ring as f64,
            ]);
        }
    }
    let cloud = build_cloud(
        Header {
            stamp: Time::default(),
            frame_id: "os_sensor".into(),
        },
        &fields,
        &values,
    )?;
    let scans = (megabytes << 20) / cloud.data.len();
    let t = Instant::now();
    let mut w = BagWriter::create(out)?;
    for i in 0..scans as u64 {
        let mut c = cloud.clone();
        c.header.stamp = Time::from_nanos(i * 100_000_000);
        w.write("/os_cloud_node/points", i * 100_000_000, &c)?;
    }
    let dir = w.finish()?;
    let payload_mb = (scans * cloud.data.len()) as f64 / 1e6;
    let file_mb = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok())
        .map(|e| e.metadata().map(|m| m.len()).unwrap_or(0))
        .sum::<u64>() as f64
        / 1e6;
    println!("wrote {scans} clouds, {payload_mb:.0} MB of payload ({file_mb:.0} MB on disk, zstd) in {:.2} s", t.elapsed().as_secs_f64());
    for round in 1..=3 {
        let t = Instant::now();
        let mut sum = 0.0;
        let mut n = 0usize;
        BagReader::open(&dir)?.for_each(Some(&["/os_cloud_node/points"]), None, |m| {
            let c: PointCloud2 = m.decode()?;
            let view = c.view().map_err(|e| trav_rosbag::BagError::Format {
                path: dir.clone(),
                reason: e.to_string(),
            })?;
            for p in view.xyz().map_err(|e| trav_rosbag::BagError::Format {
                path: dir.clone(),
                reason: e.to_string(),
            })? {
                sum += p[0] + p[1] + p[2];
                n += 1;
            }
            Ok(())
        })?;
        let s = t.elapsed().as_secs_f64();
        println!("round {round}: read + decode + xyz of {n} points in {s:.2} s: {:.0} MB/s of payload (checksum {sum:.1})", payload_mb / s);
    }
    Ok(())
}
