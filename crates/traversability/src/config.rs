//! The traversability layer's parameters (the `[traversability]` table).

use serde::{Deserialize, Serialize};
use trav_encoder::PATCH_SIZE;

/// Algorithm 1 and the learner's shared window rules.
///
/// The defaults of `step`, `kernel_sigma`, `fill_reach`, `min_observed` and
/// `learn_symmetries` were chosen together on the held-out worlds of
/// `data/worlds/tuning/` (meadow, orchard, quarry: layouts and textures no reported
/// scenario uses) by `scripts/tune.sh`, as the best mean f0.5 over every observed cell
/// across their six checkpoints, both encoders; docs/results.md gives the figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LayerConfig {
    /// Window side n in cells (the encoders' patch: 16).
    pub window: usize,
    /// Cells between window positions s (1 ≤ s < n: windows overlap). With the
    /// kernel's reach of half a window, 4 judges as well as 2 at a quarter of the
    /// windows.
    pub step: usize,
    /// ε: latent distance at which a window's score reaches 0. The score is
    /// `max(0, 1 − d / ε)` for the distance d to the nearest learned subcluster.
    /// `None` (the default): the encoder's own ([`trav_encoder::Encoder::epsilon`]),
    /// since every encoder spreads its latents on its own scale; those were chosen on
    /// the held-out worlds of `data/worlds/tuning/` by `scripts/tune.sh`. Smaller ε is
    /// more conservative (undriven look-alikes stay non-traversable), larger ε
    /// generalises further over a class once it is driven.
    pub epsilon: Option<f32>,
    /// Width of the centre-weighted kernel: a Gaussian of σ = `kernel_sigma` · n cells,
    /// 1 at the window's centre. At 0.42 a window scoring 1 lifts cells to τ = 0.5 up
    /// to ≈ 8 cells (half a window) from its centre: a window of one ground reaches
    /// its own edge, not beyond, and cells beside a class boundary are reached by the
    /// pure windows next to them (at 0.3 the reach is 5.6 cells, leaving a band the
    /// mixed windows decide).
    pub kernel_sigma: f64,
    /// Largest share of a window's cells that may be unknown after the gaps are filled
    /// (`fill_reach`); they are filled with the mean of the window's known cells (per
    /// channel). Windows with more are skipped.
    pub max_unknown: f64,
    /// Gaps of the fused map (between LiDAR rings, at the edge of what the sensors
    /// saw) are filled from their known neighbours up to this many cells away before
    /// windows are read (0: no filling). Only the encoder's input is filled: the layer
    /// is written on observed cells only. A gap up to twice this wide closes.
    pub fill_reach: usize,
    /// Least share of a window's cells observed (by the LiDAR and the camera) before
    /// the fill: a window mostly made of filled cells says little about the ground.
    pub min_observed: f64,
    /// The learner also inserts each window's rotations and mirror images
    /// (the square's eight symmetries): ground is the same ground whatever the
    /// heading it was driven at.
    pub learn_symmetries: bool,
    /// The learner also inserts this many sparse views of each window: the same ground
    /// thinned to bands as a LiDAR's rings leave it a few metres away, then filled by
    /// the layer's rule ([`crate::sparse_views`]), so that the driven ground is
    /// recognised where the map is sparse too (0: the windows alone).
    pub learn_sparse_views: usize,
    /// τ: cells scoring at least this are traversable in the binary map.
    pub tau: f32,
}

impl Default for LayerConfig {
    fn default() -> Self {
        LayerConfig {
            window: PATCH_SIZE,
            step: 4,
            epsilon: None,
            kernel_sigma: 0.42,
            max_unknown: 0.1,
            fill_reach: 16,
            min_observed: 0.1,
            learn_symmetries: false,
            learn_sparse_views: 4,
            tau: 0.5,
        }
    }
}

impl LayerConfig {
    /// `max_unknown` as a number of a window's cells (rounded down).
    pub fn max_unknown_cells(&self) -> usize {
        (self.max_unknown * (self.window * self.window) as f64).floor() as usize
    }

    /// Most cells of a window that may be unobserved before the fill.
    pub fn max_unobserved_cells(&self) -> usize {
        ((1.0 - self.min_observed) * (self.window * self.window) as f64).floor() as usize
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.window != PATCH_SIZE {
            return Err(format!(
                "[traversability] window must be {PATCH_SIZE} cells (the encoders' patch), got {}",
                self.window
            ));
        }
        if self.step == 0 || self.step >= self.window {
            return Err(format!(
                "[traversability] step must satisfy 1 ≤ step < window (= {}), got {}",
                self.window, self.step
            ));
        }
        if let Some(e) = self.epsilon.filter(|e| !(*e > 0.0 && e.is_finite())) {
            return Err(format!(
                "[traversability] epsilon must be positive, got {e}"
            ));
        }
        if !(self.kernel_sigma > 0.0 && self.kernel_sigma.is_finite()) {
            return Err("[traversability] kernel_sigma must be positive".into());
        }
        if !(0.0..1.0).contains(&self.max_unknown) {
            return Err("[traversability] max_unknown must be in [0, 1)".into());
        }
        if self.fill_reach > 4 * self.window {
            return Err(format!(
                "[traversability] fill_reach must be at most {} cells (4 windows), got {}",
                4 * self.window,
                self.fill_reach
            ));
        }
        if !(0.0..=1.0).contains(&self.min_observed) {
            return Err(format!(
                "[traversability] min_observed must be in [0, 1], got {}",
                self.min_observed
            ));
        }
        if self.learn_sparse_views > 64 {
            return Err(format!(
                "[traversability] learn_sparse_views must be at most 64, got {}",
                self.learn_sparse_views
            ));
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return Err("[traversability] tau must be in [0, 1]".into());
        }
        Ok(())
    }
}
