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

/// A checkpoint whose share of non-traversable cells is below this is "recall-only":
/// nearly every cell is traversable, so "everything traversable" scores almost 1 and
/// f0.5 says little about a method's precision.
pub const RECALL_ONLY_BELOW: f64 = 0.1;

/// The scores of one map, on the observed cells and on the judged ones.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Sample {
    /// Seconds since the start of the recording.
    pub t: f64,
    /// The recording's stamp of the scored map.
    #[serde(skip)]
    pub stamp_ns: u64,
    /// Index of the driven-set stage, `None` before anything was driven.
    pub stage: Option<usize>,
    /// Every observed cell with ground truth; a cell the method left unknown counts as
    /// "not traversable" (the paper's Algorithm 1 starts the layer at 0; a planner
    /// treats unknown ground the same). The headline score.
    pub scores: Scores,
    /// Only the observed cells the method judged (not NaN): the flattering figure,
    /// kept as a second column.
    pub judged: Scores,
    /// "Every observed cell traversable", on the same cells as `scores`.
    pub trivial: Scores,
    /// Judged cells / observed cells with ground truth.
    pub coverage: f64,
    /// Truly non-traversable cells / observed cells with ground truth.
    pub negatives_share: Option<f64>,
    /// Where the honest score's errors lie: per ground class of the cell's pillar
    /// (single-class cells), and `mixed` for cells whose pillar holds several classes.
    pub by_class: Vec<ClassConfusion>,
}

/// One class's cells in a [`Sample`]'s confusion.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ClassConfusion {
    pub class: String,
    pub confusion: Confusion,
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
    /// f0.5 over every observed cell (unjudged ones count as non-traversable).
    pub f05_observed: Option<f64>,
    /// f0.5 over the judged cells only.
    pub f05_judged: Option<f64>,
    /// f0.5 of "every observed cell traversable", on the same cells.
    pub f05_trivial: Option<f64>,
    pub coverage: f64,
    pub negatives_share: Option<f64>,
    /// Fewer than [`RECALL_ONLY_BELOW`] of the cells are non-traversable.
    pub recall_only: bool,
    pub scores: Scores,
    pub judged: Scores,
    pub by_class: Vec<ClassConfusion>,
}

impl Checkpoint {
    fn of(stage: usize, driven: Vec<String>, began: f64, s: &Sample) -> Self {
        Checkpoint {
            stage,
            driven,
            began,
            t: s.t,
            f05_observed: s.scores.f05,
            f05_judged: s.judged.f05,
            f05_trivial: s.trivial.f05,
            coverage: s.coverage,
            negatives_share: s.negatives_share,
            recall_only: s.negatives_share.is_none_or(|n| n < RECALL_ONLY_BELOW),
            scores: s.scores,
            judged: s.judged,
            by_class: s.by_class.clone(),
        }
    }
}

/// How long a newly driven class took to be traversable.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Adaptation {
    pub class: String,
    /// When the robot first drove onto it (s since the start).
    pub first_driven: f64,
    /// Seconds after that until ≥ 80 % of its observed cells were traversable; `None`
    /// if that never happened in the recording.
    #[serde(rename = "time_to_adapt_s")]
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
    /// Per sample: per class, (observed single-class cells, of them traversable).
    class_cells: Vec<Vec<(u64, u64)>>,
}

/// Scores maps of one or more methods against one ground truth.
pub struct Evaluator<'a> {
    truth: &'a GroundTruth,
    tau: f32,
    period_ns: u64,
    tracks: Vec<Track>,
}

/// The confusions one pass over a map counts: per class (the last slot for mixed
/// cells), on every observed cell and on the judged ones.
struct Counts {
    by_class: Vec<Confusion>,
    judged: Confusion,
    judged_cells: u64,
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
            class_cells: Vec::new(),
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

    /// Scores `values` (a layer of `map`'s geometry) at `stamp_ns` on the cells that
    /// `observed` knows (not NaN: the fused elevation, so that every method compared is
    /// scored on the same cells) and the ground truth labels. A NaN value there counts
    /// as "not traversable", as a planner treats unknown ground.
    pub fn observe(
        &mut self,
        method: usize,
        stamp_ns: u64,
        map: &GridMap,
        values: &[f32],
        observed: &[f32],
    ) -> Result<&Sample, EvalError> {
        let mut counts = Counts {
            by_class: vec![Confusion::default(); MAX_CLASSES + 1],
            judged: Confusion::default(),
            judged_cells: 0,
        };
        self.for_each_cell(stamp_ns, map, values, observed, |_, cell| {
            let Some((predicted, label)) = cell.verdict else {
                return;
            };
            let slot = if cell.classes.is_power_of_two() {
                cell.classes.trailing_zeros() as usize
            } else {
                MAX_CLASSES
            };
            counts.by_class[slot].add(predicted, label);
            if cell.judged {
                counts.judged.add(predicted, label);
                counts.judged_cells += 1;
            }
        })?;
        let sample = self.sample(stamp_ns, &counts);
        let class_cells = counts.by_class[..MAX_CLASSES]
            .iter()
            .map(|c| (c.total(), c.tp + c.fp))
            .collect();
        let track = &mut self.tracks[method];
        track.samples.push(sample);
        track.class_cells.push(class_cells);
        Ok(track.samples.last().expect("just pushed"))
    }

    fn sample(&self, stamp_ns: u64, counts: &Counts) -> Sample {
        let mut all = Confusion::default();
        for c in &counts.by_class {
            all.tp += c.tp;
            all.fp += c.fp;
            all.fn_ += c.fn_;
            all.tn += c.tn;
        }
        let trivial = Confusion {
            tp: all.tp + all.fn_,
            fp: all.fp + all.tn,
            fn_: 0,
            tn: 0,
        };
        let total = all.total();
        let legend = &self.truth.legend;
        let by_class = counts
            .by_class
            .iter()
            .enumerate()
            .filter(|(_, c)| c.total() > 0)
            .map(|(k, c)| ClassConfusion {
                class: if k == MAX_CLASSES {
                    "mixed".into()
                } else {
                    legend.name(k as u16).to_owned()
                },
                confusion: *c,
            })
            .collect();
        Sample {
            t: self.seconds(stamp_ns),
            stamp_ns,
            stage: self.truth.timeline.stage(stamp_ns),
            scores: all.scores(),
            judged: counts.judged.scores(),
            trivial: trivial.scores(),
            coverage: counts.judged_cells as f64 / total.max(1) as f64,
            negatives_share: (total > 0).then(|| (all.fp + all.tn) as f64 / total as f64),
            by_class,
        }
    }

    /// Where the errors of `values` at `stamp_ns` lie (scored as [`observe`](Self::observe)
    /// scores them): near the edge of the observed cells, near a class boundary, or
    /// elsewhere; "near" is within `reach` cells.
    pub fn error_places(
        &self,
        stamp_ns: u64,
        map: &GridMap,
        values: &[f32],
        observed: &[f32],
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
        self.for_each_cell(stamp_ns, map, values, observed, |i, mut cell| {
            // The edge that matters to a planner is that of what the sensors saw.
            cell.judged = !observed[i].is_nan();
            cells[i] = cell;
        })?;
        Ok(error_places(size.nx, size.ny, &cells, reach))
    }

    /// Calls `f` with every cell of `map`: whether the method judged it, its pillar's
    /// classes, and for the scored ones (observed, with ground truth) the prediction
    /// and the truth.
    fn for_each_cell(
        &self,
        stamp_ns: u64,
        map: &GridMap,
        values: &[f32],
        observed: &[f32],
        mut f: impl FnMut(usize, CellTruth),
    ) -> Result<(), EvalError> {
        let size = map.size();
        let n = size.nx * size.ny;
        if values.len() != n || observed.len() != n {
            return Err(EvalError::Maps(format!(
                "a layer of {} values (observed cells {}) for a {}×{} map",
                values.len(),
                observed.len(),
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
                let pillar = pillars.cell_at(geometry.cell_center(Index { ix, iy }));
                let classes = pillar.map_or(0, |j| pillars.classes(j));
                let verdict = pillar
                    .filter(|_| !observed[i].is_nan())
                    .and_then(|j| pillars.label(j, driven))
                    .map(|label| (v >= self.tau, label));
                f(
                    i,
                    CellTruth {
                        judged: !v.is_nan(),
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
                Some(Checkpoint::of(
                    stage,
                    legend.names(mask),
                    self.seconds(began),
                    last,
                ))
            })
            .collect();
        let adaptation = timeline
            .first_drives()
            .into_iter()
            .map(|(stamp, class)| {
                let first = self.seconds(stamp);
                let reached = track
                    .samples
                    .iter()
                    .zip(&track.class_cells)
                    .find(|(s, cells)| {
                        let (seen, traversable) = cells[class as usize];
                        s.t >= first
                            && seen > 0
                            && traversable as f64 >= ADAPTED_FRACTION * seen as f64
                    })
                    .map(|(s, _)| s);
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
