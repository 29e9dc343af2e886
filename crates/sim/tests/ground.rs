//! The relief and the ground surface have the shapes the world file asks for.

use trav_sim::{Ground, WorldSpec};

fn world(extra: &str) -> WorldSpec {
    let text = format!(
        r#"
name = "t"
extent = {{ min = [0.0, 0.0], max = [40.0, 20.0] }}
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "water"
obstacle = true
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
[[materials]]
name = "gravel"
texture = "b.jpg"
class = "path"
height_offset = 0.05
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[0.0, 10.0], [40.0, 10.0]]
width = 2.0
{extra}
"#
    );
    WorldSpec::from_toml(&text, "t").unwrap()
}

#[test]
fn a_ramp_has_the_inclination_asked_for_and_no_cliff() {
    let w = world(
        "[terrain]\nbase_height = 5.0\nslopes = [{ inclination = 20.0, from = [10.0, 0.0], to = [30.0, 0.0] }]",
    );
    let g = Ground::new(&w).unwrap();
    let t = g.terrain();
    assert!(
        (t.height(5.0, 3.0) - 5.0).abs() < 1e-12,
        "flat before the ramp"
    );
    let grade = (t.height(21.0, 3.0) - t.height(19.0, 3.0)) / 2.0;
    assert!(
        (grade - 20f64.to_radians().tan()).abs() < 1e-9,
        "grade {grade}"
    );
    let top = 5.0 + 20.0 * 20f64.to_radians().tan();
    assert!(
        (t.height(35.0, 3.0) - top).abs() < 1e-9,
        "level beyond the ramp"
    );
    let n = t.normal(20.0, 3.0, 0.05);
    assert!(
        (n[2].acos().to_degrees() - 20.0).abs() < 1e-6,
        "normal tilt"
    );
}

#[test]
fn a_hill_given_its_steepest_slope_has_that_slope() {
    let w = world("[terrain]\nhills = [{ center = [20.0, 10.0], max_slope = 25.0, height = 3.0 }]");
    let g = Ground::new(&w).unwrap();
    let t = g.terrain();
    assert!((t.height(20.0, 10.0) - 3.0).abs() < 1e-12);
    let radius = std::f64::consts::PI * 3.0 / (2.0 * 25f64.to_radians().tan());
    let steepest = (0..200)
        .map(|i| {
            let r = radius * i as f64 / 200.0;
            (t.height(20.0 + r + 1e-4, 10.0) - t.height(20.0 + r - 1e-4, 10.0)).abs() / 2e-4
        })
        .fold(0.0, f64::max);
    assert!(
        (steepest.atan().to_degrees() - 25.0).abs() < 0.05,
        "steepest {}",
        steepest.atan().to_degrees()
    );
    assert_eq!(t.height(20.0 + radius + 0.1, 10.0), 0.0);
}

#[test]
fn noise_is_seeded_and_bounded() {
    let a = Ground::new(&world(
        "[terrain]\nnoise = [{ amplitude = 0.5, wavelength = 4.0 }]",
    ))
    .unwrap();
    let mut w = world("[terrain]\nnoise = [{ amplitude = 0.5, wavelength = 4.0 }]");
    let b = Ground::new(&w).unwrap();
    w.seed = 2;
    let c = Ground::new(&w).unwrap();
    let (mut same, mut differ) = (true, false);
    for i in 0..100 {
        let (x, y) = (i as f64 * 0.37, i as f64 * 0.21);
        let h = a.terrain().height(x, y);
        assert!(h.abs() <= 0.5 + 1e-12);
        same &= h == b.terrain().height(x, y);
        differ |= h != c.terrain().height(x, y);
    }
    assert!(same && differ);
}

#[test]
fn materials_paint_in_order_and_water_covers_low_ground() {
    let w = world("[[water]]\nlevel = 0.5\nclass = \"water\"\ncenter = [35.0, 3.0]\nradius = 2.0");
    let g = Ground::new(&w).unwrap();
    let path = g.surface([5.0, 10.5]);
    assert_eq!((path.class, path.material), (1, 1));
    assert!(
        (path.height - 0.05).abs() < 1e-12,
        "the path's height offset"
    );
    let lawn = g.surface([5.0, 12.0]);
    assert_eq!((lawn.class, lawn.material, lawn.height), (0, 0, 0.0));
    let lake = g.surface([35.0, 3.0]);
    assert_eq!((lake.class, lake.water, lake.height), (2, Some(0), 0.5));
}

#[test]
fn the_class_map_follows_the_regions() {
    let g = Ground::new(&world("")).unwrap();
    let map = g.class_map(0.5).unwrap();
    assert_eq!((map.size().nx, map.size().ny), (80, 40));
    let class = map.layer("class").unwrap().data();
    // Row iy = 20 has centre y = 10.25: on the 2 m path; row 30 (y = 15.25) is lawn.
    assert_eq!(class[20 * 80 + 5], 1.0);
    assert_eq!(class[30 * 80 + 5], 0.0);
    let path_cells = class.iter().filter(|&&c| c == 1.0).count();
    assert_eq!(path_cells, 4 * 80, "2 m wide path at 0.5 m cells: 4 rows");
    assert!(g.class_map(0.0).is_err());
}
