//! When the pipeline learns (time spans, dead-man flags) and what the safety veto does.

use trav_birch::{Birch, BirchParams};
use trav_encoder::{Encoder, HandcraftedEncoder};
use trav_mapping::{FusionConfig, Isometry, MapSpec, Points};
use trav_traversability::{
    Frame, GeometricLimits, LayerConfig, LearningGate, Pipeline, PipelineConfig, TRAVERSABILITY,
};

const S: u64 = 1_000_000_000;

/// A coloured stripe texture on the ground plane, with a 0.4 m step up at x ≥ 3 m
/// (in the lidar frame, 1 m above the ground).
fn ground(step: bool) -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
    let (mut xyz, mut rgb) = (Vec::new(), Vec::new());
    for i in 0..140 {
        for j in 0..80 {
            let (x, y) = (-1.475 + i as f32 * 0.05, -1.975 + j as f32 * 0.05);
            let z = if step && x >= 3.0 { -0.6 } else { -1.0 };
            xyz.push([x, y, z]);
            rgb.push(if (i / 2) % 2 == 0 {
                [90, 150, 60]
            } else {
                [70, 120, 50]
            });
        }
    }
    (xyz, rgb)
}

fn pipeline(learning: LearningGate, spans: Vec<[f64; 2]>, veto: bool) -> Pipeline {
    let encoder = HandcraftedEncoder::default();
    let model = Birch::new(encoder.dim(), BirchParams::default()).unwrap();
    let config = PipelineConfig {
        map: MapSpec {
            length: [7.0, 4.0],
            follow_robot: false,
            center: [2.0, 0.0],
            ..MapSpec::default()
        },
        fusion: FusionConfig {
            // No robot body to cut out of this synthetic ground.
            body_box: [[0.0, 0.0, 9.0], [0.0, 0.0, 9.0]],
            min_range: 0.0,
            ..FusionConfig::default()
        },
        // The windows alone: these tests are about the gates and the veto on a ground
        // seen densely everywhere, where the sparse views only pull the few subclusters'
        // centres away from it (the cell beside the step scores 0.35 with them).
        layer: LayerConfig {
            learn_sparse_views: 0,
            ..LayerConfig::default()
        },
        learning,
        learning_spans: spans,
        veto: veto.then(GeometricLimits::default),
        ..PipelineConfig::default()
    };
    let mut p = Pipeline::new(config, Box::new(encoder), model).unwrap();
    p.push(Frame::Transform {
        parent: "base_link",
        child: "lidar",
        stamp_ns: 0,
        transform: Isometry::new([0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]),
        is_static: true,
    })
    .unwrap();
    p
}

/// The robot at x at time t, then a cloud.
fn drive(p: &mut Pipeline, t: u64, x: f64, cloud: &(Vec<[f32; 3]>, Vec<[u8; 3]>)) {
    p.push(Frame::Transform {
        parent: "map",
        child: "base_link",
        stamp_ns: t,
        transform: Isometry::new([x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
        is_static: false,
    })
    .unwrap();
    // The cloud is in the lidar frame of the robot at x: shift it back.
    let xyz: Vec<[f32; 3]> = cloud
        .0
        .iter()
        .map(|p| [p[0] - x as f32, p[1], p[2]])
        .collect();
    p.push(Frame::Cloud {
        source: "/points",
        stamp_ns: t,
        frame: "lidar",
        points: Points {
            xyz: &xyz,
            rgb: Some(&cloud.1),
        },
    })
    .unwrap();
}

#[test]
fn learning_spans_and_dead_man_flags_decide_when_windows_are_learned() {
    let cloud = ground(false);
    // Spans: learning only within [1 s, 2 s) after the first frame (at t = 0).
    let mut p = pipeline(LearningGate::Spans, vec![[1.0, 2.0]], false);
    let mut learned = Vec::new();
    for (k, x) in [0.0, 0.5, 1.0, 1.5, 2.0].into_iter().enumerate() {
        drive(&mut p, k as u64 * S / 2, x, &cloud);
        learned.push(p.stats().windows_learned);
    }
    // Frames at 0, 0.5, 1.0, 1.5, 2.0 s: the ones at 1.0 and 1.5 s learn.
    assert_eq!(learned[0], 0);
    assert_eq!(learned[1], 0);
    assert!(learned[2] > 0 && learned[3] > learned[2], "{learned:?}");
    assert_eq!(learned[4], learned[3], "{learned:?}");

    // Dead-man flags (what the adapters make of a Joy button): off until held.
    let mut p = pipeline(LearningGate::Joy, Vec::new(), false);
    drive(&mut p, 0, 0.0, &cloud);
    assert_eq!(p.stats().windows_learned, 0);
    p.push(Frame::Teleop {
        stamp_ns: S / 4,
        on: true,
    })
    .unwrap();
    drive(&mut p, S / 2, 0.5, &cloud);
    let held = p.stats().windows_learned;
    assert!(held > 0);
    p.push(Frame::Teleop {
        stamp_ns: 3 * S / 4,
        on: false,
    })
    .unwrap();
    drive(&mut p, S, 1.0, &cloud);
    assert_eq!(p.stats().windows_learned, held);

    // Spans that cannot be: refused.
    let encoder = HandcraftedEncoder::default();
    let model = Birch::new(encoder.dim(), BirchParams::default()).unwrap();
    let bad = PipelineConfig {
        learning: LearningGate::Spans,
        learning_spans: vec![[2.0, 1.0]],
        ..PipelineConfig::default()
    };
    assert!(Pipeline::new(bad, Box::new(encoder), model).is_err());
}

#[test]
fn the_safety_veto_zeroes_what_the_geometry_rejects_and_nothing_else() {
    let cloud = ground(true);
    let layers: Vec<Vec<f32>> = [false, true]
        .into_iter()
        .map(|veto| {
            let mut p = pipeline(LearningGate::Always, Vec::new(), veto);
            // The robot drives over the step: experience says the step is fine.
            for (k, x) in [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
                .into_iter()
                .enumerate()
            {
                drive(&mut p, k as u64 * S / 10, x, &cloud);
            }
            p.finish().unwrap();
            assert_eq!(p.stats().veto_updates > 0, veto);
            p.map().layer(TRAVERSABILITY).unwrap().data().to_vec()
        })
        .collect();
    let (free, vetoed) = (&layers[0], &layers[1]);
    let nx = 70;
    let at = |v: &[f32], x: f64, y: f64| {
        let (ix, iy) = (((x + 1.5) / 0.1) as usize, ((y + 2.0) / 0.1) as usize);
        v[iy * nx + ix]
    };
    // Beside the step (x = 3 m) experience scores high — the robot drove over it —
    // but a 0.4 m step is beyond a Husky: the veto sets those cells to 0.
    let near_step = at(free, 2.95, 0.0);
    assert!(near_step >= 0.5, "experience alone: {near_step}");
    assert_eq!(at(vetoed, 2.95, 0.0), 0.0);
    // Away from the step nothing changes.
    assert_eq!(at(vetoed, 1.0, 0.0), at(free, 1.0, 0.0));
    assert!(at(free, 1.0, 0.0) >= 0.5);
    let changed = free
        .iter()
        .zip(vetoed)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert!(
        changed > 0 && changed < free.len() / 4,
        "{changed} cells changed"
    );
}

#[test]
fn the_operator_switch_stops_learning_and_a_recorded_copy_teaches_another_pipeline() {
    let cloud = ground(false);
    let mut p = pipeline(LearningGate::Always, Vec::new(), false);
    p.record_learned().unwrap();
    drive(&mut p, 0, 0.0, &cloud);
    drive(&mut p, S / 2, 0.5, &cloud);
    let samples = p.model().samples_seen();
    assert!(samples > 0);
    let learned = p.take_learned().unwrap().expect("recording is on");
    assert_eq!(learned.samples_seen(), samples);

    // Switched off: the gate says "always", the operator says no.
    p.set_learning_enabled(false);
    assert!(!p.is_learning());
    drive(&mut p, S, 1.0, &cloud);
    assert_eq!(p.model().samples_seen(), samples);
    assert!(p.take_learned().unwrap().unwrap().is_empty());
    p.set_learning_enabled(true);
    drive(&mut p, 3 * S / 2, 1.5, &cloud);
    assert!(p.model().samples_seen() > samples);

    // Another robot that never drove merges the copy: it holds the same samples and
    // scores the driven ground as the first one does.
    let mut other = pipeline(LearningGate::Spans, vec![[100.0, 101.0]], false);
    other.merge_experience(&learned).unwrap();
    assert_eq!(other.model().samples_seen(), samples);
    drive(&mut other, 0, 0.0, &cloud);
    drive(&mut other, S / 2, 0.5, &cloud);
    other.finish().unwrap();
    assert_eq!(
        other.model().samples_seen(),
        samples,
        "it learned nothing itself"
    );
    let layer = other.map().layer(TRAVERSABILITY).unwrap().data();
    assert!(
        layer.iter().any(|v| *v >= 0.5),
        "experience from the copy scores"
    );

    // A model of another dimension is refused and the current one kept.
    let wrong = Birch::new(3, BirchParams::default()).unwrap();
    assert!(other.replace_model(wrong).is_err());
    assert_eq!(other.model().samples_seen(), samples);
}

#[test]
fn a_cloud_waits_for_its_transform_and_is_skipped_only_past_the_tolerance() {
    let (xyz, rgb) = ground(false);
    let points = Points {
        xyz: &xyz,
        rgb: Some(&rgb),
    };
    let base_at = |p: &mut Pipeline, t: u64| {
        p.push(Frame::Transform {
            parent: "map",
            child: "base_link",
            stamp_ns: t,
            transform: Isometry::new([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            is_static: false,
        })
        .unwrap();
    };
    let mut p = pipeline(LearningGate::Always, Vec::new(), false);
    base_at(&mut p, 0);
    // The cloud at 0.1 s arrives before the robot's pose at 0.1 s (live, that happens).
    p.push(Frame::Cloud {
        source: "/points",
        stamp_ns: S / 10,
        frame: "lidar",
        points,
    })
    .unwrap();
    assert_eq!(p.stats().clouds + p.stats().clouds_skipped, 0, "it waits");
    base_at(&mut p, S / 10);
    assert_eq!(p.stats().clouds, 1);
    assert_eq!(p.stats().clouds_skipped, 0);

    // A cloud whose pose never comes is given up once the input is past the tolerance
    // (image_tolerance, 50 ms), not held forever.
    p.push(Frame::Cloud {
        source: "/points",
        stamp_ns: 2 * S / 10,
        frame: "lidar",
        points,
    })
    .unwrap();
    p.push(Frame::Teleop {
        stamp_ns: 3 * S / 10,
        on: true,
    })
    .unwrap();
    assert_eq!(p.stats().clouds_skipped, 1);
}
