//! The map's inputs as the encoders see them, and which cells changed since the last
//! update: one pass over the map, on all cores.
//!
//! Each channel is quantised and its gaps filled ([`crate::fill`]); then each row is
//! compared with the previous update's row at the same world cells and flagged
//! unknown where any channel is still NaN; the flags become summed-area tables, so "did a cell of
//! this window change?" and "how many of its cells are unknown?" are O(1).

use rayon::prelude::*;
use trav_encoder::PATCH_CHANNELS;
use trav_gridmap::{GridMap, GridMapError};

use crate::counts::CellCounts;
use crate::fill::fill_layers;
use crate::patches::{quantise, InputLayers, INPUTS};

/// The quantised inputs as they were at an update, to find changed cells at the next.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// Global index of the map's min cell.
    pub offset: (i64, i64),
    pub nx: usize,
    pub ny: usize,
    pub resolution: f64,
    pub inputs: [Vec<f32>; PATCH_CHANNELS],
    /// Per cell, 1 where a channel was NaN before the fill: a cell that becomes
    /// observed with the very value the fill had given it still changes its windows'
    /// count of observed cells.
    pub unobserved: Vec<u8>,
}

/// What one pass over the map found.
pub struct Changes {
    pub inputs: InputLayers<'static>,
    /// Cells whose quantised inputs differ from the previous snapshot's at the same
    /// world cell (cells it did not cover count as changed).
    pub changed: CellCounts,
    /// Cells with a NaN channel after the fill.
    pub unknown: CellCounts,
    /// Cells with a NaN channel before the fill (not observed by every sensor).
    pub unobserved: CellCounts,
    /// The same, cell by cell, for the next update's snapshot.
    pub unobserved_flags: Vec<u8>,
}

/// Rows handed to a task at a time.
const ROWS: usize = 8;

/// Quantises `map`'s input layers (into `reuse`'s buffers when given: no page faults
/// on every update), fills their gaps up to `fill_reach` cells ([`crate::fill`]) and
/// compares them with `previous`, placed at `offset`.
pub fn read_changes(
    map: &GridMap,
    offset: (i64, i64),
    previous: Option<&Snapshot>,
    reuse: Option<[Vec<f32>; PATCH_CHANNELS]>,
    fill_reach: usize,
) -> Result<Changes, GridMapError> {
    let (nx, ny) = (map.size().nx, map.size().ny);
    let src = map.layers_data(&INPUTS)?;
    let mut out = reuse.unwrap_or_default();
    for dst in &mut out {
        dst.resize(nx * ny, 0.0);
    }
    let chunk = (ROWS * nx).max(1);
    let mut unobserved = vec![0u8; nx * ny];
    unobserved
        .par_chunks_mut(chunk)
        .enumerate()
        .for_each(|(k, flags)| {
            let cells = k * chunk..k * chunk + flags.len();
            for (j, f) in flags.iter_mut().enumerate() {
                let i = cells.start + j;
                *f = u8::from(src.iter().any(|layer| layer[i].is_nan()));
            }
        });
    out.par_iter_mut().enumerate().for_each(|(c, dst)| {
        dst.par_chunks_mut(chunk)
            .zip(src[c].par_chunks(chunk))
            .for_each(|(d, s)| {
                for (d, &v) in d.iter_mut().zip(s) {
                    *d = quantise(c, v);
                }
            });
    });
    fill_layers(&mut out.each_mut().map(|l| &mut l[..]), nx, fill_reach);
    let mut changed = vec![0u8; nx * ny];
    let mut unknown = vec![0u8; nx * ny];
    (changed.par_chunks_mut(chunk), unknown.par_chunks_mut(chunk))
        .into_par_iter()
        .enumerate()
        .for_each(|(k, (changed, unknown))| {
            for r in 0..changed.len() / nx {
                let iy = k * ROWS + r;
                let cells = iy * nx..(iy + 1) * nx;
                let rows = out.each_ref().map(|d| &d[cells.clone()]);
                let local = r * nx..(r + 1) * nx;
                for (ix, u) in unknown[local.clone()].iter_mut().enumerate() {
                    *u = u8::from(rows.iter().any(|row| row[ix].is_nan()));
                }
                let flags = &unobserved[cells.clone()];
                flag_changed(&rows, flags, iy, offset, previous, &mut changed[local]);
            }
        });
    Ok(Changes {
        inputs: InputLayers::from_quantised(out, nx),
        changed: CellCounts::from_flags(nx, ny, &changed),
        unknown: CellCounts::from_flags(nx, ny, &unknown),
        unobserved: CellCounts::from_flags(nx, ny, &unobserved),
        unobserved_flags: unobserved,
    })
}

/// Flags the cells of row `iy` (channels `rows`) that differ, bit for bit, from
/// `previous` at the same world cell, or that it did not cover.
fn flag_changed(
    rows: &[&[f32]; PATCH_CHANNELS],
    unobserved: &[u8],
    iy: usize,
    offset: (i64, i64),
    previous: Option<&Snapshot>,
    changed: &mut [u8],
) {
    changed.fill(1);
    let Some(p) = previous else {
        return;
    };
    let py = iy as i64 + offset.1 - p.offset.1;
    if !(0..p.ny as i64).contains(&py) {
        return;
    }
    // The columns both placements share.
    let nx = changed.len() as i64;
    let dx = offset.0 - p.offset.0;
    let (lo, hi) = ((-dx).max(0), (p.nx as i64 - dx).min(nx));
    if lo >= hi {
        return;
    }
    let (lo, hi) = (lo as usize, hi as usize);
    let start = py as usize * p.nx;
    let shared = &mut changed[lo..hi];
    shared.fill(0);
    for (row, before) in rows.iter().zip(&p.inputs) {
        let was = &before[(start as i64 + lo as i64 + dx) as usize..][..hi - lo];
        for ((f, now), was) in shared.iter_mut().zip(&row[lo..hi]).zip(was) {
            *f |= u8::from(now.to_bits() != was.to_bits());
        }
    }
    let was = &p.unobserved[(start as i64 + lo as i64 + dx) as usize..][..hi - lo];
    for ((f, now), was) in shared.iter_mut().zip(&unobserved[lo..hi]).zip(was) {
        *f |= u8::from(now != was);
    }
}
