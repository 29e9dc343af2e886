//! Moving the map with the robot.
//!
//! grid_map keeps a circular buffer and a start index so that a move copies nothing;
//! every consumer then has to unwrap that start index, and getting it wrong is its
//! users' most common bug. Here the data stays plain row-major and a move shifts it
//! in place with `copy_within` (one pass over memory, ~1 ms for a 1000×1000 layer),
//! so every index means the same thing at every moment.

use crate::map::GridMap;

/// What a move did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MoveResult {
    /// Whole cells the map moved along x and y (positive = towards +x / +y).
    pub shift: (i64, i64),
}

impl GridMap {
    /// Moves the map so that its centre is as close to `center` as whole-cell steps
    /// allow. Cells seen from both placements keep their data; the rest become NaN.
    /// Non-finite positions leave the map unchanged and report a zero shift.
    pub fn move_to(&mut self, center: [f64; 2]) -> MoveResult {
        if !(center[0].is_finite() && center[1].is_finite()) {
            return MoveResult { shift: (0, 0) };
        }
        let shift = self
            .geometry()
            .cells_between(self.geometry().center(), center);
        self.shift_by(shift.0, shift.1);
        MoveResult { shift }
    }

    /// Moves the map by whole cells: the cell that was at index `(ix + dx, iy + dy)`
    /// is at `(ix, iy)` afterwards, at the same position in the frame.
    pub fn shift_by(&mut self, dx: i64, dy: i64) {
        if dx == 0 && dy == 0 {
            return;
        }
        let size = self.size();
        let geometry = self.geometry().shifted(dx, dy);
        self.set_geometry_keep_data(geometry);
        let (nx, ny) = (size.nx as i64, size.ny as i64);
        let overlap_x = (nx - dx.abs()).max(0);
        let overlap_y = (ny - dy.abs()).max(0);
        for (_, data) in self.layers_iter_mut() {
            if overlap_x == 0 || overlap_y == 0 {
                data.fill(f32::NAN);
                continue;
            }
            let (src_x, dst_x) = (dx.max(0), (-dx).max(0));
            // Destination row iy takes source row iy + dy. Walking away from the source
            // side means no source row is overwritten before it is read.
            let rows: Box<dyn Iterator<Item = i64>> = if dy >= 0 {
                Box::new(0..ny)
            } else {
                Box::new((0..ny).rev())
            };
            for iy in rows {
                let row = (iy * nx) as usize;
                let src_y = iy + dy;
                if (0..ny).contains(&src_y) {
                    let src = (src_y * nx + src_x) as usize;
                    let dst = row + dst_x as usize;
                    data.copy_within(src..src + overlap_x as usize, dst);
                    data[row..dst].fill(f32::NAN);
                    data[dst + overlap_x as usize..row + nx as usize].fill(f32::NAN);
                } else {
                    data[row..row + nx as usize].fill(f32::NAN);
                }
            }
        }
    }
}
