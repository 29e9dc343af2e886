use trav_mapping::transform::{Isometry, TfBuffer, TfError};

/// A transform `parent → child` at `t_ns`: a translation and a yaw.
struct Tf<'a>(&'a str, &'a str, u64, Isometry);

fn tf<'a>(parent: &'a str, child: &'a str, t_ns: u64, xyz: [f64; 3], yaw: f64) -> Tf<'a> {
    Tf(
        parent,
        child,
        t_ns,
        Isometry::new(xyz, [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()]),
    )
}

fn put(buf: &mut TfBuffer, t: Tf, is_static: bool) {
    buf.insert(t.0, t.1, t.2, t.3, is_static);
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
}

const S: u64 = 1_000_000_000;

#[test]
fn chains_interpolates_and_refuses_what_it_cannot_know() {
    let mut buf = TfBuffer::new(10 * S);
    // map → odom static, odom → base_link moving, base_link → lidar static.
    put(&mut buf, tf("map", "odom", 0, [10.0, 0.0, 0.0], 0.0), true);
    put(
        &mut buf,
        tf("odom", "base_link", 100 * S, [0.0, 0.0, 0.0], 0.0),
        false,
    );
    put(
        &mut buf,
        tf(
            "odom",
            "base_link",
            102 * S,
            [2.0, 0.0, 0.0],
            std::f64::consts::FRAC_PI_2,
        ),
        false,
    );
    put(
        &mut buf,
        tf("base_link", "lidar", 0, [0.5, 0.0, 1.0], 0.0),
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
    put(&mut buf, tf("world", "gps", 0, [0.0; 3], 0.0), true);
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
        put(
            &mut buf,
            tf("odom", "base_link", k * S, [k as f64, 0.0, 0.0], 0.0),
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
    put(
        &mut buf,
        tf("odom", "base_link", 17 * S + S / 2, [100.0, 0.0, 0.0], 0.0),
        false,
    );
    let t = buf.lookup("odom", "base_link", 17 * S + S / 4).unwrap();
    assert!(close(t.apply([0.0; 3]), [58.5, 0.0, 0.0]));
}

#[test]
fn the_rotation_matrix_agrees_with_the_quaternion() {
    let iso = Isometry::new([1.0, 2.0, 3.0], [0.1, -0.3, 0.2, 0.9]);
    let m = iso.matrix();
    for v in [[1.0, 0.0, 0.0], [0.3, -2.0, 0.7], [0.0, 0.0, -1.5]] {
        let by_matrix = [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ];
        assert!(
            close(by_matrix, iso.rotate(v)),
            "{by_matrix:?} vs {:?}",
            iso.rotate(v)
        );
    }
    assert_eq!(
        Isometry::new([0.0; 3], [0.0; 4]).rotation,
        [0.0, 0.0, 0.0, 1.0]
    );
}
