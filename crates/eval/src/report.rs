//! Paper-style tables in Markdown: one row per checkpoint of the driven set, one
//! column per method, the best f0.5 of each row in bold.

use crate::errors::ErrorPlaces;
use crate::evaluator::MethodResult;
use crate::metrics::Scores;

fn fmt(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.3}"))
}

/// A Markdown table's header and alignment rows: the first column is a label (left),
/// every other one a figure (right-aligned).
pub fn table_head<S: AsRef<str>>(columns: impl IntoIterator<Item = S>) -> String {
    let mut names = String::from("|");
    let mut align = String::from("|");
    for (i, c) in columns.into_iter().enumerate() {
        names.push_str(&format!(" {} |", c.as_ref()));
        align.push_str(if i == 0 { "---|" } else { "---:|" });
    }
    format!("{names}\n{align}\n")
}

/// The f0.5 at each checkpoint, per method, over every observed cell (unjudged cells
/// count as non-traversable), beside "every observed cell traversable" and the share
/// of non-traversable cells; a checkpoint with fewer than 10 % of them is marked
/// recall-only. `targets`: an optional reference value per checkpoint (the paper's),
/// shown in a last column.
pub fn checkpoint_table(methods: &[MethodResult], targets: &[Option<f64>]) -> String {
    let Some(first) = methods.first() else {
        return String::new();
    };
    let with_targets = targets.iter().any(Option::is_some);
    let mut out = table_head(
        ["checkpoint: classes driven", "t (s)", "not trav."]
            .into_iter()
            .chain(methods.iter().map(|m| m.method.as_str()))
            .chain(["all traversable"])
            .chain(with_targets.then_some("paper")),
    );
    for (row, cp) in first.checkpoints.iter().enumerate() {
        let mut values: Vec<Option<f64>> = methods
            .iter()
            .map(|m| checkpoint_of(m, cp.stage).and_then(|c| c.f05_observed))
            .collect();
        values.push(cp.f05_trivial);
        let share = cp.negatives_share.map_or("–".into(), |n| {
            format!(
                "{:.1} %{}",
                100.0 * n,
                if cp.recall_only { " (recall-only)" } else { "" }
            )
        });
        out.push_str(&format!(
            "| {} | {:.0} | {share} |{}",
            cp.driven.join(" + "),
            cp.t,
            bold_best(&values)
        ));
        if with_targets {
            out.push_str(&format!(" {} |", fmt(targets.get(row).copied().flatten())));
        }
        out.push('\n');
    }
    out
}

/// The judged-only figures: per checkpoint and method, f0.5 over the cells the method
/// judged and the share of observed cells that is.
pub fn judged_table(methods: &[MethodResult]) -> String {
    let Some(first) = methods.first() else {
        return String::new();
    };
    let mut out = table_head(
        std::iter::once("checkpoint: classes driven".to_string()).chain(
            methods
                .iter()
                .map(|m| format!("{}: f0.5 judged, coverage", m.method)),
        ),
    );
    for cp in &first.checkpoints {
        out.push_str(&format!("| {} |", cp.driven.join(" + ")));
        for m in methods {
            let text = checkpoint_of(m, cp.stage).map_or("–".into(), |c| {
                format!("{}, {:.0} %", fmt(c.f05_judged), 100.0 * c.coverage)
            });
            out.push_str(&format!(" {text} |"));
        }
        out.push('\n');
    }
    out
}

/// Per checkpoint, the classes a method's false positives and false negatives lie on
/// (cells of a single ground class, `mixed` for pillars of several).
pub fn class_errors_table(method: &MethodResult) -> String {
    let mut out = String::from(
        "| checkpoint | class | cells | truly traversable | false positives | false negatives |\n|---|---|---:|---:|---:|---:|\n",
    );
    for cp in &method.checkpoints {
        for c in &cp.by_class {
            let k = c.confusion;
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                cp.driven.join(" + "),
                c.class,
                k.total(),
                k.tp + k.fn_,
                k.fp,
                k.fn_
            ));
        }
    }
    out
}

fn checkpoint_of(m: &MethodResult, stage: usize) -> Option<&crate::evaluator::Checkpoint> {
    m.checkpoints.iter().find(|c| c.stage == stage)
}

/// One table row's cells, the best value in bold.
fn bold_best(values: &[Option<f64>]) -> String {
    let best = values
        .iter()
        .flatten()
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    let mut out = String::new();
    for v in values {
        let text = fmt(*v);
        if v.is_some_and(|v| (v - best).abs() < 5e-4) && values.len() > 1 {
            out.push_str(&format!(" **{text}** |"));
        } else {
            out.push_str(&format!(" {text} |"));
        }
    }
    out
}

/// Precision, recall, f0.5, f1 and IoU at the end of the recording, per method.
pub fn final_table(methods: &[MethodResult]) -> String {
    let mut out =
        String::from("| method | precision | recall | f0.5 | f1 | IoU | cells |\n|---|---:|---:|---:|---:|---:|---:|\n");
    for m in methods {
        let Some(s) = m.last.as_ref().map(|s| &s.scores) else {
            continue;
        };
        // Every observed cell; unjudged ones count as non-traversable.
        let Scores {
            precision,
            recall,
            f05,
            f1,
            iou,
            cells,
            ..
        } = *s;
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {cells} |\n",
            m.method,
            fmt(precision),
            fmt(recall),
            fmt(f05),
            fmt(f1),
            fmt(iou)
        ));
    }
    out
}

/// Seconds from first driving onto a class until 80 % of its cells are traversable.
pub fn adaptation_table(methods: &[MethodResult]) -> String {
    let Some(first) = methods.first() else {
        return String::new();
    };
    let mut out = table_head(
        ["class", "first driven (s)"]
            .into_iter()
            .chain(methods.iter().map(|m| m.method.as_str())),
    );
    for (i, a) in first.adaptation.iter().enumerate() {
        out.push_str(&format!("| {} | {:.0} |", a.class, a.first_driven));
        for m in methods {
            let text = m
                .adaptation
                .get(i)
                .and_then(|a| a.seconds)
                .map_or("not reached".into(), |s| format!("{s:.1} s"));
            out.push_str(&format!(" {text} |"));
        }
        out.push('\n');
    }
    out
}

/// Where each method's errors lie: per place (near the edge of the observed cells, near a
/// class boundary, elsewhere), the scored cells there and each method's recall and
/// false-alarm rate (false positives / truly non-traversable cells). The places, and
/// so the cell counts, are the same for every method scored on the same coverage.
pub fn error_places_table(methods: &[(&str, ErrorPlaces)]) -> String {
    let Some((_, first)) = methods.first() else {
        return String::new();
    };
    let mut out = table_head(
        ["where", "traversable cells", "not traversable"]
            .into_iter()
            .map(String::from)
            .chain(
                methods
                    .iter()
                    .map(|(name, _)| format!("{name}: recall, false alarms")),
            ),
    );
    for (k, (label, p)) in first.places().into_iter().enumerate() {
        out.push_str(&format!("| {label} | {} | {} |", p.positives, p.negatives));
        for (_, e) in methods {
            let c = e.places()[k].1;
            out.push_str(&format!(
                " {}, {} |",
                fmt(c.recall()),
                fmt(c.false_alarm_rate())
            ));
        }
        out.push('\n');
    }
    out
}
