//! Scores and the evaluator on hand-computed cases.

use trav_eval::truth::{DrivenTimeline, GroundTruth, Legend, PillarMap};
use trav_eval::{Confusion, Evaluator};
use trav_gridmap::{GridGeometry, GridMap, Size};

fn close(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() < 1e-9)
}

#[test]
fn scores_of_a_hand_counted_confusion_matrix() {
    let c = Confusion {
        tp: 6,
        fp: 2,
        fn_: 3,
        tn: 9,
    };
    let s = c.scores();
    assert!(close(s.precision, 0.75));
    assert!(close(s.recall, 6.0 / 9.0));
    // (1 + 0.25)·0.75·(2/3) / (0.25·0.75 + 2/3) = 0.625 / 0.854166…
    assert!(close(s.f05, 0.625 / (0.1875 + 2.0 / 3.0)));
    assert!(close(s.f1, 2.0 * 0.75 * (2.0 / 3.0) / (0.75 + 2.0 / 3.0)));
    assert!(close(s.iou, 6.0 / 11.0));
    assert_eq!(s.cells, 20);
}

#[test]
fn undefined_ratios_are_none_and_all_wrong_is_zero() {
    let nothing_predicted = Confusion {
        tp: 0,
        fp: 0,
        fn_: 5,
        tn: 5,
    };
    assert_eq!(nothing_predicted.precision(), None);
    assert_eq!(nothing_predicted.f_beta(0.5), None);
    assert!(close(nothing_predicted.recall(), 0.0));
    let all_wrong = Confusion {
        tp: 0,
        fp: 4,
        fn_: 4,
        tn: 0,
    };
    assert!(close(all_wrong.f_beta(0.5), 0.0));
    assert!(close(all_wrong.iou(), 0.0));
}

const T0: u64 = 1_000_000_000_000;

/// One row of six 1-m cells: path, path, grass, grass, grass + tree, unobserved.
fn truth() -> GroundTruth {
    let legend = Legend::from_json(
        r#"{"world": "row", "classes": [
            {"id": 0, "name": "path", "obstacle": false},
            {"id": 1, "name": "grass", "obstacle": false},
            {"id": 2, "name": "tree", "obstacle": true}]}"#,
    )
    .unwrap();
    let geometry = GridGeometry::new(1.0, Size { nx: 6, ny: 1 }, [0.0, 0.0]).unwrap();
    let mut pillars = PillarMap::new(geometry, &legend);
    for (x, class) in [(0.5, 0), (1.5, 0), (2.5, 1), (3.5, 1), (4.5, 1), (4.6, 2)] {
        pillars.add([x, 0.5], class);
    }
    GroundTruth {
        legend,
        pillars,
        timeline: DrivenTimeline {
            changes: vec![(T0 + 10_000_000_000, 0b01), (T0 + 20_000_000_000, 0b11)],
        },
        span_ns: (T0, T0 + 30_000_000_000),
        bag_damage: Vec::new(),
    }
}

fn map() -> GridMap {
    let geometry = GridGeometry::new(1.0, Size { nx: 6, ny: 1 }, [0.0, 0.0]).unwrap();
    GridMap::new(geometry, "map")
}

/// Every cell observed (the fused elevation knows it).
const OBSERVED: [f32; 6] = [0.0; 6];

#[test]
fn the_driven_set_decides_the_truth_and_checkpoints_close_each_stage() {
    let truth = truth();
    let map = map();
    let mut eval = Evaluator::new(&truth, 0.5, 1.0);
    let m = eval.add_method("test");
    // Stage 0 (path driven): predicts path and grass traversable, the tree cell not,
    // the unobserved cell is ignored, the NaN cell (grass) is "not traversable".
    let stage0 = [0.9, 0.8, 0.7, f32::NAN, 0.1, 1.0];
    let s = eval
        .observe(m, T0 + 15_000_000_000, &map, &stage0, &OBSERVED)
        .unwrap();
    assert_eq!(s.stage, Some(0));
    // Truth: T T F F F: tp 2, fp 1 (grass), tn 2 (the unjudged grass, the tree cell).
    assert_eq!(
        s.scores.confusion,
        Confusion {
            tp: 2,
            fp: 1,
            fn_: 0,
            tn: 2
        }
    );
    // Stage 1 (grass driven too): the same prediction is now right about the grass;
    // the grass cell with a tree stays non-traversable (mixed cells are).
    let stage1 = [0.9, 0.8, 0.7, 0.2, 0.1, 1.0];
    let s = eval
        .observe(m, T0 + 25_000_000_000, &map, &stage1, &OBSERVED)
        .unwrap();
    assert_eq!(
        s.scores.confusion,
        Confusion {
            tp: 3,
            fp: 0,
            fn_: 1,
            tn: 1
        }
    );
    let stage1_later = [0.9, 0.8, 0.7, 0.6, 0.1, 1.0];
    eval.observe(m, T0 + 28_000_000_000, &map, &stage1_later, &OBSERVED)
        .unwrap();
    let result = &eval.results()[0];
    assert_eq!(result.checkpoints.len(), 2);
    assert_eq!(result.checkpoints[0].driven, ["path"]);
    assert_eq!(result.checkpoints[1].driven, ["path", "grass"]);
    assert!((result.checkpoints[1].t - 28.0).abs() < 1e-9);
    assert!(close(result.checkpoints[1].scores.f05, 1.0));
    // Path: all its observed cells traversable at the first sample after 10 s.
    assert_eq!(result.adaptation[0].class, "path");
    assert!((result.adaptation[0].seconds.unwrap() - 5.0).abs() < 1e-9);
    // Grass (single-class cells 2, 3): 1 of 2 at 25 s, 2 of 2 at 28 s.
    assert_eq!(result.adaptation[1].class, "grass");
    assert!((result.adaptation[1].seconds.unwrap() - 8.0).abs() < 1e-9);
}

/// The protocol, by hand: at stage 1 (path and grass driven) the truth of the five
/// observed cells is T T T T F (cell 4 holds a tree); the method judged cells 0, 2, 4
/// (0.9, 0.7, 0.1) and left 1, 3 unknown; cell 5 is unobserved by the map.
/// - Observed: tp 2 (0, 2), fn 2 (1, 3 unknown → not traversable), tn 1 (4): P = 1,
///   R = 0.5, f0.5 = 1.25 · 0.5 / (0.25 + 0.5) = 5/6.
/// - Judged only: tp 2, tn 1: f0.5 = 1.
/// - Trivial (everything observed traversable): tp 4, fp 1: P = 0.8, R = 1,
///   f0.5 = 1.25 · 0.8 / (0.2 + 1) = 5/6.
#[test]
fn unjudged_cells_count_as_not_traversable_beside_the_judged_and_trivial_figures() {
    let truth = truth();
    let map = map();
    let mut eval = Evaluator::new(&truth, 0.5, 1.0);
    let m = eval.add_method("test");
    let values = [0.9, f32::NAN, 0.7, f32::NAN, 0.1, 1.0];
    let observed = [0.0, 0.0, 0.0, 0.0, 0.0, f32::NAN];
    let s = eval
        .observe(m, T0 + 25_000_000_000, &map, &values, &observed)
        .unwrap();
    assert_eq!(
        s.scores.confusion,
        Confusion {
            tp: 2,
            fp: 0,
            fn_: 2,
            tn: 1
        }
    );
    assert!(close(s.scores.f05, 5.0 / 6.0));
    assert!(close(s.judged.f05, 1.0));
    assert!(close(s.trivial.f05, 5.0 / 6.0));
    assert!((s.coverage - 3.0 / 5.0).abs() < 1e-12);
    assert!(close(s.negatives_share, 0.2));
    // The errors by class: both false negatives on the classes they lie on.
    let class = |name: &str| {
        s.by_class
            .iter()
            .find(|c| c.class == name)
            .map(|c| c.confusion)
    };
    assert_eq!(class("path").map(|c| (c.tp, c.fn_)), Some((1, 1)));
    assert_eq!(class("grass").map(|c| (c.tp, c.fn_)), Some((1, 1)));
    assert_eq!(class("mixed").map(|c| c.tn), Some(1));
    let cp = &eval.results()[0].checkpoints[0];
    assert!(close(cp.f05_observed, 5.0 / 6.0));
    assert!(close(cp.f05_judged, 1.0));
    assert!(close(cp.f05_trivial, 5.0 / 6.0));
    // 20 % non-traversable: a checkpoint that measures precision too.
    assert!(!cp.recall_only);
}

#[test]
fn samples_are_due_a_period_apart() {
    let truth = truth();
    let map = map();
    let mut eval = Evaluator::new(&truth, 0.5, 1.0);
    let m = eval.add_method("test");
    assert!(eval.due(m, T0));
    eval.observe(m, T0 + 2_000_000_000, &map, &[0.0; 6], &OBSERVED)
        .unwrap();
    assert!(!eval.due(m, T0 + 2_500_000_000));
    assert!(eval.due(m, T0 + 3_000_000_000));
    assert!(eval.observe(m, T0, &map, &[0.0; 5], &OBSERVED).is_err());
}
