//! Renders one camera frame of a small park (grass, a gravel path, trees, a lake) to a
//! PNG, and times it: `cargo run --release -p trav-sim --example render_view -- out.png`

use std::time::Instant;

use trav_sim::lidar::Pose;
use trav_sim::{CameraSpec, Renderer, Scene, SurfaceRaster, WorldSpec};

const WORLD: &str = r#"
name = "view"
extent = { min = [0.0, 0.0], max = [80.0, 80.0] }
sun = { azimuth = 200.0, elevation = 35.0, ambient = 0.35 }
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "tree"
obstacle = true
[[classes]]
name = "water"
obstacle = true
[[materials]]
name = "lawn"
texture = "TEX/grass--medit_grass_wild.jpg"
tile_size = 3.0
class = "grass"
[[materials]]
name = "gravel"
texture = "TEX/gravel--steppe_river_rocks.jpg"
tile_size = 2.0
class = "path"
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[5.0, 40.0], [30.0, 42.0], [50.0, 50.0], [75.0, 52.0]]
width = 2.5
[[water]]
level = -0.3
class = "water"
center = [55.0, 25.0]
radius = 9.0
[[scatter]]
kind = "tree"
density = 1.0
clearance = 1.5
everywhere = true
[terrain]
noise = [{ amplitude = 0.6, wavelength = 18.0 }]
hills = [{ center = [55.0, 25.0], radius = 14.0, height = -1.2 }]
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "view.png".into());
    let tex = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/textures/sim");
    let scene = Scene::build(&WorldSpec::from_toml(&WORLD.replace("TEX", tex), "view")?)?;
    let surface = SurfaceRaster::new(&scene, 0.05);
    let renderer = Renderer::new(&scene, &surface)?;
    let spec = CameraSpec::default();
    // Looking along +x from the start of the path, tilted 10° down.
    let pitch = 10f64.to_radians();
    let (s, c) = pitch.sin_cos();
    let z = surface.height_at(6.0, 40.0).unwrap_or(0.0) + 1.0;
    let pose = Pose {
        position: [6.0, 40.0, z],
        // optical z = (c, 0, −s), optical x = (0, −1, 0), optical y = (−s, 0, −c)
        rotation: [[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]],
    };
    // Ten frames 0.1 m apart, as at 1 m/s and 10 Hz: the first fills the ground's
    // shadow cache, the others mostly reuse it.
    let mut times = Vec::new();
    let mut img = Vec::new();
    for i in 0..10 {
        let mut p = pose;
        p.position[0] += 0.1 * i as f64;
        let t = Instant::now();
        img = renderer.render(&spec, &p);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let first = times[0];
    let mut rest = times[1..].to_vec();
    rest.sort_by(f64::total_cmp);
    println!(
        "{}×{}: first frame {first:.0} ms, then {:.0} ms (median of 9)",
        spec.width,
        spec.height,
        rest[rest.len() / 2]
    );
    image::save_buffer(&out, &img, spec.width, spec.height, image::ColorType::Rgb8)?;
    Ok(())
}
