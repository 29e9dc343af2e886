//! ROS messages into the sensor types of `trav-mapping` (what the fusion reads): TF
//! messages into a TF buffer, `CameraInfo` into intrinsics, images (raw or compressed)
//! into checked images, `PointCloud2` into points with optional colour.

use trav_mapping::camera::{CameraIntrinsics, Roi};
use trav_mapping::image::{Image as MapImage, ImageError};
use trav_mapping::transform::{BadTransform, Isometry, TfBuffer};

use trav_rosbag::msg::{CameraInfo, CompressedImage, Image, Odometry, PointCloud2, TfMessage};
use trav_rosbag::pointcloud::CloudError;

/// One transform of a TF message in plain types: parent, child, stamp (ns) and the
/// transform taking child-frame points to the parent frame, or why it cannot be used
/// (NaN, a zero quaternion, an implausible translation).
pub type StampedTransform<'a> = (&'a str, &'a str, u64, Result<Isometry, BadTransform>);

/// Every transform of a TF message.
pub fn transforms(msg: &TfMessage) -> impl Iterator<Item = StampedTransform<'_>> {
    msg.transforms.iter().map(|t| {
        let (v, q) = (&t.transform.translation, &t.transform.rotation);
        (
            t.header.frame_id.as_str(),
            t.child_frame_id.as_str(),
            t.header.stamp.to_nanos(),
            Isometry::checked([v.x, v.y, v.z], [q.x, q.y, q.z, q.w]),
        )
    })
}

/// The transform an odometry message states: `header.frame_id` → `child_frame_id` at
/// its stamp (what a robot without an odometry TF broadcaster would have published).
pub fn odometry_transform(msg: &Odometry) -> StampedTransform<'_> {
    let (p, q) = (&msg.pose.pose.position, &msg.pose.pose.orientation);
    (
        msg.header.frame_id.as_str(),
        msg.child_frame_id.as_str(),
        msg.header.stamp.to_nanos(),
        Isometry::checked([p.x, p.y, p.z], [q.x, q.y, q.z, q.w]),
    )
}

/// Every usable transform of a `/tf` (or, with `is_static`, `/tf_static`) message;
/// how many were refused as unusable.
pub fn insert_tf(buffer: &mut TfBuffer, msg: &TfMessage, is_static: bool) -> usize {
    let mut refused = 0;
    for (parent, child, stamp, iso) in transforms(msg) {
        match iso {
            Ok(iso) => buffer.insert(parent, child, stamp, iso, is_static),
            Err(_) => refused += 1,
        }
    }
    refused
}

pub fn camera_intrinsics(info: &CameraInfo) -> CameraIntrinsics {
    CameraIntrinsics {
        width: info.width,
        height: info.height,
        distortion_model: info.distortion_model.clone(),
        d: info.d.clone(),
        k: info.k,
        p: info.p,
        binning_x: info.binning_x,
        binning_y: info.binning_y,
        roi: Roi {
            x_offset: info.roi.x_offset,
            y_offset: info.roi.y_offset,
            width: info.roi.width,
            height: info.roi.height,
        },
    }
}

/// A raw image (its encoding and size checked).
pub fn image(msg: &Image) -> Result<MapImage, ImageError> {
    MapImage::new(
        msg.width,
        msg.height,
        &msg.encoding,
        msg.step as usize,
        msg.data.clone(),
    )
}

/// Why a compressed image could not be used.
#[derive(Debug, thiserror::Error)]
pub enum CompressedError {
    #[error("cannot decode compressed image: {0}")]
    Decode(#[from] image::ImageError),
    #[error(transparent)]
    Image(#[from] ImageError),
}

/// A JPEG or PNG image, decoded to `rgb8`.
pub fn compressed_image(msg: &CompressedImage) -> Result<MapImage, CompressedError> {
    let rgb = msg.decode_rgb()?;
    let (w, h) = (rgb.width(), rgb.height());
    Ok(MapImage::from_rgb8(w, h, rgb.into_raw())?)
}

/// A cloud's points in its frame, with one colour per point when it has them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CloudPoints {
    pub xyz: Vec<[f32; 3]>,
    pub rgb: Option<Vec<[u8; 3]>>,
}

impl CloudPoints {
    /// What [`trav_mapping::fusion::Fuser::fuse`] takes.
    pub fn as_points(&self) -> trav_mapping::fusion::Points<'_> {
        trav_mapping::fusion::Points {
            xyz: &self.xyz,
            rgb: self.rgb.as_deref(),
        }
    }
}

/// A cloud's points (NaN ones kept: the fusion counts and drops them) and, when it
/// has an `rgb`/`rgba` field, their colours.
pub fn points(cloud: &PointCloud2) -> Result<CloudPoints, CloudError> {
    let view = cloud.view()?;
    let (x, y, z) = (view.field("x")?, view.field("y")?, view.field("z")?);
    let rgb_field = view.rgb_field();
    let mut xyz = Vec::with_capacity(view.len());
    let mut rgb = rgb_field.map(|_| Vec::with_capacity(view.len()));
    for p in view.points() {
        xyz.push([
            view.value(p, x) as f32,
            view.value(p, y) as f32,
            view.value(p, z) as f32,
        ]);
        if let (Some(field), Some(out)) = (rgb_field, rgb.as_mut()) {
            out.push(view.rgb(p, field));
        }
    }
    Ok(CloudPoints { xyz, rgb })
}
