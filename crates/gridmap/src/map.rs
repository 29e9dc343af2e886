//! The multi-layer map: a geometry plus named `f32` layers stored row-major.

use indexmap::IndexMap;

use crate::error::GridMapError;
use crate::geometry::{GridGeometry, Index, Region, Size};

/// Read access to one layer, with bounds-checked cell access.
#[derive(Debug, Clone, Copy)]
pub struct LayerRef<'a> {
    data: &'a [f32],
    size: Size,
}

impl<'a> LayerRef<'a> {
    /// All values, row-major (`iy · nx + ix`).
    pub fn data(&self) -> &'a [f32] {
        self.data
    }

    pub fn size(&self) -> Size {
        self.size
    }

    /// The value of a cell, `None` outside the layer.
    pub fn get(&self, index: Index) -> Option<f32> {
        (index.ix < self.size.nx && index.iy < self.size.ny)
            .then(|| self.data[index.iy * self.size.nx + index.ix])
    }

    /// One row of cells (constant y), `None` outside the layer.
    pub fn row(&self, iy: usize) -> Option<&'a [f32]> {
        (iy < self.size.ny).then(|| &self.data[iy * self.size.nx..(iy + 1) * self.size.nx])
    }
}

/// Write access to one layer, with bounds-checked cell access.
#[derive(Debug)]
pub struct LayerMut<'a> {
    data: &'a mut [f32],
    size: Size,
}

impl LayerMut<'_> {
    pub fn data(&mut self) -> &mut [f32] {
        self.data
    }

    pub fn get(&self, index: Index) -> Option<f32> {
        (index.ix < self.size.nx && index.iy < self.size.ny)
            .then(|| self.data[index.iy * self.size.nx + index.ix])
    }

    /// A mutable reference to a cell, `None` outside the layer.
    pub fn get_mut(&mut self, index: Index) -> Option<&mut f32> {
        (index.ix < self.size.nx && index.iy < self.size.ny)
            .then(|| &mut self.data[index.iy * self.size.nx + index.ix])
    }

    pub fn fill(&mut self, value: f32) {
        self.data.fill(value);
    }
}

/// A 2.5-D grid map with named layers (NaN = unknown). See the crate docs for the
/// layout and the axis convention.
#[derive(Debug, Clone, PartialEq)]
pub struct GridMap {
    geometry: GridGeometry,
    frame_id: String,
    timestamp_ns: u64,
    layers: IndexMap<String, Vec<f32>>,
    basic_layers: Vec<String>,
}

impl GridMap {
    /// An empty map (no layers) with the given geometry, in frame `frame_id`.
    pub fn new(geometry: GridGeometry, frame_id: impl Into<String>) -> Self {
        Self {
            geometry,
            frame_id: frame_id.into(),
            timestamp_ns: 0,
            layers: IndexMap::new(),
            basic_layers: Vec::new(),
        }
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    pub(crate) fn set_geometry_keep_data(&mut self, geometry: GridGeometry) {
        debug_assert_eq!(geometry.size(), self.geometry.size());
        self.geometry = geometry;
    }

    pub fn size(&self) -> Size {
        self.geometry.size()
    }

    pub fn resolution(&self) -> f64 {
        self.geometry.resolution()
    }

    pub fn frame_id(&self) -> &str {
        &self.frame_id
    }

    pub fn set_frame_id(&mut self, frame_id: impl Into<String>) {
        self.frame_id = frame_id.into();
    }

    /// Time of the data, nanoseconds since the epoch (ROS time).
    pub fn timestamp_ns(&self) -> u64 {
        self.timestamp_ns
    }

    pub fn set_timestamp_ns(&mut self, timestamp_ns: u64) {
        self.timestamp_ns = timestamp_ns;
    }

    /// Adds a layer filled with `value`, or refills it if it exists (as grid_map's `add`).
    pub fn add_layer(&mut self, name: impl Into<String>, value: f32) -> LayerMut<'_> {
        let cells = self.size().cells();
        let size = self.size();
        let data = self.layers.entry(name.into()).or_default();
        data.clear();
        data.resize(cells, value);
        LayerMut { data, size }
    }

    /// Adds or replaces a layer with the given row-major data.
    pub fn insert_layer(
        &mut self,
        name: impl Into<String>,
        data: Vec<f32>,
    ) -> Result<(), GridMapError> {
        let name = name.into();
        if data.len() != self.size().cells() {
            return Err(GridMapError::LayerSizeMismatch {
                layer: name,
                got: data.len(),
                size: self.size(),
            });
        }
        self.layers.insert(name, data);
        Ok(())
    }

    /// Removes a layer (and its basic-layer mark), returning its data.
    pub fn remove_layer(&mut self, name: &str) -> Option<Vec<f32>> {
        self.basic_layers.retain(|b| b != name);
        self.layers.shift_remove(name)
    }

    pub fn has_layer(&self, name: &str) -> bool {
        self.layers.contains_key(name)
    }

    /// Layer names in insertion order.
    pub fn layer_names(&self) -> impl Iterator<Item = &str> {
        self.layers.keys().map(String::as_str)
    }

    pub fn layer(&self, name: &str) -> Result<LayerRef<'_>, GridMapError> {
        self.layers
            .get(name)
            .map(|data| LayerRef {
                data,
                size: self.geometry.size(),
            })
            .ok_or_else(|| GridMapError::UnknownLayer(name.to_owned()))
    }

    pub fn layer_mut(&mut self, name: &str) -> Result<LayerMut<'_>, GridMapError> {
        let size = self.geometry.size();
        self.layers
            .get_mut(name)
            .map(|data| LayerMut { data, size })
            .ok_or_else(|| GridMapError::UnknownLayer(name.to_owned()))
    }

    /// Several layers' data at once, in the order asked (the fast path for patch reads).
    pub fn layers_data(&self, names: &[&str]) -> Result<Vec<&[f32]>, GridMapError> {
        names
            .iter()
            .map(|n| self.layer(n).map(|l| l.data()))
            .collect()
    }

    /// Several distinct layers' data at once, mutably, in the order asked (for code
    /// that updates many layers per cell, like sensor fusion). Unknown or repeated
    /// names are errors.
    pub fn layers_data_mut(&mut self, names: &[&str]) -> Result<Vec<&mut [f32]>, GridMapError> {
        for (i, n) in names.iter().enumerate() {
            if !self.layers.contains_key(*n) {
                return Err(GridMapError::UnknownLayer((*n).to_owned()));
            }
            if names[..i].contains(n) {
                return Err(GridMapError::DuplicateLayer((*n).to_owned()));
            }
        }
        let mut found: Vec<(usize, &mut [f32])> = self
            .layers
            .iter_mut()
            .filter_map(|(name, data)| {
                names
                    .iter()
                    .position(|n| n == name)
                    .map(|i| (i, data.as_mut_slice()))
            })
            .collect();
        found.sort_by_key(|(i, _)| *i);
        Ok(found.into_iter().map(|(_, d)| d).collect())
    }

    pub(crate) fn layers_iter_mut(&mut self) -> impl Iterator<Item = (&String, &mut Vec<f32>)> {
        self.layers.iter_mut()
    }

    /// The value of a cell of a layer: an error for an unknown layer or an index outside.
    pub fn get(&self, layer: &str, index: Index) -> Result<f32, GridMapError> {
        let size = self.size();
        self.layer(layer)?
            .get(index)
            .ok_or(GridMapError::OutOfBounds { index, size })
    }

    pub fn set(&mut self, layer: &str, index: Index, value: f32) -> Result<(), GridMapError> {
        let size = self.size();
        let mut l = self.layer_mut(layer)?;
        *l.get_mut(index)
            .ok_or(GridMapError::OutOfBounds { index, size })? = value;
        Ok(())
    }

    /// The value at a position: `Ok(None)` when the position is outside the map.
    pub fn at_position(
        &self,
        layer: &str,
        position: [f64; 2],
    ) -> Result<Option<f32>, GridMapError> {
        let l = self.layer(layer)?;
        Ok(self.geometry.index_of(position).and_then(|i| l.get(i)))
    }

    /// The layers whose values must all be finite for a cell to be valid.
    pub fn basic_layers(&self) -> &[String] {
        &self.basic_layers
    }

    pub fn set_basic_layers<S: AsRef<str>>(&mut self, names: &[S]) -> Result<(), GridMapError> {
        for n in names {
            if !self.has_layer(n.as_ref()) {
                return Err(GridMapError::UnknownLayer(n.as_ref().to_owned()));
            }
        }
        self.basic_layers = names.iter().map(|n| n.as_ref().to_owned()).collect();
        Ok(())
    }

    /// A cell is valid when every basic layer holds a finite value there; with no basic
    /// layers, every layer must (grid_map instead calls every cell invalid then).
    pub fn is_valid(&self, index: Index) -> bool {
        let Some(offset) = self.geometry.linear(index) else {
            return false;
        };
        if self.basic_layers.is_empty() {
            self.layers.values().all(|d| d[offset].is_finite())
        } else {
            self.basic_layers
                .iter()
                .all(|b| self.layers.get(b).is_some_and(|d| d[offset].is_finite()))
        }
    }

    /// Sets every cell of every layer to NaN.
    pub fn clear_all(&mut self) {
        for d in self.layers.values_mut() {
            d.fill(f32::NAN);
        }
    }

    /// Sets every cell of a region of every layer to NaN.
    pub fn clear_region(&mut self, region: Region) -> Result<(), GridMapError> {
        self.check_region(region)?;
        let nx = self.size().nx;
        let end = region.end();
        for d in self.layers.values_mut() {
            for iy in region.start.iy..end.iy {
                d[iy * nx + region.start.ix..iy * nx + end.ix].fill(f32::NAN);
            }
        }
        Ok(())
    }

    /// An error unless `region` lies inside the map.
    pub(crate) fn check_region(&self, region: Region) -> Result<(), GridMapError> {
        let end = region.end();
        let size = self.size();
        if end.ix > size.nx || end.iy > size.ny {
            return Err(GridMapError::OutOfBounds {
                index: Index::new(end.ix.saturating_sub(1), end.iy.saturating_sub(1)),
                size,
            });
        }
        Ok(())
    }
}
