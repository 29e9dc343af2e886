//! `trav bench`: the figures the crate READMEs quote, measured on this machine.
//!
//! Each workload runs a few times and reports the median, so one noisy run does not
//! move the figure; `--json` prints the same numbers for scripts that compare them with
//! a peer measured in the same run.

use std::hint::black_box;
use std::time::Instant;

use std::path::Path;

use anyhow::{ensure, Context, Result};
use serde::Serialize;
use trav_birch::synthetic::{blob_centers, blob_samples, Rng};
use trav_birch::{Birch, BirchParams};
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
    /// Size of the BIRCH model, for the BIRCH workloads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub subclusters: Option<usize>,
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
        subclusters: None,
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

/// Thresholds of the BIRCH runs (the same as `scripts/peers/birch_bench.py`): the
/// reference stack's 0.5, and two that give about 10 000 and 1 000 subclusters on the
/// benchmark data.
const INSERT_THRESHOLDS: [f64; 3] = [0.5, 1.35, 1.67];
const NEAREST_THRESHOLDS: [f64; 2] = [1.67, 1.35];
const BIRCH_DIM: usize = 32;

fn read_f32(path: &Path, rows: usize) -> Result<Vec<f32>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    ensure!(
        bytes.len() == rows * BIRCH_DIM * 4,
        "{} holds {} bytes, expected {rows} × {BIRCH_DIM} little-endian f32 ({} bytes)",
        path.display(),
        bytes.len(),
        rows * BIRCH_DIM * 4
    );
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// The benchmark vectors: from the peer script's files when given (so both sides time
/// the same data), else generated here with the same distribution.
fn birch_data(data: Option<&Path>) -> Result<(Vec<f32>, Vec<f32>)> {
    match data {
        Some(dir) => {
            let meta: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(dir.join("meta.json"))
                    .with_context(|| format!("cannot read {}/meta.json", dir.display()))?,
            )
            .with_context(|| format!("{}/meta.json is not JSON", dir.display()))?;
            let count = |key: &str| -> Result<usize> {
                meta[key]
                    .as_u64()
                    .map(|v| v as usize)
                    .with_context(|| format!("meta.json has no `{key}`"))
            };
            Ok((
                read_f32(&dir.join("samples.f32"), count("samples")?)?,
                read_f32(&dir.join("queries.f32"), count("queries")?)?,
            ))
        }
        None => {
            let mut rng = Rng::new(0);
            let centers = blob_centers(&mut rng, 20, BIRCH_DIM, 3.0);
            Ok((
                blob_samples(&mut rng, &centers, BIRCH_DIM, 20_000, 0.3),
                blob_samples(&mut rng, &centers, BIRCH_DIM, 60_000, 0.3),
            ))
        }
    }
}

fn fit(samples: &[f32], threshold: f64) -> Result<Birch> {
    let mut model = Birch::new(
        BIRCH_DIM,
        BirchParams {
            threshold,
            ..BirchParams::default()
        },
    )?;
    model.insert_batch(samples)?;
    Ok(model)
}

/// BIRCH workloads: inserting the samples (one model per threshold) and the exact
/// nearest-subcluster search of every query.
pub fn birch(data: Option<&Path>, repeats: usize) -> Result<Vec<BenchResult>> {
    let (samples, queries) = birch_data(data)?;
    let (n, nq) = (samples.len() / BIRCH_DIM, queries.len() / BIRCH_DIM);
    let mut out = Vec::new();
    for threshold in INSERT_THRESHOLDS {
        let mut result = measure(
            &format!("birch.insert_{n}x{BIRCH_DIM}_t{threshold}"),
            "inserts",
            n as f64,
            repeats,
            || {
                black_box(fit(&samples, threshold).ok());
            },
        );
        result.subclusters = Some(fit(&samples, threshold)?.len());
        out.push(result);
    }
    for threshold in NEAREST_THRESHOLDS {
        let model = fit(&samples, threshold)?;
        model.centres();
        let mut result = measure(
            &format!("birch.nearest_{nq}x{BIRCH_DIM}_t{threshold}"),
            "queries",
            nq as f64,
            repeats,
            || {
                black_box(model.nearest_batch(&queries).ok());
            },
        );
        result.subclusters = Some(model.len());
        out.push(result);
        // The indices alone, as scikit-learn's `predict` gives them.
        let mut result = measure(
            &format!("birch.predict_{nq}x{BIRCH_DIM}_t{threshold}"),
            "queries",
            nq as f64,
            repeats,
            || {
                black_box(model.predict(&queries).ok());
            },
        );
        result.subclusters = Some(model.len());
        out.push(result);
    }
    Ok(out)
}

/// Patches the encoder workloads run on: `DIR/patches.f32` (raw little-endian f32,
/// the encoder's patch layout) when given, else procedural training patches.
fn encoder_patches(data: Option<&Path>, count: usize) -> Result<Vec<f32>> {
    use trav_encoder::PATCH_LEN;
    if let Some(dir) = data {
        let path = dir.join("patches.f32");
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        ensure!(
            bytes.len() % (4 * PATCH_LEN) == 0,
            "{} is not a whole number of 4×16×16 f32 patches",
            path.display()
        );
        return Ok(bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect());
    }
    let mut out = vec![0.0f32; count * PATCH_LEN];
    for (i, p) in out.chunks_exact_mut(PATCH_LEN).enumerate() {
        trav_encoder::synthetic::draw_procedural_patch(&Default::default(), i as u64, p);
    }
    Ok(out)
}

/// Encoder throughput: the shipped VAE and the hand-crafted features on 8192 patches.
/// With `data`, the VAE's latents are written to `DIR/trav_latents.f32` so the bench
/// script can check them against PyTorch's on the same weights.
pub fn encoder(data: Option<&Path>, repeats: usize) -> Result<Vec<BenchResult>> {
    use trav_encoder::{Encoder, HandcraftedEncoder, QuantisedVae, VaeEncoder, VaeWeights};
    let patches = encoder_patches(data, 8192)?;
    let n = patches.len() / trav_encoder::PATCH_LEN;
    let vae = match data
        .map(|d| d.join("weights.safetensors"))
        .filter(|p| p.exists())
    {
        Some(p) => VaeEncoder::from_weights(&VaeWeights::load(&p)?)?,
        None => VaeEncoder::default_model()?,
    };
    let hand = HandcraftedEncoder::default();
    let int8 = QuantisedVae::new(&vae);
    let mut out_vae = vec![0.0f32; n * vae.dim()];
    let mut out_int8 = vec![0.0f32; n * vae.dim()];
    let mut out_hand = vec![0.0f32; n * hand.dim()];
    let a = vae.arch();
    let results = vec![
        measure(
            &format!(
                "encoder.vae_{}_{}_{}_z{}_{n}",
                a.channels[0], a.channels[1], a.channels[2], a.latent
            ),
            "patches",
            n as f64,
            repeats,
            || {
                vae.encode_into(black_box(&patches), &mut out_vae)
                    .expect("sizes match")
            },
        ),
        measure(
            &format!(
                "encoder.vae_int8_{}_{}_{}_{}_z{}_{n}",
                int8.kernel().name(),
                a.channels[0],
                a.channels[1],
                a.channels[2],
                a.latent
            ),
            "patches",
            n as f64,
            repeats,
            || {
                int8.encode_into(black_box(&patches), &mut out_int8)
                    .expect("sizes match")
            },
        ),
        measure(
            &format!("encoder.handcrafted_{n}"),
            "patches",
            n as f64,
            repeats,
            || {
                hand.encode_into(black_box(&patches), &mut out_hand)
                    .expect("sizes match")
            },
        ),
    ];
    if let Some(dir) = data {
        for (name, latents) in [
            ("trav_latents.f32", &out_vae),
            ("trav_int8_latents.f32", &out_int8),
        ] {
            let bytes: Vec<u8> = latents.iter().flat_map(|v| v.to_le_bytes()).collect();
            let path = dir.join(name);
            std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        }
    }
    Ok(results)
}

/// Fusing an OS1-64-size cloud (65 536 points) into a 500 × 500 map, without and with
/// one 640 × 480 camera colouring it (one thread: the fusion is single-threaded).
pub fn mapping(repeats: usize) -> Result<Vec<BenchResult>> {
    use trav_mapping::bench_support::{fuser_with_camera, os1_like_cloud};
    use trav_mapping::Points;
    let cloud = os1_like_cloud(65_536);
    let mut results = Vec::new();
    for camera in [false, true] {
        let (mut fuser, stamp) = fuser_with_camera(camera);
        let mut t = stamp;
        let mut fused = 0;
        let name = if camera {
            "mapping.fuse_os1_64_cloud_one_camera_500x500"
        } else {
            "mapping.fuse_os1_64_cloud_500x500"
        };
        let r = measure(name, "points", cloud.len() as f64, repeats, || {
            t += 1;
            fused = fuser
                .fuse(
                    "/points",
                    t,
                    "lidar",
                    Points {
                        xyz: black_box(&cloud),
                        rgb: None,
                    },
                )
                .map_or(0, |r| r.coloured.max(r.fused));
        });
        ensure!(fused > 0, "{name}: nothing was fused");
        results.push(r);
    }
    Ok(results)
}

/// The benchmark's map: three grounds in diagonal bands with a fine wobble, painted
/// whole or only its newest column (after a shift by one cell, `offset` columns in).
fn paint(map: &mut GridMap, offset: i64, only_new_column: bool) -> Result<()> {
    use trav_mapping::elevation::{BLUE, ELEVATION, GREEN, RED};
    let size = map.size();
    let mut l = map.layers_data_mut(&[RED, GREEN, BLUE, ELEVATION])?;
    for iy in 0..size.ny {
        let cols = if only_new_column {
            size.nx - 1..size.nx
        } else {
            0..size.nx
        };
        for ix in cols {
            let (gx, gy) = (ix as i64 + offset, iy as i64);
            let t = ((gx / 37 + gy / 23) % 3) as f32;
            let wobble = ((gx * 13 + gy * 7) % 11) as f32 / 11.0;
            let c = iy * size.nx + ix;
            l[0][c] = 0.2 + 0.2 * t + 0.05 * wobble;
            l[1][c] = 0.5 - 0.1 * t + 0.04 * wobble;
            l[2][c] = 0.2 + 0.05 * t;
            l[3][c] = 0.03 * wobble + 0.2 * t;
        }
    }
    Ok(())
}

/// Algorithm 1 on a 500 × 500 map (n = 16, s = 2: 58 081 windows) against a model of
/// a few hundred subclusters: a full update (fresh caches), and an incremental update
/// after what one scan does while driving (the map follows the robot by one cell, a
/// new column of cells appears, a 2 m disc around the robot changes).
pub fn traversability(repeats: usize) -> Result<Vec<BenchResult>> {
    use trav_encoder::{Encoder, HandcraftedEncoder, QuantisedVae, VaeEncoder};
    use trav_mapping::elevation::{new_map, ELEVATION};
    use trav_traversability::{LayerConfig, Learner, TraversabilityLayer};
    let cells = 500usize;
    let geometry = GridGeometry::new(0.1, Size::new(cells, cells), [0.0, 0.0])?;
    let mut base = new_map(geometry, "map");
    paint(&mut base, 0, false)?;
    let config = LayerConfig::default();
    let learner = Learner::new(&config).map_err(anyhow::Error::msg)?;
    let encoders: Vec<Box<dyn Encoder>> = vec![
        Box::new(QuantisedVae::default_model()?),
        Box::new(VaeEncoder::default_model()?),
        Box::new(HandcraftedEncoder::default()),
    ];
    let mut results = Vec::new();
    for encoder in &encoders {
        let mut model = Birch::new(
            encoder.dim(),
            BirchParams {
                threshold: 0.1,
                ..BirchParams::default()
            },
        )?;
        // Experience: windows along a drive across the map.
        let drive: Vec<Region> = (0..240)
            .map(|k| {
                Region::new(
                    Index::new(2 * k - (2 * k / 480) * 480, 100 + (k % 7) * 40),
                    Size::new(16, 16),
                )
            })
            .collect();
        learner.learn(&base, &drive, &mut model, encoder.as_ref())?;
        let mut map = base.clone();
        let name = encoder.name().to_owned();
        let windows = {
            let mut layer = TraversabilityLayer::new(config.clone()).map_err(anyhow::Error::msg)?;
            layer.update(&mut map, &model, encoder.as_ref())?.windows
        };
        let mut full = measure(
            &format!("traversability.full_500x500_{name}"),
            "windows",
            windows as f64,
            repeats,
            || {
                let mut layer = TraversabilityLayer::new(config.clone()).expect("valid config");
                layer
                    .update(&mut map, &model, encoder.as_ref())
                    .expect("update");
            },
        );
        full.subclusters = Some(model.len());
        results.push(full);

        let mut layer = TraversabilityLayer::new(config.clone()).map_err(anyhow::Error::msg)?;
        let mut map = base.clone();
        layer.update(&mut map, &model, encoder.as_ref())?;
        let mut offset = 0i64;
        let mut encoded = 0;
        let mut incremental = measure(
            &format!("traversability.incremental_after_scan_500x500_{name}"),
            "updates",
            1.0,
            repeats,
            || {
                offset += 1;
                map.shift_by(1, 0);
                paint(&mut map, offset, true).expect("paint");
                let mut e = map.layer_mut(ELEVATION).expect("layer");
                for iy in 230..270 {
                    for ix in 230..270 {
                        if (ix as i64 - 250).pow(2) + (iy as i64 - 250).pow(2) <= 400 {
                            *e.get_mut(Index::new(ix, iy)).expect("inside") += 0.002;
                        }
                    }
                }
                encoded = layer
                    .update(&mut map, &model, encoder.as_ref())
                    .expect("update")
                    .encoded;
            },
        );
        ensure!(encoded > 0, "the incremental update encoded nothing");
        incremental.subclusters = Some(model.len());
        results.push(incremental);
    }
    Ok(results)
}
