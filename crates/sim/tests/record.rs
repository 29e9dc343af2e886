//! Recorded bags: complete, consistent with the world's ground truth through their own
//! TF tree, and reproducible byte for byte.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use trav_gridmap::convert::GridMapMsgData;
use trav_gridmap::GridMap;
use trav_mapping::transform::TfBuffer;
use trav_rosbag::mcap_bag::{BagMessage, BagReader};
use trav_rosbag::msg::{
    CameraInfo, GridMapMsg, Image, Odometry, PointCloud2, StringMsg, TfMessage,
};
use trav_runtime::frames::insert_tf;
use trav_sim::lidar::Pose;
use trav_sim::trajectory::Trajectory;
use trav_sim::{record, RecordError, RecordOptions, Scene, WorldSpec};

fn world(extra: &str) -> WorldSpec {
    parse_world(extra).unwrap()
}

fn parse_world(extra: &str) -> Result<WorldSpec, trav_sim::WorldError> {
    let tex = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/textures/sim");
    let text = format!(
        r#"
name = "strip"
seed = 5
extent = {{ min = [0.0, 0.0], max = [40.0, 30.0] }}
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "lamp_post"
obstacle = true
[[materials]]
name = "lawn"
texture = "{tex}/grass--temp_grass_mod_04.jpg"
class = "grass"
[[materials]]
name = "gravel"
texture = "{tex}/gravel--temp_dirt_gravel_b.jpg"
class = "path"
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[0.0, 15.0], [40.0, 15.0]]
width = 3.0
[[obstacles]]
kind = "lamp_post"
position = [12.0, 17.0]
[terrain]
noise = [{{ amplitude = 0.3, wavelength = 12.0 }}]
[trajectory]
waypoints = [[5.0, 15.0], [12.0, 15.0], [14.0, 20.0]]
speed = 2.0
teleop = [[0.0, 0.5]]
[sensors]
lidar = "vlp_16"
camera = {{ width = 160, height = 120 }}
{extra}
"#
    );
    WorldSpec::from_toml(&text, "strip")
}

fn fresh_dir(tag: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "trav-sim-record-{}-{tag}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn options(duration: f64) -> RecordOptions {
    RecordOptions {
        duration: Some(duration),
        ..RecordOptions::default()
    }
}

fn messages(dir: &PathBuf) -> Vec<BagMessage> {
    let mut all = Vec::new();
    BagReader::open(dir)
        .unwrap()
        .for_each(None, None, |m| {
            all.push(m);
            Ok(())
        })
        .unwrap();
    all
}

#[test]
fn a_bag_holds_every_stream_and_its_labels_match_the_ground_truth() {
    let spec = world("");
    let dir = fresh_dir("full");
    let summary = record(&spec, &dir, &options(1.0), &mut |_, _| {}).unwrap();
    assert_eq!(
        (summary.scans, summary.images, summary.odometry),
        (11, 11, 51)
    );
    let all = messages(&dir);
    let count = |topic: &str| all.iter().filter(|m| m.topic == topic).count();
    assert_eq!(count("/lidar/points"), 11);
    assert_eq!(count("/camera/image_raw"), 11);
    assert_eq!(count("/camera/camera_info"), 11);
    assert_eq!(count("/odom"), 51);
    assert_eq!(count("/tf"), 51);
    assert_eq!(count("/tf_static"), 1);
    assert_eq!(count("/teleop"), 11);
    assert!(all.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns));

    let mut tf = TfBuffer::new(u64::MAX / 4);
    let mut truth: Option<GridMap> = None;
    for m in &all {
        match m.topic.as_str() {
            "/tf" => assert_eq!(
                insert_tf(&mut tf, &m.decode::<TfMessage>().unwrap(), false),
                0
            ),
            "/tf_static" => assert_eq!(
                insert_tf(&mut tf, &m.decode::<TfMessage>().unwrap(), true),
                0
            ),
            "/sim/ground_truth" => {
                let msg = m.decode::<GridMapMsg>().unwrap();
                truth = Some(GridMap::from_grid_map_msg(&GridMapMsgData::from(&msg)).unwrap());
            }
            "/sim/class_legend" => {
                let legend: serde_json::Value =
                    serde_json::from_str(&m.decode::<StringMsg>().unwrap().data).unwrap();
                let names: Vec<&str> = legend["classes"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c["name"].as_str().unwrap())
                    .collect();
                assert_eq!(names, ["grass", "path", "lamp_post"]);
                assert_eq!(legend["classes"][2]["obstacle"], true);
            }
            _ => {}
        }
    }
    let truth = truth.expect("a ground-truth map");
    let teleop: Vec<bool> = all
        .iter()
        .filter(|m| m.topic == "/teleop")
        .map(|m| m.decode::<trav_rosbag::msg::Bool>().unwrap().data)
        .collect();
    assert_eq!(
        teleop.iter().filter(|&&b| b).count(),
        6,
        "on for 0–0.5 s: {teleop:?}"
    );

    // Every ground point, taken into the map through the bag's own TF tree, lands in
    // a cell of its label (points on the border of two materials may disagree).
    let (mut agree, mut ground) = (0usize, 0usize);
    for m in all.iter().filter(|m| m.topic == "/lidar/points") {
        let cloud = m.decode::<PointCloud2>().unwrap();
        let view = cloud.view().unwrap();
        let stamp = cloud.header.stamp.to_nanos();
        let to_map = tf.lookup("map", &cloud.header.frame_id, stamp).unwrap();
        let (x, y, z) = (
            view.field("x").unwrap(),
            view.field("y").unwrap(),
            view.field("z").unwrap(),
        );
        let (label, instance) = (
            view.field("label").unwrap(),
            view.field("instance").unwrap(),
        );
        for p in view.points() {
            if view.value(p, instance) != 0.0 {
                continue;
            }
            let q = to_map.apply([view.value(p, x), view.value(p, y), view.value(p, z)]);
            let Some(cell) = truth.geometry().index_of([q[0], q[1]]) else {
                continue;
            };
            ground += 1;
            let elevation = truth.get("elevation", cell).unwrap() as f64;
            assert!(
                (q[2] - elevation).abs() < 0.15,
                "ground point at {q:?} is {:.3} m off the ground",
                q[2] - elevation
            );
            agree += usize::from(truth.get("class", cell).unwrap() == view.value(p, label) as f32);
        }
    }
    assert!(ground > 20_000, "{ground} ground points");
    assert!(
        agree as f64 > 0.995 * ground as f64,
        "{agree} of {ground} labels agree"
    );

    // CameraInfo is the renderer's K, and the image has its size.
    let info = all
        .iter()
        .find(|m| m.topic == "/camera/camera_info")
        .unwrap()
        .decode::<CameraInfo>()
        .unwrap();
    assert_eq!(info.k, spec.sensors.camera.k());
    assert_eq!((info.width, info.height), (160, 120));
    let image = all
        .iter()
        .find(|m| m.topic == "/camera/image_raw")
        .unwrap()
        .decode::<Image>()
        .unwrap();
    assert_eq!(
        (image.encoding.as_str(), image.data.len()),
        ("rgb8", 160 * 120 * 3)
    );
    assert_eq!(image.header.frame_id, info.header.frame_id);
}

#[test]
fn the_camera_frame_in_tf_sees_a_known_point_where_camera_info_says() {
    // The lamp post's pole at (12, 17), seen from the start of the drive: project its
    // mid-height point through the recorded TF and CameraInfo; the pixel must be the
    // post's flat grey, not grass or sky.
    let spec = world("");
    let dir = fresh_dir("camera");
    record(&spec, &dir, &options(0.0), &mut |_, _| {}).unwrap();
    assert_post_is_grey(&spec, &messages(&dir), "/camera");
}

#[test]
fn every_camera_of_the_rig_records_its_own_topics_and_frame() {
    // A second camera turned 20° left: the post (16° left of the drive at the start)
    // is in both views, at each camera's own pixel.
    let spec = world("[robot]\ncamera_headings = [0.0, 20.0]");
    let dir = fresh_dir("rig");
    record(&spec, &dir, &options(0.0), &mut |_, _| {}).unwrap();
    let all = messages(&dir);
    assert_post_is_grey(&spec, &all, "/camera");
    assert_post_is_grey(&spec, &all, "/camera_1");
    let frames: Vec<String> = all
        .iter()
        .filter(|m| m.topic == "/camera_1/camera_info")
        .map(|m| m.decode::<CameraInfo>().unwrap().header.frame_id)
        .collect();
    assert!(!frames.is_empty() && frames.iter().all(|f| f == "camera_1_optical_frame"));
    let twice = parse_world("[robot]\ncamera_headings = [0.0, 360.0]").unwrap_err();
    assert!(twice.to_string().contains("camera_headings"), "{twice}");
    let just_below = parse_world("[robot]\ncamera_headings = [359.9999999, 0.0]").unwrap_err();
    assert!(just_below.to_string().contains("twice"), "{just_below}");
}

/// Projects the post's mid-height point through the recorded TF and the camera's
/// CameraInfo into its first image: the pixel must be the post's flat grey.
fn assert_post_is_grey(spec: &WorldSpec, all: &[BagMessage], camera: &str) {
    let mut tf = TfBuffer::new(u64::MAX / 4);
    for m in all {
        match m.topic.as_str() {
            "/tf" => assert_eq!(
                insert_tf(&mut tf, &m.decode::<TfMessage>().unwrap(), false),
                0
            ),
            "/tf_static" => assert_eq!(
                insert_tf(&mut tf, &m.decode::<TfMessage>().unwrap(), true),
                0
            ),
            _ => {}
        }
    }
    let decode = |topic: String| all.iter().find(|m| m.topic == topic).unwrap();
    let info = decode(format!("{camera}/camera_info"))
        .decode::<CameraInfo>()
        .unwrap();
    let image = decode(format!("{camera}/image_raw"))
        .decode::<Image>()
        .unwrap();
    let stamp = info.header.stamp.to_nanos();
    let from_map = tf.lookup(&info.header.frame_id, "map", stamp).unwrap();
    let scene = Scene::build(spec).unwrap();
    let ground = scene.ground.ground_height([12.0, 17.0]);
    let p = from_map.apply([12.0, 17.0, ground + 1.2]);
    assert!(p[2] > 0.0, "{camera}: the post is in front of the camera");
    let u = info.k[0] * p[0] / p[2] + info.k[2];
    let v = info.k[4] * p[1] / p[2] + info.k[5];
    assert!(
        u > 0.0 && v > 0.0 && u < 160.0 && v < 120.0,
        "{camera}: ({u}, {v})"
    );
    let px = &image.data[(v as usize * 160 + u as usize) * 3..][..3];
    let grey = px[0].abs_diff(px[2]) < 20 && px[1].abs_diff(px[2]) < 20;
    assert!(
        grey,
        "{camera}: pixel ({u:.1}, {v:.1}) = {px:?} is not the post's grey"
    );
}

#[test]
fn the_same_world_gives_byte_identical_messages() {
    let spec = world("");
    let (a, b) = (fresh_dir("a"), fresh_dir("b"));
    record(&spec, &a, &options(0.5), &mut |_, _| {}).unwrap();
    record(&spec, &b, &options(0.5), &mut |_, _| {}).unwrap();
    let (ma, mb) = (messages(&a), messages(&b));
    assert_eq!(ma.len(), mb.len());
    for (x, y) in ma.iter().zip(&mb) {
        assert_eq!((&x.topic, x.log_time_ns), (&y.topic, y.log_time_ns));
        assert!(x.data == y.data, "{} at {} differs", x.topic, x.log_time_ns);
    }
    let mut other = spec.clone();
    other.seed = 6;
    let c = fresh_dir("c");
    record(&other, &c, &options(0.5), &mut |_, _| {}).unwrap();
    let clouds = |m: &[BagMessage]| -> Vec<Vec<u8>> {
        m.iter()
            .filter(|m| m.topic == "/lidar/points")
            .map(|m| m.data.clone())
            .collect()
    };
    assert_ne!(
        clouds(&ma),
        clouds(&messages(&c)),
        "another seed, other noise"
    );
}

#[test]
fn drifting_odometry_keeps_map_to_base_exact() {
    let spec = world("odometry = { distance_noise = 0.05, yaw_noise_per_m = 2.0 }");
    let dir = fresh_dir("drift");
    record(&spec, &dir, &options(4.0), &mut |_, _| {}).unwrap();
    let all = messages(&dir);
    let mut tf = TfBuffer::new(u64::MAX / 4);
    for m in all.iter().filter(|m| m.topic == "/tf") {
        insert_tf(&mut tf, &m.decode::<TfMessage>().unwrap(), false);
    }
    let trajectory = Trajectory::new(spec.trajectory.as_ref().unwrap()).unwrap();
    let scene = Scene::build(&spec).unwrap();
    let last = all.iter().rfind(|m| m.topic == "/odom").unwrap();
    let odom = last.decode::<Odometry>().unwrap();
    let t = 4.0;
    let truth: Pose = trajectory.base_pose(t, &scene.ground, &spec.robot);
    let stamp = odom.header.stamp.to_nanos();
    let map_base = tf.lookup("map", "base_link", stamp).unwrap().translation;
    for (got, want) in map_base.iter().zip(truth.position) {
        assert!((got - want).abs() < 1e-6, "map → base_link exact");
    }
    let o = odom.pose.pose.position;
    let drift = (o.x - truth.position[0]).hypot(o.y - truth.position[1]);
    assert!(drift > 0.01, "odometry should drift, drifted {drift} m");
    assert!(drift < 2.0, "drift {drift} m is implausible for 8 m driven");
}

#[test]
fn bad_requests_are_refused_with_reasons() {
    let mut spec = world("");
    spec.trajectory = None;
    let dir = fresh_dir("none");
    let e = record(&spec, &dir, &options(1.0), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, RecordError::Invalid { .. }));
    assert!(e.to_string().contains("trajectory"), "{e}");
    assert!(!dir.exists(), "nothing written for a refused request");

    let spec = world("");
    let dir = fresh_dir("twice");
    record(&spec, &dir, &options(0.0), &mut |_, _| {}).unwrap();
    let e = record(&spec, &dir, &options(0.0), &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("already exists"), "{e}");

    let e = record(&spec, &fresh_dir("neg"), &options(-1.0), &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("duration"), "{e}");

    let text = "name = \"x\"\nextent = { min = [0.0, 0.0], max = [1.0, 1.0] }\n\
        [[classes]]\nname = \"a\"\n[[materials]]\nname = \"m\"\ntexture = \"t.jpg\"\nclass = \"a\"\n\
        [[regions]]\nmaterial = \"m\"\neverywhere = true\n[sensors]\nlidar = \"hdl_64\"\n";
    let e = WorldSpec::from_toml(text, "x").unwrap_err().to_string();
    assert!(e.contains("unknown preset `hdl_64`"), "{e}");
}
