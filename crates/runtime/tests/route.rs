//! Broken messages from the wire are counted per topic and skipped, never a panic or
//! the end of a run, and leave the pipeline as it was.

use trav_birch::{Birch, BirchParams};
use trav_encoder::{Encoder, HandcraftedEncoder};
use trav_rosbag::msg::{RosMessage, StringMsg};
use trav_runtime::route::{Message, Routes};
use trav_traversability::{LearningGate, Pipeline, PipelineConfig};

fn pipeline() -> Pipeline {
    let encoder = HandcraftedEncoder::default();
    let model = Birch::new(encoder.dim(), BirchParams::default()).unwrap();
    Pipeline::new(PipelineConfig::default(), Box::new(encoder), model).unwrap()
}

#[test]
fn malformed_messages_are_counted_skips_and_change_nothing() {
    let mut routes = Routes::for_learning(LearningGate::Teleop, "/teleop", "/joy", 0);
    routes.clouds = vec!["/points".into()];
    let mut p = pipeline();
    let garbage = StringMsg {
        data: "not a cloud".into(),
    }
    .encode();
    let cases: [(&str, &str, &[u8]); 4] = [
        ("/points", "sensor_msgs/msg/PointCloud2", &garbage),
        (
            "/tf",
            "tf2_msgs/msg/TFMessage",
            &[0, 1, 0, 0, 255, 255, 255, 127],
        ),
        ("/teleop", "std_msgs/msg/Bool", &[0, 1]),
        ("/points", "sensor_msgs/msg/PointCloud2", &[]),
    ];
    for (topic, type_name, bytes) in cases {
        let m = Message {
            topic,
            type_name,
            bytes,
            time_ns: None,
        };
        assert!(!routes.push(m, &mut p).unwrap(), "{topic}");
    }
    // Said once per topic and reason (rate-limited), naming the type.
    let said = p.diagnostics_mut().drain_messages();
    assert_eq!(said.len(), 3, "{said:?}");
    for (topic, type_name, _) in &cases[..3] {
        assert!(
            said.iter()
                .any(|m| m.contains(topic) && m.contains(type_name)),
            "{said:?}"
        );
    }
    assert_eq!(p.stats().clouds + p.stats().clouds_skipped, 0);
    let counted: Vec<(String, u64)> = p
        .fuser()
        .diagnostics()
        .counts()
        .map(|(problem, n)| (format!("{}: {}", problem.source, problem.reason), n))
        .collect();
    assert_eq!(
        counted,
        [
            ("/points: undecodable message".to_owned(), 2),
            ("/teleop: undecodable message".to_owned(), 1),
            ("/tf: undecodable message".to_owned(), 1),
        ],
        "per topic and reason"
    );
    // A topic nobody routes is ignored.
    let m = Message {
        topic: "/elsewhere",
        type_name: "std_msgs/msg/String",
        bytes: &garbage,
        time_ns: None,
    };
    assert!(!routes.push(m, &mut p).unwrap());
}

#[test]
fn odometry_poses_become_transforms_when_routed() {
    use trav_rosbag::msg::{Header, Odometry, Time};
    let odom = Odometry {
        header: Header {
            stamp: Time::from_nanos(2_000_000_000),
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        ..Odometry::default()
    };
    let mut with = p_with_odometry(Some("/odom"));
    let mut without = p_with_odometry(None);
    for (routes, p) in [&mut with, &mut without] {
        let m = Message {
            topic: "/odom",
            type_name: "nav_msgs/msg/Odometry",
            bytes: &odom.encode(),
            time_ns: None,
        };
        routes.push(m, p).unwrap();
    }
    let looked_up = |p: &Pipeline| {
        p.fuser()
            .tf()
            .lookup("odom", "base_link", 2_000_000_000)
            .is_ok()
    };
    assert!(looked_up(&with.1));
    assert!(!looked_up(&without.1), "not routed: ignored");
}

fn p_with_odometry(topic: Option<&str>) -> (Routes, Pipeline) {
    let mut routes = Routes::for_learning(LearningGate::Always, "/teleop", "/joy", 0);
    routes.odometry = topic.map(str::to_owned);
    (routes, pipeline())
}

#[test]
fn unusable_transforms_are_counted_per_topic_and_reason_and_not_used() {
    use trav_rosbag::msg::{
        Header, Odometry, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3,
    };
    let stamp = Time::from_nanos(1_000_000_000);
    let stamped = |child: &str, translation: Vector3, rotation: Quaternion| TransformStamped {
        header: Header {
            stamp,
            frame_id: "odom".into(),
        },
        child_frame_id: child.into(),
        transform: Transform {
            translation,
            rotation,
        },
    };
    let origin = Vector3::default();
    let tf = TfMessage {
        transforms: vec![
            stamped(
                "nan",
                origin,
                Quaternion {
                    x: f64::NAN,
                    ..Quaternion::default()
                },
            ),
            stamped(
                "zero",
                origin,
                Quaternion {
                    w: 0.0,
                    ..Quaternion::default()
                },
            ),
            stamped(
                "far",
                Vector3 {
                    x: 1e12,
                    y: 0.0,
                    z: 0.0,
                },
                Quaternion::default(),
            ),
            stamped("good", origin, Quaternion::default()),
        ],
    };
    let mut odom = Odometry {
        header: Header {
            stamp,
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        ..Odometry::default()
    };
    odom.pose.pose.position.z = f64::INFINITY;
    let (routes, mut p) = p_with_odometry(Some("/odom"));
    for (topic, type_name, bytes) in [
        ("/tf", "tf2_msgs/msg/TFMessage", tf.encode()),
        ("/odom", "nav_msgs/msg/Odometry", odom.encode()),
    ] {
        let m = Message {
            topic,
            type_name,
            bytes: &bytes,
            time_ns: None,
        };
        routes.push(m, &mut p).unwrap();
    }
    let at = |child: &str| p.fuser().tf().lookup("odom", child, 1_000_000_000).is_ok();
    assert!(at("good"));
    for child in ["nan", "zero", "far", "base_link"] {
        assert!(!at(child), "{child} was used");
    }
    let counts: Vec<(String, &str, u64)> = p
        .fuser()
        .diagnostics()
        .counts()
        .map(|(problem, n)| (problem.source.clone(), problem.reason, n))
        .collect();
    assert_eq!(
        counts,
        [
            ("/odom".to_string(), "transform not finite", 1),
            ("/tf".to_string(), "implausible translation", 1),
            ("/tf".to_string(), "transform not finite", 1),
            ("/tf".to_string(), "zero quaternion", 1),
        ]
    );
}

#[test]
fn clouds_with_a_broken_layout_are_counted_as_skipped() {
    use trav_rosbag::msg::{Header, PointField};
    use trav_rosbag::pointcloud::build_cloud;
    let f32_ = PointField::FLOAT32;
    let mut cloud = build_cloud(
        Header::default(),
        &[("x", f32_), ("y", f32_), ("z", f32_)],
        &[1.0, 2.0, 3.0],
    )
    .unwrap();
    // y read as FLOAT64 runs over z.
    cloud.fields[1].datatype = PointField::FLOAT64;
    let mut routes = Routes::for_learning(LearningGate::Always, "/teleop", "/joy", 0);
    routes.clouds = vec!["/points".into()];
    let mut p = pipeline();
    let bytes = cloud.encode();
    let m = Message {
        topic: "/points",
        type_name: "sensor_msgs/msg/PointCloud2",
        bytes: &bytes,
        time_ns: None,
    };
    assert!(!routes.push(m, &mut p).unwrap());
    assert_eq!((p.stats().clouds, p.stats().clouds_skipped), (0, 1));
    let counts: Vec<_> = p.fuser().diagnostics().counts().collect();
    assert_eq!(counts.len(), 1);
    assert_eq!(
        (counts[0].0.source.as_str(), counts[0].0.reason, counts[0].1),
        ("/points", "unreadable cloud", 1)
    );
}
