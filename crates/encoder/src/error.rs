//! Errors of the encoder crate: bad batches and bad weight files.

use std::path::PathBuf;

/// A batch that cannot be encoded. Unknown cells are *not* an error (see the crate docs).
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EncodeError {
    #[error(
        "a batch of patches must hold a multiple of {} values (4 channels × 16 × 16), got {len}",
        crate::PATCH_LEN
    )]
    RaggedBatch { len: usize },
    #[error("output buffer for {patches} patches of dimension {dim} must hold {} values, got {len}", patches * dim)]
    OutputSize {
        patches: usize,
        dim: usize,
        len: usize,
    },
}

/// A weights file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("cannot read weights file {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{what} is not a safetensors file: {reason}")]
    NotSafetensors { what: String, reason: String },
    #[error("{what} is not a trav VAE weights file (metadata `format` is {found:?}, expected {expected:?})")]
    WrongFormat {
        what: String,
        found: Option<String>,
        expected: &'static str,
    },
    #[error("{what} has weights format version {found}, this build reads version {supported}")]
    UnsupportedVersion {
        what: String,
        found: String,
        supported: u32,
    },
    #[error("{what}: bad architecture metadata: {reason}")]
    BadArchitecture { what: String, reason: String },
    #[error("{what} lacks tensor `{name}`")]
    MissingTensor { what: String, name: String },
    #[error(
        "{what}: tensor `{name}` has shape {found:?} and type {dtype}, expected f32 {expected:?}"
    )]
    WrongShape {
        what: String,
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
        dtype: String,
    },
    #[error("{what}: tensor `{name}` holds non-finite values")]
    NonFinite { what: String, name: String },
    #[error("{what}: batch-norm `{name}` has a non-positive running variance")]
    BadVariance { what: String, name: String },
    #[error("cannot write weights file {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}
