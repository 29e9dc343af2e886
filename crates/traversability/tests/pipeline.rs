//! The pipeline's handling of time: a cloud waits for a camera image that arrives
//! after it (drivers rarely deliver both at once), then is fused and coloured.

use trav_birch::{Birch, BirchParams};
use trav_encoder::{Encoder, HandcraftedEncoder};
use trav_mapping::elevation::{ELEVATION, RED};
use trav_mapping::{
    CameraConfig, CameraIntrinsics, FusionConfig, Image, Isometry, MapSpec, Points,
};
use trav_traversability::{Frame, Pipeline, PipelineConfig};

const S: u64 = 1_000_000_000;

fn plane() -> Vec<[f32; 3]> {
    let mut out = Vec::new();
    for i in 0..100 {
        for j in 0..100 {
            out.push([-2.475 + i as f32 * 0.05, -2.475 + j as f32 * 0.05, -1.0]);
        }
    }
    out
}

#[test]
fn a_cloud_waits_for_a_late_image_then_is_coloured() {
    let encoder = HandcraftedEncoder::default();
    let model = Birch::new(encoder.dim(), BirchParams::default()).unwrap();
    let config = PipelineConfig {
        map: MapSpec {
            length: [10.0, 10.0],
            follow_robot: false,
            ..MapSpec::default()
        },
        fusion: FusionConfig {
            cameras: vec![CameraConfig {
                name: "/cam".into(),
                frame: None,
                time_offset: 0.0,
            }],
            ..FusionConfig::default()
        },
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(config, Box::new(encoder), model).unwrap();
    let tf = |parent, child, xyz, q| Frame::Transform {
        parent,
        child,
        stamp_ns: 0,
        transform: Isometry::new(xyz, q),
        is_static: true,
    };
    p.push(tf("map", "base_link", [0.0; 3], [0.0, 0.0, 0.0, 1.0]))
        .unwrap();
    p.push(tf(
        "base_link",
        "lidar",
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, 1.0],
    ))
    .unwrap();
    p.push(tf(
        "base_link",
        "cam",
        [0.0, 0.0, 2.0],
        [1.0, 0.0, 0.0, 0.0],
    ))
    .unwrap();
    let info = CameraIntrinsics {
        width: 200,
        height: 200,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [100.0, 0.0, 100.0, 0.0, 100.0, 100.0, 0.0, 0.0, 1.0],
        ..CameraIntrinsics::default()
    };
    p.push(Frame::CameraInfo {
        camera: 0,
        stamp_ns: 0,
        info: &info,
    })
    .unwrap();
    let xyz = plane();
    p.push(Frame::Cloud {
        source: "/points",
        stamp_ns: S,
        frame: "lidar",
        points: Points {
            xyz: &xyz,
            rgb: None,
        },
    })
    .unwrap();
    let at = |p: &Pipeline, layer: &str| {
        let map = p.map();
        let i = map.geometry().index_of([1.05, 1.05]).unwrap();
        map.get(layer, i).unwrap()
    };
    assert!(at(&p, ELEVATION).is_nan(), "the cloud waits for the camera");
    // The image of that moment arrives 20 ms later (within the 50 ms tolerance).
    let red = Image::from_rgb8(200, 200, [255u8, 0, 0].repeat(200 * 200)).unwrap();
    p.push(Frame::Image {
        camera: 0,
        stamp_ns: S + 20_000_000,
        frame: "cam",
        image: Ok(red),
    })
    .unwrap();
    assert_eq!(at(&p, ELEVATION), 0.0, "fused once the image came");
    assert_eq!(at(&p, RED), 1.0, "and coloured by it");
    assert_eq!(p.stats().clouds, 1);

    // A cloud no image catches up with is fused once the input is past the tolerance
    // (here: a transform 60 ms later), uncoloured; `finish` flushes what is left.
    p.push(Frame::Cloud {
        source: "/points",
        stamp_ns: 2 * S,
        frame: "lidar",
        points: Points {
            xyz: &xyz,
            rgb: None,
        },
    })
    .unwrap();
    assert_eq!(p.stats().clouds, 1);
    p.push(Frame::Teleop {
        stamp_ns: 2 * S + 60_000_000,
        on: true,
    })
    .unwrap();
    assert_eq!(p.stats().clouds, 2);
    p.push(Frame::Cloud {
        source: "/points",
        stamp_ns: 3 * S,
        frame: "lidar",
        points: Points {
            xyz: &xyz,
            rgb: None,
        },
    })
    .unwrap();
    p.finish().unwrap();
    assert_eq!(p.stats().clouds, 3);
}
