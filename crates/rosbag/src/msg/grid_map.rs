use trav_gridmap::convert::{
    GridMapMsgData, MultiArrayData, MultiArrayDim, OccupancyGridData, Pose as MapPose,
};

use super::geometry::POSE;
use super::nav::MapMetaData;
use super::std_msgs::HEADER;
use super::{Header, OccupancyGrid, Point, Pose, Quaternion, RosMessage, Time, TypeDef};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static MULTI_ARRAY_DIMENSION: TypeDef = TypeDef {
    name: "std_msgs/MultiArrayDimension",
    fields: "string label\nuint32 size\nuint32 stride\n",
    deps: &[],
};
pub static MULTI_ARRAY_LAYOUT: TypeDef = TypeDef {
    name: "std_msgs/MultiArrayLayout",
    fields: "MultiArrayDimension[] dim\nuint32 data_offset\n",
    deps: &[&MULTI_ARRAY_DIMENSION],
};
pub static FLOAT32_MULTI_ARRAY: TypeDef = TypeDef {
    name: "std_msgs/Float32MultiArray",
    fields: "MultiArrayLayout layout\nfloat32[] data\n",
    deps: &[&MULTI_ARRAY_LAYOUT],
};
pub static GRID_MAP_INFO: TypeDef = TypeDef {
    name: "grid_map_msgs/GridMapInfo",
    fields: "float64 resolution\nfloat64 length_x\nfloat64 length_y\ngeometry_msgs/Pose pose\n",
    deps: &[&POSE],
};
pub static GRID_MAP: TypeDef = TypeDef {
    name: "grid_map_msgs/GridMap",
    fields: "std_msgs/Header header\ngrid_map_msgs/GridMapInfo info\nstring[] layers\nstring[] basic_layers\nstd_msgs/Float32MultiArray[] data\nuint16 outer_start_index\nuint16 inner_start_index\n",
    deps: &[&HEADER, &GRID_MAP_INFO, &FLOAT32_MULTI_ARRAY],
};

/// `std_msgs/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct MultiArrayDimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/MultiArrayLayout`.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct MultiArrayLayout {
    pub dim: Vec<MultiArrayDimension>,
    pub data_offset: u32,
}

/// `std_msgs/Float32MultiArray`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Float32MultiArray {
    pub layout: MultiArrayLayout,
    pub data: Vec<f32>,
}

/// `grid_map_msgs/GridMapInfo`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct GridMapInfo {
    pub resolution: f64,
    pub length_x: f64,
    pub length_y: f64,
    pub pose: Pose,
}

/// `grid_map_msgs/GridMap` (ROS 2).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct GridMapMsg {
    pub header: Header,
    pub info: GridMapInfo,
    pub layers: Vec<String>,
    pub basic_layers: Vec<String>,
    pub data: Vec<Float32MultiArray>,
    pub outer_start_index: u16,
    pub inner_start_index: u16,
}

impl RosMessage for GridMapMsg {
    const DEF: &'static TypeDef = &GRID_MAP;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            info: GridMapInfo {
                resolution: r.f64()?,
                length_x: r.f64()?,
                length_y: r.f64()?,
                pose: Pose::read(r)?,
            },
            layers: r.seq(5, |r| r.string())?,
            basic_layers: r.seq(5, |r| r.string())?,
            data: r.seq(12, |r| {
                Ok(Float32MultiArray {
                    layout: MultiArrayLayout {
                        dim: r.seq(13, |r| {
                            Ok(MultiArrayDimension {
                                label: r.string()?,
                                size: r.u32()?,
                                stride: r.u32()?,
                            })
                        })?,
                        data_offset: r.u32()?,
                    },
                    data: r.seq(4, |r| r.f32())?,
                })
            })?,
            outer_start_index: r.u16()?,
            inner_start_index: r.u16()?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.f64(self.info.resolution);
        w.f64(self.info.length_x);
        w.f64(self.info.length_y);
        self.info.pose.write(w);
        for names in [&self.layers, &self.basic_layers] {
            w.seq_len(names.len());
            for n in names {
                w.string(n);
            }
        }
        w.seq_len(self.data.len());
        for a in &self.data {
            w.seq_len(a.layout.dim.len());
            for d in &a.layout.dim {
                w.string(&d.label);
                w.u32(d.size);
                w.u32(d.stride);
            }
            w.u32(a.layout.data_offset);
            w.seq_len(a.data.len());
            for &v in &a.data {
                w.f32(v);
            }
        }
        w.u16(self.outer_start_index);
        w.u16(self.inner_start_index);
    }
}

fn header(frame_id: &str, stamp_ns: u64) -> Header {
    Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: frame_id.to_owned(),
    }
}

fn pose_from(p: &MapPose) -> Pose {
    let [x, y, z] = p.position;
    let [qx, qy, qz, qw] = p.orientation;
    Pose {
        position: Point { x, y, z },
        orientation: Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        },
    }
}

fn pose_to(p: &Pose) -> MapPose {
    MapPose {
        position: [p.position.x, p.position.y, p.position.z],
        orientation: [
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            p.orientation.w,
        ],
    }
}

impl From<&GridMapMsgData> for GridMapMsg {
    fn from(d: &GridMapMsgData) -> Self {
        Self {
            header: header(&d.frame_id, d.stamp_ns),
            info: GridMapInfo {
                resolution: d.resolution,
                length_x: d.length_x,
                length_y: d.length_y,
                pose: pose_from(&d.pose),
            },
            layers: d.layers.clone(),
            basic_layers: d.basic_layers.clone(),
            data: d
                .data
                .iter()
                .map(|a| Float32MultiArray {
                    layout: MultiArrayLayout {
                        dim: a
                            .dims
                            .iter()
                            .map(|x| MultiArrayDimension {
                                label: x.label.clone(),
                                size: x.size,
                                stride: x.stride,
                            })
                            .collect(),
                        data_offset: a.data_offset,
                    },
                    data: a.data.clone(),
                })
                .collect(),
            outer_start_index: d.outer_start_index,
            inner_start_index: d.inner_start_index,
        }
    }
}

impl From<&GridMapMsg> for GridMapMsgData {
    fn from(m: &GridMapMsg) -> Self {
        Self {
            frame_id: m.header.frame_id.clone(),
            stamp_ns: m.header.stamp.to_nanos(),
            resolution: m.info.resolution,
            length_x: m.info.length_x,
            length_y: m.info.length_y,
            pose: pose_to(&m.info.pose),
            layers: m.layers.clone(),
            basic_layers: m.basic_layers.clone(),
            data: m
                .data
                .iter()
                .map(|a| MultiArrayData {
                    dims: a
                        .layout
                        .dim
                        .iter()
                        .map(|x| MultiArrayDim {
                            label: x.label.clone(),
                            size: x.size,
                            stride: x.stride,
                        })
                        .collect(),
                    data_offset: a.layout.data_offset,
                    data: a.data.clone(),
                })
                .collect(),
            outer_start_index: m.outer_start_index,
            inner_start_index: m.inner_start_index,
        }
    }
}

impl From<&OccupancyGridData> for OccupancyGrid {
    fn from(d: &OccupancyGridData) -> Self {
        Self {
            header: header(&d.frame_id, d.stamp_ns),
            info: MapMetaData {
                map_load_time: Time::from_nanos(d.stamp_ns),
                resolution: d.resolution,
                width: d.width,
                height: d.height,
                origin: pose_from(&d.origin),
            },
            data: d.data.clone(),
        }
    }
}

impl From<&OccupancyGrid> for OccupancyGridData {
    fn from(m: &OccupancyGrid) -> Self {
        Self {
            frame_id: m.header.frame_id.clone(),
            stamp_ns: m.header.stamp.to_nanos(),
            resolution: m.info.resolution,
            width: m.info.width,
            height: m.info.height,
            origin: pose_to(&m.info.origin),
            data: m.data.clone(),
        }
    }
}
