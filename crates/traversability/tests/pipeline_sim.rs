//! The whole method on a simulated recording: the robot drives a gravel path through
//! grass; afterwards the path — including the stretch it has not driven — scores as
//! traversable and the grass does not.

use trav_birch::{Birch, BirchParams};
use trav_encoder::{Encoder, VaeEncoder};
use trav_gridmap::convert::GridMapMsgData;
use trav_gridmap::GridMap;
use trav_mapping::{CameraConfig, FusionConfig, MapSpec};
use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::{CameraInfo, GridMapMsg, Image, PointCloud2, TfMessage};
use trav_runtime::frames::{camera_intrinsics, image, points, transforms};
use trav_sim::{record, RecordOptions, WorldSpec};
use trav_traversability::{
    Frame, LayerConfig, Pipeline, PipelineConfig, TraversabilityLayer, TRAVERSABILITY,
};

fn world() -> WorldSpec {
    let tex = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/textures/sim");
    let text = format!(
        r#"
name = "path-through-grass"
seed = 21
extent = {{ min = [0.0, 0.0], max = [40.0, 30.0] }}
sun = {{ azimuth = 200.0, elevation = 50.0, ambient = 0.4 }}
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[materials]]
name = "lawn"
texture = "{tex}/grass--temp_grass_mod_04.jpg"
class = "grass"
roughness = 0.02
[[materials]]
name = "gravel"
texture = "{tex}/gravel--temp_dirt_gravel_b.jpg"
class = "path"
roughness = 0.003
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[0.0, 15.0], [40.0, 15.0]]
width = 3.0
[terrain]
noise = [{{ amplitude = 0.2, wavelength = 20.0 }}]
[trajectory]
waypoints = [[4.0, 15.0], [26.0, 15.0]]
speed = 2.0
[sensors]
lidar = "os1_64"
camera = {{ width = 320, height = 240, hfov = 80.0 }}
"#
    );
    WorldSpec::from_toml(&text, "path").unwrap()
}

#[test]
fn the_driven_path_is_traversable_ahead_of_the_robot_and_the_grass_is_not() {
    let dir = std::env::temp_dir().join(format!("trav-pipeline-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    record(&world(), &dir, &RecordOptions::default(), &mut |_, _| {}).unwrap();

    let encoder = VaeEncoder::default_model().unwrap();
    let model = Birch::new(
        encoder.dim(),
        BirchParams {
            threshold: 0.3,
            ..BirchParams::default()
        },
    )
    .unwrap();
    let config = PipelineConfig {
        map: MapSpec {
            length: [40.0, 30.0],
            follow_robot: false,
            center: [20.0, 15.0],
            ..MapSpec::default()
        },
        fusion: FusionConfig {
            cameras: vec![CameraConfig {
                name: "/camera/image_raw".into(),
                frame: None,
                time_offset: 0.0,
            }],
            ..FusionConfig::default()
        },
        layer: LayerConfig::default(),
        update_every: 10,
        ..PipelineConfig::default()
    };
    let mut pipeline = Pipeline::new(config.clone(), Box::new(encoder), model).unwrap();
    let camera = pipeline.camera_index("/camera/image_raw").unwrap();
    let mut truth: Option<GridMap> = None;
    BagReader::open(&dir)
        .unwrap()
        .for_each(None, None, |m| {
            match m.topic.as_str() {
                "/tf" | "/tf_static" => {
                    let msg = m.decode::<TfMessage>()?;
                    for (parent, child, stamp_ns, transform) in transforms(&msg) {
                        pipeline
                            .push(Frame::Transform {
                                parent,
                                child,
                                stamp_ns,
                                transform: transform
                                    .expect("the simulator publishes valid transforms"),
                                is_static: m.topic == "/tf_static",
                            })
                            .unwrap();
                    }
                }
                "/camera/camera_info" => {
                    let info = camera_intrinsics(&m.decode::<CameraInfo>()?);
                    pipeline
                        .push(Frame::CameraInfo {
                            camera,
                            stamp_ns: m.log_time_ns,
                            info: &info,
                        })
                        .unwrap();
                }
                "/camera/image_raw" => {
                    let msg = m.decode::<Image>()?;
                    pipeline
                        .push(Frame::Image {
                            camera,
                            stamp_ns: msg.header.stamp.to_nanos(),
                            frame: &msg.header.frame_id,
                            image: image(&msg).map_err(|e| e.to_string()),
                        })
                        .unwrap();
                }
                "/lidar/points" => {
                    let cloud = m.decode::<PointCloud2>()?;
                    let pts = points(&cloud).unwrap();
                    pipeline
                        .push(Frame::Cloud {
                            source: "/lidar/points",
                            stamp_ns: cloud.header.stamp.to_nanos(),
                            frame: &cloud.header.frame_id,
                            points: pts.as_points(),
                        })
                        .unwrap();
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
    pipeline.finish().unwrap();
    let stats = pipeline.stats();
    eprintln!("{stats:?}, {} subclusters", pipeline.model().len());
    assert_eq!(stats.clouds, 111);
    assert!(stats.windows_learned >= 50, "{stats:?}");
    assert!(stats.layer_updates >= 11);

    // Incremental = full recompute, bit for bit, over the whole recording: a fresh
    // layer computed once on the final map and model equals the pipeline's layer,
    // updated incrementally eleven times as the map grew and the model learned.
    let mut fresh_map = pipeline.map().clone();
    let mut fresh = TraversabilityLayer::new(config.layer.clone()).unwrap();
    fresh
        .update(
            &mut fresh_map,
            pipeline.model(),
            &VaeEncoder::default_model().unwrap(),
        )
        .unwrap();
    let bits = |m: &GridMap| -> Vec<u32> {
        m.layer(TRAVERSABILITY)
            .unwrap()
            .data()
            .iter()
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&fresh_map), bits(pipeline.map()));

    let truth = truth.unwrap();
    let map = pipeline.map();
    let class = truth.layer("class").unwrap().data();
    let score = map.layer(TRAVERSABILITY).unwrap().data();
    let nx = map.size().nx;
    // Path cells the robot never drove (x > 28 m) against grass cells at least 2 m off
    // the path, both within the mapped area around the drive.
    let (mut path, mut grass) = (Vec::new(), Vec::new());
    for iy in 0..map.size().ny {
        for ix in 0..nx {
            let (x, y) = (ix as f64 * 0.1 + 0.05, iy as f64 * 0.1 + 0.05);
            let s = score[iy * nx + ix];
            if s.is_nan() || !(4.0..34.0).contains(&x) {
                continue;
            }
            if class[iy * nx + ix] == 1.0 && x > 28.0 && (y - 15.0).abs() < 1.0 {
                path.push(s);
            } else if class[iy * nx + ix] == 0.0 && (y - 15.0).abs() > 3.5 && (y - 15.0).abs() < 8.0
            {
                grass.push(s);
            }
        }
    }
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    let share =
        |v: &[f32], tau: f32| v.iter().filter(|&&s| s >= tau).count() as f32 / v.len() as f32;
    let tau = config.layer.tau;
    eprintln!(
        "undriven path: {} cells, mean {:.3}, {:.0} % ≥ τ; grass: {} cells, mean {:.3}, {:.0} % ≥ τ",
        path.len(),
        mean(&path),
        100.0 * share(&path, tau),
        grass.len(),
        mean(&grass),
        100.0 * share(&grass, tau)
    );
    assert!(path.len() > 200 && grass.len() > 1000);
    assert!(
        share(&path, tau) > 0.8,
        "the undriven path should be traversable"
    );
    assert!(share(&grass, tau) < 0.2, "the grass should not be");
    std::fs::remove_dir_all(&dir).ok();
}
