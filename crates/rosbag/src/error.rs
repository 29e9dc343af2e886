//! Errors of the rosbag crate; each names the file, topic or field at fault.

use std::path::PathBuf;

/// A message that cannot be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CdrError {
    #[error("truncated CDR: {needed} bytes needed at offset {offset}, {available} left")]
    Truncated {
        offset: usize,
        needed: usize,
        available: usize,
    },
    #[error("unknown CDR encapsulation {0:02x?} (expected 00 00 or 00 01)")]
    Encapsulation([u8; 2]),
    #[error("malformed CDR: {0}")]
    Invalid(String),
}

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("cannot {action} {path}")]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
    /// The CDR error is part of the message (not a `source`), so that `{:#}` chains
    /// do not print it twice.
    #[error("topic {topic}: message at {stamp_ns} ns: {cause}")]
    Decode {
        topic: String,
        stamp_ns: u64,
        cause: CdrError,
    },
    /// Damage found by a strict read ([`crate::mcap_bag::BagReader::strict`]).
    #[error("{0} (a strict read refuses any damage)")]
    Damaged(String),
    #[error("topic {topic} has type {actual}, not {expected}")]
    WrongType {
        topic: String,
        expected: String,
        actual: String,
    },
}
