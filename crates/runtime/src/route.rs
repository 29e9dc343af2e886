//! Serialized ROS messages into pipeline frames: the one decoder of every input topic,
//! shared by `trav run` (messages from a bag) and `trav node` (messages from DDS).

use crate::frames::{
    camera_intrinsics, compressed_image, image, odometry_transform, points, transforms,
};
use trav_mapping::transform::{BadTransform, Isometry};
use trav_rosbag::msg::{
    Bool, CameraInfo, CompressedImage, Image, Joy, Odometry, PointCloud2, RosMessage, TfMessage,
};
use trav_traversability::{Frame, LearningGate, Pipeline, PipelineError};

/// A camera: its image topic, its camera_info topic, its index in the pipeline.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraTopics {
    pub image: String,
    /// `sensor_msgs/msg/Image` or `sensor_msgs/msg/CompressedImage`.
    pub image_type: String,
    pub info: String,
    pub index: usize,
}

/// Where each input comes from.
#[derive(Debug, Clone, Default)]
pub struct Routes {
    /// The newest header stamp seen (the time of header-less messages when live).
    last_stamp: std::cell::Cell<u64>,
    pub clouds: Vec<String>,
    pub cameras: Vec<CameraTopics>,
    /// The `std_msgs/Bool` learning flag, when learning follows it.
    pub teleop: Option<String>,
    /// The `sensor_msgs/Joy` topic and dead-man button, when learning follows it.
    pub joy: Option<(String, usize)>,
    /// A `nav_msgs/Odometry` topic whose poses become transforms, for robots that do
    /// not broadcast their odometry on `/tf`.
    pub odometry: Option<String>,
}

/// Why a message did not reach the pipeline, or what the pipeline refused.
#[derive(Debug, thiserror::Error)]
pub enum RouteError {
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
}

/// One message on its way in.
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    pub topic: &'a str,
    /// `pkg/msg/Type`.
    pub type_name: &'a str,
    /// CDR, encapsulation header included.
    pub bytes: &'a [u8],
    /// When it was recorded (a bag's log time). `None` (live): messages with a
    /// header use its stamp, those without the newest stamp seen so far, so that
    /// wall-clock and sensor time never mix.
    pub time_ns: Option<u64>,
}

impl Routes {
    /// The topics to subscribe to, with their types, transforms first.
    pub fn subscriptions(&self) -> Vec<(String, String)> {
        let mut out = vec![
            ("/tf_static".to_owned(), TfMessage::type_name()),
            ("/tf".to_owned(), TfMessage::type_name()),
        ];
        if let Some(t) = &self.odometry {
            out.push((t.clone(), Odometry::type_name()));
        }
        for c in &self.cameras {
            out.push((c.info.clone(), CameraInfo::type_name()));
        }
        if let Some(t) = &self.teleop {
            out.push((t.clone(), Bool::type_name()));
        }
        if let Some((t, _)) = &self.joy {
            out.push((t.clone(), Joy::type_name()));
        }
        for c in &self.cameras {
            out.push((c.image.clone(), c.image_type.clone()));
        }
        for c in &self.clouds {
            out.push((c.clone(), PointCloud2::type_name()));
        }
        out
    }

    pub fn for_learning(gate: LearningGate, teleop: &str, joy: &str, button: usize) -> Self {
        Routes {
            teleop: (gate == LearningGate::Teleop).then(|| teleop.to_owned()),
            joy: (gate == LearningGate::Joy).then(|| (joy.to_owned(), button)),
            ..Routes::default()
        }
    }

    pub fn is_cloud(&self, topic: &str) -> bool {
        self.clouds.iter().any(|c| c == topic)
    }

    /// Feeds one message to `pipeline`; whether it led to a layer update (a cloud may
    /// wait for its image and be fused when that arrives). Messages of topics not
    /// routed are ignored. An unreadable or undecodable message is counted and
    /// skipped, as an unusable one is: one damaged message must not end a run or stop a
    /// robot's map.
    pub fn push(&self, m: Message<'_>, pipeline: &mut Pipeline) -> Result<bool, RouteError> {
        let topic = m.topic;
        if topic == "/tf" || topic == "/tf_static" {
            self.push_tf(&m, pipeline)
        } else if self.odometry.as_deref() == Some(topic) {
            self.push_odometry(&m, pipeline)
        } else if let Some(camera) = self.cameras.iter().find(|c| c.image == topic) {
            self.push_image(&m, camera.index, pipeline)
        } else if let Some(camera) = self.cameras.iter().find(|c| c.info == topic) {
            let Some(msg) = decoded::<CameraInfo>(&m, pipeline, self.now(&m)) else {
                return Ok(false);
            };
            let info = camera_intrinsics(&msg);
            let frame = Frame::CameraInfo {
                camera: camera.index,
                stamp_ns: m.time_ns.unwrap_or(msg.header.stamp.to_nanos()),
                info: &info,
            };
            Ok(pipeline.push(frame)?.is_some())
        } else if self.joy.as_ref().is_some_and(|(t, _)| t == topic)
            && m.type_name == "sensor_msgs/msg/Joy"
        {
            let button = self.joy.as_ref().map_or(0, |j| j.1);
            let Some(msg) = decoded::<Joy>(&m, pipeline, self.now(&m)) else {
                return Ok(false);
            };
            let frame = Frame::Teleop {
                stamp_ns: m.time_ns.unwrap_or(msg.header.stamp.to_nanos()),
                on: msg.button_held(button),
            };
            Ok(pipeline.push(frame)?.is_some())
        } else if self.teleop.as_deref() == Some(topic) && m.type_name == "std_msgs/msg/Bool" {
            let Some(flag) = decoded::<Bool>(&m, pipeline, self.now(&m)) else {
                return Ok(false);
            };
            let frame = Frame::Teleop {
                stamp_ns: self.now(&m),
                on: flag.data,
            };
            Ok(pipeline.push(frame)?.is_some())
        } else if self.is_cloud(topic) {
            self.push_cloud(&m, pipeline)
        } else {
            Ok(false)
        }
    }

    /// The message's time: its log time, or live the newest stamp seen so far.
    fn now(&self, m: &Message<'_>) -> u64 {
        m.time_ns.unwrap_or(self.last_stamp.get())
    }

    /// Remembers `stamp` as seen (the newest one times messages without a header).
    fn seen(&self, stamp: u64) -> u64 {
        self.last_stamp.set(self.last_stamp.get().max(stamp));
        stamp
    }

    fn push_tf(&self, m: &Message<'_>, pipeline: &mut Pipeline) -> Result<bool, RouteError> {
        let Some(msg) = decoded::<TfMessage>(m, pipeline, self.now(m)) else {
            return Ok(false);
        };
        let is_static = m.topic == "/tf_static";
        let mut updated = false;
        for (parent, child, stamp_ns, transform) in transforms(&msg) {
            let Some(transform) = usable(pipeline, m.topic, child, stamp_ns, transform) else {
                continue;
            };
            if !is_static {
                self.seen(stamp_ns);
            }
            let frame = Frame::Transform {
                parent,
                child,
                stamp_ns,
                transform,
                is_static,
            };
            updated |= pipeline.push(frame)?.is_some();
        }
        Ok(updated)
    }

    fn push_odometry(&self, m: &Message<'_>, pipeline: &mut Pipeline) -> Result<bool, RouteError> {
        let Some(msg) = decoded::<Odometry>(m, pipeline, self.now(m)) else {
            return Ok(false);
        };
        let (parent, child, stamp_ns, transform) = odometry_transform(&msg);
        let Some(transform) = usable(pipeline, m.topic, child, stamp_ns, transform) else {
            return Ok(false);
        };
        let frame = Frame::Transform {
            parent,
            child,
            stamp_ns: self.seen(stamp_ns),
            transform,
            is_static: false,
        };
        Ok(pipeline.push(frame)?.is_some())
    }

    fn push_image(
        &self,
        m: &Message<'_>,
        camera: usize,
        pipeline: &mut Pipeline,
    ) -> Result<bool, RouteError> {
        let now = self.now(m);
        let (stamp, frame, decoded) = if m.type_name == "sensor_msgs/msg/CompressedImage" {
            let Some(msg) = decoded::<CompressedImage>(m, pipeline, now) else {
                return Ok(false);
            };
            let img = compressed_image(&msg).map_err(|e| e.to_string());
            (msg.header.stamp.to_nanos(), msg.header.frame_id, img)
        } else {
            let Some(msg) = decoded::<Image>(m, pipeline, now) else {
                return Ok(false);
            };
            let img = image(&msg).map_err(|e| e.to_string());
            (
                msg.header.stamp.to_nanos(),
                msg.header.frame_id.clone(),
                img,
            )
        };
        let frame = Frame::Image {
            camera,
            stamp_ns: self.seen(stamp),
            frame: &frame,
            image: decoded,
        };
        Ok(pipeline.push(frame)?.is_some())
    }

    fn push_cloud(&self, m: &Message<'_>, pipeline: &mut Pipeline) -> Result<bool, RouteError> {
        let Some(cloud) = decoded::<PointCloud2>(m, pipeline, self.now(m)) else {
            return Ok(false);
        };
        let pts = match points(&cloud) {
            Ok(p) => p,
            Err(e) => {
                let stamp = m.time_ns.unwrap_or(cloud.header.stamp.to_nanos());
                pipeline.skip_unreadable_cloud(m.topic, stamp, e.to_string());
                return Ok(false);
            }
        };
        let frame = Frame::Cloud {
            source: m.topic,
            stamp_ns: self.seen(cloud.header.stamp.to_nanos()),
            frame: &cloud.header.frame_id,
            points: pts.as_points(),
        };
        Ok(pipeline.push(frame)?.is_some())
    }
}

/// The message decoded as `M`, or `None` after counting it (per topic, in the
/// pipeline's diagnostics) as undecodable.
fn decoded<M: RosMessage>(m: &Message<'_>, pipeline: &mut Pipeline, stamp_ns: u64) -> Option<M> {
    match M::decode(m.bytes) {
        Ok(msg) => Some(msg),
        Err(e) => {
            pipeline
                .diagnostics_mut()
                .warn(m.topic, "undecodable message", stamp_ns, || {
                    format!("cannot decode {}: {e}; skipped", m.type_name)
                });
            None
        }
    }
}

/// The transform, or `None` after counting why it was refused (per topic and reason in
/// the pipeline's diagnostics): an unusable pose must not move the map.
fn usable(
    pipeline: &mut Pipeline,
    topic: &str,
    child: &str,
    stamp_ns: u64,
    transform: Result<Isometry, BadTransform>,
) -> Option<Isometry> {
    match transform {
        Ok(t) => Some(t),
        Err(e) => {
            let reason = match e {
                BadTransform::NotFinite => "transform not finite",
                BadTransform::ZeroQuaternion => "zero quaternion",
                BadTransform::TooFar => "implausible translation",
            };
            pipeline
                .diagnostics_mut()
                .warn(topic, reason, stamp_ns, || format!("{child}: {e}; skipped"));
            None
        }
    }
}
