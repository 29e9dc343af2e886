//! `diagnostic_msgs`: what a live node reports about itself (rqt_robot_monitor and
//! Foxglove show it), and trav's own message for sharing experience between robots.

use super::std_msgs::{Header, HEADER};
use super::{RosMessage, TypeDef};
use crate::cdr::{CdrReader, CdrWriter};
use crate::error::CdrError;

pub static KEY_VALUE: TypeDef = TypeDef {
    name: "diagnostic_msgs/KeyValue",
    fields: "string key\nstring value\n",
    deps: &[],
};
pub static DIAGNOSTIC_STATUS: TypeDef = TypeDef {
    name: "diagnostic_msgs/DiagnosticStatus",
    fields: "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
    deps: &[&KEY_VALUE],
};
pub static DIAGNOSTIC_ARRAY: TypeDef = TypeDef {
    name: "diagnostic_msgs/DiagnosticArray",
    fields: "std_msgs/Header header\nDiagnosticStatus[] status\n",
    deps: &[&HEADER, &DIAGNOSTIC_STATUS],
};
pub static EXPERIENCE: TypeDef = TypeDef {
    name: "trav_msgs/Experience",
    fields: "# What one robot learned since its last message: a trav BIRCH model file.\nstd_msgs/Header header\nstring robot\nuint64 sequence\nuint8[] model\n",
    deps: &[&HEADER],
};

/// `diagnostic_msgs/KeyValue`.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

/// `diagnostic_msgs/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct DiagnosticStatus {
    /// 0 OK, 1 WARN, 2 ERROR, 3 STALE.
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
}

/// `diagnostic_msgs/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

impl RosMessage for DiagnosticArray {
    const DEF: &'static TypeDef = &DIAGNOSTIC_ARRAY;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            status: r.seq(20, |r| {
                Ok(DiagnosticStatus {
                    level: r.u8()?,
                    name: r.string()?,
                    message: r.string()?,
                    hardware_id: r.string()?,
                    values: r.seq(8, |r| {
                        Ok(KeyValue {
                            key: r.string()?,
                            value: r.string()?,
                        })
                    })?,
                })
            })?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.seq_len(self.status.len());
        for s in &self.status {
            w.u8(s.level);
            w.string(&s.name);
            w.string(&s.message);
            w.string(&s.hardware_id);
            w.seq_len(s.values.len());
            for kv in &s.values {
                w.string(&kv.key);
                w.string(&kv.value);
            }
        }
    }
}

/// `trav_msgs/Experience`: fleet learning's unit of exchange.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Experience {
    pub header: Header,
    /// Who learned it (a receiver skips its own).
    pub robot: String,
    /// Consecutive per robot from 0, so a receiver can count what it missed.
    pub sequence: u64,
    /// The model's file bytes (`trav_birch` format: versioned, checksummed).
    pub model: Vec<u8>,
}

impl RosMessage for Experience {
    const DEF: &'static TypeDef = &EXPERIENCE;

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            robot: r.string()?,
            sequence: r.u64()?,
            model: r.bytes()?.to_vec(),
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.robot);
        w.u64(self.sequence);
        w.bytes(&self.model);
    }
}
