use super::std_msgs::HEADER;
use super::{Header, RosMessage, TypeDef};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static POINT_FIELD: TypeDef = TypeDef {
    name: "sensor_msgs/PointField",
    fields: "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\nuint8 datatype\nuint32 count\n",
    deps: &[],
};
pub static POINT_CLOUD2: TypeDef = TypeDef {
    name: "sensor_msgs/PointCloud2",
    fields: "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
    deps: &[&HEADER, &POINT_FIELD],
};
pub static IMAGE: TypeDef = TypeDef {
    name: "sensor_msgs/Image",
    fields: "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
    deps: &[&HEADER],
};
pub static COMPRESSED_IMAGE: TypeDef = TypeDef {
    name: "sensor_msgs/CompressedImage",
    fields: "std_msgs/Header header\nstring format\nuint8[] data\n",
    deps: &[&HEADER],
};
pub static REGION_OF_INTEREST: TypeDef = TypeDef {
    name: "sensor_msgs/RegionOfInterest",
    fields: "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    deps: &[],
};
pub static CAMERA_INFO: TypeDef = TypeDef {
    name: "sensor_msgs/CameraInfo",
    fields: "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
    deps: &[&HEADER, &REGION_OF_INTEREST],
};
pub static JOY: TypeDef = TypeDef {
    name: "sensor_msgs/Joy",
    fields: "std_msgs/Header header\nfloat32[] axes\nint32[] buttons\n",
    deps: &[&HEADER],
};

/// `sensor_msgs/PointField`.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

impl PointField {
    pub const INT8: u8 = 1;
    pub const UINT8: u8 = 2;
    pub const INT16: u8 = 3;
    pub const UINT16: u8 = 4;
    pub const INT32: u8 = 5;
    pub const UINT32: u8 = 6;
    pub const FLOAT32: u8 = 7;
    pub const FLOAT64: u8 = 8;

    /// Bytes of one value of `datatype`, `None` for unknown datatypes.
    pub fn datatype_size(datatype: u8) -> Option<usize> {
        match datatype {
            1 | 2 => Some(1),
            3 | 4 => Some(2),
            5..=7 => Some(4),
            8 => Some(8),
            _ => None,
        }
    }
}

/// `sensor_msgs/PointCloud2`. See [`crate::pointcloud`] for reading the points.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct PointCloud2 {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: Vec<u8>,
    pub is_dense: bool,
}

impl RosMessage for PointCloud2 {
    const DEF: &'static TypeDef = &POINT_CLOUD2;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32()?,
            width: r.u32()?,
            fields: r.seq(13, |r| {
                Ok(PointField {
                    name: r.string()?,
                    offset: r.u32()?,
                    datatype: r.u8()?,
                    count: r.u32()?,
                })
            })?,
            is_bigendian: r.bool()?,
            point_step: r.u32()?,
            row_step: r.u32()?,
            data: r.bytes()?.to_vec(),
            is_dense: r.bool()?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            w.string(&f.name);
            w.u32(f.offset);
            w.u8(f.datatype);
            w.u32(f.count);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.bytes(&self.data);
        w.bool(self.is_dense);
    }
}

/// `sensor_msgs/Image`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub encoding: String,
    pub is_bigendian: u8,
    pub step: u32,
    pub data: Vec<u8>,
}

impl RosMessage for Image {
    const DEF: &'static TypeDef = &IMAGE;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32()?,
            width: r.u32()?,
            encoding: r.string()?,
            is_bigendian: r.u8()?,
            step: r.u32()?,
            data: r.bytes()?.to_vec(),
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }
}

/// `sensor_msgs/CompressedImage` (`format`: "jpeg", "png", or "rgb8; jpeg compressed bgr8"…).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const DEF: &'static TypeDef = &COMPRESSED_IMAGE;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            format: r.string()?,
            data: r.bytes()?.to_vec(),
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }
}

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    pub k: [f64; 9],
    pub r: [f64; 9],
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

impl RosMessage for CameraInfo {
    const DEF: &'static TypeDef = &CAMERA_INFO;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.u32()?,
            width: r.u32()?,
            distortion_model: r.string()?,
            d: r.seq(8, |r| r.f64())?,
            k: r.f64_array()?,
            r: r.f64_array()?,
            p: r.f64_array()?,
            binning_x: r.u32()?,
            binning_y: r.u32()?,
            roi: RegionOfInterest {
                x_offset: r.u32()?,
                y_offset: r.u32()?,
                height: r.u32()?,
                width: r.u32()?,
                do_rectify: r.bool()?,
            },
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.seq_len(self.d.len());
        w.f64_array(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        w.u32(self.roi.x_offset);
        w.u32(self.roi.y_offset);
        w.u32(self.roi.height);
        w.u32(self.roi.width);
        w.bool(self.roi.do_rectify);
    }
}

/// `sensor_msgs/Joy`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Joy {
    pub header: Header,
    pub axes: Vec<f32>,
    pub buttons: Vec<i32>,
}

impl Joy {
    /// Whether button `index` is pressed (1); a missing button is not.
    pub fn button_held(&self, index: usize) -> bool {
        self.buttons.get(index) == Some(&1)
    }
}

impl RosMessage for Joy {
    const DEF: &'static TypeDef = &JOY;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            axes: r.seq(4, |r| r.f32())?,
            buttons: r.seq(4, |r| r.i32())?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.seq_len(self.axes.len());
        for &a in &self.axes {
            w.f32(a);
        }
        w.seq_len(self.buttons.len());
        for &b in &self.buttons {
            w.i32(b);
        }
    }
}

impl CompressedImage {
    /// Decodes the JPEG or PNG payload to RGB (the codec is recognised from the bytes,
    /// so `format` strings such as "bgr8; jpeg compressed bgr8" need no parsing:
    /// OpenCV-encoded BGR frames decode to correct RGB).
    pub fn decode_rgb(&self) -> Result<image::RgbImage, image::ImageError> {
        Ok(image::load_from_memory(&self.data)?.to_rgb8())
    }
}
