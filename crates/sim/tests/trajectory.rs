//! The robot drives the waypoints at its speed and leans with the ground.

use trav_sim::{Ground, RobotSpec, Trajectory, TrajectorySpec, WorldSpec};

fn ramp_world() -> Ground {
    let text = r#"
name = "ramp"
extent = { min = [-10.0, -10.0], max = [60.0, 10.0] }
[[classes]]
name = "grass"
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
[[regions]]
material = "lawn"
everywhere = true
[terrain]
slopes = [{ inclination = 20.0, from = [20.0, 0.0], to = [40.0, 0.0] }]
"#;
    Ground::new(&WorldSpec::from_toml(text, "ramp").unwrap()).unwrap()
}

fn drive() -> Trajectory {
    Trajectory::new(&TrajectorySpec {
        waypoints: vec![[0.0, 0.0], [30.0, 0.0], [30.0, 5.0]],
        speed: 2.0,
        teleop: vec![[0.0, 5.0]],
    })
    .unwrap()
}

#[test]
fn it_drives_the_waypoints_at_its_speed() {
    let t = drive();
    assert_eq!((t.length(), t.duration()), (35.0, 17.5));
    let (p, yaw) = t.planar(0.0);
    assert_eq!((p, yaw), ([0.0, 0.0], 0.0));
    let (p, _) = t.planar(7.5);
    assert!((p[0] - 15.0).abs() < 1e-12);
    let (p, yaw) = t.planar(16.0);
    assert!((p[0] - 30.0).abs() < 1e-12 && (p[1] - 2.0).abs() < 1e-12);
    assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    assert_eq!(t.planar(100.0).0, [30.0, 5.0], "clamped to the end");
    assert!(t.teleoperated(4.0) && !t.teleoperated(6.0));
}

#[test]
fn the_pose_pitches_up_the_ramp() {
    let g = ramp_world();
    let robot = RobotSpec::default();
    let t = drive();
    let flat = t.base_pose(2.0, &g, &robot); // x = 4: flat ground
    assert!((flat.position[2] - robot.base_height).abs() < 1e-12);
    assert!(flat.rotate([1.0, 0.0, 0.0])[2].abs() < 1e-12);
    let up = t.base_pose(12.5, &g, &robot); // x = 25: on the 20° ramp, heading uphill
    let nose = up.rotate([1.0, 0.0, 0.0]);
    assert!(
        (nose[2] - 20f64.to_radians().sin()).abs() < 1e-9,
        "nose up: {nose:?}"
    );
    assert!(
        up.rotate([0.0, 1.0, 0.0])[2].abs() < 1e-9,
        "no roll on a straight ramp"
    );
}

#[test]
fn bad_trajectories_are_refused() {
    let bad = |w: Vec<[f64; 2]>, speed: f64, teleop: Vec<[f64; 2]>| {
        Trajectory::new(&TrajectorySpec {
            waypoints: w,
            speed,
            teleop,
        })
        .is_err()
    };
    assert!(bad(vec![[0.0, 0.0]], 1.0, vec![]));
    assert!(bad(vec![[0.0, 0.0], [0.0, 0.0]], 1.0, vec![]));
    assert!(bad(vec![[0.0, 0.0], [1.0, 0.0]], 0.0, vec![]));
    assert!(bad(vec![[0.0, 0.0], [1.0, 0.0]], 1.0, vec![[5.0, 1.0]]));
}
