//! Sub-maps: owned copies and borrowed views of a rectangle of cells.

use crate::error::GridMapError;
use crate::geometry::{ClippedRegion, GridGeometry, Index, Region, Size};
use crate::map::GridMap;

/// A borrowed rectangle of a map. Indices passed to it are local (0,0 = the region's
/// min corner).
#[derive(Debug, Clone, Copy)]
pub struct SubMapView<'a> {
    map: &'a GridMap,
    region: Region,
}

impl<'a> SubMapView<'a> {
    /// The region of the parent map this view covers.
    pub fn region(&self) -> Region {
        self.region
    }

    pub fn size(&self) -> Size {
        self.region.size
    }

    /// The geometry of the view, placed in the parent's frame.
    pub fn geometry(&self) -> GridGeometry {
        self.map.geometry().sub_geometry(self.region)
    }

    /// The value of a local cell: an error for an unknown layer or an index outside the view.
    pub fn get(&self, layer: &str, local: Index) -> Result<f32, GridMapError> {
        if local.ix >= self.region.size.nx || local.iy >= self.region.size.ny {
            return Err(GridMapError::OutOfBounds {
                index: local,
                size: self.region.size,
            });
        }
        self.map.get(
            layer,
            Index::new(
                self.region.start.ix + local.ix,
                self.region.start.iy + local.iy,
            ),
        )
    }

    /// Rows of the view for one layer, in increasing y, each a slice of increasing x.
    pub fn rows(&self, layer: &str) -> Result<impl Iterator<Item = &'a [f32]> + 'a, GridMapError> {
        let data = self.map.layer(layer)?.data();
        let nx = self.map.size().nx;
        let region = self.region;
        Ok((region.start.iy..region.end().iy)
            .map(move |iy| &data[iy * nx + region.start.ix..iy * nx + region.end().ix]))
    }

    /// Copies one layer of the view, row-major, into `out` (which must hold exactly the
    /// view's cells).
    pub fn copy_layer_into(&self, layer: &str, out: &mut [f32]) -> Result<(), GridMapError> {
        if out.len() != self.region.size.cells() {
            return Err(GridMapError::InvalidArgument(format!(
                "output buffer holds {} values, the view has {} cells",
                out.len(),
                self.region.size.cells()
            )));
        }
        let nx = self.region.size.nx;
        for (dst, src) in out.chunks_exact_mut(nx).zip(self.rows(layer)?) {
            dst.copy_from_slice(src);
        }
        Ok(())
    }

    /// An owned map of the view's cells, with all layers, frame, time and basic layers.
    pub fn to_map(&self) -> GridMap {
        let mut out = GridMap::new(self.geometry(), self.map.frame_id());
        out.set_timestamp_ns(self.map.timestamp_ns());
        for name in self.map.layer_names() {
            let mut data = vec![0.0; self.region.size.cells()];
            // Layer names come from the parent and the buffer has the view's size.
            if self.copy_layer_into(name, &mut data).is_ok() {
                let _ = out.insert_layer(name, data);
            }
        }
        let _ = out.set_basic_layers(self.map.basic_layers());
        out
    }
}

impl GridMap {
    /// A borrowed view of `region`; an error if the region is not inside the map.
    pub fn view(&self, region: Region) -> Result<SubMapView<'_>, GridMapError> {
        self.check_region(region)?;
        if region.size.is_empty() {
            return Err(GridMapError::InvalidArgument(
                "a sub-map needs at least one cell".into(),
            ));
        }
        Ok(SubMapView { map: self, region })
    }

    /// An owned copy of `region` (all layers); an error if the region is not inside the map.
    pub fn submap(&self, region: Region) -> Result<GridMap, GridMapError> {
        Ok(self.view(region)?.to_map())
    }

    /// The sub-map of `length` metres centred on `center`, clipped at the map's borders.
    ///
    /// Returns the copy and the clipping result (what was asked, what was taken), or
    /// `None` when the window misses the map entirely. See
    /// [`GridGeometry::region_around`] for how the window is placed on the cells.
    pub fn submap_at(
        &self,
        center: [f64; 2],
        length: [f64; 2],
    ) -> Option<(GridMap, ClippedRegion)> {
        let clipped = self.geometry().region_around(center, length)?;
        let map = self.submap(clipped.region).ok()?;
        Some((map, clipped))
    }
}
