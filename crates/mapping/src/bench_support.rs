//! Workloads shared by the criterion benchmark and `trav bench` (not a public API).

use crate::camera::CameraIntrinsics;
use crate::config::{CameraConfig, FusionConfig, MapSpec};
use crate::fusion::Fuser;
use crate::image::Image;
use crate::transform::Isometry;

/// `n` returns of a 64-beam, 1024-column sensor 0.7 m over flat ground with a few
/// walls: downward beams hit the ground, the others a wall 12–30 m away.
pub fn os1_like_cloud(n: usize) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(n);
    let (beams, columns) = (64usize, 1024usize);
    for k in 0..n {
        let (b, c) = (k % beams, (k / beams) % columns);
        let el = (-22.5 + 45.0 * b as f64 / (beams - 1) as f64).to_radians();
        let az = std::f64::consts::TAU * c as f64 / columns as f64;
        let wall = 12.0 + 18.0 * ((az * 3.0).sin() * 0.5 + 0.5);
        let range = if el < -0.02 {
            (0.7 / -el.tan()).min(wall)
        } else {
            wall
        };
        let h = range * el.cos();
        out.push([
            (h * az.cos()) as f32,
            (h * az.sin()) as f32,
            (range * el.sin()) as f32,
        ]);
    }
    out
}

/// A fuser with a fixed 500 × 500 map at 0.1 m around the sensor, the TF tree set,
/// and (if `camera`) a 640 × 480 forward camera with an image at the returned stamp.
pub fn fuser_with_camera(camera: bool) -> (Fuser, u64) {
    let map = MapSpec {
        length: [50.0, 50.0],
        follow_robot: false,
        ..MapSpec::default()
    };
    let config = FusionConfig {
        min_range: 0.3,
        max_range: 40.0,
        cameras: if camera {
            vec![CameraConfig {
                name: "/camera".into(),
                frame: None,
                time_offset: 0.0,
            }]
        } else {
            Vec::new()
        },
        ..FusionConfig::default()
    };
    let mut fuser = match Fuser::new(map, config) {
        Ok(f) => f,
        Err(e) => panic!("benchmark configuration: {e}"),
    };
    let stamp = 1_000_000_000;
    let tf = fuser.tf_mut();
    tf.insert("map", "base_link", 0, Isometry::IDENTITY, true);
    tf.insert(
        "base_link",
        "lidar",
        0,
        Isometry::new([0.0, 0.0, 0.7], [0.0, 0.0, 0.0, 1.0]),
        true,
    );
    // Optical frame: z forward (base x), x right (−y), y down (−z).
    let half = std::f64::consts::FRAC_1_SQRT_2 / std::f64::consts::SQRT_2;
    tf.insert(
        "base_link",
        "camera",
        0,
        Isometry::new([0.3, 0.0, 0.6], [-half, half, -half, half]),
        true,
    );
    if camera {
        let (w, h) = (640u32, 480u32);
        let info = CameraIntrinsics {
            width: w,
            height: h,
            distortion_model: "plumb_bob".into(),
            d: vec![-0.1, 0.02, 0.001, -0.001, 0.0],
            k: [400.0, 0.0, 320.0, 0.0, 400.0, 240.0, 0.0, 0.0, 1.0],
            p: [
                400.0, 0.0, 320.0, 0.0, 0.0, 400.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            ..CameraIntrinsics::default()
        };
        fuser.set_camera_info(0, &info, 0);
        let data: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
        match Image::from_rgb8(w, h, data) {
            Ok(image) => fuser.add_image(0, stamp, "camera", image),
            Err(e) => panic!("benchmark image: {e}"),
        }
    }
    (fuser, stamp)
}
