//! Drives the robot through a world and records what it senses as a rosbag2 (MCAP)
//! bag that `trav run`, `trav eval` and `ros2 bag play` all read.
//!
//! | topic | type | rate |
//! |---|---|---|
//! | `/tf_static` | `tf2_msgs/TFMessage` (`base_link → lidar_link, camera_optical_frame`) | once, transient-local |
//! | `/tf` | `map → odom`, `odom → base_link` | odometry rate |
//! | `/odom` | `nav_msgs/Odometry` (`odom`, child `base_link`) | odometry rate |
//! | `/lidar/points` | `sensor_msgs/PointCloud2` in `lidar_link`: `x y z intensity` (f32), `ring` (u16), `label` (u16, class id), `instance` (u32), `time` (f32, s after the stamp) | LiDAR rate |
//! | `/camera/image_raw` | `sensor_msgs/Image` `rgb8` | camera rate |
//! | `/camera/camera_info` | `sensor_msgs/CameraInfo` (`plumb_bob`, no distortion) | camera rate |
//! | `/camera_k/…` | the same, for the k-th of `robot.camera_headings` (frame `camera_k_optical_frame`) | camera rate |
//! | `/teleop` | `std_msgs/Bool`: learning on | teleop rate |
//! | `/sim/ground_truth` | `grid_map_msgs/GridMap` in `map`: `class`, `instance`, `elevation` | once, transient-local |
//! | `/sim/class_legend` | `std_msgs/String`: JSON `{world, seed, classes: [{id, name, obstacle, colour}]}` | once, transient-local |
//!
//! Stamps are integer nanoseconds from a fixed start, every random draw is seeded from
//! the world's seed, and messages are written in one deterministic order, so the same
//! world file gives byte-identical messages.
//!
//! A scan is taken from the pose at its stamp (as if de-skewed); each point's `time`
//! still says when in the sweep its column fired.

use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use trav_rosbag::mcap_bag::{BagWriter, Durability};
use trav_rosbag::msg::{
    Bool, CameraInfo, GridMapMsg, Header, Image, Odometry, PointField, PoseWithCovariance,
    Quaternion, RegionOfInterest, StringMsg, TfMessage, Time, Transform, TransformStamped, Twist,
    TwistWithCovariance, Vector3,
};
use trav_rosbag::pointcloud::build_cloud;
use trav_rosbag::BagError;

use crate::camera::{CameraSpec, Renderer};
use crate::lidar::{gaussian, scan, LidarPoint, LidarSpec, Pose};
use crate::raycast::SurfaceRaster;
use crate::rig::{
    camera_places, lidar_mount, quaternion, CameraPlace, BASE_FRAME, LIDAR_FRAME, MAP_FRAME,
    ODOM_FRAME,
};
use crate::scene::Scene;
use crate::trajectory::Trajectory;
use crate::world::{WorldError, WorldSpec};

pub const TOPIC_POINTS: &str = "/lidar/points";
pub const TOPIC_ODOM: &str = "/odom";
pub const TOPIC_TELEOP: &str = "/teleop";
pub const TOPIC_GROUND_TRUTH: &str = "/sim/ground_truth";
pub const TOPIC_LEGEND: &str = "/sim/class_legend";

/// How to record.
#[derive(Clone, Debug)]
pub struct RecordOptions {
    /// Seconds to record (default: the whole drive).
    pub duration: Option<f64>,
    /// Cell size of the ground-truth class map (m).
    pub ground_truth_resolution: f64,
    /// Sampling of the ground for ray casting (m).
    pub surface_resolution: f64,
    /// Stamp of the first message (ns since the Unix epoch).
    pub start_ns: u64,
    /// Leave the camera out (LiDAR-only recordings are ~2× faster).
    pub no_camera: bool,
    /// Raised (by a signal handler, say), the recording ends after the current frame
    /// and the bag is finished: a shorter, whole recording.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            duration: None,
            ground_truth_resolution: 0.1,
            surface_resolution: 0.05,
            // 2025-01-01T00:00:00Z: a fixed start keeps bags reproducible.
            start_ns: 1_735_689_600_000_000_000,
            stop: None,
            no_camera: false,
        }
    }
}

/// What a recording holds and how long it took.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RecordSummary {
    pub bag: PathBuf,
    pub world: String,
    /// Seconds of drive recorded (less than asked when the recording was stopped).
    pub duration_s: f64,
    /// Whether [`RecordOptions::stop`] ended the recording early.
    pub interrupted: bool,
    pub scans: usize,
    pub points: usize,
    pub images: usize,
    pub odometry: usize,
    /// Wall-clock seconds: preparing the world; sensing (LiDAR and camera); the
    /// writer thread busy encoding, compressing and writing (alongside the sensing);
    /// the whole recording.
    pub seconds_setup: f64,
    pub seconds_sensing: f64,
    pub seconds_write: f64,
    pub seconds_total: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    World(#[from] WorldError),
    #[error(transparent)]
    Bag(#[from] BagError),
    #[error("{world}: {message}")]
    Invalid { world: String, message: String },
}

/// One message-producing moment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Stream {
    // Declaration order is the order of events at equal stamps: poses before the
    // sensor data that needs them. (A camera frame paired with a scan is written
    // before the scan's cloud, so a consumer holds the image when the cloud arrives.)
    Odometry,
    Teleop,
    Lidar,
    Camera,
}

/// The two messages of a camera frame.
fn camera_job<'a>(
    camera: &'a CameraSpec,
    place: &'a CameraPlace,
    stamp: u64,
    rgb: Vec<u8>,
) -> Job<'a> {
    Box::new(move |bag| {
        bag.write(
            &place.info_topic,
            stamp,
            &camera_info(camera, &place.frame, stamp),
        )?;
        bag.write(
            &place.image_topic,
            stamp,
            &Image {
                header: header(&place.frame, stamp),
                height: camera.height,
                width: camera.width,
                encoding: "rgb8".into(),
                is_bigendian: 0,
                step: camera.width * 3,
                data: rgb,
            },
        )?;
        Ok(())
    })
}

/// Nanosecond stamps `k / rate` for every k with stamp ≤ `duration_ns`.
fn ticks(rate_hz: f64, duration_ns: u64, stream: Stream, out: &mut Vec<(u64, Stream)>) {
    let period = 1e9 / rate_hz;
    let mut k = 0u64;
    loop {
        let t = (k as f64 * period).round() as u64;
        if t > duration_ns {
            break;
        }
        out.push((t, stream));
        k += 1;
    }
}

/// Wheel odometry integrated from the true motion with seeded multiplicative noise:
/// `odom_k = odom_{k−1} ∘ noisy(true_{k−1}⁻¹ ∘ true_k)`; with zero noise it equals the
/// true planar pose.
struct OdometryIntegrator {
    rng: Pcg64Mcg,
    distance_noise: f64,
    yaw_noise_per_m: f64,
    last_true: Option<[f64; 3]>,
    estimate: [f64; 3],
}

impl OdometryIntegrator {
    fn step(&mut self, truth: [f64; 3]) -> [f64; 3] {
        let Some(prev) = self.last_true.replace(truth) else {
            self.estimate = truth;
            return truth;
        };
        // The true increment in the previous body frame.
        let (s, c) = prev[2].sin_cos();
        let (dx, dy) = (truth[0] - prev[0], truth[1] - prev[1]);
        let (mut lx, mut ly) = (c * dx + s * dy, -s * dx + c * dy);
        let mut dyaw = wrap(truth[2] - prev[2]);
        let dist = lx.hypot(ly);
        if dist > 0.0 && (self.distance_noise > 0.0 || self.yaw_noise_per_m > 0.0) {
            let scale = 1.0 + self.distance_noise * gaussian(&mut self.rng);
            lx *= scale;
            ly *= scale;
            dyaw += (self.yaw_noise_per_m.to_radians() * dist.sqrt()) * gaussian(&mut self.rng);
        }
        let e = self.estimate;
        let (s, c) = e[2].sin_cos();
        self.estimate = [
            e[0] + c * lx - s * ly,
            e[1] + s * lx + c * ly,
            wrap(e[2] + dyaw),
        ];
        self.estimate
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn header(frame: &str, stamp_ns: u64) -> Header {
    Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: frame.into(),
    }
}

fn transform(parent: &str, child: &str, stamp_ns: u64, pose: &Pose) -> TransformStamped {
    let q = quaternion(&pose.rotation);
    TransformStamped {
        header: header(parent, stamp_ns),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: pose.position[0],
                y: pose.position[1],
                z: pose.position[2],
            },
            rotation: Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        },
    }
}

/// Yaw of a rotation (ZYX).
fn yaw_of(r: &[[f64; 3]; 3]) -> f64 {
    r[1][0].atan2(r[0][0])
}

/// The same attitude with its yaw replaced.
fn with_yaw(pose: &Pose, position: [f64; 3], yaw: f64) -> Pose {
    let undo = Pose::from_ypr([0.0; 3], yaw - yaw_of(&pose.rotation), 0.0, 0.0);
    Pose {
        position,
        rotation: undo.compose(pose).rotation,
    }
}

fn cloud_message(
    points: &[LidarPoint],
    stamp_ns: u64,
) -> Result<trav_rosbag::msg::PointCloud2, RecordError> {
    const FIELDS: [(&str, u8); 8] = [
        ("x", PointField::FLOAT32),
        ("y", PointField::FLOAT32),
        ("z", PointField::FLOAT32),
        ("intensity", PointField::FLOAT32),
        ("ring", PointField::UINT16),
        ("label", PointField::UINT16),
        ("instance", PointField::UINT32),
        ("time", PointField::FLOAT32),
    ];
    let mut values = Vec::with_capacity(points.len() * FIELDS.len());
    for p in points {
        values.extend_from_slice(&[
            p.xyz[0] as f64,
            p.xyz[1] as f64,
            p.xyz[2] as f64,
            p.intensity as f64,
            p.ring as f64,
            p.class as f64,
            p.instance as f64,
            p.time as f64,
        ]);
    }
    build_cloud(header(LIDAR_FRAME, stamp_ns), &FIELDS, &values).map_err(|e| RecordError::Invalid {
        world: String::new(),
        message: e.to_string(),
    })
}

fn camera_info(spec: &CameraSpec, frame: &str, stamp_ns: u64) -> CameraInfo {
    let k = spec.k();
    CameraInfo {
        header: header(frame, stamp_ns),
        height: spec.height,
        width: spec.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k,
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

fn legend(spec: &WorldSpec) -> StringMsg {
    let classes: Vec<serde_json::Value> = spec
        .classes
        .iter()
        .enumerate()
        .map(|(id, c)| {
            serde_json::json!({
                "id": id, "name": c.name, "obstacle": c.obstacle, "colour": c.colour,
            })
        })
        .collect();
    StringMsg {
        data: serde_json::json!({
            "world": spec.name, "seed": spec.seed, "classes": classes,
        })
        .to_string(),
    }
}

/// Every sensor frame of the drive in time order: odometry, teleop flag, LiDAR scans
/// and (unless left out) camera images, each at its own rate.
fn schedule(
    spec: &WorldSpec,
    lidar: &LidarSpec,
    no_camera: bool,
    duration: f64,
) -> Vec<(u64, Stream)> {
    let duration_ns = (duration * 1e9).round() as u64;
    let mut events = Vec::new();
    ticks(
        spec.sensors.odometry.rate_hz,
        duration_ns,
        Stream::Odometry,
        &mut events,
    );
    ticks(
        spec.sensors.teleop_rate_hz,
        duration_ns,
        Stream::Teleop,
        &mut events,
    );
    ticks(lidar.rate_hz, duration_ns, Stream::Lidar, &mut events);
    if !no_camera {
        ticks(
            spec.sensors.camera.rate_hz,
            duration_ns,
            Stream::Camera,
            &mut events,
        );
    }
    events.sort();
    events
}

/// The bag, with what is known before the drive: the ground truth, the class legend
/// and the sensors' static transforms.
fn start_bag(
    out: &Path,
    spec: &WorldSpec,
    truth_map: &trav_gridmap::GridMap,
    t0: u64,
    (lidar_in_base, cameras): (&Pose, &[CameraPlace]),
) -> Result<BagWriter, RecordError> {
    let invalid = |message: String| RecordError::Invalid {
        world: spec.name.clone(),
        message,
    };
    // zstd's fastest level: at the default level compression was ≈ 6 % of the
    // recording's CPU time (measured: 30 s of park 15.6 → 13.8 s together with the
    // raster changes; the bag 1 % larger).
    let mut bag = BagWriter::create_with_level(out, 1)?;
    bag.add_topic::<GridMapMsg>(TOPIC_GROUND_TRUTH, Durability::TransientLocal)?;
    bag.add_topic::<StringMsg>(TOPIC_LEGEND, Durability::TransientLocal)?;
    let mut truth = truth_map
        .to_grid_map_msg(None)
        .map_err(|e| invalid(e.to_string()))?;
    truth.stamp_ns = t0;
    truth.frame_id = MAP_FRAME.into();
    bag.write(TOPIC_GROUND_TRUTH, t0, &GridMapMsg::from(&truth))?;
    bag.write(TOPIC_LEGEND, t0, &legend(spec))?;
    bag.write(
        "/tf_static",
        t0,
        &TfMessage {
            transforms: std::iter::once(transform(BASE_FRAME, LIDAR_FRAME, t0, lidar_in_base))
                .chain(
                    cameras
                        .iter()
                        .map(|c| transform(BASE_FRAME, &c.frame, t0, &c.in_base)),
                )
                .collect(),
        },
    )?;
    Ok(bag)
}

/// The world's drive and how long to record it, checked with the options.
fn drive_of(spec: &WorldSpec, options: &RecordOptions) -> Result<(Trajectory, f64), String> {
    let Some(drive) = &spec.trajectory else {
        return Err("no [trajectory]: a recording needs waypoints to drive".into());
    };
    let trajectory = Trajectory::new(drive)?;
    let duration = options.duration.unwrap_or_else(|| trajectory.duration());
    if !(0.0..=24.0 * 3600.0).contains(&duration) {
        return Err(format!("duration {duration} s: must be within 0 s to 24 h"));
    }
    if !(options.ground_truth_resolution >= 0.01 && options.surface_resolution >= 0.005) {
        return Err("resolutions: ground truth ≥ 0.01 m, surface ≥ 0.005 m".into());
    }
    Ok((trajectory, duration))
}

/// Records `spec`'s drive into a new bag folder `out`; `progress(t, duration)` is
/// called after each sensor frame.
pub fn record(
    spec: &WorldSpec,
    out: &Path,
    options: &RecordOptions,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<RecordSummary, RecordError> {
    let invalid = |message: String| RecordError::Invalid {
        world: spec.name.clone(),
        message,
    };
    let setup = Instant::now();
    let (trajectory, duration) = drive_of(spec, options).map_err(&invalid)?;
    let lidar: LidarSpec = spec.sensors.lidar.resolve().map_err(&invalid)?;
    let camera = &spec.sensors.camera;
    let scene = Scene::build(spec)?;
    let surface = SurfaceRaster::new(&scene, options.surface_resolution);
    let renderer = Renderer::new(&scene, &surface)?;
    let truth_map = scene.class_map(options.ground_truth_resolution)?;

    let events = schedule(spec, &lidar, options.no_camera, duration);

    let t0 = options.start_ns;
    let (lidar_in_base, cameras) = (lidar_mount(&spec.robot), camera_places(&spec.robot));
    let mut bag = start_bag(out, spec, &truth_map, t0, (&lidar_in_base, &cameras))?;

    let mut odometry = OdometryIntegrator {
        rng: Pcg64Mcg::seed_from_u64(spec.seed ^ 0x0D0_3E7A),
        distance_noise: spec.sensors.odometry.distance_noise,
        yaw_noise_per_m: spec.sensors.odometry.yaw_noise_per_m,
        last_true: None,
        estimate: [0.0; 3],
    };
    let mut summary = RecordSummary {
        bag: out.to_path_buf(),
        world: spec.name.clone(),
        duration_s: duration,
        interrupted: false,
        scans: 0,
        points: 0,
        images: 0,
        odometry: 0,
        seconds_setup: setup.elapsed().as_secs_f64(),
        seconds_sensing: 0.0,
        seconds_write: 0.0,
        seconds_total: 0.0,
    };
    // Messages are encoded, compressed and written on a thread of their own while the
    // next frames are sensed; a bounded queue keeps memory flat.
    let (queue, jobs) = std::sync::mpsc::sync_channel::<Job>(8);
    let rig = Rig {
        scene: &scene,
        surface: &surface,
        renderer: &renderer,
        lidar: &lidar,
        camera,
        lidar_in_base,
        cameras: &cameras,
    };
    std::thread::scope(|threads| {
        let writer = threads.spawn(move || -> Result<f64, RecordError> {
            let mut busy = 0.0;
            for job in jobs {
                let start = Instant::now();
                job(&mut bag)?;
                busy += start.elapsed().as_secs_f64();
            }
            let start = Instant::now();
            bag.finish()?;
            Ok(busy + start.elapsed().as_secs_f64())
        });
        let sensed = sense_and_queue(
            spec,
            &trajectory,
            &rig,
            &events,
            t0,
            duration,
            &queue,
            &mut odometry,
            &mut summary,
            options.stop.as_deref(),
            progress,
        );
        drop(queue);
        let written = writer.join().map_err(|_| RecordError::Invalid {
            world: spec.name.clone(),
            message: "the bag writer thread panicked".into(),
        })?;
        // A writer error explains a failed send, so it goes first.
        summary.seconds_write = written?;
        sensed
    })?;
    summary.seconds_total = setup.elapsed().as_secs_f64();
    Ok(summary)
}

/// A message (or two) to write, run on the writer thread.
type Job<'a> = Box<dyn FnOnce(&mut BagWriter) -> Result<(), RecordError> + Send + 'a>;

/// What senses: the world and the sensors on the robot.
struct Rig<'a> {
    scene: &'a Scene,
    surface: &'a SurfaceRaster,
    renderer: &'a Renderer<'a>,
    lidar: &'a LidarSpec,
    camera: &'a CameraSpec,
    lidar_in_base: Pose,
    cameras: &'a [CameraPlace],
}

/// Every camera's image from the robot at `base`, in the rig's order.
fn render_all(rig: &Rig<'_>, base: &Pose) -> Vec<Vec<u8>> {
    rig.cameras
        .iter()
        .map(|place| {
            rig.renderer
                .render(rig.camera, &base.compose(&place.in_base))
        })
        .collect()
}

/// Walks the events in order, sensing and queueing messages. A LiDAR scan and a
/// camera frame at the same stamp are sensed together (both are parallel inside, and
/// together they keep the cores busier).
#[allow(clippy::too_many_arguments)]
fn sense_and_queue<'a>(
    spec: &'a WorldSpec,
    trajectory: &Trajectory,
    rig: &Rig<'a>,
    events: &[(u64, Stream)],
    t0: u64,
    duration: f64,
    queue: &std::sync::mpsc::SyncSender<Job<'a>>,
    odometry: &mut OdometryIntegrator,
    summary: &mut RecordSummary,
    stop: Option<&std::sync::atomic::AtomicBool>,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<(), RecordError> {
    let send = |job: Job<'a>| {
        // A closed queue means the writer stopped on an error, which `record` reports.
        queue.send(job).map_err(|_| RecordError::Invalid {
            world: spec.name.clone(),
            message: "the bag writer stopped".into(),
        })
    };
    let camera = rig.camera;
    // One frame's images, one per camera of the rig, in its order.
    let send_images = |stamp: u64, images: Vec<Vec<u8>>, summary: &mut RecordSummary| {
        for (place, rgb) in rig.cameras.iter().zip(images) {
            send(camera_job(camera, place, stamp, rgb))?;
            summary.images += 1;
        }
        Ok::<(), RecordError>(())
    };
    let mut last_odom: Option<(u64, [f64; 3])> = None;
    let mut image_written_at: Option<u64> = None;
    for (i, &(t_ns, stream)) in events.iter().enumerate() {
        let t = t_ns as f64 * 1e-9;
        if stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
            summary.interrupted = true;
            summary.duration_s = t;
            break;
        }
        let stamp = t0 + t_ns;
        let base = trajectory.base_pose(t, &rig.scene.ground, &spec.robot);
        match stream {
            Stream::Odometry => {
                send(odometry_job(&base, t_ns, stamp, odometry, &mut last_odom))?;
                summary.odometry += 1;
            }
            Stream::Teleop => {
                let data = trajectory.teleoperated(t);
                send(Box::new(move |bag| {
                    Ok(bag.write(TOPIC_TELEOP, stamp, &Bool { data })?)
                }))?;
            }
            Stream::Lidar => {
                let sense = Instant::now();
                let seed =
                    spec.seed ^ (summary.scans as u64 + 1).wrapping_mul(0xA24B_AED4_963E_E407);
                let lidar_pose = base.compose(&rig.lidar_in_base);
                let scan_now = || scan(rig.scene, rig.surface, rig.lidar, &lidar_pose, seed);
                let points = if events.get(i + 1) == Some(&(t_ns, Stream::Camera)) {
                    let (points, images) = rayon::join(scan_now, || render_all(rig, &base));
                    send_images(stamp, images, summary)?;
                    image_written_at = Some(t_ns);
                    points
                } else {
                    scan_now()
                };
                summary.seconds_sensing += sense.elapsed().as_secs_f64();
                summary.scans += 1;
                summary.points += points.len();
                send(Box::new(move |bag| {
                    Ok(bag.write(TOPIC_POINTS, stamp, &cloud_message(&points, stamp)?)?)
                }))?;
                progress(t, duration);
            }
            Stream::Camera => {
                if image_written_at == Some(t_ns) {
                    continue; // sensed and written with the scan of this stamp
                }
                let sense = Instant::now();
                let images = render_all(rig, &base);
                summary.seconds_sensing += sense.elapsed().as_secs_f64();
                send_images(stamp, images, summary)?;
                progress(t, duration);
            }
        }
    }
    Ok(())
}

/// The `/tf` (`map → odom → base_link`) and `/odom` messages of one odometry tick:
/// the integrator's drifting estimate, the correction a perfect localiser would
/// publish, and the speeds since the last tick.
fn odometry_job<'a>(
    base: &Pose,
    t_ns: u64,
    stamp: u64,
    odometry: &mut OdometryIntegrator,
    last_odom: &mut Option<(u64, [f64; 3])>,
) -> Job<'a> {
    let truth = [base.position[0], base.position[1], yaw_of(&base.rotation)];
    let est = odometry.step(truth);
    let in_odom = with_yaw(base, [est[0], est[1], base.position[2]], est[2]);
    let map_to_odom = base.compose(&in_odom.inverse());
    let (v, w) = match *last_odom {
        Some((tp, p)) if t_ns > tp => {
            let dt = (t_ns - tp) as f64 * 1e-9;
            (
                (est[0] - p[0]).hypot(est[1] - p[1]) / dt,
                wrap(est[2] - p[2]) / dt,
            )
        }
        _ => (0.0, 0.0),
    };
    *last_odom = Some((t_ns, est));
    Box::new(move |bag| {
        bag.write(
            "/tf",
            stamp,
            &TfMessage {
                transforms: vec![
                    transform(MAP_FRAME, ODOM_FRAME, stamp, &map_to_odom),
                    transform(ODOM_FRAME, BASE_FRAME, stamp, &in_odom),
                ],
            },
        )?;
        bag.write(TOPIC_ODOM, stamp, &odometry_message(stamp, &in_odom, v, w))?;
        Ok(())
    })
}

fn odometry_message(stamp: u64, in_odom: &Pose, v: f64, w: f64) -> Odometry {
    let q = quaternion(&in_odom.rotation);
    let mut pose_cov = [0.0; 36];
    let mut twist_cov = [0.0; 36];
    for i in 0..6 {
        pose_cov[i * 7] = 1e-3;
        twist_cov[i * 7] = 1e-3;
    }
    Odometry {
        header: header(ODOM_FRAME, stamp),
        child_frame_id: BASE_FRAME.into(),
        pose: PoseWithCovariance {
            pose: trav_rosbag::msg::Pose {
                position: Vector3 {
                    x: in_odom.position[0],
                    y: in_odom.position[1],
                    z: in_odom.position[2],
                },
                orientation: Quaternion {
                    x: q[0],
                    y: q[1],
                    z: q[2],
                    w: q[3],
                },
            },
            covariance: pose_cov,
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3 {
                    x: v,
                    y: 0.0,
                    z: 0.0,
                },
                angular: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: w,
                },
            },
            covariance: twist_cov,
        },
    }
}
