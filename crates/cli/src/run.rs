//! `trav run BAG`: a recording through the whole pipeline, at full speed, into an output
//! bag (GridMap and Nav2 OccupancyGrid over time), final maps (PNG, a Nav2 map_server
//! map) and the learned experience.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use trav_birch::{Birch, BirchParams};
use trav_encoder::{Encoder, HandcraftedEncoder, VaeEncoder, VaeWeights};
use trav_gridmap::{ColorMap, GridMap};
use trav_mapping::CameraConfig;
use trav_rosbag::frames::{camera_intrinsics, compressed_image, image, points, transforms};
use trav_rosbag::mcap_bag::{BagReader, BagWriter, Durability};
use trav_rosbag::msg::{
    Bool, CameraInfo, CompressedImage, GridMapMsg, Image, OccupancyGrid, PointCloud2, TfMessage,
};
use trav_traversability::{Frame, LearningGate, Pipeline, PipelineConfig, TRAVERSABILITY};

use crate::config::{EncoderKind, TravConfig};

#[derive(clap::Args)]
pub struct Options {
    /// Bag folder, .mcap or .db3 file.
    bag: PathBuf,
    /// Configuration file (TOML; `trav config --print-defaults`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (created; files in it are replaced).
    #[arg(long, default_value = "trav-run")]
    out: PathBuf,
    /// Start from this experience file instead of an empty model.
    #[arg(long)]
    experience_in: Option<PathBuf>,
    /// Where to save the experience (default: OUT/experience.birch).
    #[arg(long)]
    experience_out: Option<PathBuf>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

const PNG_LAYERS: &str = "traversability.png";

/// The sibling `camera_info` topic of an image topic (`/ns/image_raw` → `/ns/camera_info`).
fn info_topic(image: &str) -> String {
    match image.rsplit_once('/') {
        Some((ns, _)) => format!("{ns}/camera_info"),
        None => "camera_info".into(),
    }
}

fn encoder(config: &TravConfig) -> Result<Box<dyn Encoder>> {
    Ok(match config.experience.encoder {
        EncoderKind::Handcrafted => Box::new(HandcraftedEncoder::default()),
        EncoderKind::Vae if config.experience.weights.is_empty() => {
            Box::new(VaeEncoder::default_model()?)
        }
        EncoderKind::Vae => {
            let path = Path::new(&config.experience.weights);
            let weights = VaeWeights::load(path)
                .with_context(|| format!("[experience] weights {}", path.display()))?;
            Box::new(VaeEncoder::from_weights(&weights)?)
        }
    })
}

/// Writes the traversability layer as a Nav2 map_server map: `map.pgm` (trinary:
/// traversable 254, not 0, unknown 205) and `map.yaml`.
fn write_nav2_map(map: &GridMap, tau: f32, dir: &Path) -> Result<()> {
    let layer = map.layer(TRAVERSABILITY)?;
    let size = map.size();
    let mut pgm = format!("P5\n{} {}\n255\n", size.nx, size.ny).into_bytes();
    // PGM rows run top to bottom: the max-y row first.
    for iy in (0..size.ny).rev() {
        for &v in &layer.data()[iy * size.nx..(iy + 1) * size.nx] {
            pgm.push(if v.is_nan() {
                205
            } else if v >= tau {
                254
            } else {
                0
            });
        }
    }
    std::fs::write(dir.join("map.pgm"), pgm).context("cannot write map.pgm")?;
    let o = map.geometry().origin();
    let yaml = format!(
        "image: map.pgm\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        map.resolution(),
        o[0],
        o[1]
    );
    std::fs::write(dir.join("map.yaml"), yaml).context("cannot write map.yaml")?;
    Ok(())
}

/// The maps after a layer update: an OccupancyGrid always, a GridMap when
/// `period_ns` has passed since the last one.
fn publish(
    writer: &mut BagWriter,
    map: &GridMap,
    t: u64,
    last_grid_map: &mut Option<u64>,
    period_ns: u64,
) -> Result<()> {
    let occ = map.to_occupancy_grid_inverted(TRAVERSABILITY, 0.0, 1.0)?;
    writer.write("/traversability/occupancy", t, &OccupancyGrid::from(&occ))?;
    if last_grid_map.is_none_or(|last| t.saturating_sub(last) >= period_ns) {
        let msg = map.to_grid_map_msg(None)?;
        writer.write("/traversability/grid_map", t, &GridMapMsg::from(&msg))?;
        *last_grid_map = Some(t);
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct Summary {
    bag: PathBuf,
    out: PathBuf,
    clouds: usize,
    clouds_skipped: usize,
    points_fused: usize,
    windows_learned: usize,
    layer_updates: usize,
    subclusters: usize,
    traversable_cells: usize,
    known_cells: usize,
    warnings: u64,
    seconds: f64,
    recording_seconds: f64,
}

pub fn run(o: Options) -> Result<()> {
    let started = std::time::Instant::now();
    let mut config = match &o.config {
        Some(path) => TravConfig::load(path)?,
        None => TravConfig::default(),
    };
    let reader = BagReader::open(&o.bag)?;
    let (topics, _) = reader.topics()?;
    let has = |name: &str, ty: &str| topics.iter().any(|t| t.name == name && t.type_name == ty);
    // Clouds and cameras: as configured, or everything of the right type in the bag.
    let clouds: Vec<String> = if config.topics.clouds.is_empty() {
        topics
            .iter()
            .filter(|t| t.type_name == "sensor_msgs/msg/PointCloud2")
            .map(|t| t.name.clone())
            .collect()
    } else {
        config.topics.clouds.clone()
    };
    for c in &clouds {
        if !has(c, "sensor_msgs/msg/PointCloud2") {
            bail!(
                "{}: no PointCloud2 topic `{c}` (the bag has: {})",
                o.bag.display(),
                topics
                    .iter()
                    .map(|t| format!("{} [{}]", t.name, t.type_name))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    if clouds.is_empty() {
        bail!(
            "{}: the bag has no PointCloud2 topic to fuse",
            o.bag.display()
        );
    }
    if config.fusion.cameras.is_empty() {
        config.fusion.cameras = topics
            .iter()
            .filter(|t| {
                (t.type_name == "sensor_msgs/msg/Image"
                    || t.type_name == "sensor_msgs/msg/CompressedImage")
                    && has(&info_topic(&t.name), "sensor_msgs/msg/CameraInfo")
            })
            .map(|t| CameraConfig {
                name: t.name.clone(),
                frame: None,
                time_offset: 0.0,
            })
            .collect();
    }
    if config.topics.learning == LearningGate::Teleop
        && !has(&config.topics.teleop, "std_msgs/msg/Bool")
    {
        bail!(
            "{}: learning follows `{}`, but the bag has no std_msgs/Bool topic of that name",
            o.bag.display(),
            config.topics.teleop
        );
    }
    let encoder = encoder(&config)?;
    let model = match &o.experience_in {
        Some(path) => Birch::load_with_dim(path, encoder.dim())
            .with_context(|| format!("cannot use experience {}", path.display()))?,
        None => Birch::new(
            encoder.dim(),
            BirchParams {
                threshold: config.experience.threshold,
                branching_factor: config.experience.branching_factor,
                ..BirchParams::default()
            },
        )?,
    };
    let pipeline_config = PipelineConfig {
        map: config.map.clone(),
        fusion: config.fusion.clone(),
        footprint: config.footprint.clone(),
        layer: config.traversability.clone(),
        learning: config.topics.learning,
        update_every: config.output.update_every,
    };
    let mut pipeline = Pipeline::new(pipeline_config, encoder, model)?;
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create {}", o.out.display()))?;
    let bag_out = o.out.join("maps");
    if bag_out.exists() {
        std::fs::remove_dir_all(&bag_out)
            .with_context(|| format!("cannot replace {}", bag_out.display()))?;
    }
    let mut writer = BagWriter::create(&bag_out)?;
    writer.add_topic::<GridMapMsg>("/traversability/grid_map", Durability::Volatile)?;
    writer.add_topic::<OccupancyGrid>("/traversability/occupancy", Durability::Volatile)?;

    let cameras: Vec<(String, String, usize)> = config
        .fusion
        .cameras
        .iter()
        .filter_map(|c| {
            Some((
                c.name.clone(),
                info_topic(&c.name),
                pipeline.camera_index(&c.name)?,
            ))
        })
        .collect();
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) && !o.json {
        ProgressBar::new(1000)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({elapsed})")?
            .progress_chars("=> "),
    );
    bar.set_message(format!("trav run {}", o.bag.display()));
    let total: u64 = topics.iter().map(|t| t.message_count).sum();
    let mut seen = 0u64;
    let mut span: Option<(u64, u64)> = None;
    let mut last_grid_map: Option<u64> = None;
    let period_ns = (config.output.grid_map_period * 1e9) as u64;
    let tau = config.traversability.tau;
    let mut failure: Option<anyhow::Error> = None;
    reader
        .for_each(None, None, |m| {
            seen += 1;
            if seen.is_multiple_of(64) {
                bar.set_position(seen * 1000 / total.max(1));
            }
            span = Some(span.map_or((m.log_time_ns, m.log_time_ns), |(a, _)| (a, m.log_time_ns)));
            // Whether the message led to a layer update (a cloud may wait for its image
            // and be fused when that arrives).
            let step = (|| -> Result<bool> {
                let mut updated = false;
                let topic = m.topic.as_str();
                if topic == "/tf" || topic == "/tf_static" {
                    let msg = m.decode::<TfMessage>()?;
                    for (parent, child, stamp_ns, transform) in transforms(&msg) {
                        updated |= pipeline
                            .push(Frame::Transform {
                                parent,
                                child,
                                stamp_ns,
                                transform,
                                is_static: topic == "/tf_static",
                            })?
                            .is_some();
                    }
                } else if let Some((_, _, camera)) = cameras.iter().find(|c| c.0 == topic) {
                    let (stamp, frame, decoded) =
                        if m.type_name == "sensor_msgs/msg/CompressedImage" {
                            let msg = m.decode::<CompressedImage>()?;
                            let img = compressed_image(&msg).map_err(|e| e.to_string());
                            (msg.header.stamp.to_nanos(), msg.header.frame_id, img)
                        } else {
                            let msg = m.decode::<Image>()?;
                            let img = image(&msg).map_err(|e| e.to_string());
                            (
                                msg.header.stamp.to_nanos(),
                                msg.header.frame_id.clone(),
                                img,
                            )
                        };
                    updated |= pipeline
                        .push(Frame::Image {
                            camera: *camera,
                            stamp_ns: stamp,
                            frame: &frame,
                            image: decoded,
                        })?
                        .is_some();
                } else if let Some((_, _, camera)) = cameras.iter().find(|c| c.1 == topic) {
                    let info = camera_intrinsics(&m.decode::<CameraInfo>()?);
                    updated |= pipeline
                        .push(Frame::CameraInfo {
                            camera: *camera,
                            stamp_ns: m.log_time_ns,
                            info: &info,
                        })?
                        .is_some();
                } else if topic == config.topics.teleop && m.type_name == "std_msgs/msg/Bool" {
                    let on = m.decode::<Bool>()?.data;
                    updated |= pipeline
                        .push(Frame::Teleop {
                            stamp_ns: m.log_time_ns,
                            on,
                        })?
                        .is_some();
                } else if clouds.iter().any(|c| c == topic) {
                    let cloud = m.decode::<PointCloud2>()?;
                    let pts = match points(&cloud) {
                        Ok(p) => p,
                        Err(e) => {
                            pipeline.diagnostics_mut().warn(
                                topic,
                                "unreadable cloud",
                                m.log_time_ns,
                                || e.to_string(),
                            );
                            return Ok(false);
                        }
                    };
                    let stamp = cloud.header.stamp.to_nanos();
                    updated |= pipeline
                        .push(Frame::Cloud {
                            source: topic,
                            stamp_ns: stamp,
                            frame: &cloud.header.frame_id,
                            points: pts.as_points(),
                        })?
                        .is_some();
                }
                if updated {
                    publish(
                        &mut writer,
                        pipeline.map(),
                        m.log_time_ns,
                        &mut last_grid_map,
                        period_ns,
                    )?;
                }
                for line in pipeline.diagnostics_mut().drain_messages() {
                    bar.suspend(|| eprintln!("warning: {line}"));
                }
                Ok(updated)
            })();
            if let Err(e) = step {
                // Keep what was learned: stop reading, save below, then report.
                failure = Some(e.context(format!("at {} on {}", m.log_time_ns, m.topic)));
                return Err(trav_rosbag::BagError::Format {
                    path: o.bag.clone(),
                    reason: "stopped".into(),
                });
            }
            Ok(())
        })
        .or_else(|e| {
            if failure.is_some() {
                Ok(Default::default())
            } else {
                Err(e)
            }
        })?;
    bar.finish_and_clear();
    if failure.is_none() {
        // The recording has ended: clouds still waiting for images are fused, and the
        // layer catches up with the last clouds.
        match pipeline.finish() {
            Ok(Some(_)) => {
                let t = span.map_or(0, |s| s.1);
                publish(
                    &mut writer,
                    pipeline.map(),
                    t,
                    &mut last_grid_map,
                    period_ns,
                )?;
            }
            Ok(None) => {}
            Err(e) => failure = Some(anyhow::Error::from(e).context("at the end of the recording")),
        }
    }
    writer.finish()?;

    let map = pipeline.map();
    let stats = pipeline.stats();
    map.save_layer_png(
        o.out.join(PNG_LAYERS),
        TRAVERSABILITY,
        ColorMap::RedYellowGreen,
        Some((0.0, 1.0)),
    )?;
    map.save_color_png(o.out.join("colour.png"), ["r", "g", "b"])?;
    // An all-unknown elevation layer has no range to colour: no picture then.
    let _ = map.save_layer_png(
        o.out.join("elevation.png"),
        "elevation",
        ColorMap::Viridis,
        None,
    );
    write_nav2_map(map, tau, &o.out)?;
    let layer = map.layer(TRAVERSABILITY)?;
    let known = layer.data().iter().filter(|v| !v.is_nan()).count();
    let traversable = layer.data().iter().filter(|v| **v >= tau).count();
    let warnings = pipeline.fuser().diagnostics().total();
    let experience = o
        .experience_out
        .clone()
        .unwrap_or_else(|| o.out.join("experience.birch"));
    let model = pipeline.into_model();
    model
        .save(&experience)
        .with_context(|| format!("cannot save experience {}", experience.display()))?;
    if let Some(e) = failure {
        return Err(e.context(format!(
            "stopped early; the maps and the experience so far are saved in {}",
            o.out.display()
        )));
    }
    let summary = Summary {
        bag: o.bag.clone(),
        out: o.out.clone(),
        clouds: stats.clouds,
        clouds_skipped: stats.clouds_skipped,
        points_fused: stats.points_fused,
        windows_learned: stats.windows_learned,
        layer_updates: stats.layer_updates,
        subclusters: model.len(),
        traversable_cells: traversable,
        known_cells: known,
        warnings,
        seconds: started.elapsed().as_secs_f64(),
        recording_seconds: span.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9),
    };
    std::fs::write(
        o.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    if o.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "{}: {} clouds ({} skipped), {} windows learned → {} subclusters; {} of {} known cells traversable (τ = {tau}); {:.1} s for {:.1} s of recording → {}",
            o.bag.display(),
            summary.clouds,
            summary.clouds_skipped,
            summary.windows_learned,
            summary.subclusters,
            summary.traversable_cells,
            summary.known_cells,
            summary.seconds,
            summary.recording_seconds,
            o.out.display()
        )?;
    }
    Ok(())
}
