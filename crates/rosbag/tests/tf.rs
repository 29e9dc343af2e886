use trav_rosbag::msg::{Header, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3};
use trav_rosbag::tf::{TfBuffer, TfError};

fn tf(parent: &str, child: &str, t_ns: u64, xyz: [f64; 3], yaw: f64) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp: Time::from_nanos(t_ns),
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: xyz[0],
                y: xyz[1],
                z: xyz[2],
            },
            rotation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: (yaw / 2.0).sin(),
                w: (yaw / 2.0).cos(),
            },
        },
    }
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
}

const S: u64 = 1_000_000_000;

#[test]
fn chains_interpolates_and_refuses_what_it_cannot_know() {
    let mut buf = TfBuffer::new(10 * S);
    // map → odom static, odom → base_link moving, base_link → lidar static.
    buf.insert(&tf("map", "odom", 0, [10.0, 0.0, 0.0], 0.0), true);
    buf.insert(
        &tf("odom", "base_link", 100 * S, [0.0, 0.0, 0.0], 0.0),
        false,
    );
    buf.insert(
        &tf(
            "odom",
            "base_link",
            102 * S,
            [2.0, 0.0, 0.0],
            std::f64::consts::FRAC_PI_2,
        ),
        false,
    );
    buf.insert_all(
        &TfMessage {
            transforms: vec![tf("base_link", "lidar", 0, [0.5, 0.0, 1.0], 0.0)],
        },
        true,
    );

    // At t = 100 s: lidar origin is at map (10.5, 0, 1).
    let t = buf.lookup("map", "lidar", 100 * S).unwrap();
    assert!(close(t.apply([0.0; 3]), [10.5, 0.0, 1.0]));
    // Halfway: base at (1, 0) in odom, rotated 45°; lidar 0.5 m ahead of it.
    let t = buf.lookup("map", "lidar", 101 * S).unwrap();
    let h = std::f64::consts::FRAC_1_SQRT_2 * 0.5;
    assert!(
        close(t.apply([0.0; 3]), [11.0 + h, h, 1.0]),
        "{:?}",
        t.apply([0.0; 3])
    );
    // Inverse lookups invert.
    let back = buf.lookup("lidar", "map", 101 * S).unwrap();
    assert!(close(back.apply(t.apply([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0]));
    // Between two leaves of one tree, and the identity.
    assert!(close(
        buf.lookup("lidar", "lidar", 7)
            .unwrap()
            .apply([1.0, 1.0, 1.0]),
        [1.0, 1.0, 1.0]
    ));

    assert!(matches!(
        buf.lookup("map", "lidar", 99 * S),
        Err(TfError::Extrapolation { .. })
    ));
    assert!(matches!(
        buf.lookup("map", "lidar", 103 * S),
        Err(TfError::Extrapolation { .. })
    ));
    assert_eq!(
        buf.lookup("map", "camera", 100 * S),
        Err(TfError::UnknownFrame("camera".into()))
    );
    buf.insert(&tf("world", "gps", 0, [0.0; 3], 0.0), true);
    assert!(matches!(
        buf.lookup("map", "gps", 100 * S),
        Err(TfError::NotConnected { .. })
    ));
    let msg = buf.lookup("map", "lidar", 99 * S).unwrap_err().to_string();
    assert!(msg.contains("odom") && msg.contains("base_link"), "{msg}");
}

#[test]
fn the_cache_keeps_only_its_length() {
    let mut buf = TfBuffer::new(5 * S);
    for k in 0..20 {
        buf.insert(
            &tf("odom", "base_link", k * S, [k as f64, 0.0, 0.0], 0.0),
            false,
        );
    }
    assert!(buf.lookup("odom", "base_link", 19 * S).is_ok());
    assert!(buf.lookup("odom", "base_link", 14 * S).is_ok());
    assert!(
        buf.lookup("odom", "base_link", 13 * S).is_err(),
        "older than the cache"
    );
    // Out of order samples land in order.
    buf.insert(
        &tf("odom", "base_link", 17 * S + S / 2, [100.0, 0.0, 0.0], 0.0),
        false,
    );
    let t = buf.lookup("odom", "base_link", 17 * S + S / 4).unwrap();
    assert!(close(t.apply([0.0; 3]), [58.5, 0.0, 0.0]));
}
