//! A recording through a [`Pipeline`]: the topics it reads (as configured, or found by
//! type), the pipeline built from the configuration, and the message loop that
//! decodes each message into frames. `trav run` writes maps from it, `trav demo` scores
//! them as they come.

use std::ops::ControlFlow;
use std::path::Path;

use anyhow::{bail, Context, Result};
use indicatif::ProgressBar;
use trav_birch::Birch;
use trav_encoder::{Encoder, HandcraftedEncoder, QuantisedVae, VaeEncoder, VaeWeights};
use trav_mapping::CameraConfig;
use trav_node::{CameraTopics, Message, Routes};
use trav_rosbag::mcap_bag::{BagMessage, BagReader};
use trav_rosbag::msg::{Image, RosMessage};
use trav_traversability::{LearningGate, Pipeline, PipelineConfig};

use crate::config::{Precision, TravConfig};

/// The sibling `camera_info` topic of an image topic (`/ns/image_raw` → `/ns/camera_info`).
pub fn info_topic(image: &str) -> String {
    match image.rsplit_once('/') {
        Some((ns, _)) => format!("{ns}/camera_info"),
        None => "camera_info".into(),
    }
}

pub fn encoder(config: &TravConfig) -> Result<Box<dyn Encoder>> {
    let exp = &config.experience;
    let Some(builtin) = exp.encoder.builtin() else {
        return Ok(Box::new(HandcraftedEncoder::default()));
    };
    if exp.weights.is_empty() {
        return Ok(match exp.precision {
            Precision::Int8 => Box::new(QuantisedVae::builtin(builtin)?),
            Precision::F32 => Box::new(VaeEncoder::builtin(builtin)?),
        });
    }
    let path = Path::new(&exp.weights);
    let weights = VaeWeights::load(path)
        .with_context(|| format!("[experience] weights {}", path.display()))?;
    let vae = VaeEncoder::from_weights(&weights)?;
    Ok(match exp.precision {
        Precision::Int8 => Box::new(QuantisedVae::new(&vae)),
        Precision::F32 => Box::new(vae),
    })
}

/// What a bag offers the pipeline.
pub struct Inputs {
    /// Which topic feeds what (cameras are filled in by [`build_pipeline`]).
    pub routes: Routes,
    /// Image topic → its type (raw or compressed).
    image_types: Vec<(String, String)>,
    /// Messages in the bag (for progress).
    pub messages: u64,
}

impl Inputs {
    /// The inputs of a live node: the configured clouds and learning topics, and the
    /// types of the topics seen on the network.
    pub fn live(config: &TravConfig, topics: &[(String, String)]) -> Self {
        let mut routes = Routes::for_learning(
            config.topics.learning,
            &config.topics.teleop,
            &config.topics.joy,
            config.topics.joy_button,
        );
        routes.clouds = config.topics.clouds.clone();
        routes.odometry =
            (!config.topics.odometry.is_empty()).then(|| config.topics.odometry.clone());
        Inputs {
            routes,
            image_types: topics.to_vec(),
            messages: 0,
        }
    }
}

/// Fills what the configuration leaves open from the topics on offer (a bag's, or the
/// network's), as `(name, type)`: no clouds configured → every PointCloud2; no cameras
/// → every image topic with a sibling CameraInfo.
pub fn fill_open_inputs(config: &mut TravConfig, topics: &[(String, String)]) {
    let has = |name: &str, ty: &str| topics.iter().any(|(n, t)| n == name && t == ty);
    if config.topics.clouds.is_empty() {
        config.topics.clouds = topics
            .iter()
            .filter(|(_, t)| t == "sensor_msgs/msg/PointCloud2")
            .map(|(n, _)| n.clone())
            .collect();
    }
    if config.fusion.cameras.is_empty() {
        config.fusion.cameras = topics
            .iter()
            .filter(|(n, t)| {
                (t == "sensor_msgs/msg/Image" || t == "sensor_msgs/msg/CompressedImage")
                    && has(&info_topic(n), "sensor_msgs/msg/CameraInfo")
            })
            .map(|(n, _)| CameraConfig {
                name: n.clone(),
                frame: None,
                time_offset: 0.0,
            })
            .collect();
    }
}

/// Finds the topics to read in `reader`'s bag: the configured clouds, or every
/// PointCloud2; the configured cameras, or every image topic with a sibling
/// CameraInfo (both written into `config`). Fails naming what is missing.
pub fn resolve_topics(bag: &Path, reader: &BagReader, config: &mut TravConfig) -> Result<Inputs> {
    let (topics, report) = reader.topics()?;
    // A damaged bag's missing topics are a consequence: name the damage first.
    let damage = if report.warnings.is_empty() {
        String::new()
    } else {
        format!(
            "the bag is damaged ({}), so what follows it is missing: ",
            report.warnings.join("; ")
        )
    };
    let has = |name: &str, ty: &str| topics.iter().any(|t| t.name == name && t.type_name == ty);
    let pairs: Vec<(String, String)> = topics
        .iter()
        .map(|t| (t.name.clone(), t.type_name.clone()))
        .collect();
    fill_open_inputs(config, &pairs);
    let clouds = config.topics.clouds.clone();
    for c in &clouds {
        if !has(c, "sensor_msgs/msg/PointCloud2") {
            bail!(
                "{}: {damage}no PointCloud2 topic `{c}` (the bag has: {})",
                bag.display(),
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
            "{}: {damage}the bag has no PointCloud2 topic to fuse",
            bag.display()
        );
    }
    // A configured camera the bag lacks would leave every cell colourless: nothing
    // could be judged, and the run would end "successfully" with an empty layer.
    for camera in &config.fusion.cameras {
        let image = has(&camera.name, "sensor_msgs/msg/Image")
            || has(&camera.name, "sensor_msgs/msg/CompressedImage");
        let info = info_topic(&camera.name);
        let missing = match (image, has(&info, "sensor_msgs/msg/CameraInfo")) {
            (true, true) => continue,
            (false, _) => format!(
                "no sensor_msgs/Image or CompressedImage topic `{}`",
                camera.name
            ),
            (true, false) => format!("no sensor_msgs/CameraInfo topic `{info}`"),
        };
        bail!(
            "{}: [fusion] cameras names `{}`, but the bag has {missing} (the bag has: {})",
            bag.display(),
            camera.name,
            topics
                .iter()
                .map(|t| format!("{} [{}]", t.name, t.type_name))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if config.topics.learning == LearningGate::Teleop
        && !has(&config.topics.teleop, "std_msgs/msg/Bool")
    {
        bail!(
            "{}: learning follows `{}`, but the bag has no std_msgs/Bool topic of that name",
            bag.display(),
            config.topics.teleop
        );
    }
    if config.topics.learning == LearningGate::Joy
        && !has(&config.topics.joy, "sensor_msgs/msg/Joy")
    {
        bail!(
            "{}: learning follows the dead-man button of `{}`, but the bag has no sensor_msgs/Joy topic of that name",
            bag.display(),
            config.topics.joy
        );
    }
    let mut routes = Routes::for_learning(
        config.topics.learning,
        &config.topics.teleop,
        &config.topics.joy,
        config.topics.joy_button,
    );
    routes.clouds = clouds;
    if !config.topics.odometry.is_empty() {
        if !has(&config.topics.odometry, "nav_msgs/msg/Odometry") {
            bail!(
                "{}: [topics] odometry is `{}`, but the bag has no nav_msgs/Odometry topic of that name",
                bag.display(),
                config.topics.odometry
            );
        }
        routes.odometry = Some(config.topics.odometry.clone());
    }
    Ok(Inputs {
        routes,
        image_types: pairs,
        messages: topics.iter().map(|t| t.message_count).sum(),
    })
}

/// The pipeline of `config`, starting from a saved experience or an empty model;
/// `inputs.routes` gets the cameras with their indices in the pipeline.
pub fn build_pipeline(
    config: &TravConfig,
    experience_in: Option<&Path>,
    inputs: &mut Inputs,
) -> Result<Pipeline> {
    let encoder = encoder(config)?;
    let model = match experience_in {
        Some(path) => Birch::load_with_dim(path, encoder.dim())
            .with_context(|| format!("cannot use experience {}", path.display()))?,
        None => Birch::new(encoder.dim(), config.experience.birch_params())?,
    };
    let pipeline_config = PipelineConfig {
        map: config.map.clone(),
        fusion: config.fusion.clone(),
        footprint: config.footprint.clone(),
        layer: config.traversability.clone(),
        learning: config.topics.learning,
        learning_spans: config.topics.spans.clone(),
        update_every: config.output.update_every,
        veto: config.safety.veto.then(|| config.geometric.clone()),
    };
    let pipeline = Pipeline::new(pipeline_config, encoder, model)?;
    inputs.routes.cameras = config
        .fusion
        .cameras
        .iter()
        .filter_map(|c| {
            let image_type = inputs
                .image_types
                .iter()
                .find(|(name, _)| *name == c.name)
                .map_or_else(Image::type_name, |(_, ty)| ty.clone());
            Some(CameraTopics {
                image: c.name.clone(),
                image_type,
                info: info_topic(&c.name),
                index: pipeline.camera_index(&c.name)?,
            })
        })
        .collect();
    Ok(pipeline)
}

/// How a replay ended.
pub struct ReplayEnd {
    /// Log time of the first and last message.
    pub span: Option<(u64, u64)>,
    /// Why it stopped early, if it did: what was learned is still in the pipeline.
    pub failure: Option<anyhow::Error>,
    /// What the bag reader found wrong with the recording (a damaged chunk, a file cut
    /// short): the messages after it may be missing, so the maps may be incomplete.
    pub bag_warnings: Vec<String>,
}

/// Plays the bag through `pipeline`, calling `on_update(pipeline, log_time)` after every
/// message that led to a layer update, and once more if the end of the recording
/// (clouds still waiting for images, the last clouds) did.
/// Messages read ahead of processing (a cloud or an image is ≈ 1 MB).
const READ_AHEAD: usize = 16;

pub fn replay(
    reader: &BagReader,
    inputs: &Inputs,
    pipeline: &mut Pipeline,
    bar: &ProgressBar,
    on_update: &mut dyn FnMut(&Pipeline, u64) -> Result<()>,
) -> Result<ReplayEnd> {
    let mut seen = 0u64;
    let mut span: Option<(u64, u64)> = None;
    let mut failure: Option<anyhow::Error> = None;
    // A thread of its own reads and decompresses the bag a few messages ahead, while
    // this one fuses and updates: the same messages in the same order, on both cores.
    let (tx, rx) = std::sync::mpsc::sync_channel::<BagMessage>(READ_AHEAD);
    let read = std::thread::scope(|scope| {
        let reading = scope.spawn(move || {
            reader.try_for_each::<trav_rosbag::BagError>(None, None, |m| {
                // A closed channel: processing stopped (an error); stop reading too.
                Ok(match tx.send(m) {
                    Ok(()) => ControlFlow::Continue(()),
                    Err(_) => ControlFlow::Break(()),
                })
            })
        });
        for m in rx.iter() {
            if crate::interrupt::requested() {
                failure = Some(anyhow::anyhow!(
                    "interrupted (SIGINT or SIGTERM) at {} ns",
                    m.log_time_ns
                ));
                break;
            }
            seen += 1;
            if seen.is_multiple_of(64) {
                bar.set_position(seen * 1000 / inputs.messages.max(1));
            }
            span = Some(span.map_or((m.log_time_ns, m.log_time_ns), |(a, _)| (a, m.log_time_ns)));
            let step = (|| -> Result<()> {
                let updated = inputs.routes.push(
                    Message {
                        topic: &m.topic,
                        type_name: &m.type_name,
                        bytes: &m.data,
                        time_ns: Some(m.log_time_ns),
                    },
                    pipeline,
                )?;
                if updated {
                    on_update(pipeline, m.log_time_ns)?;
                }
                for line in pipeline.diagnostics_mut().drain_messages() {
                    bar.suspend(|| eprintln!("warning: {line}"));
                }
                Ok(())
            })();
            if let Err(e) = step {
                // Keep what was learned: stop reading and let the caller save it.
                failure = Some(e.context(format!("at {} on {}", m.log_time_ns, m.topic)));
                break;
            }
        }
        drop(rx);
        reading.join()
    });
    let bag_warnings = match read {
        Ok(result) => result?.warnings,
        Err(_) => bail!("the bag reader thread panicked"),
    };
    for w in &bag_warnings {
        bar.suspend(|| eprintln!("warning: the recording is damaged: {w}"));
    }
    if failure.is_none() {
        // The recording has ended: clouds still waiting for images are fused, and the
        // layer catches up with the last clouds.
        match pipeline.finish() {
            Ok(Some(_)) => {
                if let Err(e) = on_update(pipeline, span.map_or(0, |s| s.1)) {
                    failure = Some(e.context("at the end of the recording"));
                }
            }
            Ok(None) => {}
            Err(e) => failure = Some(anyhow::Error::from(e).context("at the end of the recording")),
        }
    }
    Ok(ReplayEnd {
        span,
        failure,
        bag_warnings,
    })
}
