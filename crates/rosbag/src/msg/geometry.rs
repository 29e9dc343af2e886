use super::std_msgs::HEADER;
use super::{Header, RosMessage, TypeDef};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static VECTOR3: TypeDef = TypeDef {
    name: "geometry_msgs/Vector3",
    fields: "float64 x\nfloat64 y\nfloat64 z\n",
    deps: &[],
};
pub static POINT: TypeDef = TypeDef {
    name: "geometry_msgs/Point",
    fields: "float64 x\nfloat64 y\nfloat64 z\n",
    deps: &[],
};
pub static QUATERNION: TypeDef = TypeDef {
    name: "geometry_msgs/Quaternion",
    fields: "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    deps: &[],
};
pub static POSE: TypeDef = TypeDef {
    name: "geometry_msgs/Pose",
    fields: "Point position\nQuaternion orientation\n",
    deps: &[&POINT, &QUATERNION],
};
pub static POSE_STAMPED: TypeDef = TypeDef {
    name: "geometry_msgs/PoseStamped",
    fields: "std_msgs/Header header\nPose pose\n",
    deps: &[&HEADER, &POSE],
};
pub static POSE_WITH_COVARIANCE: TypeDef = TypeDef {
    name: "geometry_msgs/PoseWithCovariance",
    fields: "Pose pose\nfloat64[36] covariance\n",
    deps: &[&POSE],
};
pub static POSE_WITH_COVARIANCE_STAMPED: TypeDef = TypeDef {
    name: "geometry_msgs/PoseWithCovarianceStamped",
    fields: "std_msgs/Header header\nPoseWithCovariance pose\n",
    deps: &[&HEADER, &POSE_WITH_COVARIANCE],
};
pub static TRANSFORM: TypeDef = TypeDef {
    name: "geometry_msgs/Transform",
    fields: "Vector3 translation\nQuaternion rotation\n",
    deps: &[&VECTOR3, &QUATERNION],
};
pub static TRANSFORM_STAMPED: TypeDef = TypeDef {
    name: "geometry_msgs/TransformStamped",
    fields: "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    deps: &[&HEADER, &TRANSFORM],
};
pub static TWIST: TypeDef = TypeDef {
    name: "geometry_msgs/Twist",
    fields: "Vector3 linear\nVector3 angular\n",
    deps: &[&VECTOR3],
};
pub static TWIST_WITH_COVARIANCE: TypeDef = TypeDef {
    name: "geometry_msgs/TwistWithCovariance",
    fields: "Twist twist\nfloat64[36] covariance\n",
    deps: &[&TWIST],
};

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/Point`.
pub type Point = Vector3;

impl Vector3 {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64()?,
            y: r.f64()?,
            z: r.f64()?,
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }
}

/// `geometry_msgs/Quaternion` (defaults to the identity).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x: r.f64()?,
            y: r.f64()?,
            z: r.f64()?,
            w: r.f64()?,
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl Pose {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            position: Vector3::read(r)?,
            orientation: Quaternion::read(r)?,
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

impl RosMessage for TransformStamped {
    const DEF: &'static TypeDef = &TRANSFORM_STAMPED;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.string()?,
            transform: Transform {
                translation: Vector3::read(r)?,
                rotation: Quaternion::read(r)?,
            },
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.child_frame_id);
        self.transform.translation.write(w);
        self.transform.rotation.write(w);
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const DEF: &'static TypeDef = &POSE_STAMPED;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

/// `geometry_msgs/PoseWithCovariance` (row-major 6×6 covariance: x, y, z, rot x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    #[serde(with = "serde_big_array::BigArray")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

impl PoseWithCovariance {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            pose: Pose::read(r)?,
            covariance: r.f64_array()?,
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        self.pose.write(w);
        w.f64_array(&self.covariance);
    }
}

/// `geometry_msgs/PoseWithCovarianceStamped`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: PoseWithCovariance,
}

impl RosMessage for PoseWithCovarianceStamped {
    const DEF: &'static TypeDef = &POSE_WITH_COVARIANCE_STAMPED;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: PoseWithCovariance::read(r)?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

/// `geometry_msgs/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    #[serde(with = "serde_big_array::BigArray")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

impl TwistWithCovariance {
    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            twist: Twist {
                linear: Vector3::read(r)?,
                angular: Vector3::read(r)?,
            },
            covariance: r.f64_array()?,
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        self.twist.linear.write(w);
        self.twist.angular.write(w);
        w.f64_array(&self.covariance);
    }
}
