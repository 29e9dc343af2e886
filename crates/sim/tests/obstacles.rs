//! Rays hit obstacles where geometry says, and obstacles land in the class map.

use trav_sim::{Primitive, Ray, Scene, WorldSpec};

fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    Ray {
        origin: o,
        dir: [d[0] / n, d[1] / n, d[2] / n],
    }
}

#[test]
fn a_post_at_a_known_range_is_hit_at_that_range() {
    let post = Primitive::Cylinder {
        center: [10.0, 0.0],
        radius: 0.1,
        z0: 0.0,
        z1: 4.0,
    };
    let (t, n) = post
        .intersect(&ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
        .unwrap();
    assert!((t - 9.9).abs() < 1e-9 && (n[0] + 1.0).abs() < 1e-9);
    // Over the top, and beside it: misses.
    assert!(post
        .intersect(&ray([0.0, 0.0, 5.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
        .is_none());
    assert!(post
        .intersect(&ray([0.0, 0.5, 1.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
        .is_none());
    // Down onto the cap.
    let (t, n) = post
        .intersect(&ray([10.0, 0.0, 6.0], [0.0, 0.0, -1.0]), 0.0, 100.0)
        .unwrap();
    assert!((t - 2.0).abs() < 1e-9 && n[2] == 1.0);
    // Beyond t_max: no hit.
    assert!(post
        .intersect(&ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0, 5.0)
        .is_none());
}

#[test]
fn ellipsoids_boxes_and_logs_are_hit_on_their_surfaces() {
    let rock = Primitive::Ellipsoid {
        center: [5.0, 0.0, 0.0],
        radii: [2.0, 1.0, 0.5],
        yaw: 0.0,
    };
    let (t, _) = rock
        .intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
        .unwrap();
    assert!((t - 3.0).abs() < 1e-9);
    // Yawed 90°: the long axis now points along y.
    let turned = Primitive::Ellipsoid {
        center: [5.0, 0.0, 0.0],
        radii: [2.0, 1.0, 0.5],
        yaw: std::f64::consts::FRAC_PI_2,
    };
    let (t, _) = turned
        .intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
        .unwrap();
    assert!((t - 4.0).abs() < 1e-9);
    let wall = Primitive::Cuboid {
        center: [0.0, 8.0],
        half: [3.0, 0.2],
        yaw: 0.0,
        z0: 0.0,
        z1: 2.0,
    };
    let (t, n) = wall
        .intersect(&ray([1.0, 0.0, 1.0], [0.0, 1.0, 0.0]), 0.0, 100.0)
        .unwrap();
    assert!((t - 7.8).abs() < 1e-9 && (n[1] + 1.0).abs() < 1e-9);
    let log = Primitive::Log {
        center: [0.0, 4.0],
        half_length: 2.0,
        radius: 0.25,
        yaw: 0.0,
        z: 0.25,
    };
    let (t, _) = log
        .intersect(&ray([0.5, 0.0, 0.25], [0.0, 1.0, 0.0]), 0.0, 100.0)
        .unwrap();
    assert!((t - 3.75).abs() < 1e-9);
    assert!(
        log.intersect(&ray([2.5, 0.0, 0.25], [0.0, 1.0, 0.0]), 0.0, 100.0)
            .is_none(),
        "past its end"
    );
    // Grazing rays over random directions never report a hit behind the origin.
    for i in 0..500 {
        let a = i as f64 * 0.0127;
        let r = ray([0.0, 0.0, 1.0], [a.cos(), a.sin(), (a * 3.0).sin() * 0.3]);
        for p in [rock, turned, wall, log] {
            if let Some((t, n)) = p.intersect(&r, 0.0, 100.0) {
                assert!(t > 0.0);
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                assert!((len - 1.0).abs() < 1e-9);
            }
        }
    }
}

const WORLD: &str = r#"
name = "posts"
extent = { min = [0.0, 0.0], max = [20.0, 20.0] }
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "tree"
obstacle = true
[[classes]]
name = "lamp_post"
obstacle = true
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
[[materials]]
name = "gravel"
texture = "b.jpg"
class = "path"
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[0.0, 10.0], [20.0, 10.0]]
width = 3.0
[[obstacles]]
kind = "lamp_post"
position = [5.0, 5.0]
[[scatter]]
kind = "tree"
density = 2.0
clearance = 1.0
everywhere = true
"#;

#[test]
fn obstacles_are_placed_seeded_clear_of_paths_and_mapped() {
    let spec = WorldSpec::from_toml(WORLD, "posts").unwrap();
    let scene = Scene::build(&spec).unwrap();
    let trees: Vec<_> = scene.obstacles.iter().filter(|o| o.class == 2).collect();
    assert_eq!(trees.len(), 8, "2 per 100 m² over 400 m²");
    for t in &trees {
        let Primitive::Cylinder { center, .. } = t.parts[0] else {
            panic!("a trunk first")
        };
        assert!(
            (center[1] - 10.0).abs() > 1.5 + 1.0 - 1e-9,
            "tree at {center:?} within the path's clearance"
        );
    }
    let again = Scene::build(&spec).unwrap();
    assert_eq!(again.obstacles, scene.obstacles, "same seed, same world");

    let map = scene.class_map(0.1).unwrap();
    let class = map.layer("class").unwrap().data();
    let instance = map.layer("instance").unwrap().data();
    let nx = map.size().nx;
    // The lamp post (r = 0.07 m) stands on the corner of four 0.1 m cells; no cell
    // centre is within its radius, but all four cells touch it.
    for (ix, iy) in [(49, 49), (49, 50), (50, 49), (50, 50)] {
        assert_eq!(class[iy * nx + ix], 3.0, "cell ({ix}, {iy})");
        assert_eq!(instance[iy * nx + ix], 1.0);
    }
    assert_eq!(class[50 * nx + 51], 0.0, "the next cell is lawn");
    // A tree's canopy is above the blocking height: cells under it but off the trunk
    // keep the ground class.
    let Primitive::Cylinder { center, .. } = trees[0].parts[0] else {
        unreachable!()
    };
    let (ix, iy) = ((center[0] / 0.1) as usize, (center[1] / 0.1) as usize);
    assert_eq!(class[iy * nx + ix], 2.0, "trunk cell");
    let off = (iy * nx + ix + 10).min(class.len() - 1); // 1 m east: under the canopy
    assert_ne!(class[off], 2.0, "canopy does not block");
}

#[test]
fn a_building_fills_its_whole_footprint_in_the_class_map() {
    // Regression: the map's vertical test once started inside tall boxes and saw no
    // entry, so buildings and walls were missing from the ground truth.
    let world = r#"
name = "block"
extent = { min = [0.0, 0.0], max = [30.0, 30.0] }
[[classes]]
name = "grass"
[[classes]]
name = "building"
obstacle = true
[[classes]]
name = "wall"
obstacle = true
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
[[regions]]
material = "lawn"
everywhere = true
[[obstacles]]
kind = "building"
position = [10.0, 10.0]
length = 10.0
[[obstacles]]
kind = "wall"
position = [20.0, 25.0]
length = 6.0
"#;
    let scene = Scene::build(&WorldSpec::from_toml(world, "block").unwrap()).unwrap();
    let map = scene.class_map(0.5).unwrap();
    let class = map.layer("class").unwrap().data();
    let nx = map.size().nx;
    let at = |x: f64, y: f64| class[(y / 0.5) as usize * nx + (x / 0.5) as usize];
    // The building is 10 × 8 m centred at (10, 10).
    for (x, y) in [(10.2, 10.2), (5.3, 6.3), (14.7, 13.7)] {
        assert_eq!(at(x, y), 1.0, "inside the building at ({x}, {y})");
    }
    for (x, y) in [(4.2, 10.0), (10.0, 14.7)] {
        assert_eq!(at(x, y), 0.0, "outside the building at ({x}, {y})");
    }
    assert_eq!(at(20.2, 25.0), 2.0, "on the wall");
    assert_eq!(at(20.2, 26.0), 0.0, "beside the wall");
}

#[test]
fn scattered_obstacles_keep_clear_of_the_drive() {
    let world = format!("{WORLD}\n[trajectory]\nwaypoints = [[2.0, 2.0], [18.0, 18.0]]\n");
    let spec = WorldSpec::from_toml(&world, "posts").unwrap();
    let scene = Scene::build(&spec).unwrap();
    let mut trees = 0;
    for o in scene.obstacles.iter().filter(|o| o.class == 2) {
        let Primitive::Cylinder { center, .. } = o.parts[0] else {
            panic!("a trunk first")
        };
        // Distance to the diagonal x = y.
        let d = (center[0] - center[1]).abs() / 2f64.sqrt();
        let half_drive = spec.robot.length.hypot(spec.robot.width) / 2.0;
        assert!(
            d > half_drive + 1.0 - 1e-9,
            "tree at {center:?} on the drive"
        );
        trees += 1;
    }
    assert!(trees >= 6, "{trees} trees placed");
}
