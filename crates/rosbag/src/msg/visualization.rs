use super::geometry::{POINT, POSE, VECTOR3};
use super::sensor::COMPRESSED_IMAGE;
use super::std_msgs::{Time, HEADER};
use super::{CompressedImage, Header, Point, Pose, RosMessage, TypeDef, Vector3};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static COLOR_RGBA: TypeDef = TypeDef {
    name: "std_msgs/ColorRGBA",
    fields: "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    deps: &[],
};
pub static DURATION: TypeDef = TypeDef {
    name: "builtin_interfaces/Duration",
    fields: "int32 sec\nuint32 nanosec\n",
    deps: &[],
};
pub static UV_COORDINATE: TypeDef = TypeDef {
    name: "visualization_msgs/UVCoordinate",
    fields: "float32 u\nfloat32 v\n",
    deps: &[],
};
pub static MESH_FILE: TypeDef = TypeDef {
    name: "visualization_msgs/MeshFile",
    fields: "string filename\nuint8[] data\n",
    deps: &[],
};
pub static MARKER: TypeDef = TypeDef {
    name: "visualization_msgs/Marker",
    fields: "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n",
    deps: &[&HEADER, &POSE, &VECTOR3, &COLOR_RGBA, &DURATION, &POINT, &COMPRESSED_IMAGE, &UV_COORDINATE, &MESH_FILE],
};
pub static MARKER_ARRAY: TypeDef = TypeDef {
    name: "visualization_msgs/MarkerArray",
    fields: "Marker[] markers\n",
    deps: &[&MARKER],
};

/// `std_msgs/ColorRGBA` (components in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ColorRgba {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

impl ColorRgba {
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            r: r.f32()?,
            g: r.f32()?,
            b: r.f32()?,
            a: r.f32()?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        for v in [self.r, self.g, self.b, self.a] {
            w.f32(v);
        }
    }
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct UvCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker` (the layout of Humble's current interfaces and later).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub marker_type: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRgba,
    /// `builtin_interfaces/Duration` (sec, nanosec), 0 = forever.
    pub lifetime: Time,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRgba>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UvCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const CUBE: i32 = 1;
    pub const LINE_STRIP: i32 = 4;
    pub const CUBE_LIST: i32 = 6;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const ADD: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;
}

impl RosMessage for Marker {
    const DEF: &'static TypeDef = &MARKER;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            ns: r.string()?,
            id: r.i32()?,
            marker_type: r.i32()?,
            action: r.i32()?,
            pose: Pose::read(r)?,
            scale: Vector3::read(r)?,
            color: ColorRgba::read(r)?,
            lifetime: Time::read(r)?,
            frame_locked: r.bool()?,
            points: r.seq(24, Vector3::read)?,
            colors: r.seq(16, ColorRgba::read)?,
            texture_resource: r.string()?,
            texture: CompressedImage::read(r)?,
            uv_coordinates: r.seq(8, |r| {
                Ok(UvCoordinate {
                    u: r.f32()?,
                    v: r.f32()?,
                })
            })?,
            text: r.string()?,
            mesh_resource: r.string()?,
            mesh_file: MeshFile {
                filename: r.string()?,
                data: r.bytes()?.to_vec(),
            },
            mesh_use_embedded_materials: r.bool()?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.marker_type);
        w.i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        self.lifetime.write(w);
        w.bool(self.frame_locked);
        w.seq_len(self.points.len());
        for p in &self.points {
            p.write(w);
        }
        w.seq_len(self.colors.len());
        for c in &self.colors {
            c.write(w);
        }
        w.string(&self.texture_resource);
        self.texture.write(w);
        w.seq_len(self.uv_coordinates.len());
        for uv in &self.uv_coordinates {
            w.f32(uv.u);
            w.f32(uv.v);
        }
        w.string(&self.text);
        w.string(&self.mesh_resource);
        w.string(&self.mesh_file.filename);
        w.bytes(&self.mesh_file.data);
        w.bool(self.mesh_use_embedded_materials);
    }
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl RosMessage for MarkerArray {
    const DEF: &'static TypeDef = &MARKER_ARRAY;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            markers: r.seq(100, Marker::read)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.seq_len(self.markers.len());
        for m in &self.markers {
            m.write(w);
        }
    }
}
