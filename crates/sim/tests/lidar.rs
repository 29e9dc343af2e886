//! The LiDAR hits what it should: a known plane, a known post, the right labels.

use trav_sim::{scan, LidarSpec, Pose, Scene, SurfaceRaster, WorldSpec};

fn scene(extra: &str, terrain: &str) -> Scene {
    let text = format!(
        r#"
name = "range"
extent = {{ min = [-40.0, -40.0], max = [40.0, 40.0] }}
[[classes]]
name = "grass"
[[classes]]
name = "path"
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
polygon = [[0.0, -40.0], [40.0, -40.0], [40.0, 40.0], [0.0, 40.0]]
{extra}
[terrain]
{terrain}
"#
    );
    Scene::build(&WorldSpec::from_toml(&text, "range").unwrap()).unwrap()
}

fn exact(mut spec: LidarSpec) -> LidarSpec {
    spec.range_noise = 0.0;
    spec.dropout = 0.0;
    spec
}

#[test]
fn every_downward_beam_hits_a_flat_plane_at_the_geometric_range() {
    let s = scene("", "base_height = 2.0");
    let surface = SurfaceRaster::new(&s, 0.05);
    let spec = exact(LidarSpec::vlp_16());
    let pose = Pose::from_ypr([1.0, 2.0, 3.5], 0.3, 0.0, 0.0);
    let points = scan(&s, &surface, &spec, &pose, 1);
    let down_beams = (0..spec.beams)
        .filter(|&b| spec.elevation(b) < -0.02)
        .count();
    assert!(
        points.len() >= down_beams * spec.columns * 99 / 100,
        "{} points",
        points.len()
    );
    for p in &points {
        let el = spec.elevation(p.ring as usize);
        assert!(el < 0.0, "an upward beam hit nothing above a plane");
        let range = (p.xyz.iter().map(|v| (*v as f64).powi(2)).sum::<f64>()).sqrt();
        let expected = 1.5 / (-el).sin();
        assert!(
            (range - expected).abs() < 2e-3 * expected.max(1.0),
            "ring {}: {range} vs {expected}",
            p.ring
        );
        assert!((p.xyz[2] as f64 + 1.5).abs() < 2e-3, "z {}", p.xyz[2]);
    }
}

#[test]
fn labels_match_the_material_under_the_point() {
    let s = scene("", "noise = [{ amplitude = 0.3, wavelength = 6.0 }]");
    let surface = SurfaceRaster::new(&s, 0.05);
    let spec = exact(LidarSpec::os1_64());
    let pose = Pose::from_ypr([-0.5, 0.0, 1.2], 0.0, 0.0, 0.0);
    let points = scan(&s, &surface, &spec, &pose, 2);
    assert!(points.len() > 10_000);
    let mut checked = 0;
    for p in &points {
        let x = pose.position[0] + p.xyz[0] as f64;
        if x.abs() < 0.1 {
            continue; // the material border: the raster's nearest vertex decides
        }
        assert_eq!(p.class, if x > 0.0 { 1 } else { 0 }, "point at x = {x}");
        checked += 1;
    }
    assert!(checked > 10_000);
}

#[test]
fn a_post_at_a_known_range_is_seen_at_that_range_with_its_label() {
    let s = scene(
        "[[obstacles]]\nkind = \"lamp_post\"\nposition = [10.0, 0.0]",
        "",
    );
    let surface = SurfaceRaster::new(&s, 0.05);
    let mut spec = exact(LidarSpec::os1_64());
    spec.columns = 4096;
    let pose = Pose::from_ypr([0.0, 0.0, 1.0], 0.0, 0.0, 0.0);
    let points = scan(&s, &surface, &spec, &pose, 3);
    let post: Vec<_> = points.iter().filter(|p| p.class == 2).collect();
    assert!(post.iter().all(|p| p.instance == 1));
    // The pole (radius 0.07 m, below its lamp head at 4.1 m).
    let pole: Vec<_> = post.iter().filter(|p| p.xyz[2] < 2.5).collect();
    assert!(pole.len() >= 20, "{} pole points", pole.len());
    for p in &pole {
        // On the pole's surface, on the side facing the sensor.
        let off_axis = (p.xyz[0] as f64 - 10.0).hypot(p.xyz[1] as f64);
        assert!(
            (off_axis - 0.07).abs() < 1e-4,
            "{off_axis} m from the pole's axis"
        );
        assert!(p.xyz[0] < 10.0);
    }
    let nearest = pole.iter().map(|p| p.xyz[0]).fold(f32::MAX, f32::min);
    assert!(
        (nearest - 9.93).abs() < 1e-3,
        "nearest pole return at {nearest}"
    );
    // The pole hides the ground straight behind it.
    let behind = points
        .iter()
        .filter(|p| {
            p.class != 2
                && p.xyz[0] > 10.0
                && (p.xyz[1] as f64).atan2(p.xyz[0] as f64).abs() < 0.003
        })
        .count();
    assert_eq!(behind, 0, "the pole casts a LiDAR shadow");
}

#[test]
fn same_seed_same_scan_and_noise_is_seeded() {
    let s = scene("", "");
    let surface = SurfaceRaster::new(&s, 0.05);
    let spec = LidarSpec::vlp_16();
    let pose = Pose::from_ypr([0.0, 0.0, 1.0], 0.0, 0.0, 0.0);
    assert_eq!(
        scan(&s, &surface, &spec, &pose, 5),
        scan(&s, &surface, &spec, &pose, 5)
    );
    assert_ne!(
        scan(&s, &surface, &spec, &pose, 5),
        scan(&s, &surface, &spec, &pose, 6)
    );
}
