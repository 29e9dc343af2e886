//! The traversability layer (the paper's Algorithm 1), updated incrementally.
//!
//! Windows of n × n cells sit on a lattice of step s anchored to the world's origin
//! (not to the moving map), so a window keeps its identity while the map follows the
//! robot. Each
//! window caches its latent vector and its nearest learned subcluster. An update
//! re-encodes only windows with a changed cell (found by comparing the input layers
//! with their copy from the previous update, through a summed-area table), and when
//! the model changed it compares cached latents only against the subclusters that are
//! new or moved — except for windows whose nearest subcluster moved or vanished, which
//! are searched in full. Every distance is computed by the same function
//! ([`crate::distance::dist2`]) and the max-merge is order-free, so the result equals
//! a full recompute bit for bit (tested).

use std::collections::{HashMap, HashSet};

use rayon::prelude::*;
use trav_birch::Birch;
use trav_encoder::{Encoder, PATCH_LEN};
use trav_gridmap::{GridMap, GridMapError};

use crate::config::LayerConfig;
use crate::counts::CellCounts;
use crate::distance::Centres;
use crate::kernel::{centre_kernel, score};
use crate::patches::{quantise, InputLayers, INPUTS};

/// Name of the output layer: scores in [0, 1], NaN where the map is unknown or no
/// window could be scored.
pub const TRAVERSABILITY: &str = "traversability";

#[derive(Debug, thiserror::Error)]
pub enum LayerError {
    #[error(transparent)]
    Map(#[from] GridMapError),
    #[error("encoder: {0}")]
    Encoder(#[from] trav_encoder::EncodeError),
    #[error("the encoder makes {encoder}-d vectors, the experience model holds {model}-d ones")]
    Dimension { encoder: usize, model: usize },
    #[error("experience model: {0}")]
    Model(String),
}

/// What an update did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct UpdateStats {
    /// Window positions inside the map.
    pub windows: usize,
    /// Windows (re-)encoded this update.
    pub encoded: usize,
    /// Windows with too many unknown cells to score.
    pub skipped: usize,
    /// Windows searched against every subcluster / only against new or moved ones.
    pub searched_all: usize,
    pub searched_changed: usize,
    /// Subclusters new or moved since the last update.
    pub changed_subclusters: usize,
}

#[derive(Clone, Debug)]
struct Entry {
    /// None: too many unknown cells.
    latent: Option<Box<[f32]>>,
    /// Squared distance to the nearest subcluster (∞ with no model) and its index in
    /// the layer's `centres`.
    dist2: f32,
    nearest: Option<usize>,
    /// Encoded this update: search every subcluster.
    fresh: bool,
}

/// The inputs as they were at the last update, to find changed cells.
#[derive(Clone, Debug)]
struct Snapshot {
    /// Global index of the map's min cell.
    offset: (i64, i64),
    nx: usize,
    ny: usize,
    resolution: f64,
    inputs: Vec<Vec<f32>>,
}

/// Algorithm 1 with its caches.
pub struct TraversabilityLayer {
    config: LayerConfig,
    kernel: Vec<f32>,
    max_unknown_cells: usize,
    previous: Option<Snapshot>,
    windows: HashMap<(i64, i64), Entry>,
    centres: Centres,
}

fn same_bits(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits()
}

impl TraversabilityLayer {
    pub fn new(config: LayerConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(TraversabilityLayer {
            kernel: centre_kernel(config.window, config.kernel_sigma),
            max_unknown_cells: config.max_unknown_cells(),
            config,
            previous: None,
            windows: HashMap::new(),
            centres: Centres::default(),
        })
    }

    pub fn config(&self) -> &LayerConfig {
        &self.config
    }

    /// Forgets every cache (the next update is a full recompute).
    pub fn reset(&mut self) {
        self.previous = None;
        self.windows.clear();
        self.centres = Centres::default();
    }

    /// Updates the layer for `map` (layers r, g, b, elevation) and `model`, and writes
    /// it into the map as [`TRAVERSABILITY`].
    pub fn update(
        &mut self,
        map: &mut GridMap,
        model: &Birch,
        encoder: &dyn Encoder,
    ) -> Result<UpdateStats, LayerError> {
        if model.dim() != encoder.dim() {
            return Err(LayerError::Dimension {
                encoder: encoder.dim(),
                model: model.dim(),
            });
        }
        let out = self.compute(map, model, encoder)?;
        let (stats, layer) = out;
        map.insert_layer(TRAVERSABILITY, layer)?;
        Ok(stats)
    }

    fn compute(
        &mut self,
        map: &GridMap,
        model: &Birch,
        encoder: &dyn Encoder,
    ) -> Result<(UpdateStats, Vec<f32>), LayerError> {
        let g = *map.geometry();
        let (nx, ny, res) = (g.size().nx, g.size().ny, g.resolution());
        if self.previous.as_ref().is_some_and(|p| p.resolution != res) {
            self.reset();
        }
        // The lattice is anchored to the world's origin: any layer, fresh or not, puts
        // its windows on the same cells.
        let offset = (
            (g.origin()[0] / res).round() as i64,
            (g.origin()[1] / res).round() as i64,
        );
        let inputs = InputLayers::of(map)?;
        let current: Vec<&[f32]> = map.layers_data(&INPUTS)?;
        let dirty = self.dirty_counts(&current, offset, nx, ny);

        // The window lattice inside the map.
        let (n, s) = (self.config.window as i64, self.config.step as i64);
        let first = |o: i64| o.div_euclid(s) + i64::from(o.rem_euclid(s) != 0);
        let (wx0, wy0) = (first(offset.0), first(offset.1));
        let (wx1, wy1) = (
            (offset.0 + nx as i64 - n).div_euclid(s),
            (offset.1 + ny as i64 - n).div_euclid(s),
        );
        let mut positions = Vec::new();
        for wy in wy0..=wy1 {
            for wx in wx0..=wx1 {
                positions.push((wx, wy));
            }
        }
        self.windows
            .retain(|&(wx, wy), _| (wx0..=wx1).contains(&wx) && (wy0..=wy1).contains(&wy));

        // Windows to (re-)encode: new ones and ones with a changed cell.
        let local =
            |(wx, wy): (i64, i64)| ((wx * s - offset.0) as usize, (wy * s - offset.1) as usize);
        let mut stats = UpdateStats {
            windows: positions.len(),
            ..UpdateStats::default()
        };
        let todo: Vec<(i64, i64)> = positions
            .iter()
            .copied()
            .filter(|&p| {
                let (ix, iy) = local(p);
                !self.windows.contains_key(&p) || dirty.in_window(ix, iy) > 0
            })
            .collect();
        let unknown = inputs.unknown_counts();
        let max_unknown = self.max_unknown_cells as u32;
        let read: Vec<Option<Vec<f32>>> = todo
            .par_iter()
            .map(|&p| {
                let (ix, iy) = local(p);
                // `read` would count the same cells and refuse: skip the copy.
                if unknown.in_window(ix, iy) > max_unknown {
                    return None;
                }
                let mut patch = vec![0.0f32; PATCH_LEN];
                inputs
                    .read(ix, iy, self.max_unknown_cells, &mut patch)
                    .then_some(patch)
            })
            .collect();
        let mut batch = Vec::new();
        for p in read.iter().flatten() {
            batch.extend_from_slice(p);
        }
        let dim = encoder.dim();
        let mut latents = vec![0.0f32; batch.len() / PATCH_LEN * dim];
        encoder.encode_into(&batch, &mut latents)?;
        let mut next = latents.chunks_exact(dim);
        for (p, patch) in todo.iter().zip(&read) {
            let latent = patch.as_ref().and_then(|_| next.next()).map(Box::from);
            stats.encoded += usize::from(latent.is_some());
            self.windows.insert(
                *p,
                Entry {
                    latent,
                    dist2: f32::INFINITY,
                    nearest: None,
                    fresh: true,
                },
            );
        }
        stats.skipped = self.windows.values().filter(|e| e.latent.is_none()).count();

        // The model: which subclusters are new or moved since the last update.
        let centres = Centres::from_f64(model.dim(), &model.centers());
        let bits = |c: &[f32]| c.iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
        let new_index: HashMap<Vec<u32>, usize> = (0..centres.len())
            .map(|i| (bits(centres.get(i)), i))
            .collect();
        let old_to_new: Vec<Option<usize>> = (0..self.centres.len())
            .map(|i| new_index.get(&bits(self.centres.get(i))).copied())
            .collect();
        let old_set: HashSet<Vec<u32>> = (0..self.centres.len())
            .map(|i| bits(self.centres.get(i)))
            .collect();
        let changed: Vec<usize> = (0..centres.len())
            .filter(|&i| !old_set.contains(&bits(centres.get(i))))
            .collect();
        stats.changed_subclusters = changed.len();
        let (all, partial) = self
            .windows
            .par_iter_mut()
            .map(|(_, e)| {
                let Some(v) = &e.latent else {
                    return (0, 0);
                };
                let kept = e.nearest.and_then(|i| old_to_new.get(i).copied().flatten());
                if e.fresh || (e.nearest.is_some() && kept.is_none()) {
                    let best = centres.nearest_among(v, 0..centres.len());
                    e.dist2 = best.map_or(f32::INFINITY, |b| b.0);
                    e.nearest = best.map(|b| b.1);
                    e.fresh = false;
                    return (1, 0);
                }
                e.nearest = kept;
                if changed.is_empty() {
                    return (0, 0);
                }
                if let Some((d, i)) = centres.nearest_among(v, changed.iter().copied()) {
                    if e.nearest.is_none() || d < e.dist2 {
                        e.dist2 = d;
                        e.nearest = Some(i);
                    }
                }
                (0, 1)
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        stats.searched_all = all;
        stats.searched_changed = partial;
        self.centres = centres;

        // Spread each window's score with the kernel and max-merge (order-free), in
        // bands of rows on all cores: a band takes the windows that overlap it.
        let eps = self.config.epsilon;
        let w = self.config.window;
        let mut scored: Vec<(usize, usize, f32)> = self
            .windows
            .iter()
            .filter(|(_, e)| e.latent.is_some())
            .map(|(&p, e)| {
                let (ix, iy) = local(p);
                (iy, ix, score(e.dist2.sqrt(), eps))
            })
            .collect();
        scored.sort_unstable_by_key(|&(iy, ix, _)| (iy, ix));
        let mut layer = vec![f32::NEG_INFINITY; nx * ny];
        const BAND: usize = 32;
        let kernel = &self.kernel;
        layer
            .par_chunks_mut(BAND * nx)
            .enumerate()
            .for_each(|(b, band)| {
                let (y0, y1) = (b * BAND, (b * BAND + band.len() / nx).min(ny));
                let first = scored.partition_point(|&(iy, _, _)| iy + w <= y0);
                for &(iy, ix, sc) in scored[first..].iter().take_while(|&&(iy, _, _)| iy < y1) {
                    for row in iy.max(y0)..(iy + w).min(y1) {
                        let k = &kernel[(row - iy) * w..(row - iy + 1) * w];
                        let dst = &mut band[(row - y0) * nx + ix..(row - y0) * nx + ix + w];
                        for (d, k) in dst.iter_mut().zip(k) {
                            *d = d.max(sc * k);
                        }
                    }
                }
            });
        let elevation = current[3]; // INPUTS: r, g, b, elevation
        for (v, h) in layer.iter_mut().zip(elevation) {
            if *v == f32::NEG_INFINITY || h.is_nan() {
                *v = f32::NAN;
            }
        }
        self.previous = Some(Snapshot {
            offset,
            nx,
            ny,
            resolution: res,
            inputs: current.iter().map(|l| l.to_vec()).collect(),
        });
        Ok((stats, layer))
    }

    /// A summed-area table ((nx+1) × (ny+1)) of cells whose inputs differ from the
    /// previous update's at the same world cell (cells it did not cover count as
    /// changed).
    fn dirty_counts(
        &self,
        current: &[&[f32]],
        offset: (i64, i64),
        nx: usize,
        ny: usize,
    ) -> CellCounts {
        CellCounts::build(nx, ny, |iy, changed| {
            changed.fill(true);
            let Some(p) = &self.previous else {
                return;
            };
            let py = iy as i64 + offset.1 - p.offset.1;
            if !(0..p.ny as i64).contains(&py) {
                return;
            }
            // The columns both placements share, compared channel by channel.
            let dx = offset.0 - p.offset.0;
            let (lo, hi) = ((-dx).max(0), (p.nx as i64 - dx).min(nx as i64));
            if lo >= hi {
                return;
            }
            let (lo, hi) = (lo as usize, hi as usize);
            changed[lo..hi].fill(false);
            for (c, now) in current.iter().enumerate() {
                let row = &now[iy * nx..(iy + 1) * nx];
                let before = &p.inputs[c][py as usize * p.nx..(py as usize + 1) * p.nx];
                for ix in lo..hi {
                    let was = before[(ix as i64 + dx) as usize];
                    changed[ix] |= !same_bits(quantise(c, row[ix]), quantise(c, was));
                }
            }
        })
    }
}
