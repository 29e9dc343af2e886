//! `trav bench`: the figures the crate READMEs quote, measured on this machine.
//!
//! Each workload runs a few times and reports the median, so one noisy run does not
//! move the figure; `--json` prints the same numbers for scripts that compare them with
//! a peer measured in the same run.

use std::hint::black_box;
use std::time::Instant;

use anyhow::Result;
use serde::Serialize;
use trav_gridmap::{EdgePolicy, GridGeometry, GridMap, Index, Region, Size, WindowSpec};

#[derive(Debug, Serialize)]
pub struct BenchResult {
    pub name: String,
    /// What one unit of `per_s` is.
    pub unit: &'static str,
    pub repeats: usize,
    pub median_s: f64,
    pub min_s: f64,
    pub per_s: f64,
}

fn measure(
    name: &str,
    unit: &'static str,
    units: f64,
    repeats: usize,
    mut f: impl FnMut(),
) -> BenchResult {
    f(); // warm caches and page in memory
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    BenchResult {
        name: name.into(),
        unit,
        repeats,
        median_s: median,
        min_s: times[0],
        per_s: units / median,
    }
}

const LAYERS: [&str; 4] = ["r", "g", "b", "elevation"];

fn map(n: usize) -> Result<GridMap> {
    let g = GridGeometry::new(0.1, Size::square(n), [0.0, 0.0])?;
    let mut map = GridMap::new(g, "map");
    for (k, name) in LAYERS.iter().enumerate() {
        let data = (0..g.size().cells())
            .map(|i| ((i * (k + 3)) % 97) as f32 / 97.0)
            .collect();
        map.insert_layer(*name, data)?;
    }
    Ok(map)
}

/// Grid map workloads on a `cells`×`cells` map with 4 layers.
pub fn gridmap(cells: usize, repeats: usize) -> Result<Vec<BenchResult>> {
    let map = map(cells)?;
    let spec = WindowSpec::square(16, 2, EdgePolicy::Inside);
    let windows = map.geometry().sliding_windows(spec)?.count() as f64;
    let reader = map.patch_reader(&LAYERS)?;
    let mut patch = vec![0.0f32; 4 * 256];
    let mut out = vec![measure(
        &format!("gridmap.sliding_window_16x16_step2_read_4_layers_{cells}x{cells}"),
        "window cells",
        windows * 256.0,
        repeats,
        || {
            let mut acc = 0.0f32;
            if let Ok(it) = map.geometry().sliding_windows(spec) {
                for w in it {
                    if reader.read(&w, &mut patch).is_ok() {
                        acc += patch[0];
                    }
                }
            }
            black_box(acc);
        },
    )];
    let n = (cells / 10).max(1);
    let region = Region::new(Index::new(0, 0), Size::square(n));
    out.push(measure(
        &format!("gridmap.submap_copy_{n}x{n}_4_layers"),
        "cells",
        (n * n) as f64 * 1000.0,
        repeats,
        || {
            for _ in 0..1000 {
                black_box(map.submap(region).ok());
            }
        },
    ));
    let mut moving = map.clone();
    let mut flip = 1;
    out.push(measure(
        &format!("gridmap.move_7x3_cells_{cells}x{cells}_4_layers"),
        "cells",
        (cells * cells) as f64 * 10.0,
        repeats,
        || {
            for _ in 0..10 {
                flip = -flip;
                moving.shift_by(7 * flip, 3 * flip);
            }
        },
    ));
    Ok(out)
}
