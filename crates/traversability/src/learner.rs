//! The learner: patches under the robot, encoded and inserted into the experience.

use trav_birch::Birch;
use trav_encoder::{turned_source, Encoder, PATCH_LEN, PATCH_SIZE};
use trav_gridmap::{GridMap, Region};

use crate::config::LayerConfig;
use crate::layer::LayerError;
use crate::patches::InputLayers;
use crate::sparse_views::SparseViews;

/// What a learning step did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LearnStats {
    /// Windows encoded and inserted into the model (each with its rotations and
    /// mirror images when [`LayerConfig::learn_symmetries`] is on).
    pub inserted: usize,
    /// Windows with too many unknown cells, or not 16 × 16 inside the map.
    pub skipped: usize,
    /// Sparse views of the inserted windows inserted beside them
    /// ([`LayerConfig::learn_sparse_views`]).
    pub sparse_views: usize,
}

/// Reads, fills (the same rule as the traversability layer), encodes and inserts the
/// windows the footprint tracker hands over.
pub struct Learner {
    max_unknown_cells: usize,
    symmetries: bool,
    sparse: SparseViews,
}

impl Learner {
    pub fn new(config: &LayerConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(Learner {
            max_unknown_cells: config.max_unknown_cells(),
            symmetries: config.learn_symmetries,
            sparse: SparseViews {
                count: config.learn_sparse_views,
                fill_reach: config.fill_reach,
                min_kept: PATCH_SIZE * PATCH_SIZE - config.max_unobserved_cells(),
                max_unknown: config.max_unknown_cells(),
            },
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
                if self.symmetries {
                    for k in 0..SYMMETRIES {
                        batch.extend(dihedral(&patch, k));
                    }
                } else {
                    batch.extend_from_slice(&patch);
                }
                stats.sparse_views += self.sparse.append(&patch, &mut batch);
                stats.inserted += 1;
            } else {
                stats.skipped += 1;
            }
        }
        let latents = encoder.encode(&batch)?;
        Ok((stats, latents))
    }
}

/// The square's symmetries: four rotations, each also mirrored.
const SYMMETRIES: usize = 8;

/// Symmetry `k` (0 = identity) of a channel-major patch: every channel plane rotated by
/// `k % 4` quarter turns, then mirrored across its columns when `k ≥ 4`. Why: the robot
/// learns a ground from the few windows under it, all seen at the heading it drove;
/// the same ground at other orientations (a path that bends, grass seen from the
/// side) is the same ground.
fn dihedral(patch: &[f32], k: usize) -> impl Iterator<Item = f32> + '_ {
    let n = PATCH_SIZE;
    (0..PATCH_LEN).map(move |o| {
        let (c, row, col) = (o / (n * n), (o / n) % n, o % n);
        let (r, q) = turned_source(row, col, (k % 4) as u8, k >= 4);
        patch[c * n * n + r * n + q]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The eight symmetries are distinct for an asymmetric patch, each a permutation of
    /// every channel's plane, and four quarter turns bring a patch back.
    #[test]
    fn the_eight_symmetries_permute_each_plane_and_are_distinct() {
        let patch: Vec<f32> = (0..PATCH_LEN).map(|i| i as f32).collect();
        let all: Vec<Vec<f32>> = (0..SYMMETRIES)
            .map(|k| dihedral(&patch, k).collect())
            .collect();
        assert_eq!(all[0], patch);
        for (k, a) in all.iter().enumerate() {
            for (j, b) in all.iter().enumerate().skip(k + 1) {
                assert_ne!(a, b, "symmetries {k} and {j}");
            }
            let n2 = PATCH_SIZE * PATCH_SIZE;
            for c in 0..PATCH_LEN / n2 {
                let mut plane: Vec<f32> = a[c * n2..(c + 1) * n2].to_vec();
                plane.sort_by(f32::total_cmp);
                assert_eq!(plane, patch[c * n2..(c + 1) * n2], "channel {c} of {k}");
            }
        }
        let mut turned = patch.clone();
        for _ in 0..4 {
            turned = dihedral(&turned, 1).collect();
        }
        assert_eq!(turned, patch);
    }
}
