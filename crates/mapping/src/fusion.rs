//! LiDAR + camera fusion: clouds are filtered, coloured by the camera image nearest in
//! time (or by their own colour field), transformed with the TF at their stamp and
//! folded into the map's cells.

use std::collections::{HashMap, VecDeque};

use trav_gridmap::{GridGeometry, GridMap};

use crate::camera::{CameraIntrinsics, CameraModel};
use crate::config::{FusionConfig, MapSpec};
use crate::diagnostics::Diagnostics;
use crate::elevation::{new_map, update_colour, update_elevation, Cell, CellRule, Layers};
use crate::image::Image;
use crate::transform::{Isometry, TfBuffer};

/// A cloud's points in its sensor frame, with colours when the cloud has them.
#[derive(Clone, Copy, Debug)]
pub struct Points<'a> {
    pub xyz: &'a [[f32; 3]],
    /// One colour per point (a PointCloud2 `rgb`/`rgba` field).
    pub rgb: Option<&'a [[u8; 3]]>,
}

/// What became of a cloud's points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct CloudReport {
    pub points: usize,
    /// Points that reached a cell.
    pub fused: usize,
    /// Fused points that brought a colour.
    pub coloured: usize,
    pub not_finite: usize,
    pub out_of_range: usize,
    pub on_robot: usize,
    pub out_of_height_band: usize,
    pub outside_map: usize,
}

/// A rotation matrix and a translation: the per-point form of an [`Isometry`].
#[derive(Clone, Copy, Debug)]
struct Affine {
    r: [[f64; 3]; 3],
    t: [f64; 3],
}

impl Affine {
    fn of(iso: &Isometry) -> Self {
        Affine {
            r: iso.matrix(),
            t: iso.translation,
        }
    }

    #[inline(always)]
    fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.r;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.t[2],
        ]
    }
}

struct StampedImage {
    /// Image stamp plus the camera's time offset.
    stamp_ns: u64,
    frame: String,
    image: Image,
}

struct CameraSlot {
    name: String,
    frame_override: Option<String>,
    offset_ns: i64,
    model: Option<CameraModel>,
    images: VecDeque<StampedImage>,
}

/// Images kept per camera to match clouds against.
const IMAGES_KEPT: usize = 8;

/// A camera ready to colour one cloud.
struct ActiveCamera<'a> {
    model: &'a CameraModel,
    image: &'a Image,
    sensor_to_camera: Affine,
}

/// The fusion: owns the map, the TF buffer and the latest camera images.
pub struct Fuser {
    spec: MapSpec,
    config: FusionConfig,
    rule: CellRule,
    map: GridMap,
    tf: TfBuffer,
    cameras: Vec<CameraSlot>,
    diagnostics: Diagnostics,
    time_origin_ns: Option<u64>,
    last_cloud_ns: HashMap<String, u64>,
}

impl Fuser {
    pub fn new(spec: MapSpec, config: FusionConfig) -> Result<Self, String> {
        spec.validate()?;
        config.validate()?;
        let geometry = GridGeometry::from_center(spec.center, spec.length, spec.resolution)
            .map_err(|e| format!("[map] {e}"))?;
        let cameras = config
            .cameras
            .iter()
            .map(|c| CameraSlot {
                name: c.name.clone(),
                frame_override: c.frame.clone(),
                offset_ns: (c.time_offset * 1e9).round() as i64,
                model: None,
                images: VecDeque::new(),
            })
            .collect();
        Ok(Fuser {
            rule: CellRule::from_config(&config),
            map: new_map(geometry, &spec.frame_id),
            spec,
            config,
            tf: TfBuffer::default(),
            cameras,
            diagnostics: Diagnostics::default(),
            time_origin_ns: None,
            last_cloud_ns: HashMap::new(),
        })
    }

    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    pub fn map_spec(&self) -> &MapSpec {
        &self.spec
    }

    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// For the footprint and the traversability layer, which live in the same map.
    pub fn map_mut(&mut self) -> &mut GridMap {
        &mut self.map
    }

    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }

    pub fn tf_mut(&mut self) -> &mut TfBuffer {
        &mut self.tf
    }

    pub fn diagnostics(&self) -> &Diagnostics {
        &self.diagnostics
    }

    pub fn diagnostics_mut(&mut self) -> &mut Diagnostics {
        &mut self.diagnostics
    }

    /// Number of configured cameras.
    pub fn cameras(&self) -> usize {
        self.cameras.len()
    }

    /// Stamp (with its time offset) of the newest image a camera has delivered.
    pub fn latest_image_ns(&self, camera: usize) -> Option<u64> {
        self.cameras.get(camera)?.images.back().map(|i| i.stamp_ns)
    }

    /// Index of the configured camera called `name`.
    pub fn camera_index(&self, name: &str) -> Option<usize> {
        self.cameras.iter().position(|c| c.name == name)
    }

    /// Sets (or replaces) a camera's model from its `CameraInfo`; a bad one is counted
    /// and leaves the previous model in place.
    pub fn set_camera_info(&mut self, camera: usize, info: &CameraIntrinsics, stamp_ns: u64) {
        let Some(slot) = self.cameras.get_mut(camera) else {
            return;
        };
        match CameraModel::new(info) {
            Ok(model) => slot.model = Some(model),
            Err(e) => {
                let name = slot.name.clone();
                self.diagnostics
                    .warn(&name, "bad camera info", stamp_ns, || e.to_string());
            }
        }
    }

    /// [`add_image`](Self::add_image) for an image the adapter may have failed to
    /// read (an unknown encoding, a size that does not match its data, a compressed
    /// image that does not decode): a failure is counted and reported against the
    /// camera, and the camera keeps colouring with its earlier images.
    pub fn add_image_or_warn<E: std::fmt::Display>(
        &mut self,
        camera: usize,
        stamp_ns: u64,
        frame_id: &str,
        image: Result<Image, E>,
    ) {
        match image {
            Ok(image) => self.add_image(camera, stamp_ns, frame_id, image),
            Err(e) => {
                let name = self
                    .cameras
                    .get(camera)
                    .map_or_else(|| format!("camera {camera}"), |c| c.name.clone());
                self.diagnostics
                    .warn(&name, "unreadable image", stamp_ns, || {
                        format!("{e}; skipped")
                    });
            }
        }
    }

    /// Keeps an image to colour the clouds near it in time. Images older than the
    /// camera's newest are out of order: counted and skipped.
    pub fn add_image(&mut self, camera: usize, stamp_ns: u64, frame_id: &str, image: Image) {
        let Some(slot) = self.cameras.get_mut(camera) else {
            return;
        };
        let stamp = stamp_ns.saturating_add_signed(slot.offset_ns);
        if slot.images.back().is_some_and(|last| stamp < last.stamp_ns) {
            let name = slot.name.clone();
            self.diagnostics
                .warn(&name, "image out of order", stamp_ns, || {
                    format!("stamp {stamp_ns} ns is older than the previous image; skipped")
                });
            return;
        }
        if slot.images.len() == IMAGES_KEPT {
            slot.images.pop_front();
        }
        slot.images.push_back(StampedImage {
            stamp_ns: stamp,
            frame: slot
                .frame_override
                .clone()
                .unwrap_or_else(|| frame_id.to_owned()),
            image,
        });
    }

    /// Fuses one cloud (`source` names it in warnings). A cloud is skipped, with a
    /// counted warning, when its stamp is older than the previous one from the same
    /// source or the TF tree cannot place it; then `None` and the map is untouched.
    pub fn fuse(
        &mut self,
        source: &str,
        stamp_ns: u64,
        frame_id: &str,
        points: Points<'_>,
    ) -> Option<CloudReport> {
        if let Some(&last) = self.last_cloud_ns.get(source) {
            if stamp_ns < last {
                self.diagnostics
                    .warn(source, "cloud out of order", stamp_ns, || {
                        format!("stamp {stamp_ns} ns is older than the previous cloud; skipped")
                    });
                return None;
            }
        }
        if points.rgb.is_some_and(|c| c.len() != points.xyz.len()) {
            self.diagnostics
                .warn(source, "mismatched colours", stamp_ns, || {
                    "the colour field's length differs from the points'; skipped".into()
                });
            return None;
        }
        let (map_frame, base_frame) = (self.spec.frame_id.clone(), self.config.base_frame.clone());
        let looked_up = self
            .tf
            .lookup(&map_frame, frame_id, stamp_ns)
            .and_then(|m| Ok((m, self.tf.lookup(&base_frame, frame_id, stamp_ns)?)));
        let (to_map, to_base) = match looked_up {
            Ok(t) => t,
            Err(e) => {
                self.diagnostics.warn(source, "no transform", stamp_ns, || {
                    format!("{e}; cloud skipped")
                });
                return None;
            }
        };
        self.last_cloud_ns.insert(source.to_owned(), stamp_ns);
        if self.spec.follow_robot {
            let base = to_map.compose(&to_base.inverse()).translation;
            self.map.move_to([base[0], base[1]]);
        }
        let origin = *self.time_origin_ns.get_or_insert(stamp_ns);
        let now = (stamp_ns.saturating_sub(origin) as f64 * 1e-9) as f32;
        self.map.set_timestamp_ns(stamp_ns);

        let geometry = *self.map.geometry();
        let cloud_colour = points.rgb.filter(|_| self.config.use_cloud_colour);
        // Cameras only when the cloud brings no colour of its own.
        let cameras = if cloud_colour.is_some() {
            Vec::new()
        } else {
            active_cameras(
                &self.cameras,
                &self.tf,
                &self.config,
                &self.spec.frame_id,
                &mut self.diagnostics,
                stamp_ns,
                &to_map,
            )
        };
        let mut layers = match Layers::of(&mut self.map) {
            Ok(l) => l,
            Err(_) => return None, // the map always has its layers
        };
        let mut report = CloudReport {
            points: points.xyz.len(),
            ..CloudReport::default()
        };
        fuse_points(
            &self.config,
            &self.rule,
            &geometry,
            &Affine::of(&to_map),
            &Affine::of(&to_base),
            &cameras,
            points.xyz,
            cloud_colour,
            now,
            &mut layers,
            &mut report,
        );
        Some(report)
    }
}

/// The cameras that can colour a cloud at `stamp_ns` whose points go to the map
/// through `to_map`, with each camera's transform from the sensor frame.
fn active_cameras<'a>(
    cameras: &'a [CameraSlot],
    tf: &TfBuffer,
    config: &FusionConfig,
    map_frame: &str,
    diagnostics: &mut Diagnostics,
    stamp_ns: u64,
    to_map: &Isometry,
) -> Vec<ActiveCamera<'a>> {
    let tolerance = (config.image_tolerance * 1e9) as u64;
    let mut out = Vec::new();
    for slot in cameras {
        let Some(nearest) = slot
            .images
            .iter()
            .min_by_key(|i| i.stamp_ns.abs_diff(stamp_ns))
            .filter(|i| i.stamp_ns.abs_diff(stamp_ns) <= tolerance)
        else {
            continue;
        };
        let Some(model) = &slot.model else {
            diagnostics.warn(&slot.name, "no camera info", stamp_ns, || {
                "images arrive but no CameraInfo yet: not colouring".into()
            });
            continue;
        };
        if (nearest.image.width(), nearest.image.height()) != (model.width(), model.height()) {
            diagnostics.warn(&slot.name, "image size", stamp_ns, || {
                format!(
                    "image is {}×{}, CameraInfo says {}×{}: not colouring",
                    nearest.image.width(),
                    nearest.image.height(),
                    model.width(),
                    model.height()
                )
            });
            continue;
        }
        // The point's place at the cloud's time, seen from where the camera was
        // when it took the image.
        match tf.lookup(&nearest.frame, map_frame, nearest.stamp_ns) {
            Ok(map_to_camera) => out.push(ActiveCamera {
                model,
                image: &nearest.image,
                sensor_to_camera: Affine::of(&map_to_camera.compose(to_map)),
            }),
            Err(e) => diagnostics.warn(&slot.name, "no transform", stamp_ns, || e.to_string()),
        }
    }
    out
}

/// The hot loop: filter, transform, place, update; no allocation, no lookups by name.
#[allow(clippy::too_many_arguments)]
fn fuse_points(
    config: &FusionConfig,
    rule: &CellRule,
    geometry: &GridGeometry,
    to_map: &Affine,
    to_base: &Affine,
    cameras: &[ActiveCamera<'_>],
    xyz: &[[f32; 3]],
    colours: Option<&[[u8; 3]]>,
    now: f32,
    layers: &mut Layers<'_>,
    report: &mut CloudReport,
) {
    let (min2, max2) = (
        config.min_range * config.min_range,
        config.max_range * config.max_range,
    );
    let [lo, hi] = config.body_box;
    let origin = geometry.origin();
    let inv_res = 1.0 / geometry.resolution();
    let (nx, ny) = (geometry.size().nx, geometry.size().ny);
    let noise = config.noise;
    for (i, p) in xyz.iter().enumerate() {
        let p = [p[0] as f64, p[1] as f64, p[2] as f64];
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            report.not_finite += 1;
            continue;
        }
        let r2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        if r2 < min2 || r2 > max2 {
            report.out_of_range += 1;
            continue;
        }
        let b = to_base.apply(p);
        if b[0] >= lo[0]
            && b[0] <= hi[0]
            && b[1] >= lo[1]
            && b[1] <= hi[1]
            && b[2] >= lo[2]
            && b[2] <= hi[2]
        {
            report.on_robot += 1;
            continue;
        }
        if b[2] < config.min_height || b[2] > config.max_height {
            report.out_of_height_band += 1;
            continue;
        }
        let m = to_map.apply(p);
        let (u, v) = ((m[0] - origin[0]) * inv_res, (m[1] - origin[1]) * inv_res);
        if !(u >= 0.0 && v >= 0.0 && u < nx as f64 && v < ny as f64) {
            report.outside_map += 1;
            continue;
        }
        let c = v as usize * nx + u as usize;
        let sigma = noise.base + noise.per_m * r2.sqrt();
        let accepted = update_elevation(
            rule,
            Cell {
                elevation: &mut layers.elevation[c],
                variance: &mut layers.variance[c],
                observations: &mut layers.observations[c],
                last_update: &mut layers.last_update[c],
            },
            m[2] as f32,
            (sigma * sigma) as f32,
            now,
        );
        report.fused += 1;
        // An outlier's colour belongs to something else than the cell's surface.
        if !accepted && rule.estimator == crate::config::Estimator::Kalman {
            continue;
        }
        let colour = match colours {
            Some(c) => Some(c[i]),
            None => cameras.iter().find_map(|cam| {
                let q = cam.sensor_to_camera.apply(p);
                cam.model
                    .project(q)
                    .map(|px| cam.image.rgb_at(px[0], px[1]))
            }),
        };
        if let Some(colour) = colour {
            update_colour(
                [&mut layers.r[c], &mut layers.g[c], &mut layers.b[c]],
                &mut layers.colour_observations[c],
                colour,
            );
            report.coloured += 1;
        }
    }
}
