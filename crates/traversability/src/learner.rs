//! The learner: patches under the robot, encoded and inserted into the experience.

use trav_birch::Birch;
use trav_encoder::{Encoder, PATCH_LEN, PATCH_SIZE};
use trav_gridmap::{GridMap, Region};

use crate::config::LayerConfig;
use crate::layer::LayerError;
use crate::patches::InputLayers;

/// What a learning step did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LearnStats {
    /// Windows encoded and inserted into the model.
    pub inserted: usize,
    /// Windows with too many unknown cells, or not 16 × 16 inside the map.
    pub skipped: usize,
}

/// Reads, fills (the same rule as the traversability layer), encodes and inserts the
/// windows the footprint tracker hands over.
pub struct Learner {
    max_unknown_cells: usize,
}

impl Learner {
    pub fn new(config: &LayerConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(Learner {
            max_unknown_cells: config.max_unknown_cells(),
        })
    }

    /// Encodes the windows and inserts their latent vectors into `model`.
    pub fn learn(
        &self,
        map: &GridMap,
        windows: &[Region],
        model: &mut Birch,
        encoder: &dyn Encoder,
    ) -> Result<LearnStats, LayerError> {
        if model.dim() != encoder.dim() {
            return Err(LayerError::Dimension {
                encoder: encoder.dim(),
                model: model.dim(),
            });
        }
        let (stats, latents) = self.encode(map, windows, encoder)?;
        model
            .insert_batch(&latents)
            .map_err(|e| LayerError::Model(e.to_string()))?;
        Ok(stats)
    }

    /// The latent vectors (row-major) of the windows that are complete enough to learn
    /// from, for callers that insert them into more than one model (a live node keeps a
    /// copy of what it learned to share with other robots).
    pub fn encode(
        &self,
        map: &GridMap,
        windows: &[Region],
        encoder: &dyn Encoder,
    ) -> Result<(LearnStats, Vec<f32>), LayerError> {
        let inputs = InputLayers::of(map)?;
        let size = map.size();
        let mut stats = LearnStats::default();
        let mut batch = Vec::with_capacity(windows.len() * PATCH_LEN);
        let mut patch = vec![0.0f32; PATCH_LEN];
        for r in windows {
            let fits = r.size.nx == PATCH_SIZE
                && r.size.ny == PATCH_SIZE
                && r.start.ix + PATCH_SIZE <= size.nx
                && r.start.iy + PATCH_SIZE <= size.ny;
            if fits && inputs.read(r.start.ix, r.start.iy, self.max_unknown_cells, &mut patch) {
                batch.extend_from_slice(&patch);
                stats.inserted += 1;
            } else {
                stats.skipped += 1;
            }
        }
        let latents = encoder.encode(&batch)?;
        Ok((stats, latents))
    }
}
