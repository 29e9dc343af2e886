//! One `Pipeline` from time-ordered sensor frames to maps: fusion, the footprint, the
//! learner and the traversability layer. Bags, the simulator and a live node feed it
//! the same [`Frame`]s.

use serde::{Deserialize, Serialize};
use trav_birch::Birch;
use trav_encoder::Encoder;
use trav_gridmap::GridMap;
use trav_mapping::{
    CameraIntrinsics, Diagnostics, FootprintConfig, FootprintTracker, Fuser, FusionConfig, Image,
    Isometry, MapSpec, Points,
};

use crate::config::LayerConfig;
use crate::geometry::{apply_veto, geometric_verdict, GeometricLimits};
use crate::layer::{LayerError, TraversabilityLayer, UpdateStats, TRAVERSABILITY};
use crate::learner::{LearnStats, Learner};

/// When the robot learns from the ground under it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LearningGate {
    /// The whole recording (the default: a recording of a teleoperated drive).
    Always,
    /// Only while the last teleop flag said so (off until the first flag).
    Teleop,
    /// Only while a joystick's dead-man button is held: the adapter turns each
    /// `sensor_msgs/Joy` into a [`Frame::Teleop`] (off until the first message).
    Joy,
    /// Only within [`PipelineConfig::learning_spans`].
    Spans,
}

/// With [`LearningGate::Spans`], the spans must be `[start, end)` seconds with
/// `0 ≤ start < end`, and at least one.
pub fn check_learning_spans(gate: LearningGate, spans: &[[f64; 2]]) -> Result<(), String> {
    let valid = |[a, b]: &[f64; 2]| a.is_finite() && b.is_finite() && *a >= 0.0 && a < b;
    if gate == LearningGate::Spans && (spans.is_empty() || !spans.iter().all(valid)) {
        return Err(
            "[topics] learning = \"spans\" needs spans = [[start, end], …] in seconds, 0 ≤ start < end"
                .into(),
        );
    }
    Ok(())
}

impl LearningGate {
    /// Whether learning follows [`Frame::Teleop`] flags.
    pub fn follows_flags(self) -> bool {
        matches!(self, LearningGate::Teleop | LearningGate::Joy)
    }
}

/// Everything the pipeline is configured with.
#[derive(Clone, Debug, PartialEq)]
pub struct PipelineConfig {
    pub map: MapSpec,
    pub fusion: FusionConfig,
    pub footprint: FootprintConfig,
    pub layer: LayerConfig,
    pub learning: LearningGate,
    /// With [`LearningGate::Spans`]: `[start, end)` intervals in seconds after the first
    /// frame, during which the robot learns.
    pub learning_spans: Vec<[f64; 2]>,
    /// Clouds between two updates of the traversability layer (1: after every cloud).
    pub update_every: usize,
    /// A safety veto (off by default, to stay comparable with the paper): cells whose
    /// geometry exceeds these limits are set to 0 after every layer update, whatever
    /// the experience says. See [`crate::geometry`].
    pub veto: Option<GeometricLimits>,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            map: MapSpec::default(),
            fusion: FusionConfig::default(),
            footprint: FootprintConfig::default(),
            layer: LayerConfig::default(),
            learning: LearningGate::Always,
            learning_spans: Vec::new(),
            update_every: 1,
            veto: None,
        }
    }
}

/// One input, in time order.
#[derive(Debug)]
pub enum Frame<'a> {
    Transform {
        parent: &'a str,
        child: &'a str,
        stamp_ns: u64,
        transform: Isometry,
        is_static: bool,
    },
    CameraInfo {
        camera: usize,
        stamp_ns: u64,
        info: &'a CameraIntrinsics,
    },
    /// An image the adapter decoded, or why it could not.
    Image {
        camera: usize,
        stamp_ns: u64,
        frame: &'a str,
        image: Result<Image, String>,
    },
    Cloud {
        source: &'a str,
        stamp_ns: u64,
        frame: &'a str,
        points: Points<'a>,
    },
    /// Learning on or off (a `std_msgs/Bool` teleop flag, a dead-man button).
    Teleop { stamp_ns: u64, on: bool },
}

/// A cloud waiting for the camera images that may still colour it.
struct PendingCloud {
    source: String,
    stamp_ns: u64,
    frame: String,
    xyz: Vec<[f32; 3]>,
    rgb: Option<Vec<[u8; 3]>>,
    /// Cameras may colour it (no colour of its own, cameras configured).
    wait_for_images: bool,
}

/// What the pipeline has done so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct PipelineStats {
    pub clouds: usize,
    pub clouds_skipped: usize,
    pub points_fused: usize,
    pub windows_learned: usize,
    pub windows_not_learned: usize,
    pub layer_updates: usize,
    /// Layer updates the safety veto was applied to.
    pub veto_updates: usize,
}

/// The whole method, fed one frame at a time.
pub struct Pipeline {
    fuser: Fuser,
    tracker: FootprintTracker,
    learner: Learner,
    layer: TraversabilityLayer,
    model: Birch,
    encoder: Box<dyn Encoder>,
    config: PipelineConfig,
    learning_on: bool,
    /// The operator's switch (a live node's `learning` topic), on top of the gate.
    learning_enabled: bool,
    /// A copy of what was learned since the last [`take_learned`](Self::take_learned),
    /// when recording is on (fleet learning shares it with other robots).
    learned: Option<Birch>,
    /// Stamp of the first frame: the origin of the learning spans.
    first_stamp: Option<u64>,
    clouds_since_update: usize,
    stats: PipelineStats,
    /// Clouds held until their transform into the map is known and every camera has
    /// an image at least as new, or until the input has moved `image_tolerance` past
    /// them (images and transforms often arrive a little after the cloud they belong
    /// to, live more than in a bag: tf2's message filter waits the same way). In
    /// stamp order.
    pending: std::collections::VecDeque<PendingCloud>,
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{0}")]
    Config(String),
    #[error(transparent)]
    Layer(#[from] LayerError),
}

impl Pipeline {
    /// `model` is the experience to start from (empty, or loaded from a file).
    pub fn new(
        config: PipelineConfig,
        encoder: Box<dyn Encoder>,
        model: Birch,
    ) -> Result<Self, PipelineError> {
        if model.dim() != encoder.dim() {
            return Err(PipelineError::Layer(LayerError::Dimension {
                encoder: encoder.dim(),
                model: model.dim(),
            }));
        }
        if config.update_every == 0 {
            return Err(PipelineError::Config(
                "[traversability] update_every must be at least 1".into(),
            ));
        }
        check_learning_spans(config.learning, &config.learning_spans)
            .map_err(PipelineError::Config)?;
        if let Some(limits) = &config.veto {
            limits
                .validate("geometric")
                .map_err(PipelineError::Config)?;
        }
        let fuser =
            Fuser::new(config.map.clone(), config.fusion.clone()).map_err(PipelineError::Config)?;
        let tracker = FootprintTracker::new(config.footprint.clone(), config.layer.window)
            .map_err(PipelineError::Config)?;
        let learner = Learner::new(&config.layer).map_err(PipelineError::Config)?;
        let layer =
            TraversabilityLayer::new(config.layer.clone()).map_err(PipelineError::Config)?;
        Ok(Pipeline {
            learning_on: config.learning == LearningGate::Always,
            learning_enabled: true,
            learned: None,
            first_stamp: None,
            fuser,
            tracker,
            learner,
            layer,
            model,
            encoder,
            config,
            clouds_since_update: 0,
            stats: PipelineStats::default(),
            pending: std::collections::VecDeque::new(),
        })
    }

    pub fn map(&self) -> &GridMap {
        self.fuser.map()
    }

    /// τ: the traversability at and above which a cell is traversable.
    pub fn tau(&self) -> f32 {
        self.config.layer.tau
    }

    pub fn model(&self) -> &Birch {
        &self.model
    }

    pub fn into_model(self) -> Birch {
        self.model
    }

    /// Replaces the experience (an operator loading a saved model); the next layer
    /// update scores against it. Returns the model it replaces.
    pub fn replace_model(&mut self, model: Birch) -> Result<Birch, PipelineError> {
        if model.dim() != self.encoder.dim() {
            return Err(PipelineError::Layer(LayerError::Dimension {
                encoder: self.encoder.dim(),
                model: model.dim(),
            }));
        }
        Ok(std::mem::replace(&mut self.model, model))
    }

    /// Absorbs another model's subclusters (another robot's experience): CF
    /// additivity, so every sample counts once. The next update scores against them.
    pub fn merge_experience(&mut self, other: &Birch) -> Result<(), PipelineError> {
        self.model
            .merge(other)
            .map_err(|e| PipelineError::Layer(LayerError::Model(e.to_string())))
    }

    /// The operator's switch: with `false` nothing is learned whatever the gate says.
    pub fn set_learning_enabled(&mut self, on: bool) {
        self.learning_enabled = on;
    }

    pub fn learning_enabled(&self) -> bool {
        self.learning_enabled
    }

    /// Whether the next cloud would be learned from (gate and switch).
    pub fn is_learning(&self) -> bool {
        self.learning_on && self.learning_enabled
    }

    /// Starts keeping a copy of everything learned from now on, in a model of the same
    /// parameters, which [`take_learned`](Self::take_learned) hands over.
    pub fn record_learned(&mut self) -> Result<(), PipelineError> {
        let fresh = Birch::new(self.model.dim(), *self.model.params())
            .map_err(|e| PipelineError::Layer(LayerError::Model(e.to_string())))?;
        self.learned = Some(fresh);
        Ok(())
    }

    /// What was learned since the last call (recording must be on); recording goes on
    /// into a fresh model.
    pub fn take_learned(&mut self) -> Result<Option<Birch>, PipelineError> {
        if self.learned.is_none() {
            return Ok(None);
        }
        let taken = self.learned.take();
        self.record_learned()?;
        Ok(taken)
    }

    pub fn stats(&self) -> PipelineStats {
        self.stats
    }

    pub fn diagnostics_mut(&mut self) -> &mut Diagnostics {
        self.fuser.diagnostics_mut()
    }

    /// Counts a cloud an adapter could not read (a broken layout) as skipped, beside
    /// the ones the fusion skips, and warns of it under `source`.
    pub fn skip_unreadable_cloud(&mut self, source: &str, stamp_ns: u64, why: String) {
        self.stats.clouds_skipped += 1;
        self.fuser
            .diagnostics_mut()
            .warn(source, "unreadable cloud", stamp_ns, || why);
    }

    pub fn fuser(&self) -> &Fuser {
        &self.fuser
    }

    /// Index of the configured camera named `name` (what `Frame::Image` and
    /// `Frame::CameraInfo` take).
    pub fn camera_index(&self, name: &str) -> Option<usize> {
        self.fuser.camera_index(name)
    }

    /// Takes one frame; returns the statistics of the last layer update the frame led
    /// to (after every `update_every` fused clouds), if any. A cloud that cameras may
    /// still colour waits until their images have caught up with it (or the input is
    /// `image_tolerance` past it); call [`finish`](Self::finish) after the last frame.
    pub fn push(&mut self, frame: Frame<'_>) -> Result<Option<UpdateStats>, PipelineError> {
        let now = match &frame {
            Frame::Transform { stamp_ns, .. }
            | Frame::CameraInfo { stamp_ns, .. }
            | Frame::Image { stamp_ns, .. }
            | Frame::Cloud { stamp_ns, .. }
            | Frame::Teleop { stamp_ns, .. } => *stamp_ns,
        };
        self.first_stamp.get_or_insert(now);
        let mut updated = self.handle(frame)?;
        if let Some(u) = self.flush(Some(now))? {
            updated = Some(u);
        }
        Ok(updated)
    }

    /// The input has ended: fuses every cloud still waiting for images, and updates the
    /// layer if clouds came since its last update (so the final maps hold everything).
    pub fn finish(&mut self) -> Result<Option<UpdateStats>, PipelineError> {
        let mut updated = self.flush(None)?;
        if self.clouds_since_update > 0 {
            self.clouds_since_update = 0;
            let stats =
                self.layer
                    .update(self.fuser.map_mut(), &self.model, self.encoder.as_ref())?;
            self.stats.layer_updates += 1;
            self.apply_veto()?;
            updated = Some(stats);
        }
        Ok(updated)
    }

    /// Zeroes the cells the geometric check rejects (the layer is rewritten whole by
    /// every update, so a veto never outlives the geometry that caused it).
    fn apply_veto(&mut self) -> Result<(), PipelineError> {
        let Some(limits) = &self.config.veto else {
            return Ok(());
        };
        let map = self.fuser.map_mut();
        let verdict = geometric_verdict(map, limits).map_err(LayerError::from)?;
        apply_veto(
            map.layer_mut(TRAVERSABILITY)
                .map_err(LayerError::from)?
                .data(),
            &verdict,
        );
        self.stats.veto_updates += 1;
        Ok(())
    }

    /// Fuses the waiting clouds that are ready (all of them with `now = None`).
    fn flush(&mut self, now: Option<u64>) -> Result<Option<UpdateStats>, PipelineError> {
        let tolerance = (self.config.fusion.image_tolerance * 1e9) as u64;
        let mut updated = None;
        while let Some(first) = self.pending.front() {
            let cameras_caught_up = !first.wait_for_images
                || (0..self.fuser.cameras()).all(|c| {
                    self.fuser
                        .latest_image_ns(c)
                        .is_some_and(|t| t >= first.stamp_ns)
                });
            let waited_enough = now.is_none_or(|t| t >= first.stamp_ns.saturating_add(tolerance));
            if !((cameras_caught_up && self.placeable(&first.frame, first.stamp_ns))
                || waited_enough)
            {
                break;
            }
            let Some(cloud) = self.pending.pop_front() else {
                break;
            };
            let points = Points {
                xyz: &cloud.xyz,
                rgb: cloud.rgb.as_deref(),
            };
            if let Some(u) = self.cloud(&cloud.source, cloud.stamp_ns, &cloud.frame, points)? {
                updated = Some(u);
            }
        }
        Ok(updated)
    }

    fn handle(&mut self, frame: Frame<'_>) -> Result<Option<UpdateStats>, PipelineError> {
        match frame {
            Frame::Transform {
                parent,
                child,
                stamp_ns,
                transform,
                is_static,
            } => {
                self.fuser
                    .tf_mut()
                    .insert(parent, child, stamp_ns, transform, is_static);
                Ok(None)
            }
            Frame::CameraInfo {
                camera,
                stamp_ns,
                info,
            } => {
                self.fuser.set_camera_info(camera, info, stamp_ns);
                Ok(None)
            }
            Frame::Image {
                camera,
                stamp_ns,
                frame,
                image,
            } => {
                self.fuser.add_image_or_warn(camera, stamp_ns, frame, image);
                Ok(None)
            }
            Frame::Teleop { on, .. } => {
                if self.config.learning.follows_flags() {
                    self.learning_on = on;
                }
                Ok(None)
            }
            Frame::Cloud {
                source,
                stamp_ns,
                frame,
                points,
            } => {
                // No camera to wait for, or colour of its own, and placeable: fuse
                // now, after the clouds before it.
                if (self.fuser.cameras() == 0 || points.rgb.is_some())
                    && self.pending.is_empty()
                    && self.placeable(frame, stamp_ns)
                {
                    let mut updated = self.flush(None)?;
                    if let Some(u) = self.cloud(source, stamp_ns, frame, points)? {
                        updated = Some(u);
                    }
                    return Ok(updated);
                }
                self.pending.push_back(PendingCloud {
                    source: source.to_owned(),
                    stamp_ns,
                    frame: frame.to_owned(),
                    xyz: points.xyz.to_vec(),
                    rgb: points.rgb.map(<[[u8; 3]]>::to_vec),
                    wait_for_images: self.fuser.cameras() > 0 && points.rgb.is_none(),
                });
                Ok(None)
            }
        }
    }

    /// Whether the transforms a cloud in `frame` at `stamp_ns` needs are buffered.
    fn placeable(&self, frame: &str, stamp_ns: u64) -> bool {
        let tf = self.fuser.tf();
        tf.lookup(&self.config.map.frame_id, frame, stamp_ns)
            .is_ok()
            && tf
                .lookup(&self.config.fusion.base_frame, frame, stamp_ns)
                .is_ok()
    }

    fn cloud(
        &mut self,
        source: &str,
        stamp_ns: u64,
        frame: &str,
        points: Points<'_>,
    ) -> Result<Option<UpdateStats>, PipelineError> {
        let Some(report) = self.fuser.fuse(source, stamp_ns, frame, points) else {
            self.stats.clouds_skipped += 1;
            return Ok(None);
        };
        self.stats.clouds += 1;
        self.stats.points_fused += report.fused;
        // The fusion just placed this cloud, so the base's pose at its stamp exists.
        let base = self.fuser.tf().lookup(
            &self.config.map.frame_id,
            &self.config.fusion.base_frame,
            stamp_ns,
        );
        if self.config.learning == LearningGate::Spans {
            let t = stamp_ns.saturating_sub(self.first_stamp.unwrap_or(stamp_ns)) as f64 * 1e-9;
            self.learning_on = self
                .config
                .learning_spans
                .iter()
                .any(|[start, end]| (*start..*end).contains(&t));
        }
        if let Ok(base) = base {
            let windows = self.tracker.update(self.fuser.map_mut(), &base);
            if self.is_learning() && !windows.is_empty() {
                let (
                    LearnStats {
                        inserted, skipped, ..
                    },
                    latents,
                ) = self
                    .learner
                    .encode(self.fuser.map(), &windows, self.encoder.as_ref())?;
                for model in std::iter::once(&mut self.model).chain(self.learned.as_mut()) {
                    model
                        .insert_batch(&latents)
                        .map_err(|e| LayerError::Model(e.to_string()))?;
                }
                self.stats.windows_learned += inserted;
                self.stats.windows_not_learned += skipped;
            }
        }
        self.clouds_since_update += 1;
        if self.clouds_since_update < self.config.update_every {
            return Ok(None);
        }
        self.clouds_since_update = 0;
        let stats = self
            .layer
            .update(self.fuser.map_mut(), &self.model, self.encoder.as_ref())?;
        self.stats.layer_updates += 1;
        self.apply_veto()?;
        Ok(Some(stats))
    }
}
