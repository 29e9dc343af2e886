//! `trav demo --seeds N`: one scenario's runs over several world seeds, summarised
//! per checkpoint and method as the mean and range of each figure.

use serde::Serialize;
use trav_eval::report::table_head;
use trav_eval::{Checkpoint, MethodResult};

/// Mean and range of one figure over the seeds that have it.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub min: f64,
    pub max: f64,
    /// Seeds with a value (a figure can be undefined in a run).
    pub n: usize,
}

impl Stat {
    pub fn of(values: impl IntoIterator<Item = Option<f64>>) -> Option<Stat> {
        let v: Vec<f64> = values.into_iter().flatten().collect();
        if v.is_empty() {
            return None;
        }
        Some(Stat {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            n: v.len(),
        })
    }

    /// `0.912 [0.90–0.93]`, or the mean alone for one seed.
    pub fn text(s: Option<Stat>) -> String {
        match s {
            None => "–".into(),
            Some(s) if s.n == 1 || s.max - s.min < 5e-4 => format!("{:.3}", s.mean),
            Some(s) => format!("{:.3} [{:.3}–{:.3}]", s.mean, s.min, s.max),
        }
    }
}

/// One method at one checkpoint, over the seeds.
#[derive(Debug, Serialize)]
pub struct MethodSummary {
    pub method: String,
    pub f05_observed: Option<Stat>,
    pub f05_judged: Option<Stat>,
    pub coverage: Option<Stat>,
    pub f05_trivial: Option<Stat>,
}

/// One checkpoint of a scenario, over the seeds.
#[derive(Debug, Serialize)]
pub struct CheckpointSummary {
    pub stage: usize,
    pub driven: Vec<String>,
    pub negatives_share: Option<Stat>,
    /// Fewer than 10 % non-traversable cells, on the mean.
    pub recall_only: bool,
    pub methods: Vec<MethodSummary>,
}

/// One class's time to adapt, per method, over the seeds.
#[derive(Debug, Serialize)]
pub struct AdaptationSummary {
    pub class: String,
    pub method: String,
    /// Over the seeds where it was reached.
    pub time_to_adapt_s: Option<Stat>,
    /// Seeds where it was not reached.
    pub not_reached: usize,
}

/// Per checkpoint (the stages of the first run; a seed whose drive has other stages is
/// left out of that checkpoint's figures), per method.
pub fn summarise<'a>(runs: &[&'a [MethodResult]]) -> Vec<CheckpointSummary> {
    let Some(first) = runs.first().and_then(|r| r.first()) else {
        return Vec::new();
    };
    first
        .checkpoints
        .iter()
        .map(|cp| {
            let at = |m: &'a MethodResult| -> Option<&'a Checkpoint> {
                m.checkpoints
                    .iter()
                    .find(|c| c.stage == cp.stage && c.driven == cp.driven)
            };
            let methods = runs[0]
                .iter()
                .map(|m0| {
                    let seeds: Vec<&Checkpoint> = runs
                        .iter()
                        .filter_map(|r| r.iter().find(|m| m.method == m0.method))
                        .filter_map(at)
                        .collect();
                    MethodSummary {
                        method: m0.method.clone(),
                        f05_observed: Stat::of(seeds.iter().map(|c| c.f05_observed)),
                        f05_judged: Stat::of(seeds.iter().map(|c| c.f05_judged)),
                        coverage: Stat::of(seeds.iter().map(|c| Some(c.coverage))),
                        f05_trivial: Stat::of(seeds.iter().map(|c| c.f05_trivial)),
                    }
                })
                .collect();
            let negatives_share = Stat::of(
                runs.iter()
                    .filter_map(|r| r.first())
                    .filter_map(at)
                    .map(|c| c.negatives_share),
            );
            CheckpointSummary {
                stage: cp.stage,
                driven: cp.driven.clone(),
                recall_only: negatives_share.is_none_or(|s| s.mean < trav_eval::RECALL_ONLY_BELOW),
                negatives_share,
                methods,
            }
        })
        .collect()
}

/// Time to adapt per class and method, over the seeds.
pub fn summarise_adaptation(runs: &[&[MethodResult]]) -> Vec<AdaptationSummary> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for m0 in first.iter() {
        for a0 in &m0.adaptation {
            let seconds: Vec<Option<f64>> = runs
                .iter()
                .filter_map(|r| r.iter().find(|m| m.method == m0.method))
                .filter_map(|m| m.adaptation.iter().find(|a| a.class == a0.class))
                .map(|a| a.seconds)
                .collect();
            out.push(AdaptationSummary {
                class: a0.class.clone(),
                method: m0.method.clone(),
                not_reached: seconds.iter().filter(|s| s.is_none()).count(),
                time_to_adapt_s: Stat::of(seconds),
            });
        }
    }
    out
}

/// The headline table: per checkpoint, the share of non-traversable cells and each
/// method's f0.5 over every observed cell (mean [range] over the seeds), beside
/// "every observed cell traversable".
pub fn summary_table(summary: &[CheckpointSummary]) -> String {
    let Some(first) = summary.first() else {
        return String::new();
    };
    let mut out = table_head(
        ["checkpoint: classes driven", "not traversable"]
            .into_iter()
            .chain(first.methods.iter().map(|m| m.method.as_str()))
            .chain(["all traversable"]),
    );
    for cp in summary {
        let share = cp.negatives_share.map_or("–".into(), |s| {
            format!(
                "{:.1} %{}",
                100.0 * s.mean,
                if cp.recall_only { " (recall-only)" } else { "" }
            )
        });
        out.push_str(&format!("| {} | {share} |", cp.driven.join(" + ")));
        for m in &cp.methods {
            out.push_str(&format!(" {} |", Stat::text(m.f05_observed)));
        }
        let trivial = cp.methods.first().and_then(|m| m.f05_trivial);
        out.push_str(&format!(" {} |\n", Stat::text(trivial)));
    }
    out
}

/// Time to adapt per class (rows) and method (columns), over the seeds.
pub fn adaptation_summary_table(rows: &[AdaptationSummary]) -> String {
    let mut methods: Vec<&str> = Vec::new();
    let mut classes: Vec<&str> = Vec::new();
    for r in rows {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
        if !classes.contains(&r.class.as_str()) {
            classes.push(&r.class);
        }
    }
    let mut out = table_head(std::iter::once("class").chain(methods.iter().copied()));
    for c in classes {
        out.push_str(&format!("| {c} |"));
        for m in &methods {
            let text =
                rows.iter()
                    .find(|r| r.class == c && r.method == *m)
                    .map_or("–".into(), |r| {
                        let t = r
                            .time_to_adapt_s
                            .map_or("not reached".into(), |s| format!("{:.1} s", s.mean));
                        if r.not_reached > 0 && r.time_to_adapt_s.is_some() {
                            format!("{t} ({} seeds not reached)", r.not_reached)
                        } else {
                            t
                        }
                    });
            out.push_str(&format!(" {text} |"));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stat_is_the_mean_and_range_of_the_defined_values() {
        let s = Stat::of([Some(0.5), None, Some(0.9), Some(0.7)]).unwrap();
        assert!((s.mean - 0.7).abs() < 1e-12);
        assert_eq!((s.min, s.max, s.n), (0.5, 0.9, 3));
        assert_eq!(Stat::text(Some(s)), "0.700 [0.500–0.900]");
        assert!(Stat::of([None, None]).is_none());
    }
}
