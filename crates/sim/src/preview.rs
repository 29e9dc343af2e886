//! A picture of a scenario: the camera's view at a moment of the drive with that
//! moment's LiDAR returns drawn over it in their ground-truth class colours, beside
//! the top-down ground-truth class map with the drive and the robot marked.

use image::{Rgb, RgbImage};

use crate::camera::{CameraSpec, Renderer};
use crate::lidar::scan;
use crate::raycast::SurfaceRaster;
use crate::rig::{camera_mount, lidar_mount};
use crate::scene::Scene;
use crate::trajectory::Trajectory;
use crate::world::{WorldError, WorldSpec};

fn invalid(spec: &WorldSpec, message: String) -> WorldError {
    WorldError::Invalid {
        path: spec.name.clone(),
        message,
    }
}

/// The picture at `t` seconds into the drive; `height` is the picture's height in
/// pixels (the camera panel keeps the camera's aspect ratio).
pub fn preview(spec: &WorldSpec, t: f64, height: u32) -> Result<RgbImage, WorldError> {
    let drive = spec
        .trajectory
        .as_ref()
        .ok_or_else(|| invalid(spec, "no [trajectory] to show".into()))?;
    let trajectory = Trajectory::new(drive).map_err(|m| invalid(spec, m))?;
    let lidar = spec.sensors.lidar.resolve().map_err(|m| invalid(spec, m))?;
    let scene = Scene::build(spec)?;
    let surface = SurfaceRaster::new(&scene, 0.05);
    let renderer = Renderer::new(&scene, &surface)?;
    let cam = &spec.sensors.camera;
    let camera = CameraSpec {
        width: (height as f64 * cam.width as f64 / cam.height as f64).round() as u32,
        height,
        ..cam.clone()
    };
    let base = trajectory.base_pose(t, &scene.ground, &spec.robot);
    let cam_pose = base.compose(&camera_mount(&spec.robot));
    let rgb = renderer.render(&camera, &cam_pose);
    let mut view = RgbImage::from_raw(camera.width, camera.height, rgb)
        .ok_or_else(|| invalid(spec, "camera frame of the wrong size".into()))?;
    let colour = |class: u16| {
        spec.classes
            .get(class as usize)
            .map_or([255, 0, 255], |c| c.colour)
    };
    // LiDAR returns, through the camera.
    let lidar_pose = base.compose(&lidar_mount(&spec.robot));
    for p in scan(&scene, &surface, &lidar, &lidar_pose, spec.seed) {
        let v = [p.xyz[0] as f64, p.xyz[1] as f64, p.xyz[2] as f64];
        let r = lidar_pose.rotate(v);
        let world = [
            lidar_pose.position[0] + r[0],
            lidar_pose.position[1] + r[1],
            lidar_pose.position[2] + r[2],
        ];
        let Some([u, v]) = camera.project(cam_pose.to_sensor(world)) else {
            continue;
        };
        if u >= 0.0 && v >= 0.0 && u < camera.width as f64 && v < camera.height as f64 {
            view.put_pixel(u as u32, v as u32, Rgb(colour(p.class)));
        }
    }
    // The class map, scaled to the picture's height.
    let e = spec.extent;
    let (w_m, h_m) = (e.max[0] - e.min[0], e.max[1] - e.min[1]);
    let map_w = (height as f64 * w_m / h_m).round().max(1.0) as u32;
    let resolution = h_m / height as f64;
    let truth = scene.class_map(resolution)?;
    let classes = truth
        .layer("class")
        .map_err(|err| invalid(spec, err.to_string()))?;
    let size = truth.geometry().size();
    let mut map = RgbImage::new(map_w, height);
    for (x, y, px) in map.enumerate_pixels_mut() {
        let (ix, iy) = (x as usize, (height - 1 - y) as usize);
        if ix < size.nx && iy < size.ny {
            *px = Rgb(colour(classes.data()[iy * size.nx + ix] as u16));
        }
    }
    let to_px = |p: [f64; 2]| {
        (
            ((p[0] - e.min[0]) / resolution) as i64,
            height as i64 - 1 - ((p[1] - e.min[1]) / resolution) as i64,
        )
    };
    let mut mark = |p: [f64; 2], r: i64, c: [u8; 3]| {
        let (cx, cy) = to_px(p);
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0 && y >= 0 && (x as u32) < map_w && (y as u32) < height {
                    map.put_pixel(x as u32, y as u32, Rgb(c));
                }
            }
        }
    };
    let steps = (trajectory.duration() * 10.0).ceil() as usize;
    for k in 0..=steps {
        let (p, _) = trajectory.planar(k as f64 / 10.0);
        mark(p, 0, [255, 40, 40]);
    }
    mark(trajectory.planar(t).0, 3, [255, 255, 0]);
    let mut out = RgbImage::from_pixel(camera.width + 8 + map_w, height, Rgb([255, 255, 255]));
    image::imageops::replace(&mut out, &view, 0, 0);
    image::imageops::replace(&mut out, &map, camera.width as i64 + 8, 0);
    Ok(out)
}
