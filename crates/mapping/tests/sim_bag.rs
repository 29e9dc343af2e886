//! The fusion on a simulated recording: the fused elevation against the world's
//! ground truth, through the bag's own TF tree, camera images and CameraInfo.

use trav_gridmap::convert::GridMapMsgData;
use trav_gridmap::GridMap;
use trav_mapping::elevation::{BLUE, ELEVATION, GREEN, RED};
use trav_mapping::{CameraConfig, Fuser, FusionConfig, MapSpec};
use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::{CameraInfo, GridMapMsg, Image, PointCloud2, TfMessage};
use trav_runtime::frames::{camera_intrinsics, image, insert_tf, points};
use trav_sim::{record, RecordOptions, WorldSpec};

fn world() -> WorldSpec {
    let tex = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/textures/sim");
    let text = format!(
        r#"
name = "rolling"
seed = 3
extent = {{ min = [0.0, 0.0], max = [50.0, 40.0] }}
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "tree"
obstacle = true
[[materials]]
name = "lawn"
texture = "{tex}/grass--temp_grass_mod_04.jpg"
class = "grass"
roughness = 0.01
[[materials]]
name = "gravel"
texture = "{tex}/gravel--temp_dirt_gravel_b.jpg"
class = "path"
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[0.0, 20.0], [50.0, 20.0]]
width = 3.0
[[scatter]]
kind = "tree"
density = 0.5
clearance = 2.0
everywhere = true
[terrain]
noise = [{{ amplitude = 0.6, wavelength = 15.0 }}]
hills = [{{ center = [25.0, 32.0], radius = 8.0, height = 2.0 }}]
[trajectory]
waypoints = [[5.0, 20.0], [45.0, 20.0]]
speed = 1.0
[sensors]
lidar = "os1_64"
camera = {{ width = 320, height = 240, hfov = 80.0 }}
"#
    );
    WorldSpec::from_toml(&text, "rolling").unwrap()
}

#[test]
fn fused_elevation_matches_the_simulated_terrain() {
    let dir = std::env::temp_dir().join(format!("trav-mapping-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let options = RecordOptions {
        duration: Some(6.0),
        ..RecordOptions::default()
    };
    record(&world(), &dir, &options, &mut |_, _| {}).unwrap();

    let map = MapSpec {
        length: [50.0, 40.0],
        follow_robot: false,
        center: [25.0, 20.0],
        ..MapSpec::default()
    };
    let fusion = FusionConfig {
        cameras: vec![CameraConfig {
            name: "/camera/image_raw".into(),
            frame: None,
            time_offset: 0.0,
        }],
        ..FusionConfig::default()
    };
    let mut fuser = Fuser::new(map, fusion).unwrap();
    let mut truth: Option<GridMap> = None;
    let mut clouds = 0;
    BagReader::open(&dir)
        .unwrap()
        .for_each(None, None, |m| {
            match m.topic.as_str() {
                "/tf" => assert_eq!(
                    insert_tf(fuser.tf_mut(), &m.decode::<TfMessage>()?, false),
                    0
                ),
                "/tf_static" => assert_eq!(
                    insert_tf(fuser.tf_mut(), &m.decode::<TfMessage>()?, true),
                    0
                ),
                "/camera/camera_info" => {
                    let info = m.decode::<CameraInfo>()?;
                    fuser.set_camera_info(0, &camera_intrinsics(&info), m.log_time_ns);
                }
                "/camera/image_raw" => {
                    let msg = m.decode::<Image>()?;
                    fuser.add_image(
                        0,
                        msg.header.stamp.to_nanos(),
                        &msg.header.frame_id,
                        image(&msg).unwrap(),
                    );
                }
                "/lidar/points" => {
                    let cloud = m.decode::<PointCloud2>()?;
                    let pts = points(&cloud).unwrap();
                    fuser
                        .fuse(
                            "/lidar/points",
                            cloud.header.stamp.to_nanos(),
                            &cloud.header.frame_id,
                            pts.as_points(),
                        )
                        .expect("the bag's TF places every cloud");
                    clouds += 1;
                }
                "/sim/ground_truth" => {
                    let msg = m.decode::<GridMapMsg>()?;
                    truth = Some(GridMap::from_grid_map_msg(&GridMapMsgData::from(&msg)).unwrap());
                }
                _ => {}
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(clouds, 61);
    assert_eq!(
        fuser.diagnostics().total(),
        0,
        "{:?}",
        fuser.diagnostics_mut().drain_messages()
    );
    let truth = truth.unwrap();
    let map = fuser.map();
    let (fused, coloured) = (
        map.layer(ELEVATION).unwrap().data(),
        map.layer(RED).unwrap().data(),
    );
    let class = truth.layer("class").unwrap().data();
    let ground = truth.layer("elevation").unwrap().data();
    let (nx, ny) = (truth.size().nx, truth.size().ny);
    assert_eq!(map.size(), truth.size(), "same 0.1 m grid over the world");
    // Ground cells at least one cell away from any obstacle cell.
    let clear = |ix: usize, iy: usize| {
        (iy.saturating_sub(1)..=(iy + 1).min(ny - 1))
            .all(|j| (ix.saturating_sub(1)..=(ix + 1).min(nx - 1)).all(|i| class[j * nx + i] < 2.0))
    };
    let green = map.layer(GREEN).unwrap().data();
    let mut errors = Vec::new();
    let mut colour_cells = 0;
    // Mean colour of coloured cells per ground-truth class (grass, path).
    let blue = map.layer(BLUE).unwrap().data();
    let mut means = [([0.0f64; 3], 0usize); 2];
    for iy in 0..ny {
        for ix in 0..nx {
            let c = iy * nx + ix;
            if fused[c].is_nan() || !clear(ix, iy) {
                continue;
            }
            errors.push((fused[c] - ground[c]).abs());
            if !coloured[c].is_nan() {
                colour_cells += 1;
                let m = &mut means[class[c] as usize];
                for (sum, v) in m.0.iter_mut().zip([coloured[c], green[c], blue[c]]) {
                    *sum += v as f64;
                }
                m.1 += 1;
            }
        }
    }
    errors.sort_by(f32::total_cmp);
    let q = |f: f64| errors[((errors.len() - 1) as f64 * f) as usize];
    let (median, p95, p99) = (q(0.5), q(0.95), q(0.99));
    eprintln!(
        "{} observed ground cells, {colour_cells} coloured: |error| median {median:.4} m, 95 % {p95:.4} m, 99 % {p99:.4} m",
        errors.len()
    );
    assert!(errors.len() > 50_000, "{} cells observed", errors.len());
    assert!(colour_cells > 5_000, "{colour_cells} cells coloured");
    assert!(means[1].1 > 500, "path cells coloured: {}", means[1].1);
    // The two materials keep their textures' relation: the ratio of their mean colours
    // (channel by channel; the same sunlight falls on both) is the textures' ratio.
    let fused = means.map(|(sum, n)| sum.map(|v| v / n as f64));
    let texture = [
        "grass--temp_grass_mod_04.jpg",
        "gravel--temp_dirt_gravel_b.jpg",
    ]
    .map(|f| {
        let path = format!("{}/../../data/textures/sim/{f}", env!("CARGO_MANIFEST_DIR"));
        let img = image::open(path).unwrap().to_rgb8();
        let mut sum = [0.0f64; 3];
        for p in img.pixels() {
            for k in 0..3 {
                sum[k] += p[k] as f64 / 255.0;
            }
        }
        sum.map(|v| v / (img.width() * img.height()) as f64)
    });
    for k in 0..3 {
        let (got, want) = (fused[1][k] / fused[0][k], texture[1][k] / texture[0][k]);
        eprintln!("channel {k}: path / grass fused {got:.2}, textures {want:.2}");
        assert!(
            (got / want - 1.0).abs() < 0.2,
            "channel {k}: {got:.2} vs {want:.2}"
        );
    }
    assert!(median < 0.01, "median error {median} m");
    assert!(p95 < 0.04, "95th percentile error {p95} m");
    std::fs::remove_dir_all(&dir).ok();
}
