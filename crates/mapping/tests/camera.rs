//! The camera model against hand-computed pixels and its own inverse.

use proptest::prelude::*;
use trav_mapping::{CameraError, CameraIntrinsics, CameraModel, Distortion, Roi};

fn info(model: &str, d: Vec<f64>) -> CameraIntrinsics {
    CameraIntrinsics {
        width: 640,
        height: 480,
        distortion_model: model.into(),
        d,
        k: [500.0, 0.0, 320.0, 0.0, 510.0, 240.0, 0.0, 0.0, 1.0],
        p: [
            500.0, 0.0, 320.0, 0.0, 0.0, 510.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        ..CameraIntrinsics::default()
    }
}

#[test]
fn a_point_lands_on_the_hand_computed_pixel() {
    let cam = CameraModel::new(&info("plumb_bob", vec![0.0; 5])).unwrap();
    // u = fx·x/z + cx = 500·0.1 + 320, v = fy·y/z + cy = 510·(−0.05) + 240.
    let px = cam.project([0.2, -0.1, 2.0]).unwrap();
    assert!(
        (px[0] - 370.0).abs() < 1e-9 && (px[1] - 214.5).abs() < 1e-9,
        "{px:?}"
    );
    assert_eq!(cam.project([0.2, -0.1, -2.0]), None, "behind the camera");
    assert_eq!(cam.project([5.0, 0.0, 1.0]), None, "outside the image");

    // With plumb_bob distortion, by hand: x = 0.1, y = −0.05, r² = 0.0125.
    let d = [-0.2, 0.05, 0.001, -0.002, 0.01];
    let cam = CameraModel::new(&info("plumb_bob", d.to_vec())).unwrap();
    let (x, y, r2) = (0.1f64, -0.05f64, 0.0125f64);
    let radial = 1.0 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
    let xd = x * radial + 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x);
    let yd = y * radial + d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y;
    let px = cam.project([0.2, -0.1, 2.0]).unwrap();
    assert!((px[0] - (500.0 * xd + 320.0)).abs() < 1e-9);
    assert!((px[1] - (510.0 * yd + 240.0)).abs() < 1e-9);
}

#[test]
fn a_fisheye_point_lands_where_the_equidistant_model_puts_it() {
    // ROS's `equidistant` (OpenCV's fisheye model): x/z = 0.25, y/z = −0.125, so
    // r = 0.2795, θ = atan r, θd = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸), and the point moves
    // to θd/r of its radius; the pixel, computed in Python from that formula, is
    // (442.781503, 177.381434).
    let d = vec![0.1, -0.02, 0.003, -0.0004];
    let cam = CameraModel::new(&info("equidistant", d.clone())).unwrap();
    let px = cam.project([0.5, -0.25, 2.0]).unwrap();
    assert!(
        (px[0] - 442.781_502_915_781_5).abs() < 1e-9
            && (px[1] - 177.381_433_512_951_45).abs() < 1e-9,
        "{px:?}"
    );
    // An ideal fisheye (D = 0) is r = f·θ, not the pinhole's r = f·tan θ: a point 30°
    // off axis lands 500 · π/6 px right of the centre (a pinhole: 500 · tan 30°).
    let ideal = CameraModel::new(&info("equidistant", vec![0.0; 4])).unwrap();
    let a = 30f64.to_radians();
    let px30 = ideal.project([a.tan(), 0.0, 1.0]).unwrap();
    let expected = 320.0 + 500.0 * std::f64::consts::FRAC_PI_6;
    assert!((px30[0] - expected).abs() < 1e-9, "{px30:?}");
    // Drivers that pad D with zeros are read; other lengths are refused by name.
    let mut padded = d.clone();
    padded.push(0.0);
    assert_eq!(
        CameraModel::new(&info("equidistant", padded))
            .unwrap()
            .project([0.5, -0.25, 2.0]),
        Some(px)
    );
    let e = CameraModel::new(&info("equidistant", vec![0.1, 0.0, 0.0]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("equidistant needs 4"), "{e}");
}

/// A 640 × 480 fisheye whose image corners lie beyond 90° off the axis.
fn wide_fisheye() -> CameraModel {
    let mut i = info("equidistant", vec![-0.01, 0.004, -0.001, 0.0002]);
    i.k = [180.0, 0.0, 320.0, 0.0, 180.0, 240.0, 0.0, 0.0, 1.0];
    CameraModel::new(&i).unwrap()
}

#[test]
fn a_wide_fisheye_images_points_far_off_axis_but_nothing_behind_it() {
    let cam = wide_fisheye();
    // 75° off axis to the right: inside the image, right of centre.
    let a = 75f64.to_radians();
    let px = cam
        .project([a.sin(), 0.0, a.cos()])
        .expect("75° is in view");
    assert!(
        px[0] > 500.0 && px[0] < 640.0 && (px[1] - 240.0).abs() < 1e-9,
        "{px:?}"
    );
    assert_eq!(cam.project([1.0, 0.0, -0.2]), None, "behind the camera");
    // The image corner lies beyond 90°: no ray in front of the camera lands there.
    assert_eq!(cam.unproject([0.0, 0.0]), None);
}

#[test]
fn binning_and_roi_map_full_resolution_pixels_into_the_delivered_image() {
    let mut i = info("plumb_bob", vec![0.0; 5]);
    i.binning_x = 2;
    i.binning_y = 2;
    i.roi = Roi {
        x_offset: 100,
        y_offset: 40,
        width: 400,
        height: 300,
    };
    i.width = 200;
    i.height = 150;
    let cam = CameraModel::new(&i).unwrap();
    // Full-resolution pixel (370, 214.5) → ((370 − 100) / 2, (214.5 − 40) / 2).
    let px = cam.project([0.2, -0.1, 2.0]).unwrap();
    assert!(
        (px[0] - 135.0).abs() < 1e-9 && (px[1] - 87.25).abs() < 1e-9,
        "{px:?}"
    );
    // Full-resolution (50, 240) is left of the ROI.
    assert_eq!(cam.project([-0.54 * 2.0, 0.0, 2.0]), None);
}

#[test]
fn impossible_camera_infos_are_refused() {
    let mut i = info("plumb_bob", vec![0.0; 5]);
    i.k[0] = 0.0;
    assert!(matches!(CameraModel::new(&i), Err(CameraError::Invalid(_))));
    let i = info("kannala_brandt", vec![0.1, 0.0, 0.0, 0.0]);
    assert!(matches!(
        CameraModel::new(&i),
        Err(CameraError::UnsupportedModel(m)) if m == "kannala_brandt"
    ));
    let i = info("rational_polynomial", vec![0.1; 3]);
    let e = CameraModel::new(&i).unwrap_err().to_string();
    assert!(e.contains("8 distortion coefficients"), "{e}");
    let mut i = info("plumb_bob", vec![0.0; 5]);
    i.width = 0;
    assert!(CameraModel::new(&i).is_err());
}

#[test]
fn strong_distortion_does_not_fold_far_points_into_the_image() {
    // A barrel lens whose polynomial turns back beyond the view: a point 66° off axis
    // would land inside the image if projected blindly.
    let cam = CameraModel::new(&info("plumb_bob", vec![-0.2, 0.0, 0.0, 0.0, 0.0])).unwrap();
    let far = [2.3, 0.0, 1.0];
    let blind = Distortion::PlumbBob([-0.2, 0.0, 0.0, 0.0, 0.0])
        .apply(2.3, 0.0)
        .0
        * 500.0
        + 320.0;
    assert!(
        (0.0..640.0).contains(&blind),
        "the polynomial folds back ({blind})"
    );
    assert_eq!(cam.project(far), None);
}

fn round_trip(model: &str, d: Vec<f64>, u: f64, v: f64) -> Result<(), TestCaseError> {
    let cam = CameraModel::new(&info(model, d)).unwrap();
    let ray = cam.unproject([u, v]).expect("invertible inside the image");
    let back = cam.project(ray).expect("in view");
    prop_assert!(
        (back[0] - u).abs() < 0.01 && (back[1] - v).abs() < 0.01,
        "({u}, {v}) → {ray:?} → {back:?}"
    );
    Ok(())
}

proptest! {
    #[test]
    fn plumb_bob_round_trips_within_a_hundredth_of_a_pixel(u in 0.5f64..639.5, v in 0.5f64..479.5) {
        round_trip("plumb_bob", vec![-0.28, 0.07, 0.0012, -0.0008, 0.0], u, v)?;
    }

    #[test]
    fn equidistant_round_trips_within_a_hundredth_of_a_pixel(u in 0.5f64..639.5, v in 0.5f64..479.5) {
        round_trip("equidistant", vec![0.1, -0.02, 0.003, -0.0004], u, v)?;
    }

    #[test]
    fn a_wide_fisheye_round_trips_wherever_a_ray_lands(u in 0.5f64..639.5, v in 0.5f64..479.5) {
        let cam = wide_fisheye();
        // Inside the circle of radius θd(90°)·f every pixel has its ray; outside, none.
        if let Some(ray) = cam.unproject([u, v]) {
            let back = cam.project(ray).expect("in view");
            prop_assert!((back[0] - u).abs() < 0.01 && (back[1] - v).abs() < 0.01, "{back:?}");
        } else {
            let rd = ((u - 320.0).powi(2) + (v - 240.0).powi(2)).sqrt() / 180.0;
            prop_assert!(rd > 1.5, "({u}, {v}) at normalised radius {rd} should invert");
        }
    }

    #[test]
    fn rational_polynomial_round_trips_within_a_hundredth_of_a_pixel(u in 0.5f64..639.5, v in 0.5f64..479.5) {
        round_trip(
            "rational_polynomial",
            vec![0.4, -0.05, 0.0005, 0.0007, -0.002, 0.75, 0.02, -0.01],
            u,
            v,
        )?;
    }
}
