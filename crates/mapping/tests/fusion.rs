//! Fusion on synthetic clouds with known geometry and colours.

use trav_gridmap::{GridMap, Index};
use trav_mapping::elevation::{BLUE, COLOUR_OBSERVATIONS, ELEVATION, OBSERVATIONS, RED, TRAVERSED};
use trav_mapping::{
    CameraConfig, CameraIntrinsics, Estimator, FootprintConfig, FootprintTracker, Fuser,
    FusionConfig, Image, ImageError, Isometry, MapSpec, Points,
};

const S: u64 = 1_000_000_000;

/// A fixed 20 × 20 m map at 0.1 m; the LiDAR 1 m above `base_link`, which sits at the
/// map origin.
fn fuser(config: FusionConfig) -> Fuser {
    let map = MapSpec {
        length: [20.0, 20.0],
        follow_robot: false,
        ..MapSpec::default()
    };
    let mut f = Fuser::new(map, config).unwrap();
    let tf = f.tf_mut();
    tf.insert("map", "base_link", 0, Isometry::IDENTITY, true);
    tf.insert(
        "base_link",
        "lidar",
        0,
        Isometry::new([0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]),
        true,
    );
    f
}

/// Points every 0.05 m over x, y in [−8, 8] (sensor frame), off the cell borders
/// (2 × 2 per cell), height from `z(x, y)`.
fn grid_cloud(z: impl Fn(f32, f32) -> f32) -> Vec<[f32; 3]> {
    let mut out = Vec::new();
    for i in 0..320 {
        for j in 0..320 {
            let (x, y) = (-7.975 + i as f32 * 0.05, -7.975 + j as f32 * 0.05);
            out.push([x, y, z(x, y)]);
        }
    }
    out
}

/// Equal layer by layer, bit for bit (NaN ≠ NaN under `==`).
fn same_bits(a: &GridMap, b: &GridMap) -> bool {
    a.geometry() == b.geometry()
        && a.layer_names().eq(b.layer_names())
        && a.layer_names().all(|l| {
            let (x, y) = (a.layer(l).unwrap().data(), b.layer(l).unwrap().data());
            x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
        })
}

fn at(map: &GridMap, layer: &str, x: f64, y: f64) -> f32 {
    let i = map.geometry().index_of([x, y]).unwrap();
    map.get(layer, i).unwrap()
}

#[test]
fn a_flat_coloured_plane_gives_its_height_and_colour() {
    let mut f = fuser(FusionConfig::default());
    // The plane 0.7 m below the sensor: z = 0.3 in the map.
    let xyz = grid_cloud(|_, _| -0.7);
    let rgb = vec![[200u8, 100, 50]; xyz.len()];
    let report = f
        .fuse(
            "/points",
            S,
            "lidar",
            Points {
                xyz: &xyz,
                rgb: Some(&rgb),
            },
        )
        .unwrap();
    assert_eq!(report.points, xyz.len());
    assert!(
        report.on_robot > 0,
        "the body box removes the points under the robot"
    );
    assert_eq!(report.fused + report.on_robot, xyz.len());
    assert_eq!(report.coloured, report.fused);
    let map = f.map();
    for (x, y) in [(3.05, 2.05), (-6.95, 5.05), (7.45, -7.45)] {
        assert!((at(map, ELEVATION, x, y) - 0.3).abs() < 1e-5);
        assert!((at(map, RED, x, y) - 200.0 / 255.0).abs() < 1e-6);
        assert!((at(map, BLUE, x, y) - 50.0 / 255.0).abs() < 1e-6);
        assert_eq!(at(map, OBSERVATIONS, x, y), 4.0, "2 × 2 points per cell");
        assert_eq!(at(map, COLOUR_OBSERVATIONS, x, y), 4.0);
    }
    assert!(
        at(map, ELEVATION, 9.5, 9.5).is_nan(),
        "no point reached that cell"
    );
}

#[test]
fn a_step_gives_both_heights() {
    let mut f = fuser(FusionConfig::default());
    let xyz = grid_cloud(|x, _| if x < 2.0 { -1.0 } else { -0.5 });
    f.fuse(
        "/points",
        S,
        "lidar",
        Points {
            xyz: &xyz,
            rgb: None,
        },
    )
    .unwrap();
    let map = f.map();
    assert!((at(map, ELEVATION, 1.85, 3.0) - 0.0).abs() < 1e-5);
    assert!((at(map, ELEVATION, 2.05, 3.0) - 0.5).abs() < 1e-5);
    assert!((at(map, ELEVATION, -5.0, -5.0) - 0.0).abs() < 1e-5);
    assert!((at(map, ELEVATION, 6.0, -5.0) - 0.5).abs() < 1e-5);
}

#[test]
fn a_camera_colours_the_points_it_sees() {
    let config = FusionConfig {
        cameras: vec![CameraConfig {
            name: "/cam/image".into(),
            frame: None,
            time_offset: 0.0,
        }],
        ..FusionConfig::default()
    };
    let mut f = fuser(config);
    // A camera 2 m over the base looking straight down, its image's top half (v < 240)
    // red and bottom half blue. Looking down, optical x = −y_map... set as: optical z =
    // −z_map, optical x = +x_map, optical y = −y_map (a 180° turn about x).
    f.tf_mut().insert(
        "base_link",
        "cam",
        0,
        Isometry::new([0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0]),
        true,
    );
    let cam = f.camera_index("/cam/image").unwrap();
    let info = CameraIntrinsics {
        width: 400,
        height: 480,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [200.0, 0.0, 200.0, 0.0, 200.0, 240.0, 0.0, 0.0, 1.0],
        ..CameraIntrinsics::default()
    };
    f.set_camera_info(cam, &info, S);
    let mut bgr = Vec::new();
    for v in 0..480 {
        for _ in 0..400 {
            bgr.extend_from_slice(if v < 240 { &[0, 0, 255] } else { &[255, 0, 0] });
        }
    }
    f.add_image(
        cam,
        S + 10_000_000,
        "cam",
        Image::new(400, 480, "bgr8", 1200, bgr).unwrap(),
    );
    let xyz = grid_cloud(|_, _| -1.0);
    let report = f
        .fuse(
            "/points",
            S,
            "lidar",
            Points {
                xyz: &xyz,
                rgb: None,
            },
        )
        .unwrap();
    assert!(
        report.coloured > 0 && report.coloured < report.fused,
        "{report:?}"
    );
    let map = f.map();
    // The ground is 2 m below the camera: image v < 240 ⇔ optical y < 0 ⇔ map y > 0.
    // Its view covers |x| ≤ 2 m, |y| ≤ 2.4 m.
    assert_eq!(at(map, RED, 1.0, 1.0), 1.0);
    assert_eq!(at(map, BLUE, 1.0, 1.0), 0.0);
    assert_eq!(at(map, RED, 1.0, -1.0), 0.0);
    assert_eq!(at(map, BLUE, 1.0, -1.0), 1.0);
    assert!(at(map, RED, 5.0, 1.0).is_nan(), "outside the camera's view");
    assert!((at(map, ELEVATION, 5.0, 1.0) - 0.0).abs() < 1e-5);

    // An image too far in time (tolerance 0.05 s) does not colour.
    // An image 0.2 s after the cloud (tolerance 0.05 s) does not colour it, unless the
    // camera's clock is known to run 0.2 s late.
    let coloured_with_offset = |time_offset: f64| {
        let mut g = fuser(FusionConfig {
            cameras: vec![CameraConfig {
                name: "/cam/image".into(),
                frame: None,
                time_offset,
            }],
            ..FusionConfig::default()
        });
        let down = Isometry::new([0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0]);
        g.tf_mut().insert("base_link", "cam", 0, down, true);
        g.set_camera_info(0, &info, S);
        let grey = Image::from_rgb8(400, 480, vec![9; 400 * 480 * 3]).unwrap();
        g.add_image(0, S + 200_000_000, "cam", grey);
        let points = Points {
            xyz: &xyz,
            rgb: None,
        };
        g.fuse("/points", S, "lidar", points).unwrap().coloured
    };
    assert_eq!(coloured_with_offset(0.0), 0);
    assert!(coloured_with_offset(-0.2) > 0);
}

#[test]
fn filters_drop_what_is_not_ground() {
    let config = FusionConfig {
        min_range: 0.5,
        max_range: 6.0,
        max_height: 1.2,
        ..FusionConfig::default()
    };
    let mut f = fuser(config);
    let xyz = vec![
        [f32::NAN, 0.0, 0.0],
        [1.0, f32::INFINITY, 0.0],
        [0.2, 0.2, -0.3], // 0.41 m away: too near
        [7.0, 0.0, -1.0], // too far
        [0.5, 0.0, -0.8], // inside the body box
        [3.0, 0.0, 0.5],  // 1.5 m above base_link: over the height band
        [3.0, 1.0, -1.0], // ground
    ];
    let r = f
        .fuse(
            "/points",
            S,
            "lidar",
            Points {
                xyz: &xyz,
                rgb: None,
            },
        )
        .unwrap();
    assert_eq!(
        (
            r.not_finite,
            r.out_of_range,
            r.on_robot,
            r.out_of_height_band,
            r.fused
        ),
        (2, 2, 1, 1, 1)
    );
    let too_far_in_map = vec![[0.0f32, 15.0, -1.0]];
    let mut g = fuser(FusionConfig::default());
    let r = g
        .fuse(
            "/points",
            S,
            "lidar",
            Points {
                xyz: &too_far_in_map,
                rgb: None,
            },
        )
        .unwrap();
    assert_eq!(r.outside_map, 1);
}

#[test]
fn estimators_fold_repeated_measurements_as_documented() {
    let heights = [-1.02f32, -0.98, -1.01, -0.99, -1.0];
    let run = |estimator| {
        let mut f = fuser(FusionConfig {
            estimator,
            ..FusionConfig::default()
        });
        for (k, h) in heights.iter().enumerate() {
            let xyz = vec![[3.05f32, 3.05, *h]];
            f.fuse(
                "/points",
                (k as u64 + 1) * S,
                "lidar",
                Points {
                    xyz: &xyz,
                    rgb: None,
                },
            )
            .unwrap();
        }
        at(f.map(), ELEVATION, 3.05, 3.05)
    };
    // Same variance every time: the Kalman estimate is the mean, like Mean's.
    assert!((run(Estimator::Kalman) - 0.0).abs() < 1e-5);
    assert!((run(Estimator::Mean) - 0.0).abs() < 1e-5);
    assert!((run(Estimator::Max) - 0.02).abs() < 1e-5);
}

#[test]
fn an_outlier_is_rejected_and_a_lasting_change_taken_up() {
    let mut f = fuser(FusionConfig::default());
    let fuse_at = |f: &mut Fuser, k: u64, z: f32| {
        let xyz = vec![[3.05f32, 3.05, z]];
        f.fuse(
            "/points",
            k * S,
            "lidar",
            Points {
                xyz: &xyz,
                rgb: None,
            },
        )
        .unwrap();
    };
    for k in 1..=10 {
        fuse_at(&mut f, k, -1.0);
    }
    fuse_at(&mut f, 11, -0.2); // one stray return 0.8 m up
    assert!(
        (at(f.map(), ELEVATION, 3.05, 3.05) - 0.0).abs() < 1e-5,
        "outlier ignored"
    );
    // Something really arrived there: after enough clouds it is accepted.
    let mut k = 12;
    while (at(f.map(), ELEVATION, 3.05, 3.05) - 0.8).abs() > 0.05 {
        fuse_at(&mut f, k, -0.2);
        k += 1;
        assert!(k < 2000, "a lasting change must eventually be accepted");
    }
    // Within one cloud the highest return wins.
    let mut g = fuser(FusionConfig::default());
    let xyz = vec![
        [3.05f32, 3.05, -1.0],
        [3.06, 3.06, -0.4],
        [3.07, 3.04, -1.0],
    ];
    g.fuse(
        "/points",
        S,
        "lidar",
        Points {
            xyz: &xyz,
            rgb: None,
        },
    )
    .unwrap();
    assert!((at(g.map(), ELEVATION, 3.05, 3.05) - 0.6).abs() < 1e-5);
}

#[test]
fn bad_input_is_skipped_counted_and_leaves_the_map_alone() {
    let mut f = fuser(FusionConfig::default());
    let xyz = grid_cloud(|_, _| -1.0);
    f.fuse(
        "/points",
        5 * S,
        "lidar",
        Points {
            xyz: &xyz,
            rgb: None,
        },
    )
    .unwrap();
    let before = f.map().clone();
    let shifted = grid_cloud(|_, _| -0.5);
    // Older than the last cloud.
    assert!(f
        .fuse(
            "/points",
            4 * S,
            "lidar",
            Points {
                xyz: &shifted,
                rgb: None
            }
        )
        .is_none());
    // A frame the TF tree does not know.
    assert!(f
        .fuse(
            "/points",
            6 * S,
            "velodyne",
            Points {
                xyz: &shifted,
                rgb: None
            }
        )
        .is_none());
    // Colours that do not match the points.
    let rgb = vec![[1u8, 2, 3]; 5];
    assert!(f
        .fuse(
            "/points",
            6 * S,
            "lidar",
            Points {
                xyz: &shifted,
                rgb: Some(&rgb)
            }
        )
        .is_none());
    assert!(same_bits(f.map(), &before), "nothing changed");
    assert_eq!(f.diagnostics().total(), 3);
    let messages = f.diagnostics_mut().drain_messages();
    assert_eq!(messages.len(), 3, "{messages:?}");
    assert!(
        messages.iter().all(|m| m.starts_with("/points: ")),
        "{messages:?}"
    );
    assert!(
        messages.iter().any(|m| m.contains("velodyne")),
        "{messages:?}"
    );
    // Repeats within 10 s of data time are counted, not repeated.
    for k in 0..50 {
        f.fuse(
            "/points",
            6 * S + k,
            "velodyne",
            Points {
                xyz: &shifted,
                rgb: None,
            },
        );
    }
    assert!(f.diagnostics_mut().drain_messages().is_empty());
    assert_eq!(f.diagnostics().total(), 53);
    f.fuse(
        "/points",
        17 * S,
        "velodyne",
        Points {
            xyz: &shifted,
            rgb: None,
        },
    );
    let later = f.diagnostics_mut().drain_messages();
    assert_eq!(later.len(), 1);
    assert!(later[0].contains("51 times"), "{later:?}");

    assert!(matches!(
        Image::new(4, 4, "yuv422", 8, vec![0; 32]),
        Err(ImageError::UnknownEncoding(e)) if e == "yuv422"
    ));
    assert!(matches!(
        Image::new(4, 4, "rgb8", 12, vec![0; 40]),
        Err(ImageError::WrongSize {
            needed: 48,
            got: 40,
            ..
        })
    ));
}

#[test]
fn a_following_map_recentres_on_the_robot() {
    let map = MapSpec {
        length: [10.0, 10.0],
        ..MapSpec::default()
    };
    let mut f = Fuser::new(map, FusionConfig::default()).unwrap();
    let tf = f.tf_mut();
    tf.insert(
        "base_link",
        "lidar",
        0,
        Isometry::new([0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]),
        true,
    );
    tf.insert(
        "map",
        "base_link",
        S,
        Isometry::new([100.0, 50.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
        false,
    );
    tf.insert(
        "map",
        "base_link",
        2 * S,
        Isometry::new([103.0, 50.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
        false,
    );
    let xyz = grid_cloud(|_, _| -1.0);
    f.fuse(
        "/points",
        S,
        "lidar",
        Points {
            xyz: &xyz,
            rgb: None,
        },
    )
    .unwrap();
    let c = f.map().geometry().center();
    assert!(
        (c[0] - 100.0).abs() < 0.051 && (c[1] - 50.0).abs() < 0.051,
        "{c:?}"
    );
    let h = at(f.map(), ELEVATION, 97.0, 50.0);
    f.fuse(
        "/points",
        2 * S,
        "lidar",
        Points {
            xyz: &xyz,
            rgb: None,
        },
    )
    .unwrap();
    let c = f.map().geometry().center();
    assert!((c[0] - 103.0).abs() < 0.051, "{c:?}");
    assert_eq!(at(f.map(), ELEVATION, 98.55, 50.0), 0.0, "seen cells stay");
    assert_eq!(h, 0.0);
    assert!(
        f.map().geometry().index_of([97.0, 50.0]).is_none(),
        "left behind"
    );
}

#[test]
fn the_footprint_marks_its_path_and_takes_windows_every_so_often() {
    let mut f = fuser(FusionConfig::default());
    let config = FootprintConfig {
        every: 1.0,
        ..FootprintConfig::default()
    };
    let mut tracker = FootprintTracker::new(config, 16).unwrap();
    let mut takes = Vec::new();
    // Drive 5 m along +x in jumps of 0.35 m (faster than one cell per pose).
    for k in 0..=14 {
        let pose = Isometry::new([-3.0 + 0.35 * k as f64, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
        let windows = tracker.update(f.map_mut(), &pose);
        if !windows.is_empty() {
            takes.push((k, windows));
        }
    }
    let map = f.map();
    // Every cell whose centre the swept strip covers (x from −3.5 to 2.4, |y − 1| <
    // 0.335) is marked.
    let mut x = -3.45;
    while x < 2.4 {
        for y in [0.75, 1.0, 1.25] {
            assert_eq!(at(map, TRAVERSED, x, y), 1.0, "gap at ({x}, {y})");
        }
        x += 0.1;
    }
    assert!(at(map, TRAVERSED, 0.0, 1.45).is_nan(), "beside the robot");
    assert!(at(map, TRAVERSED, 2.6, 1.0).is_nan(), "ahead of the robot");
    // A take at the start, then each time a metre has been driven (every 3rd pose).
    let at_poses: Vec<usize> = takes.iter().map(|(k, _)| *k).collect();
    assert_eq!(at_poses, [0, 3, 6, 9, 12]);
    // Window centres 0.3 m apart inside the 0.99 × 0.67 m Husky: a 3 × 3 grid, the
    // centre first, each a 16 × 16 window (1.6 m) whose centre is the cell of its
    // point under the robot (the robot drives along +x, so x is the centre's offset
    // forward, y sideways).
    for (k, windows) in &takes {
        assert_eq!(windows.len(), 9, "nine windows at take {k}");
        let robot = [-3.0 + 0.35 * *k as f64, 1.0];
        let centres: Vec<[i64; 2]> = windows
            .iter()
            .map(|w| {
                assert_eq!((w.size.nx, w.size.ny), (16, 16));
                let c = map.geometry().cell_center(Index {
                    ix: w.start.ix + 8,
                    iy: w.start.iy + 8,
                });
                [
                    ((c[0] - robot[0]) / 0.1).round() as i64,
                    ((c[1] - robot[1]) / 0.1).round() as i64,
                ]
            })
            .collect();
        assert!(
            centres[0][0].abs() <= 1 && centres[0][1].abs() <= 1,
            "{centres:?}"
        );
        // Each 0.3 m offset is 3 cells, give or take the cell a start rounds to.
        let mut offsets: Vec<[i64; 2]> = centres
            .iter()
            .map(|c| {
                [c[0] - centres[0][0], c[1] - centres[0][1]]
                    .map(|d| (d as f64 / 3.0).round() as i64)
            })
            .collect();
        offsets.sort_unstable();
        let want: Vec<[i64; 2]> = [-1i64, 0, 1]
            .iter()
            .flat_map(|&x| [-1i64, 0, 1].map(|y| [x, y]))
            .collect();
        assert_eq!(offsets, want, "take {k}: {centres:?}");
    }
}

#[test]
fn two_cameras_each_colour_what_they_see_and_bad_images_are_reported() {
    let cameras = ["/front/image", "/rear/image"].map(|n| CameraConfig {
        name: n.into(),
        frame: None,
        time_offset: 0.0,
    });
    let mut f = fuser(FusionConfig {
        cameras: cameras.to_vec(),
        ..FusionConfig::default()
    });
    // Both look straight down from 2 m, 1.5 m ahead of and behind the base; the front
    // one sees red, the rear one blue.
    f.tf_mut().insert(
        "base_link",
        "front",
        0,
        Isometry::new([1.5, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0]),
        true,
    );
    f.tf_mut().insert(
        "base_link",
        "rear",
        0,
        Isometry::new([-1.5, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0]),
        true,
    );
    let info = CameraIntrinsics {
        width: 100,
        height: 100,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [100.0, 0.0, 50.0, 0.0, 100.0, 50.0, 0.0, 0.0, 1.0],
        ..CameraIntrinsics::default()
    };
    for (cam, (frame, colour)) in [("front", [255u8, 0, 0]), ("rear", [0, 0, 255])]
        .iter()
        .enumerate()
    {
        f.set_camera_info(cam, &info, S);
        let data: Vec<u8> = colour.iter().copied().cycle().take(100 * 100 * 3).collect();
        f.add_image_or_warn(cam, S, frame, Image::from_rgb8(100, 100, data));
    }
    // A rear image that cannot be read is reported, and the earlier one still serves.
    f.add_image_or_warn(
        1,
        S,
        "rear",
        Image::new(100, 100, "yuv422", 200, vec![0; 20_000]),
    );
    let xyz = grid_cloud(|_, _| -1.0);
    let r = f
        .fuse(
            "/points",
            S,
            "lidar",
            Points {
                xyz: &xyz,
                rgb: None,
            },
        )
        .unwrap();
    assert!(r.coloured > 0);
    let map = f.map();
    assert_eq!(
        (at(map, RED, 1.5, 0.0), at(map, BLUE, 1.5, 0.0)),
        (1.0, 0.0)
    );
    assert_eq!(
        (at(map, RED, -1.5, 0.0), at(map, BLUE, -1.5, 0.0)),
        (0.0, 1.0)
    );
    assert!(
        at(map, RED, 6.0, 0.0).is_nan(),
        "neither camera sees 6 m ahead"
    );
    let messages = f.diagnostics_mut().drain_messages();
    assert_eq!(messages.len(), 1, "{messages:?}");
    assert!(
        messages[0].starts_with("/rear/image: unreadable image") && messages[0].contains("yuv422"),
        "{messages:?}"
    );
}
