//! The one error type of the crate: every variant names what was wrong.

use crate::geometry::{Index, Size};

#[derive(Debug, thiserror::Error)]
pub enum GridMapError {
    #[error("invalid grid geometry: {0}")]
    InvalidGeometry(String),
    #[error("no layer named `{0}` in the grid map")]
    UnknownLayer(String),
    #[error("layer `{0}` is asked for twice")]
    DuplicateLayer(String),
    #[error("index ({}, {}) is outside the {}×{} map", index.ix, index.iy, size.nx, size.ny)]
    OutOfBounds { index: Index, size: Size },
    #[error("layer `{layer}` has {got} values, the {}×{} map needs {}", size.nx, size.ny, size.cells())]
    LayerSizeMismatch {
        layer: String,
        got: usize,
        size: Size,
    },
    #[error("invalid value range [{min}, {max}]: need finite min < max")]
    InvalidRange { min: f32, max: f32 },
    #[error("invalid {kind} message: {reason}")]
    InvalidMessage { kind: &'static str, reason: String },
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("cannot write image {path}")]
    Image {
        path: String,
        #[source]
        source: image::ImageError,
    },
}
