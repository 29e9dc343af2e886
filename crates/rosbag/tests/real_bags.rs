//! Real ROS 2 recordings: the test bags in the source distribution of `evo` (GPL, so
//! downloaded at test time with pip, never committed): a Nav2 TurtleBot run in MCAP and
//! a TF recording in sqlite3. Every message is decoded; counts and a few values are
//! checked against what `rosbags` reads from the same files.

use std::path::{Path, PathBuf};
use std::process::Command;

use trav_mapping::transform::TfBuffer;
use trav_rosbag::mcap_bag::BagReader;
use trav_rosbag::msg::{Odometry, PoseWithCovarianceStamped, TfMessage};
use trav_runtime::frames::insert_tf;

fn evo_data() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("trav-evo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let status = Command::new(std::env::var("TRAV_PYTHON").unwrap_or_else(|_| "python3".into()))
        .args([
            "-m",
            "pip",
            "download",
            "--quiet",
            "--no-deps",
            "--no-binary",
            ":all:",
            "evo==1.38.1",
            "-d",
        ])
        .arg(&dir)
        .status()
        .expect("pip runs");
    assert!(status.success(), "pip download of the evo sdist failed");
    let tarball = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".tar.gz"))
        .unwrap();
    let status = Command::new("tar")
        .arg("xzf")
        .arg(&tarball)
        .arg("-C")
        .arg(&dir)
        .status()
        .unwrap();
    assert!(status.success());
    dir.join("evo-1.38.1/test/data")
}

fn count(reader: &BagReader, topic: &str) -> usize {
    let mut n = 0;
    reader
        .for_each(Some(&[topic]), None, |_| {
            n += 1;
            Ok(())
        })
        .unwrap();
    n
}

fn check_nav2(path: &Path) {
    let reader = BagReader::open(path).unwrap();
    let (topics, report) = reader.topics().unwrap();
    assert!(report.warnings.is_empty());
    let counts: Vec<(String, u64)> = topics
        .iter()
        .map(|t| (t.name.clone(), t.message_count))
        .collect();
    assert_eq!(
        counts,
        vec![
            ("/amcl_pose".into(), 135),
            ("/odom".into(), 2639),
            ("/tf".into(), 5422),
            ("/tf_static".into(), 1)
        ]
    );
    let mut first_odom = None;
    let mut last_amcl = None;
    let mut tf = TfBuffer::new(u64::MAX);
    reader
        .for_each(None, None, |m| {
            match m.topic.as_str() {
                "/odom" => {
                    let o: Odometry = m.decode()?;
                    first_odom.get_or_insert((m.log_time_ns, o));
                }
                "/amcl_pose" => {
                    last_amcl = Some((m.log_time_ns, m.decode::<PoseWithCovarianceStamped>()?))
                }
                "/tf" => assert_eq!(insert_tf(&mut tf, &m.decode::<TfMessage>()?, false), 0),
                "/tf_static" => {
                    let s: TfMessage = m.decode()?;
                    assert_eq!(s.transforms.len(), 29);
                    assert_eq!(
                        (
                            s.transforms[0].header.frame_id.as_str(),
                            s.transforms[0].child_frame_id.as_str()
                        ),
                        ("base_link", "base_footprint")
                    );
                    insert_tf(&mut tf, &s, true);
                }
                other => panic!("unexpected topic {other}"),
            }
            Ok(())
        })
        .unwrap();
    let (t, odom) = first_odom.unwrap();
    assert_eq!(t, 1_778_234_353_382_747_000);
    assert_eq!(
        (odom.header.frame_id.as_str(), odom.child_frame_id.as_str()),
        ("odom", "base_link")
    );
    assert_eq!(odom.pose.pose.position.x, -2.8019166340612314);
    assert_eq!(odom.pose.pose.position.y, 1.0977901491292252);
    let (t, amcl) = last_amcl.unwrap();
    assert_eq!(t, 1_778_234_448_539_160_000);
    assert_eq!(amcl.pose.pose.position.x, 7.188903053858683);
    assert_eq!(amcl.pose.covariance[0], 0.03519739737302739);
    // The recorded TF tree (stamped in simulation time, 928.8–1025.5 s) connects the
    // map to the robot mid-run; outside those stamps it refuses to extrapolate.
    assert!(tf
        .lookup("map", "base_footprint", 1_778_234_400_000_000_000)
        .is_err());
    let t = tf.lookup("map", "base_footprint", 1_000_000_000_000);
    assert!(t.is_ok(), "{t:?}");
}

fn check_tf_example(path: &Path) {
    let reader = BagReader::open(path).unwrap();
    assert_eq!(count(&reader, "/tf"), 517);
    assert_eq!(count(&reader, "/tf_static"), 1);
    let mut first = None;
    let mut decoded = 0;
    reader
        .for_each(None, None, |m| {
            let msg: TfMessage = m.decode()?;
            first.get_or_insert((m.topic.clone(), m.log_time_ns, msg));
            decoded += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(decoded, 518);
    let (topic, t, msg) = first.unwrap();
    assert_eq!(
        (topic.as_str(), t),
        ("/tf_static", 1_714_741_164_111_822_142),
        "sqlite3 messages come in timestamp order"
    );
    assert_eq!(
        (
            msg.transforms[0].header.frame_id.as_str(),
            msg.transforms[0].child_frame_id.as_str()
        ),
        ("base_footprint", "base_link")
    );
}

#[test]
fn reads_real_recordings_from_evo() {
    let data = evo_data();
    check_nav2(&data.join("nav2_turtlebot.mcap"));
    check_tf_example(&data.join("tf_example"));
    check_tf_example(&data.join("tf_example/tf_example.db3"));
    std::fs::remove_dir_all(data.parent().unwrap().parent().unwrap()).ok();
}
