//! A [`Pipeline`] from the configuration: the encoder it names, the experience it
//! starts from, and the topics it reads — as configured, or found by type among those
//! a bag or the network offers.

use std::path::Path;

use anyhow::{bail, Context, Result};
use trav_birch::Birch;
use trav_encoder::{Encoder, HandcraftedEncoder, QuantisedVae, VaeEncoder, VaeWeights};
use trav_mapping::CameraConfig;
use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::{Image, RosMessage};
use trav_traversability::{LearningGate, Pipeline, PipelineConfig};

use crate::config::{Precision, TravConfig};
use crate::route::{CameraTopics, Routes};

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
        Inputs {
            routes: configured_routes(config),
            image_types: topics.to_vec(),
            messages: 0,
        }
    }
}

/// The routes `[topics]` names: the learning gate's topic, the clouds, the odometry
/// (cameras come with the pipeline, [`build_pipeline`]).
fn configured_routes(config: &TravConfig) -> Routes {
    let t = &config.topics;
    let mut routes = Routes::for_learning(t.learning, &t.teleop, &t.joy, t.joy_button);
    routes.clouds = t.clouds.clone();
    routes.odometry = (!t.odometry.is_empty()).then(|| t.odometry.clone());
    routes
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
    let listing = || {
        topics
            .iter()
            .map(|t| format!("{} [{}]", t.name, t.type_name))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let clouds = &config.topics.clouds;
    for c in clouds {
        if !has(c, "sensor_msgs/msg/PointCloud2") {
            bail!(
                "{}: {damage}no PointCloud2 topic `{c}` (the bag has: {})",
                bag.display(),
                listing()
            );
        }
    }
    if clouds.is_empty() {
        bail!(
            "{}: {damage}the bag has no PointCloud2 topic to fuse",
            bag.display()
        );
    }
    if let Err(e) = check_cameras(config, &has) {
        bail!("{}: {e} (the bag has: {})", bag.display(), listing());
    }
    check_learning_topics(config, &has).map_err(|e| anyhow::anyhow!("{}: {e}", bag.display()))?;
    let odometry = &config.topics.odometry;
    if !odometry.is_empty() && !has(odometry, "nav_msgs/msg/Odometry") {
        bail!(
            "{}: [topics] odometry is `{odometry}`, but the bag has no nav_msgs/Odometry topic of that name",
            bag.display(),
        );
    }
    Ok(Inputs {
        routes: configured_routes(config),
        image_types: pairs,
        messages: topics.iter().map(|t| t.message_count).sum(),
    })
}

/// A configured camera the bag lacks would leave every cell colourless: nothing could
/// be judged, and the run would end "successfully" with an empty layer.
fn check_cameras(config: &TravConfig, has: &dyn Fn(&str, &str) -> bool) -> Result<(), String> {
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
        return Err(format!(
            "[fusion] cameras names `{}`, but the bag has {missing}",
            camera.name
        ));
    }
    Ok(())
}

/// The topic learning follows, when it follows one.
fn check_learning_topics(
    config: &TravConfig,
    has: &dyn Fn(&str, &str) -> bool,
) -> Result<(), String> {
    let t = &config.topics;
    if t.learning == LearningGate::Teleop && !has(&t.teleop, "std_msgs/msg/Bool") {
        return Err(format!(
            "learning follows `{}`, but the bag has no std_msgs/Bool topic of that name",
            t.teleop
        ));
    }
    if t.learning == LearningGate::Joy && !has(&t.joy, "sensor_msgs/msg/Joy") {
        return Err(format!(
            "learning follows the dead-man button of `{}`, but the bag has no sensor_msgs/Joy topic of that name",
            t.joy
        ));
    }
    Ok(())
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
