//! Every message decoder on arbitrary bytes: must return, never panic or over-allocate.
#![no_main]

use libfuzzer_sys::fuzz_target;
use trav_rosbag::msg::*;
use trav_rosbag::RosMessage;

fuzz_target!(|data: &[u8]| {
    let Some((&which, bytes)) = data.split_first() else { return };
    let _ = match which % 16 {
        0 => Bool::decode(bytes).map(|_| ()),
        1 => Header::decode(bytes).map(|_| ()),
        2 => PointCloud2::decode(bytes).map(|c| {
            if let Ok(v) = c.view() {
                if let Ok(points) = v.xyz() {
                    points.for_each(drop);
                }
            }
        }),
        3 => Image::decode(bytes).map(|_| ()),
        4 => CompressedImage::decode(bytes).map(|_| ()),
        5 => CameraInfo::decode(bytes).map(|_| ()),
        6 => Joy::decode(bytes).map(|_| ()),
        7 => TfMessage::decode(bytes).map(|_| ()),
        8 => Odometry::decode(bytes).map(|_| ()),
        9 => Path::decode(bytes).map(|_| ()),
        10 => PoseStamped::decode(bytes).map(|_| ()),
        11 => PoseWithCovarianceStamped::decode(bytes).map(|_| ()),
        12 => OccupancyGrid::decode(bytes).map(|_| ()),
        13 => GridMapMsg::decode(bytes).map(|_| ()),
        14 => MarkerArray::decode(bytes).map(|_| ()),
        _ => TransformStamped::decode(bytes).map(|_| ()),
    };
});
