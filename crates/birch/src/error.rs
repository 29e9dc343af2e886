//! Errors of the BIRCH crate: each names what was wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum BirchError {
    #[error("invalid BIRCH parameter: {0}")]
    InvalidParameter(String),
    #[error("vector has {got} dimensions, the model has {expected}")]
    WrongDimension { expected: usize, got: usize },
    #[error("vector component {index} is {value}: only finite values can be clustered")]
    NonFinite { index: usize, value: f32 },
    #[error("cannot {action} {path}")]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path} is not a usable BIRCH model: {reason}")]
    BadFile { path: PathBuf, reason: String },
}
