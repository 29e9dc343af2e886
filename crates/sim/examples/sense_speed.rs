//! Time spent sensing a built-in scenario, LiDAR and camera apart, on one thread:
//! `cargo run --release -p trav-sim --example sense_speed -- park 20`
//! (scenario, seconds of drive; one scan and one frame per second of drive). It also
//! prints a hash of every point and pixel sensed: a speed change that should alter
//! nothing must leave it as it was.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::time::Instant;

use trav_sim::rig::{camera_mount, lidar_mount};
use trav_sim::{scan, scenario, Renderer, Scene, SurfaceRaster, Trajectory};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "park".into());
    let seconds: usize = args.next().map_or(Ok(20), |s| s.parse())?;
    let spec = scenario(&name)?;
    let scene = Scene::build(&spec)?;
    let surface = SurfaceRaster::new(&scene, 0.05);
    let renderer = Renderer::new(&scene, &surface)?;
    let drive = spec.trajectory.as_ref().ok_or("no trajectory")?;
    let trajectory = Trajectory::new(drive)?;
    let lidar = spec.sensors.lidar.resolve()?;
    let camera = &spec.sensors.camera;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let (mut t_lidar, mut t_camera) = (Vec::new(), Vec::new());
    let (mut lidar_hash, mut camera_hash) = (DefaultHasher::new(), DefaultHasher::new());
    pool.install(|| {
        for s in 0..seconds.min(trajectory.duration() as usize) {
            let base = trajectory.base_pose(s as f64, &scene.ground, &spec.robot);
            let t = Instant::now();
            let points = scan(
                &scene,
                &surface,
                &lidar,
                &base.compose(&lidar_mount(&spec.robot)),
                1,
            );
            t_lidar.push(t.elapsed().as_secs_f64());
            for p in &points {
                p.xyz.map(f32::to_bits).hash(&mut lidar_hash);
                (p.intensity.to_bits(), p.ring, p.class, p.instance).hash(&mut lidar_hash);
            }
            let t = Instant::now();
            let img = renderer.render(camera, &base.compose(&camera_mount(&spec.robot)));
            t_camera.push(t.elapsed().as_secs_f64());
            img.hash(&mut camera_hash);
        }
    });
    let sum = |v: &[f64]| v.iter().sum::<f64>();
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "{name}, one thread, {} poses: LiDAR scan {:.1} ms median ({:.2} s total), camera frame {:.1} ms median ({:.2} s total)",
        t_lidar.len(),
        med(&mut t_lidar.clone()) * 1e3,
        sum(&t_lidar),
        med(&mut t_camera.clone()) * 1e3,
        sum(&t_camera)
    );
    println!(
        "hashes: LiDAR {:016x}, camera {:016x}",
        lidar_hash.finish(),
        camera_hash.finish()
    );
    Ok(())
}
