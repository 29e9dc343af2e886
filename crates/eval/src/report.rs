//! Paper-style tables in Markdown: one row per checkpoint of the driven set, one
//! column per method, the best f0.5 of each row in bold.

use crate::errors::ErrorPlaces;
use crate::evaluator::MethodResult;
use crate::metrics::Scores;

fn fmt(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.3}"))
}

/// The f0.5 at each checkpoint, per method. `targets`: an optional reference value
/// per checkpoint (the paper's), shown in a last column.
pub fn checkpoint_table(methods: &[MethodResult], targets: &[Option<f64>]) -> String {
    let Some(first) = methods.first() else {
        return String::new();
    };
    let mut out = String::from("| checkpoint: classes driven | t (s) |");
    for m in methods {
        out.push_str(&format!(" {} |", m.method));
    }
    let with_targets = targets.iter().any(Option::is_some);
    if with_targets {
        out.push_str(" paper |");
    }
    out.push_str("\n|---|---:|");
    for _ in methods {
        out.push_str("---:|");
    }
    if with_targets {
        out.push_str("---:|");
    }
    out.push('\n');
    for (row, cp) in first.checkpoints.iter().enumerate() {
        let values: Vec<Option<f64>> = methods
            .iter()
            .map(|m| {
                m.checkpoints
                    .iter()
                    .find(|c| c.stage == cp.stage)
                    .and_then(|c| c.scores.f05)
            })
            .collect();
        let best = values
            .iter()
            .flatten()
            .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        out.push_str(&format!("| {} | {:.0} |", cp.driven.join(" + "), cp.t));
        for v in &values {
            let text = fmt(*v);
            if v.is_some_and(|v| (v - best).abs() < 5e-4) && methods.len() > 1 {
                out.push_str(&format!(" **{text}** |"));
            } else {
                out.push_str(&format!(" {text} |"));
            }
        }
        if with_targets {
            out.push_str(&format!(" {} |", fmt(targets.get(row).copied().flatten())));
        }
        out.push('\n');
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
    let mut out = String::from("| class | first driven (s) |");
    for m in methods {
        out.push_str(&format!(" {} |", m.method));
    }
    out.push_str("\n|---|---:|");
    for _ in methods {
        out.push_str("---:|");
    }
    out.push('\n');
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

/// Where each method's errors lie: per place (near the edge of the judged cells, near a
/// class boundary, elsewhere), the scored cells there and each method's recall and
/// false-alarm rate (false positives / truly non-traversable cells). The places, and
/// so the cell counts, are the same for every method scored on the same coverage.
pub fn error_places_table(methods: &[(&str, ErrorPlaces)]) -> String {
    let Some((_, first)) = methods.first() else {
        return String::new();
    };
    let mut out = String::from("| where | traversable cells | not traversable |");
    for (name, _) in methods {
        out.push_str(&format!(" {name}: recall, false alarms |"));
    }
    out.push_str("\n|---|---:|---:|");
    for _ in methods {
        out.push_str("---:|");
    }
    out.push('\n');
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
