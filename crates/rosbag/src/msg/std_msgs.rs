use super::{RosMessage, TypeDef};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static TIME: TypeDef = TypeDef {
    name: "builtin_interfaces/Time",
    fields: "int32 sec\nuint32 nanosec\n",
    deps: &[],
};
pub static HEADER: TypeDef = TypeDef {
    name: "std_msgs/Header",
    fields: "builtin_interfaces/Time stamp\nstring frame_id\n",
    deps: &[&TIME],
};
pub static BOOL: TypeDef = TypeDef {
    name: "std_msgs/Bool",
    fields: "bool data\n",
    deps: &[],
};
pub static STRING: TypeDef = TypeDef {
    name: "std_msgs/String",
    fields: "string data\n",
    deps: &[],
};

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch (negative times clamp to 0).
    pub fn to_nanos(&self) -> u64 {
        (i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)).max(0) as u64
    }

    pub fn from_nanos(ns: u64) -> Self {
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    pub(crate) fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.i32()?,
            nanosec: r.u32()?,
        })
    }

    pub(crate) fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl RosMessage for Header {
    const DEF: &'static TypeDef = &HEADER;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.string()?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
}

/// `std_msgs/Bool`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct Bool {
    pub data: bool,
}

impl RosMessage for Bool {
    const DEF: &'static TypeDef = &BOOL;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { data: r.bool()? })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.bool(self.data);
    }
}

/// `std_msgs/String` (UTF-8 text: the simulator's class legend, as JSON).
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct StringMsg {
    pub data: String,
}

impl RosMessage for StringMsg {
    const DEF: &'static TypeDef = &STRING;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { data: r.string()? })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.string(&self.data);
    }
}
