use super::Pose;
use crate::error::GridMapError;
use crate::geometry::{GridGeometry, Size};
use crate::map::GridMap;

/// `std_msgs/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MultiArrayDim {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/Float32MultiArray`.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiArrayData {
    pub dims: Vec<MultiArrayDim>,
    pub data_offset: u32,
    pub data: Vec<f32>,
}

/// The fields of `grid_map_msgs/GridMap` (ROS 2: header, info, layers, basic_layers,
/// data, outer_start_index, inner_start_index).
///
/// grid_map stores a layer as an Eigen matrix whose row index `i` runs along **−x**
/// from the max-x edge and whose column index `j` runs along **−y** from the max-y
/// edge; the message holds it column-major (`dims[0]` = `column_index`, size = cells
/// along y; `dims[1]` = `row_index`, size = cells along x). `pose` is the map centre.
/// The start indices rotate a circular buffer; this crate writes 0 and reads any.
#[derive(Debug, Clone, PartialEq)]
pub struct GridMapMsgData {
    pub frame_id: String,
    pub stamp_ns: u64,
    pub resolution: f64,
    pub length_x: f64,
    pub length_y: f64,
    pub pose: Pose,
    pub layers: Vec<String>,
    pub basic_layers: Vec<String>,
    pub data: Vec<MultiArrayData>,
    pub outer_start_index: u16,
    pub inner_start_index: u16,
}

const COLUMN_INDEX: &str = "column_index";
const ROW_INDEX: &str = "row_index";

impl GridMap {
    /// The map as a `grid_map_msgs/GridMap` (all layers when `layers` is `None`).
    pub fn to_grid_map_msg(&self, layers: Option<&[&str]>) -> Result<GridMapMsgData, GridMapError> {
        let names: Vec<String> = match layers {
            Some(names) => names.iter().map(|s| (*s).to_owned()).collect(),
            None => self.layer_names().map(str::to_owned).collect(),
        };
        let Size { nx, ny } = self.size();
        let mut data = Vec::with_capacity(names.len());
        for name in &names {
            let layer = self.layer(name)?.data();
            let mut column_major = Vec::with_capacity(nx * ny);
            // Column j (constant y, from max y down), element i (from max x down).
            for j in 0..ny {
                let row = &layer[(ny - 1 - j) * nx..(ny - j) * nx];
                column_major.extend(row.iter().rev());
            }
            data.push(MultiArrayData {
                dims: vec![
                    MultiArrayDim {
                        label: COLUMN_INDEX.into(),
                        size: ny as u32,
                        stride: (nx * ny) as u32,
                    },
                    MultiArrayDim {
                        label: ROW_INDEX.into(),
                        size: nx as u32,
                        stride: nx as u32,
                    },
                ],
                data_offset: 0,
                data: column_major,
            });
        }
        let g = self.geometry();
        let center = g.center();
        let length = g.length();
        Ok(GridMapMsgData {
            frame_id: self.frame_id().to_owned(),
            stamp_ns: self.timestamp_ns(),
            resolution: g.resolution(),
            length_x: length[0],
            length_y: length[1],
            pose: Pose::from_position([center[0], center[1], 0.0]),
            basic_layers: self
                .basic_layers()
                .iter()
                .filter(|b| names.contains(b))
                .cloned()
                .collect(),
            layers: names,
            data,
            outer_start_index: 0,
            inner_start_index: 0,
        })
    }

    /// A map from a `grid_map_msgs/GridMap`, in either storage order and with any start
    /// indices. Inconsistent sizes, labels or lengths are errors naming the field.
    pub fn from_grid_map_msg(msg: &GridMapMsgData) -> Result<GridMap, GridMapError> {
        let bad = |reason: String| GridMapError::InvalidMessage {
            kind: "grid_map_msgs/GridMap",
            reason,
        };
        if !msg.pose.is_axis_aligned() {
            return Err(bad(format!(
                "info.pose orientation {:?} is rotated; grid maps are axis-aligned in their frame",
                msg.pose.orientation
            )));
        }
        let geometry = GridGeometry::from_center(
            [msg.pose.position[0], msg.pose.position[1]],
            [msg.length_x, msg.length_y],
            msg.resolution,
        )
        .map_err(|e| bad(format!("info: {e}")))?;
        let Size { nx, ny } = geometry.size();
        if msg.layers.len() != msg.data.len() {
            return Err(bad(format!(
                "{} layer names but {} data arrays",
                msg.layers.len(),
                msg.data.len()
            )));
        }
        let (outer, inner) = (
            msg.outer_start_index as usize,
            msg.inner_start_index as usize,
        );
        if outer >= nx || inner >= ny {
            return Err(bad(format!(
                "start index ({outer}, {inner}) is outside the {nx}×{ny} buffer"
            )));
        }
        let mut map = GridMap::new(geometry, msg.frame_id.clone());
        map.set_timestamp_ns(msg.stamp_ns);
        for (name, array) in msg.layers.iter().zip(&msg.data) {
            let column_major = match array.dims.as_slice() {
                [d0, d1] if d0.label == COLUMN_INDEX && d1.label == ROW_INDEX => true,
                [d0, d1] if d0.label == ROW_INDEX && d1.label == COLUMN_INDEX => false,
                _ => {
                    return Err(bad(format!(
                    "layer `{name}`: layout must have two dims labelled {COLUMN_INDEX}/{ROW_INDEX}"
                )))
                }
            };
            let (cols, rows) = if column_major {
                (array.dims[0].size as usize, array.dims[1].size as usize)
            } else {
                (array.dims[1].size as usize, array.dims[0].size as usize)
            };
            if rows != nx || cols != ny {
                return Err(bad(format!(
                    "layer `{name}`: layout is {rows}×{cols}, info gives {nx}×{ny}"
                )));
            }
            let offset = array.data_offset as usize;
            if array.data.len() < offset || array.data.len() - offset != nx * ny {
                return Err(bad(format!(
                    "layer `{name}`: {} values after offset {offset}, need {}",
                    array.data.len().saturating_sub(offset),
                    nx * ny
                )));
            }
            let buffer = &array.data[offset..];
            let mut values = vec![f32::NAN; nx * ny];
            for iy in 0..ny {
                for ix in 0..nx {
                    let i = (nx - 1 - ix + outer) % nx;
                    let j = (ny - 1 - iy + inner) % ny;
                    let k = if column_major { i + j * nx } else { i * ny + j };
                    values[iy * nx + ix] = buffer[k];
                }
            }
            map.insert_layer(name.clone(), values)?;
        }
        let unknown: Vec<&String> = msg
            .basic_layers
            .iter()
            .filter(|b| !msg.layers.contains(b))
            .collect();
        if !unknown.is_empty() {
            return Err(bad(format!(
                "basic layers {unknown:?} are not among the layers"
            )));
        }
        map.set_basic_layers(&msg.basic_layers)?;
        Ok(map)
    }
}
