//! Reading windows of several layers into flat patch buffers: the hot path that feeds
//! encoders.

use crate::error::GridMapError;
use crate::geometry::Size;
use crate::iter::Window;
use crate::map::GridMap;

/// Copies windows of a fixed set of layers into channel-major patches
/// (`channel · (ny·nx) + row · nx + column`, rows in increasing y).
#[derive(Debug, Clone)]
pub struct PatchReader<'a> {
    layers: Vec<&'a [f32]>,
    map_size: Size,
}

impl GridMap {
    /// A reader for the named layers, in that channel order.
    pub fn patch_reader(&self, layers: &[&str]) -> Result<PatchReader<'_>, GridMapError> {
        Ok(PatchReader {
            layers: self.layers_data(layers)?,
            map_size: self.size(),
        })
    }
}

impl PatchReader<'_> {
    pub fn channels(&self) -> usize {
        self.layers.len()
    }

    /// Number of values [`read`](Self::read) writes for a window.
    pub fn patch_len(&self, window: &Window) -> usize {
        self.layers.len() * window.cells.size.cells()
    }

    /// Copies a window into `out`; cells of the window outside the map become NaN.
    /// `out` must hold exactly [`patch_len`](Self::patch_len) values.
    pub fn read(&self, window: &Window, out: &mut [f32]) -> Result<(), GridMapError> {
        let want = self.patch_len(window);
        if out.len() != want {
            return Err(GridMapError::InvalidArgument(format!(
                "patch buffer holds {} values, the window needs {want}",
                out.len()
            )));
        }
        let inside = window.inside;
        let end = inside.end();
        if end.ix > self.map_size.nx || end.iy > self.map_size.ny {
            return Err(GridMapError::InvalidArgument(format!(
                "window reaches cell ({}, {}) of a {}×{} map: it was made for another map",
                end.ix, end.iy, self.map_size.nx, self.map_size.ny
            )));
        }
        let size = window.cells.size;
        let complete = window.is_complete();
        let nx_map = self.map_size.nx;
        for (layer, plane) in self.layers.iter().zip(out.chunks_exact_mut(size.cells())) {
            if !complete {
                plane.fill(f32::NAN);
            }
            for row in 0..inside.size.ny {
                let src_start = (inside.start.iy + row) * nx_map + inside.start.ix;
                let dst_start = (window.offset.iy + row) * size.nx + window.offset.ix;
                plane[dst_start..dst_start + inside.size.nx]
                    .copy_from_slice(&layer[src_start..src_start + inside.size.nx]);
            }
        }
        Ok(())
    }
}
