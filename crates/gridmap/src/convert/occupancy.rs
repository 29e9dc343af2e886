use super::{f32_to_f64_decimal, Pose};
use crate::error::GridMapError;
use crate::geometry::{GridGeometry, Size};
use crate::map::GridMap;

/// The fields of `nav_msgs/OccupancyGrid` (header, info, data).
///
/// `data` is row-major starting at `origin` (the map's min corner): `data[0]` is the
/// cell at min x, min y; x runs along a row (`width` cells), y across rows (`height`).
/// Values are 0–100 (occupancy probability in percent), −1 unknown.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGridData {
    pub frame_id: String,
    pub stamp_ns: u64,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
    pub data: Vec<i8>,
}

fn check_range(min: f32, max: f32) -> Result<(), GridMapError> {
    if min.is_finite() && max.is_finite() && min < max {
        Ok(())
    } else {
        Err(GridMapError::InvalidRange { min, max })
    }
}

impl GridMap {
    /// `layer` mapped linearly onto 0–100: `value_min` → 0, `value_max` → 100, values
    /// beyond clamped, NaN → −1 — grid_map's `toOccupancyGrid`, with the origin at the
    /// min corner and rows in increasing y as Nav2 expects.
    ///
    /// For layers where large means free (traversability), use
    /// [`to_occupancy_grid_inverted`](Self::to_occupancy_grid_inverted).
    pub fn to_occupancy_grid(
        &self,
        layer: &str,
        value_min: f32,
        value_max: f32,
    ) -> Result<OccupancyGridData, GridMapError> {
        self.occupancy(layer, value_min, value_max, false)
    }

    /// As [`to_occupancy_grid`](Self::to_occupancy_grid) but `value_min` → 100 and
    /// `value_max` → 0: for layers where large means free (traversability).
    pub fn to_occupancy_grid_inverted(
        &self,
        layer: &str,
        value_min: f32,
        value_max: f32,
    ) -> Result<OccupancyGridData, GridMapError> {
        self.occupancy(layer, value_min, value_max, true)
    }

    fn occupancy(
        &self,
        layer: &str,
        value_min: f32,
        value_max: f32,
        inverted: bool,
    ) -> Result<OccupancyGridData, GridMapError> {
        check_range(value_min, value_max)?;
        let values = self.layer(layer)?.data();
        let span = value_max - value_min;
        let data = values
            .iter()
            .map(|&v| {
                if v.is_nan() {
                    return -1;
                }
                let t = ((v - value_min) / span).clamp(0.0, 1.0);
                let t = if inverted { 1.0 - t } else { t };
                (t * 100.0).round() as i8
            })
            .collect();
        let g = self.geometry();
        let origin = g.origin();
        Ok(OccupancyGridData {
            frame_id: self.frame_id().to_owned(),
            stamp_ns: self.timestamp_ns(),
            resolution: g.resolution() as f32,
            width: g.size().nx as u32,
            height: g.size().ny as u32,
            origin: Pose::from_position([origin[0], origin[1], 0.0]),
            data,
        })
    }

    /// A one-layer map from an OccupancyGrid: 0–100 mapped linearly back onto
    /// `value_min`–`value_max`, −1 → NaN. Rotated origins and values outside −1…100 are
    /// errors.
    pub fn from_occupancy_grid(
        msg: &OccupancyGridData,
        layer: &str,
        value_min: f32,
        value_max: f32,
    ) -> Result<GridMap, GridMapError> {
        let bad = |reason: String| GridMapError::InvalidMessage {
            kind: "nav_msgs/OccupancyGrid",
            reason,
        };
        check_range(value_min, value_max)?;
        let cells = msg.width as usize * msg.height as usize;
        if msg.data.len() != cells {
            return Err(bad(format!(
                "data has {} values, width × height = {} × {} = {cells}",
                msg.data.len(),
                msg.width,
                msg.height
            )));
        }
        if !msg.origin.is_axis_aligned() {
            return Err(bad(format!(
                "origin orientation {:?} is rotated; only axis-aligned grids are supported",
                msg.origin.orientation
            )));
        }
        let geometry = GridGeometry::new(
            f32_to_f64_decimal(msg.resolution),
            Size::new(msg.width as usize, msg.height as usize),
            [msg.origin.position[0], msg.origin.position[1]],
        )
        .map_err(|e| bad(e.to_string()))?;
        let span = value_max - value_min;
        let mut values = Vec::with_capacity(cells);
        for (i, &v) in msg.data.iter().enumerate() {
            values.push(match v {
                -1 => f32::NAN,
                0..=100 => value_min + span * f32::from(v) / 100.0,
                _ => return Err(bad(format!("data[{i}] = {v} is outside −1…100"))),
            });
        }
        let mut map = GridMap::new(geometry, msg.frame_id.clone());
        map.set_timestamp_ns(msg.stamp_ns);
        map.insert_layer(layer, values)?;
        Ok(map)
    }
}
