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
//! ([`trav_birch::search::dist2`]) and the max-merge is order-free (and redone only in
//! the tiles a changed window covers, [`crate::merge`]), so the result equals a full
//! recompute bit for bit (tested).

use std::collections::{HashMap, HashSet};

use rayon::prelude::*;
use trav_birch::Birch;
use trav_encoder::{Encoder, PATCH_CHANNELS, PATCH_LEN};
use trav_gridmap::{GridMap, GridMapError};
use trav_mapping::elevation::ELEVATION;

use crate::changes::{read_changes, Changes, Snapshot};
use crate::config::LayerConfig;
use crate::kernel::{centre_kernel, score};
use crate::lattice::{Lattice, State, Window};
use crate::merge::{DirtyTiles, MergedLayer, Placement};
use crate::patches::InputLayers;
use crate::reuse::same_codes;
use trav_birch::search::Centres;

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
    /// Windows with changed cells that kept their latent: the encoder's input codes
    /// were unchanged ([`crate::reuse`]).
    pub reused: usize,
    /// Windows with too many unknown cells to score.
    pub skipped: usize,
    /// Windows searched against every subcluster / only against new or moved ones.
    pub searched_all: usize,
    pub searched_changed: usize,
    /// Subclusters new or moved since the last update.
    pub changed_subclusters: usize,
}

/// Windows read and encoded per task: each task reads its windows into a buffer of its
/// thread (256 KiB, warm in L2) and encodes them at once.
const TASK: usize = 64;

thread_local! {
    static PATCHES: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Algorithm 1 with its caches.
pub struct TraversabilityLayer {
    config: LayerConfig,
    kernel: Vec<f32>,
    max_unknown_cells: usize,
    previous: Option<Snapshot>,
    windows: Lattice,
    centres: Centres,
    merged: MergedLayer,
    /// The previous snapshot's buffers, reused (no page faults on every update).
    spare: Option<[Vec<f32>; PATCH_CHANNELS]>,
}

impl TraversabilityLayer {
    pub fn new(config: LayerConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(TraversabilityLayer {
            kernel: centre_kernel(config.window, config.kernel_sigma),
            max_unknown_cells: config.max_unknown_cells(),
            config,
            previous: None,
            windows: Lattice::default(),
            centres: Centres::default(),
            merged: MergedLayer::default(),
            spare: None,
        })
    }

    pub fn config(&self) -> &LayerConfig {
        &self.config
    }

    /// Forgets every cache (the next update is a full recompute).
    pub fn reset(&mut self) {
        self.previous = None;
        self.windows = Lattice::default();
        self.centres = Centres::default();
        self.merged.reset();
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
        // An update that fails half-way has moved some caches and not others (the
        // merge's placement, not the tiles it had to redo): start afresh next time.
        let (stats, layer) = self
            .compute(map, model, encoder)
            .inspect_err(|_| self.reset())?;
        map.insert_layer(TRAVERSABILITY, layer)?;
        Ok(stats)
    }

    /// One update in its phases: read what changed, place the window lattice, pick the
    /// windows to encode (keeping latents whose inputs did not change), follow the
    /// model's changes, encode and search, merge the scores, write observed cells.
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
        let changes = read_changes(
            map,
            offset,
            self.previous.as_ref(),
            self.spare.take(),
            self.config.fill_reach,
        )?;
        let mut tiles = self.place_windows(offset, nx, ny, encoder.dim());
        let at = Local {
            offset,
            step: self.config.step as i64,
        };
        let mut stats = UpdateStats {
            windows: self.windows.len(),
            ..UpdateStats::default()
        };
        let (mut todo, had_latent) = self.windows_to_encode(&changes, at);
        let reading = Reading {
            inputs: &changes.inputs,
            at,
            max_unknown_cells: self.max_unknown_cells,
        };
        let centres = model.centres().clone();
        if let Some(p) = self.previous.as_ref().filter(|_| !had_latent.is_empty()) {
            let reuse = Reuse {
                before: InputLayers::view(&p.inputs, p.nx),
                shift: (offset.0 - p.offset.0, offset.1 - p.offset.1),
            };
            stats.reused = keep_unchanged(
                &mut self.windows,
                reading,
                &reuse,
                encoder,
                &centres,
                &had_latent,
                &mut todo,
            );
        }
        let (old_to_new, changed) = model_changes(&self.centres, &centres);
        stats.changed_subclusters = changed.len();
        stats.encoded = encode_and_search(&mut self.windows, &todo, reading, encoder, &centres)?;
        stats.skipped = self
            .windows
            .windows
            .iter()
            .filter(|w| !w.has_latent())
            .count();
        (stats.searched_all, stats.searched_changed) =
            follow_model(&mut self.windows, &centres, &old_to_new, &changed);
        let eps = self.config.epsilon.unwrap_or_else(|| encoder.epsilon());
        merge_scores(&mut self.windows, &mut tiles, eps);
        self.centres = centres;
        self.merged.recompute(&tiles, &self.windows, &self.kernel);
        let layer = on_observed_cells(self.merged.values(), map.layer(ELEVATION)?.data());
        let previous = self.previous.replace(Snapshot {
            offset,
            nx,
            ny,
            resolution: res,
            inputs: changes.inputs.into_buffers(),
            unobserved: changes.unobserved_flags,
        });
        self.spare = previous.map(|p| p.inputs);
        Ok((stats, layer))
    }

    /// Moves the window lattice onto the map's extent (windows that stay keep their
    /// caches) and the merge's placement with it; returns the tiles to redo.
    fn place_windows(
        &mut self,
        offset: (i64, i64),
        nx: usize,
        ny: usize,
        dim: usize,
    ) -> DirtyTiles {
        let (n, s) = (self.config.window as i64, self.config.step as i64);
        let first = |o: i64| o.div_euclid(s) + i64::from(o.rem_euclid(s) != 0);
        let (wx0, wy0) = (first(offset.0), first(offset.1));
        let (wx1, wy1) = (
            (offset.0 + nx as i64 - n).div_euclid(s),
            (offset.1 + ny as i64 - n).div_euclid(s),
        );
        let before = std::mem::take(&mut self.windows);
        if before.dim != dim && !before.is_empty() {
            // Every window starts afresh: no merged value stands.
            self.merged.reset();
        }
        let mut tiles = self.merged.follow(Placement {
            offset,
            nx,
            ny,
            window: n as usize,
            step: s as usize,
        });
        let old = before.bounds();
        self.windows = before.moved_to(wx0, wy0, wx1, wy1, dim);
        tiles.mark_left(old, self.windows.bounds());
        tiles
    }

    /// The windows to (re-)encode, new ones and ones with a changed cell, in lattice
    /// order, and of those the ones that had a latent (candidates to keep it). Windows
    /// with too many unknown or unobserved cells are refused here.
    fn windows_to_encode(&mut self, changes: &Changes, at: Local) -> (Vec<usize>, Vec<usize>) {
        let max_unknown = self.max_unknown_cells as u32;
        let max_unobserved = self.config.max_unobserved_cells() as u32;
        let lat = &mut self.windows;
        let (mut todo, mut had_latent) = (Vec::new(), Vec::new());
        for i in 0..lat.len() {
            let (ix, iy) = at.cell(lat.position(i));
            if lat.windows[i].state == State::New || changes.changed.in_window(ix, iy) > 0 {
                let had = lat.windows[i].has_latent();
                lat.windows[i] = Window::NEW;
                // `read` would count the same unknown cells and refuse: not copied.
                if changes.unknown.in_window(ix, iy) > max_unknown
                    || changes.unobserved.in_window(ix, iy) > max_unobserved
                {
                    lat.windows[i].state = State::Refused;
                } else {
                    if had {
                        had_latent.push(i);
                    }
                    todo.push(i);
                }
            }
        }
        (todo, had_latent)
    }
}

/// Where lattice windows lie in the map: window `(wx, wy)`'s min cell.
#[derive(Clone, Copy)]
struct Local {
    offset: (i64, i64),
    step: i64,
}

impl Local {
    fn cell(self, (wx, wy): (i64, i64)) -> (usize, usize) {
        (
            (wx * self.step - self.offset.0) as usize,
            (wy * self.step - self.offset.1) as usize,
        )
    }
}

/// How windows are read from this update's inputs.
#[derive(Clone, Copy)]
struct Reading<'a> {
    inputs: &'a InputLayers<'static>,
    at: Local,
    max_unknown_cells: usize,
}

/// The previous update's inputs, against which a window's codes are compared.
struct Reuse<'a> {
    before: InputLayers<'a>,
    shift: (i64, i64),
}

/// Changed windows whose encoder input codes did not change keep their latent
/// (searched against every subcluster, as an encoded one is) and leave `todo`;
/// returns how many.
fn keep_unchanged(
    lat: &mut Lattice,
    reading: Reading<'_>,
    reuse: &Reuse<'_>,
    encoder: &dyn Encoder,
    centres: &Centres,
    had_latent: &[usize],
    todo: &mut Vec<usize>,
) -> usize {
    let cells: Vec<(usize, usize)> = had_latent
        .iter()
        .map(|&i| reading.at.cell(lat.position(i)))
        .collect();
    let same = same_codes(
        encoder,
        reading.inputs,
        &reuse.before,
        reuse.shift,
        reading.max_unknown_cells,
        &cells,
    );
    let kept: Vec<usize> = had_latent
        .iter()
        .zip(&same)
        .filter(|(_, &same)| same)
        .map(|(&i, _)| i)
        .collect();
    let lat_ref = &*lat;
    let found: Vec<Option<(f32, usize)>> = kept
        .par_iter()
        .map(|&i| centres.nearest(lat_ref.latent(i)))
        .collect();
    for (&i, best) in kept.iter().zip(found) {
        let e = &mut lat.windows[i];
        e.state = State::Fresh;
        e.dist2 = best.map_or(f32::INFINITY, |b| b.0);
        e.nearest = best.map(|b| b.1 as u32);
    }
    // `todo` and `kept` are both in lattice order.
    let mut it = kept.iter().peekable();
    todo.retain(|i| it.next_if_eq(&i).is_none());
    kept.len()
}

/// Which subclusters are new or moved since the last update: for each old centre its
/// index now (`None`: gone or moved), and the indices of the new or moved ones.
fn model_changes(before: &Centres, now: &Centres) -> (Vec<Option<usize>>, Vec<usize>) {
    let bits = |c: &[f32]| c.iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
    let new_index: HashMap<Vec<u32>, usize> =
        (0..now.len()).map(|i| (bits(now.get(i)), i)).collect();
    let old_to_new = (0..before.len())
        .map(|i| new_index.get(&bits(before.get(i))).copied())
        .collect();
    let old_set: HashSet<Vec<u32>> = (0..before.len()).map(|i| bits(before.get(i))).collect();
    let changed = (0..now.len())
        .filter(|&i| !old_set.contains(&bits(now.get(i))))
        .collect();
    (old_to_new, changed)
}

/// Reads, encodes and searches the windows of `todo`, a task of windows at a time in
/// a scratch of its own (the latents are searched while they are in cache); returns
/// how many were encoded.
fn encode_and_search(
    lat: &mut Lattice,
    todo: &[usize],
    reading: Reading<'_>,
    encoder: &dyn Encoder,
    centres: &Centres,
) -> Result<usize, LayerError> {
    let Reading {
        inputs,
        at,
        max_unknown_cells,
    } = reading;
    let dim = encoder.dim();
    let lat_ref = &*lat;
    // Per task: the windows read (with their nearest subcluster), their latents.
    type Nearest = Option<Option<(f32, usize)>>;
    type Encoded = Result<(Vec<Nearest>, Vec<f32>), trav_encoder::EncodeError>;
    let encoded: Vec<Encoded> = todo
        .par_chunks(TASK)
        .map(|task| {
            PATCHES.with_borrow_mut(|patches| {
                patches.resize(task.len() * PATCH_LEN, 0.0);
                let mut ok = Vec::with_capacity(task.len());
                for (&i, patch) in task.iter().zip(patches.chunks_exact_mut(PATCH_LEN)) {
                    let (ix, iy) = at.cell(lat_ref.position(i));
                    let read = inputs.read(ix, iy, max_unknown_cells, patch);
                    if !read {
                        patch.fill(f32::NAN);
                    }
                    ok.push(read);
                }
                let mut latents = vec![0.0f32; task.len() * dim];
                encoder.encode_into(patches, &mut latents)?;
                let found = ok
                    .iter()
                    .zip(latents.chunks_exact(dim))
                    .map(|(&ok, v)| ok.then(|| centres.nearest(v)))
                    .collect();
                Ok((found, latents))
            })
        })
        .collect();
    let mut count = 0;
    for (task, result) in todo.chunks(TASK).zip(encoded) {
        let (found, latents) = result?;
        for ((&i, found), latent) in task.iter().zip(found).zip(latents.chunks_exact(dim)) {
            let e = &mut lat.windows[i];
            match found {
                Some(best) => {
                    e.state = State::Fresh;
                    e.dist2 = best.map_or(f32::INFINITY, |b| b.0);
                    e.nearest = best.map(|b| b.1 as u32);
                    lat.latents[i * dim..(i + 1) * dim].copy_from_slice(latent);
                    count += 1;
                }
                None => e.state = State::Refused,
            }
        }
    }
    Ok(count)
}

/// Brings every cached window up to date with the model: fresh ones were searched in
/// full already; one whose nearest subcluster moved or vanished is searched in full;
/// the others against the new or moved subclusters only. Returns how many were
/// searched in full and in part.
fn follow_model(
    lat: &mut Lattice,
    centres: &Centres,
    old_to_new: &[Option<usize>],
    changed: &[usize],
) -> (usize, usize) {
    let dim = lat.dim;
    lat.windows
        .par_iter_mut()
        .zip(lat.latents.par_chunks(dim.max(1)))
        .map(|(e, v)| {
            if !e.has_latent() {
                return (0, 0);
            }
            if e.state == State::Fresh {
                e.state = State::Searched;
                return (1, 0);
            }
            let kept = e
                .nearest
                .and_then(|i| old_to_new.get(i as usize).copied().flatten());
            if e.nearest.is_some() && kept.is_none() {
                let best = centres.nearest(v);
                e.dist2 = best.map_or(f32::INFINITY, |b| b.0);
                e.nearest = best.map(|b| b.1 as u32);
                e.state = State::Searched;
                return (1, 0);
            }
            e.nearest = kept.map(|k| k as u32);
            if changed.is_empty() {
                return (0, 0);
            }
            if let Some((d, i)) = centres.nearest_among(v, changed.iter().copied()) {
                if e.nearest.is_none() || d < e.dist2 {
                    e.dist2 = d;
                    e.nearest = Some(i as u32);
                }
            }
            (0, 1)
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

/// The score each window merges; where one changed, its tiles are marked for the
/// merge to bring up to date.
fn merge_scores(lat: &mut Lattice, tiles: &mut DirtyTiles, eps: f32) {
    for i in 0..lat.len() {
        let e = &lat.windows[i];
        let sc = if e.has_latent() {
            score(e.dist2.sqrt(), eps)
        } else {
            f32::NEG_INFINITY
        };
        if sc.to_bits() != lat.merged[i].to_bits() {
            let (wx, wy) = lat.position(i);
            tiles.score_changed(wx, wy, lat.merged[i], sc);
            lat.merged[i] = sc;
        }
    }
}

/// The merged values on observed cells (NaN elsewhere): the fill feeds the encoder,
/// it observes nothing.
fn on_observed_cells(merged: &[f32], elevation: &[f32]) -> Vec<f32> {
    let mut layer = vec![0.0f32; merged.len()];
    layer
        .par_chunks_mut(4096)
        .zip(merged.par_chunks(4096).zip(elevation.par_chunks(4096)))
        .for_each(|(out, (merged, elevation))| {
            for ((v, &m), h) in out.iter_mut().zip(merged).zip(elevation) {
                *v = if m == f32::NEG_INFINITY || h.is_nan() {
                    f32::NAN
                } else {
                    m
                };
            }
        });
    layer
}
