use super::geometry::{POSE, POSE_STAMPED, POSE_WITH_COVARIANCE, TWIST_WITH_COVARIANCE};
use super::std_msgs::{HEADER, TIME};
use super::{
    Header, Pose, PoseStamped, PoseWithCovariance, RosMessage, Time, TwistWithCovariance, TypeDef,
};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static ODOMETRY: TypeDef = TypeDef {
    name: "nav_msgs/Odometry",
    fields: "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    deps: &[&HEADER, &POSE_WITH_COVARIANCE, &TWIST_WITH_COVARIANCE],
};
pub static PATH: TypeDef = TypeDef {
    name: "nav_msgs/Path",
    fields: "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    deps: &[&HEADER, &POSE_STAMPED],
};
pub static MAP_META_DATA: TypeDef = TypeDef {
    name: "nav_msgs/MapMetaData",
    fields: "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
    deps: &[&TIME, &POSE],
};
pub static OCCUPANCY_GRID: TypeDef = TypeDef {
    name: "nav_msgs/OccupancyGrid",
    fields: "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    deps: &[&HEADER, &MAP_META_DATA],
};

/// `nav_msgs/Odometry`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

impl RosMessage for Odometry {
    const DEF: &'static TypeDef = &ODOMETRY;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string()?,
            pose: PoseWithCovariance::read(r)?,
            twist: TwistWithCovariance::read(r)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.pose.write(w);
        self.twist.write(w);
    }
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Path {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

impl RosMessage for Path {
    const DEF: &'static TypeDef = &PATH;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            poses: r.seq(64, PoseStamped::read)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.seq_len(self.poses.len());
        for p in &self.poses {
            p.write(w);
        }
    }
}

/// `nav_msgs/MapMetaData`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

/// `nav_msgs/OccupancyGrid`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

impl RosMessage for OccupancyGrid {
    const DEF: &'static TypeDef = &OCCUPANCY_GRID;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            info: MapMetaData {
                map_load_time: Time::read(r)?,
                resolution: r.f32()?,
                width: r.u32()?,
                height: r.u32()?,
                origin: Pose::read(r)?,
            },
            data: r.bytes()?.iter().map(|&b| b as i8).collect(),
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.info.map_load_time.write(w);
        w.f32(self.info.resolution);
        w.u32(self.info.width);
        w.u32(self.info.height);
        self.info.origin.write(w);
        w.seq_len(self.data.len());
        for &v in &self.data {
            w.i8(v);
        }
    }
}
