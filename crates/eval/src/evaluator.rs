//! Scores predicted traversability maps against a [`GroundTruth`] as a recording plays:
//! a sample every `period` of recording time (the curve), the last sample of each stage
//! of the driven set (the paper's checkpoints: "pathway", then "pathway + grass"), and
//! the time each newly driven class takes to become traversable.

use serde::{Deserialize, Serialize};
use trav_gridmap::{GridMap, Index};

use crate::errors::{error_places, CellTruth, ErrorPlaces};
use crate::metrics::{Confusion, Scores};
use crate::truth::{GroundTruth, MAX_CLASSES};
use crate::EvalError;

/// Fraction of a class's observed cells that must be traversable for it to count as
/// adapted to ("time to adapt").
pub const ADAPTED_FRACTION: f64 = 0.8;

/// One scored moment.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Sample {
    /// Seconds since the start of the recording.
    pub t: f64,
    /// The recording's stamp of the scored map.
    #[serde(skip)]
    pub stamp_ns: u64,
    /// Index of the driven-set stage, `None` before anything was driven.
    pub stage: Option<usize>,
    pub scores: Scores,
    /// Per class: (observed single-class cells, of them predicted traversable).
    #[serde(skip)]
    pub class_cells: Vec<(u32, u32)>,
}

/// The score at the end of one stage of the driven set.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    pub stage: usize,
    /// The classes driven in this stage.
    pub driven: Vec<String>,
    /// When the stage began and when it was scored (s since the start).
    pub began: f64,
    pub t: f64,
    pub scores: Scores,
}

/// How long a newly driven class took to be traversable.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Adaptation {
    pub class: String,
    /// When the robot first drove onto it (s since the start).
    pub first_driven: f64,
    /// Seconds after that until ≥ 80 % of its observed cells were traversable; `None`
    /// if that never happened in the recording.
    pub seconds: Option<f64>,
}

/// Everything measured for one method.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MethodResult {
    pub method: String,
    pub checkpoints: Vec<Checkpoint>,
    /// The last sample (the end of the recording).
    pub last: Option<Sample>,
    pub adaptation: Vec<Adaptation>,
    pub curve: Vec<Sample>,
}

struct Track {
    name: String,
    samples: Vec<Sample>,
}

/// Scores maps of one or more methods against one ground truth.
pub struct Evaluator<'a> {
    truth: &'a GroundTruth,
    tau: f32,
    period_ns: u64,
    tracks: Vec<Track>,
}

impl<'a> Evaluator<'a> {
    /// `tau`: a cell is predicted traversable when its value is ≥ τ; `period`: seconds
    /// of recording between samples.
    pub fn new(truth: &'a GroundTruth, tau: f32, period: f64) -> Self {
        Evaluator {
            truth,
            tau,
            period_ns: (period.max(0.0) * 1e9) as u64,
            tracks: Vec::new(),
        }
    }

    /// Adds a method; its index names it in [`Evaluator::observe`].
    pub fn add_method(&mut self, name: &str) -> usize {
        self.tracks.push(Track {
            name: name.into(),
            samples: Vec::new(),
        });
        self.tracks.len() - 1
    }

    /// Whether a sample of `method` at `stamp_ns` is due (a period since the last).
    pub fn due(&self, method: usize, stamp_ns: u64) -> bool {
        self.tracks[method]
            .samples
            .last()
            .is_none_or(|s| stamp_ns >= s.stamp_ns + self.period_ns)
    }

    fn seconds(&self, stamp_ns: u64) -> f64 {
        stamp_ns.saturating_sub(self.truth.span_ns.0) as f64 * 1e-9
    }

    /// Scores `values` (a layer of `map`'s geometry) at `stamp_ns`. The cells scored
    /// are those the ground truth observed and `coverage` knows (not NaN; all methods
    /// compared are given the same coverage, the fused elevation, so they are scored on
    /// the same cells); a NaN value there counts as "not traversable", as a planner
    /// treats unknown ground. Without `coverage`, the cells `values` knows are scored.
    pub fn observe(
        &mut self,
        method: usize,
        stamp_ns: u64,
        map: &GridMap,
        values: &[f32],
        coverage: Option<&[f32]>,
    ) -> Result<&Sample, EvalError> {
        let mut confusion = Confusion::default();
        let mut class_cells = vec![(0u32, 0u32); MAX_CLASSES];
        self.for_each_cell(stamp_ns, map, values, coverage, |_, cell| {
            let Some((predicted, label)) = cell.verdict else {
                return;
            };
            confusion.add(predicted, label);
            if cell.classes.is_power_of_two() {
                let c = &mut class_cells[cell.classes.trailing_zeros() as usize];
                c.0 += 1;
                c.1 += predicted as u32;
            }
        })?;
        let sample = Sample {
            t: self.seconds(stamp_ns),
            stamp_ns,
            stage: self.truth.timeline.stage(stamp_ns),
            scores: confusion.scores(),
            class_cells,
        };
        let track = &mut self.tracks[method];
        track.samples.push(sample);
        Ok(track.samples.last().expect("just pushed"))
    }

    /// Where the errors of `values` at `stamp_ns` lie (scored as [`observe`](Self::observe)
    /// scores them): near the edge of the judged cells, near a class boundary, or
    /// elsewhere; "near" is within `reach` cells.
    pub fn error_places(
        &self,
        stamp_ns: u64,
        map: &GridMap,
        values: &[f32],
        coverage: Option<&[f32]>,
        reach: usize,
    ) -> Result<ErrorPlaces, EvalError> {
        let size = map.size();
        let mut cells = vec![
            CellTruth {
                judged: false,
                classes: 0,
                verdict: None,
            };
            size.nx * size.ny
        ];
        self.for_each_cell(stamp_ns, map, values, coverage, |i, cell| cells[i] = cell)?;
        Ok(error_places(size.nx, size.ny, &cells, reach))
    }

    /// Calls `f` with every cell of `map`: whether it is judged, its pillar's classes,
    /// and for the scored ones (judged and observed) the prediction and the truth.
    fn for_each_cell(
        &self,
        stamp_ns: u64,
        map: &GridMap,
        values: &[f32],
        coverage: Option<&[f32]>,
        mut f: impl FnMut(usize, CellTruth),
    ) -> Result<(), EvalError> {
        let size = map.size();
        let n = size.nx * size.ny;
        if values.len() != n || coverage.is_some_and(|c| c.len() != n) {
            return Err(EvalError::Maps(format!(
                "a layer of {} values (coverage {:?}) for a {}×{} map",
                values.len(),
                coverage.map(<[f32]>::len),
                size.nx,
                size.ny
            )));
        }
        let driven = self.truth.timeline.at(stamp_ns);
        let pillars = &self.truth.pillars;
        let geometry = map.geometry();
        for iy in 0..size.ny {
            for ix in 0..size.nx {
                let i = iy * size.nx + ix;
                let v = values[i];
                let judged = !coverage.map_or(v.is_nan(), |c| c[i].is_nan());
                let pillar = pillars.cell_at(geometry.cell_center(Index { ix, iy }));
                let classes = pillar.map_or(0, |j| pillars.classes(j));
                let verdict = pillar
                    .filter(|_| judged)
                    .and_then(|j| pillars.label(j, driven))
                    .map(|label| (v >= self.tau, label));
                f(
                    i,
                    CellTruth {
                        judged,
                        classes,
                        verdict,
                    },
                );
            }
        }
        Ok(())
    }

    pub fn results(&self) -> Vec<MethodResult> {
        self.tracks.iter().map(|t| self.result(t)).collect()
    }

    fn result(&self, track: &Track) -> MethodResult {
        let timeline = &self.truth.timeline;
        let legend = &self.truth.legend;
        let checkpoints = timeline
            .changes
            .iter()
            .enumerate()
            .filter_map(|(stage, &(began, mask))| {
                let last = track
                    .samples
                    .iter()
                    .rev()
                    .find(|s| s.stage == Some(stage))?;
                Some(Checkpoint {
                    stage,
                    driven: legend.names(mask),
                    began: self.seconds(began),
                    t: last.t,
                    scores: last.scores,
                })
            })
            .collect();
        let adaptation = timeline
            .first_drives()
            .into_iter()
            .map(|(stamp, class)| {
                let first = self.seconds(stamp);
                let reached = track.samples.iter().find(|s| {
                    let (seen, traversable) = s.class_cells[class as usize];
                    s.t >= first && seen > 0 && traversable as f64 >= ADAPTED_FRACTION * seen as f64
                });
                Adaptation {
                    class: legend.name(class).to_owned(),
                    first_driven: first,
                    seconds: reached.map(|s| s.t - first),
                }
            })
            .collect();
        MethodResult {
            method: track.name.clone(),
            checkpoints,
            last: track.samples.last().cloned(),
            adaptation,
            curve: track.samples.clone(),
        }
    }
}
