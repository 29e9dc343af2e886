//! The paper's figure for one scenario: ground truth | geometric | hand-crafted | VAE,
//! side by side, as traversable (green) / not (red) / not scored (grey) maps with the
//! camera colour of the fused map first, for orientation.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use trav_eval::GroundTruth;
use trav_gridmap::GridMap;
use trav_mapping::elevation::{BLUE, GREEN, RED};

const TRAVERSABLE: [u8; 3] = [46, 160, 67];
const NOT: [u8; 3] = [200, 48, 40];
const UNSCORED: [u8; 3] = [225, 225, 225];
const GAP: u32 = 8;

/// One panel: cells of `map`'s geometry coloured by `colour(i)` (row-major index),
/// north up.
fn panel(map: &GridMap, colour: impl Fn(usize) -> [u8; 3]) -> RgbImage {
    let size = map.size();
    RgbImage::from_fn(size.nx as u32, size.ny as u32, |x, y| {
        let iy = size.ny - 1 - y as usize;
        Rgb(colour(iy * size.nx + x as usize))
    })
}

/// Truth (at the end's driven set) and predictions over `coverage`, plus the colour.
pub fn scenario_figure(
    path: &Path,
    map: &GridMap,
    truth: &GroundTruth,
    coverage: &[f32],
    predictions: &[(&str, &[f32])],
    tau: f32,
) -> Result<()> {
    let driven = truth.timeline.changes.last().map_or(0, |c| c.1);
    let geometry = *map.geometry();
    let pillars = &truth.pillars;
    let truth_of = |i: usize| -> Option<bool> {
        let index = geometry.index_of_linear(i)?;
        pillars.label(pillars.cell_at(geometry.cell_center(index))?, driven)
    };
    let mut panels = Vec::new();
    let rgb = map.layers_data(&[RED, GREEN, BLUE])?;
    panels.push(panel(map, |i| {
        let c = [rgb[0][i], rgb[1][i], rgb[2][i]];
        if c[0].is_nan() {
            UNSCORED
        } else {
            c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        }
    }));
    panels.push(panel(map, |i| match truth_of(i) {
        _ if coverage[i].is_nan() => UNSCORED,
        Some(true) => TRAVERSABLE,
        Some(false) => NOT,
        None => UNSCORED,
    }));
    for (_, values) in predictions {
        panels.push(panel(map, |i| {
            if coverage[i].is_nan() || truth_of(i).is_none() {
                UNSCORED
            } else if values[i] >= tau {
                TRAVERSABLE
            } else {
                NOT
            }
        }));
    }
    let (w, h) = (panels[0].width(), panels[0].height());
    let n = panels.len() as u32;
    let mut out = RgbImage::from_pixel(n * w + (n - 1) * GAP, h, Rgb([255, 255, 255]));
    for (k, p) in panels.iter().enumerate() {
        image::imageops::replace(&mut out, p, (k as u32 * (w + GAP)) as i64, 0);
    }
    out.save(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
