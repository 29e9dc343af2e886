//! The camera sees what the geometry says, where K says, lit by the sun.

use trav_sim::lidar::Pose;
use trav_sim::raycast::NearbyParts;
use trav_sim::{CameraSpec, Renderer, Scene, SurfaceRaster, WorldSpec};

const TEX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/textures/sim");

fn scene(extra: &str) -> Scene {
    let grass = std::fs::read_dir(TEX)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_str()
                .unwrap()
                .starts_with("grass--")
        })
        .unwrap();
    let text = format!(
        r#"
name = "cam"
extent = {{ min = [-30.0, -30.0], max = [30.0, 30.0] }}
sun = {{ azimuth = 0.0, elevation = 45.0, ambient = 0.3 }}
[[classes]]
name = "grass"
[[classes]]
name = "lamp_post"
obstacle = true
[[classes]]
name = "wall"
obstacle = true
[[materials]]
name = "lawn"
texture = "{}"
tile_size = 2.0
class = "grass"
[[regions]]
material = "lawn"
everywhere = true
{extra}
"#,
        grass.display()
    );
    Scene::build(&WorldSpec::from_toml(&text, "cam").unwrap()).unwrap()
}

/// Camera looking along world +x from (0, 0, 1): optical z = world x, optical x =
/// world −y, optical y = world −z.
fn forward_pose() -> Pose {
    Pose {
        position: [0.0, 0.0, 1.0],
        rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
    }
}

#[test]
fn a_known_point_lands_on_the_pixel_k_predicts() {
    let s = scene("[[obstacles]]\nkind = \"lamp_post\"\nposition = [8.0, -2.0]");
    let surface = SurfaceRaster::new(&s, 0.05);
    let r = Renderer::new(&s, &surface).unwrap();
    let spec = CameraSpec {
        width: 320,
        height: 240,
        hfov: 90.0,
        ..CameraSpec::default()
    };
    let img = r.render(&spec, &forward_pose());
    // The pole's axis at 2.5 m high: optical (2.0, −1.5, 7.93) (front face).
    let [u, v] = spec.project([2.0, -1.5, 8.0 - 0.07]).unwrap();
    assert!((u - (160.0 + 160.0 * 2.0 / 7.93)).abs() < 1e-9);
    let px = |u: usize, v: usize| &img[(v * 320 + u) * 3..(v * 320 + u) * 3 + 3];
    let (u, v) = (u as usize, v as usize);
    let pole = px(u, v);
    // Grey pole, between green-ish grass below and sky above: neighbours a few pixels
    // to the side are not the pole.
    assert!(
        (pole[0] as i32 - pole[2] as i32).abs() < 12,
        "pole pixel {pole:?}"
    );
    assert_ne!(px(u + 8, v), pole);
    assert_ne!(px(u - 8, v), pole);
    // Above the horizon straight ahead: sky (blue above red).
    let sky = px(160, 20);
    assert!(sky[2] > sky[0], "sky {sky:?}");
    // K has the principal point at the centre and equal focal lengths.
    let k = spec.k();
    assert_eq!((k[2], k[5], k[0]), (160.0, 120.0, k[4]));
}

/// An image whose width is not a multiple of the camera's strips (8 columns): its
/// last, narrower strip still shows what K predicts there.
#[test]
fn the_last_narrow_strip_shows_what_k_predicts() {
    // The post near the right edge of a 90° view, 327 = 40 × 8 + 7 pixels wide.
    let s = scene("[[obstacles]]\nkind = \"lamp_post\"\nposition = [8.0, -7.8]");
    let surface = SurfaceRaster::new(&s, 0.05);
    let r = Renderer::new(&s, &surface).unwrap();
    let spec = CameraSpec {
        width: 327,
        height: 240,
        hfov: 90.0,
        ..CameraSpec::default()
    };
    let img = r.render(&spec, &forward_pose());
    let px = |u: usize, v: usize| &img[(v * 327 + u) * 3..(v * 327 + u) * 3 + 3];
    // The pole's axis at 2.5 m high, its near face (radius 0.07 m) towards the camera.
    let (d, axis) = ((8.0f64).hypot(7.8), [7.8, -1.5, 8.0]);
    let near = 1.0 - 0.07 / d;
    let [u, v] = spec
        .project([axis[0] * near, axis[1], axis[2] * near])
        .unwrap();
    let (u, v) = (u as usize, v as usize);
    assert!((320..327).contains(&u), "u = {u}: not in the last strip");
    let pole = px(u, v);
    assert!(
        (pole[0] as i32 - pole[2] as i32).abs() < 12,
        "pole pixel {pole:?}"
    );
    assert_ne!(px(u - 6, v), pole);
    // Beside it, in the same strip's rows above the horizon: sky.
    let sky = px(u, 20);
    assert!(sky[2] > sky[0], "sky {sky:?}");
}

#[test]
fn shadows_fall_on_the_side_away_from_the_sun() {
    // Sun from +x at 45°: a 1.5 m wall across x = 0 shades the ground at x < 0.
    let s =
        scene("[[obstacles]]\nkind = \"wall\"\nposition = [0.0, 0.0]\nyaw = 90.0\nlength = 10.0");
    let surface = SurfaceRaster::new(&s, 0.05);
    let r = Renderer::new(&s, &surface).unwrap();
    let parts = NearbyParts::gather(&s, [0.0, 0.0], 30.0);
    let up = [0.0, 0.0, 1.0];
    let lee = r.illumination(&parts, [-1.0, 0.0, 0.0], up);
    let sunny = r.illumination(&parts, [1.0, 0.0, 0.0], up);
    let beyond = r.illumination(&parts, [-3.0, 0.0, 0.0], up); // past the 1.5 m shadow
    assert!(
        (lee - 0.3).abs() < 1e-12,
        "in shadow: ambient only, got {lee}"
    );
    let direct = 0.3 + 0.7 * 45f64.to_radians().sin();
    assert!((sunny - direct).abs() < 1e-9 && (beyond - direct).abs() < 1e-9);
    // The ground's light from the world's sun-visibility raster says the same.
    for (x, want) in [(-1.0, 0.3), (1.0, direct), (-3.0, direct)] {
        let got = r.ground_illumination([x, 0.0, 0.0], up);
        assert!((got - want).abs() < 1e-9, "x = {x}: {got} against {want}");
    }
}

/// The sun-visibility raster answers at its vertices as their own shadow rays do, and
/// between them differs from a point's own shadow ray only along shadow edges.
#[test]
fn sunlit_ground_agrees_with_shadow_rays() {
    let s = scene(
        "[[classes]]\nname = \"tree\"\nobstacle = true\n\
         [[scatter]]\nkind = \"tree\"\ndensity = 3.0\neverywhere = true\n\
         [[obstacles]]\nkind = \"wall\"\nposition = [5.0, 5.0]\nyaw = 30.0\nlength = 12.0\n\
         [terrain]\nhills = [{ center = [-15.0, -15.0], radius = 6.0, height = 6.0 }]",
    );
    let surface = SurfaceRaster::new(&s, 0.05);
    let r = Renderer::new(&s, &surface).unwrap();
    let parts = NearbyParts::gather(&s, [0.0, 0.0], 100.0);
    let mut k = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        k ^= k << 13;
        k ^= k >> 7;
        k ^= k << 17;
        (k >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut shaded, mut apart, mut total) = (0, 0, 0);
    for _ in 0..4000 {
        let (x, y) = (-25.0 + 50.0 * uniform(), -25.0 + 50.0 * uniform());
        // A vertex, and a point inside a cell.
        let vertex = [(x / 0.05).round() * 0.05, (y / 0.05).round() * 0.05];
        for (p, at_vertex) in [(vertex, true), ([x, y], false)] {
            let point = [p[0], p[1], surface.height_at(p[0], p[1]).unwrap()];
            let n = surface.normal_at(p[0], p[1]);
            let ray = r.illumination(&parts, point, n);
            let raster = r.ground_illumination(point, n);
            if at_vertex {
                assert!(
                    (ray - raster).abs() < 1e-9,
                    "{point:?}: {ray} against {raster}"
                );
            } else {
                total += 1;
                shaded += usize::from(ray < 0.3 + 1e-9);
                apart += usize::from((ray - raster).abs() > 1e-6);
            }
        }
    }
    // Trees and the wall shade a good share of the ground; the two part on few points.
    assert!(
        shaded * 10 > total && shaded * 10 < total * 9,
        "{shaded} of {total}"
    );
    assert!(apart * 50 < total, "{apart} of {total} apart");
}

#[test]
fn a_missing_texture_is_an_error_naming_it() {
    let text = r#"
name = "bad"
extent = { min = [0.0, 0.0], max = [10.0, 10.0] }
[[classes]]
name = "grass"
[[materials]]
name = "lawn"
texture = "/nonexistent/grass.jpg"
class = "grass"
[[regions]]
material = "lawn"
everywhere = true
"#;
    let s = Scene::build(&WorldSpec::from_toml(text, "bad").unwrap()).unwrap();
    let surface = SurfaceRaster::new(&s, 0.1);
    let err = Renderer::new(&s, &surface).err().unwrap().to_string();
    assert!(err.contains("/nonexistent/grass.jpg"), "{err}");
}
