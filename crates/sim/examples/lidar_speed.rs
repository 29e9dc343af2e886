//! LiDAR scan speed on a 100 × 100 m park-like world (noise relief, a hill, 300 trees):
//! `cargo run --release -p trav-sim --example lidar_speed`

use std::time::Instant;

use trav_sim::{scan, LidarSpec, Pose, Scene, SurfaceRaster, WorldSpec};

const WORLD: &str = r#"
name = "speed"
extent = { min = [0.0, 0.0], max = [100.0, 100.0] }
[[classes]]
name = "grass"
[[classes]]
name = "tree"
obstacle = true
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
roughness = 0.02
[[regions]]
material = "lawn"
everywhere = true
[[scatter]]
kind = "tree"
density = 3.0
everywhere = true
[terrain]
noise = [{ amplitude = 0.8, wavelength = 20.0 }, { amplitude = 0.1, wavelength = 2.0 }]
hills = [{ center = [70.0, 70.0], radius = 20.0, height = 6.0 }]
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let density = std::env::var("TREES").unwrap_or_else(|_| "3.0".into());
    let world = WORLD.replace("density = 3.0", &format!("density = {density}"));
    let scene = Scene::build(&WorldSpec::from_toml(&world, "speed")?)?;
    let t = Instant::now();
    let surface = SurfaceRaster::new(&scene, 0.05);
    println!(
        "surface raster 2001×2001 at 0.05 m: {:.2} s",
        t.elapsed().as_secs_f64()
    );
    for (name, spec) in [
        ("OS1-64", LidarSpec::os1_64()),
        ("VLP-16", LidarSpec::vlp_16()),
    ] {
        let rays = (spec.beams * spec.columns) as f64;
        let mut times = Vec::new();
        let mut points = 0;
        for i in 0..10 {
            let pose = Pose::from_ypr([30.0 + i as f64 * 2.0, 40.0, 1.0], 0.1 * i as f64, 0.0, 0.0);
            let t = Instant::now();
            points = scan(&scene, &surface, &spec, &pose, i).len();
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let med = times[times.len() / 2];
        println!(
            "{name}: {:.1} ms per scan (median of 10), {:.2e} rays/s, {points} returns; {:.1}× real time at {} Hz",
            med * 1e3,
            rays / med,
            1.0 / (med * spec.rate_hz),
            spec.rate_hz
        );
    }
    Ok(())
}
