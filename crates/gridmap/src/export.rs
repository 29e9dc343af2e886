//! PNG pictures of layers, seen from above: x to the right, y up (image row 0 is the
//! map's max-y row), unknown cells transparent.

use std::path::Path;

use image::{Rgba, RgbaImage};

use crate::error::GridMapError;
use crate::map::GridMap;

/// How values become colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColorMap {
    Gray,
    #[default]
    Viridis,
    Turbo,
    /// Red (0) → yellow → green (1): for traversability.
    RedYellowGreen,
}

impl ColorMap {
    /// The colour of `t` in [0, 1] (clamped).
    pub fn color(&self, t: f32) -> [u8; 3] {
        let t = f64::from(t.clamp(0.0, 1.0));
        let c = match self {
            ColorMap::Gray => {
                let v = (t * 255.0).round() as u8;
                return [v, v, v];
            }
            ColorMap::Viridis => colorous::VIRIDIS.eval_continuous(t),
            ColorMap::Turbo => colorous::TURBO.eval_continuous(t),
            ColorMap::RedYellowGreen => colorous::RED_YELLOW_GREEN.eval_continuous(t),
        };
        [c.r, c.g, c.b]
    }
}

fn save(image: &RgbaImage, path: &Path) -> Result<(), GridMapError> {
    image.save(path).map_err(|source| GridMapError::Image {
        path: path.display().to_string(),
        source,
    })
}

impl GridMap {
    /// A layer as an image: `range` (min, max) maps to the colour map's ends; `None`
    /// uses the layer's finite min and max.
    pub fn layer_image(
        &self,
        layer: &str,
        colormap: ColorMap,
        range: Option<(f32, f32)>,
    ) -> Result<RgbaImage, GridMapError> {
        let l = self.layer(layer)?;
        let (lo, hi) = match range {
            Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo < hi => (lo, hi),
            Some((min, max)) => return Err(GridMapError::InvalidRange { min, max }),
            None => {
                let finite = l.data().iter().copied().filter(|v| v.is_finite());
                let (lo, hi) = finite.fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(v), b.max(v)));
                if lo > hi {
                    (0.0, 1.0)
                } else if lo == hi {
                    (lo - 0.5, hi + 0.5)
                } else {
                    (lo, hi)
                }
            }
        };
        let size = self.size();
        Ok(RgbaImage::from_fn(
            size.nx as u32,
            size.ny as u32,
            |x, y| {
                let row = size.ny - 1 - y as usize;
                let v = l.data()[row * size.nx + x as usize];
                if v.is_finite() {
                    let [r, g, b] = colormap.color((v - lo) / (hi - lo));
                    Rgba([r, g, b, 255])
                } else {
                    Rgba([0, 0, 0, 0])
                }
            },
        ))
    }

    /// Three colour layers (values in [0, 1]) as an image; a cell unknown in any of
    /// them is transparent.
    pub fn color_image(&self, rgb_layers: [&str; 3]) -> Result<RgbaImage, GridMapError> {
        let layers = self.layers_data(&rgb_layers)?;
        let size = self.size();
        Ok(RgbaImage::from_fn(
            size.nx as u32,
            size.ny as u32,
            |x, y| {
                let k = (size.ny - 1 - y as usize) * size.nx + x as usize;
                let v = [layers[0][k], layers[1][k], layers[2][k]];
                if v.iter().all(|c| c.is_finite()) {
                    let q = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
                    Rgba([q(v[0]), q(v[1]), q(v[2]), 255])
                } else {
                    Rgba([0, 0, 0, 0])
                }
            },
        ))
    }

    /// Writes [`layer_image`](Self::layer_image) as a PNG file.
    pub fn save_layer_png(
        &self,
        path: impl AsRef<Path>,
        layer: &str,
        colormap: ColorMap,
        range: Option<(f32, f32)>,
    ) -> Result<(), GridMapError> {
        save(&self.layer_image(layer, colormap, range)?, path.as_ref())
    }

    /// Writes [`color_image`](Self::color_image) as a PNG file.
    pub fn save_color_png(
        &self,
        path: impl AsRef<Path>,
        rgb_layers: [&str; 3],
    ) -> Result<(), GridMapError> {
        save(&self.color_image(rgb_layers)?, path.as_ref())
    }
}
