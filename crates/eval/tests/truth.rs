//! The ground truth of a tiny simulated world: pillars of labelled points, the driven
//! set from the footprint over the class map, and clear errors on recordings without
//! ground truth.

use trav_eval::{ground_truth_from_bag, DrivenGate, EvalError, TruthOptions};
use trav_rosbag::mcap_bag::{BagWriter, Durability};
use trav_rosbag::msg::Bool;
use trav_sim::{record, RecordOptions, WorldSpec};

fn world() -> WorldSpec {
    world_with("")
}

/// The tiny world; `trajectory_extra` goes into its `[trajectory]` table.
fn world_with(trajectory_extra: &str) -> WorldSpec {
    let tex = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/textures/sim");
    let text = format!(
        r#"
name = "tiny"
seed = 5
extent = {{ min = [0.0, 0.0], max = [30.0, 20.0] }}
[[classes]]
name = "grass"
[[classes]]
name = "path"
[[classes]]
name = "rock"
obstacle = true
[[materials]]
name = "lawn"
texture = "{tex}/grass--temp_grass_mod_04.jpg"
class = "grass"
[[materials]]
name = "gravel"
texture = "{tex}/gravel--temp_dirt_gravel_b.jpg"
class = "path"
[[regions]]
material = "lawn"
everywhere = true
[[regions]]
material = "gravel"
polyline = [[0.0, 10.0], [30.0, 10.0]]
width = 3.0
[[obstacles]]
kind = "rock"
position = [10.0, 6.0]
scale = 2.0
[trajectory]
waypoints = [[3.0, 10.0], [9.0, 10.0], [9.0, 15.0]]
speed = 1.0
{trajectory_extra}
[sensors]
lidar = "vlp_16"
camera = {{ width = 160, height = 120, hfov = 80.0 }}
"#
    );
    WorldSpec::from_toml(&text, "tiny").unwrap()
}

#[test]
fn pillars_and_the_driven_set_of_a_simulated_drive() {
    let dir = std::env::temp_dir().join(format!("trav-eval-truth-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    record(&world(), &dir, &RecordOptions::default(), &mut |_, _| {}).unwrap();
    let truth = ground_truth_from_bag(&dir, &TruthOptions::default()).unwrap();
    std::fs::remove_dir_all(&dir).ok();

    let legend = &truth.legend;
    let (grass, path, rock) = (0u16, 1u16, 2u16);
    assert_eq!(legend.name(path), "path");
    assert!(legend.classes[rock as usize].obstacle);
    // The drive: 6 m of path, then 5 m north onto the grass (the path's edge is at
    // y = 11.5 and the footprint 0.5 m long: grass from about t = 7.5 s).
    let drives = truth.timeline.first_drives();
    assert_eq!(
        drives.iter().map(|d| d.1).collect::<Vec<_>>(),
        [path, grass],
        "{drives:?}"
    );
    let t0 = truth.span_ns.0;
    let grass_at = (drives[1].0 - t0) as f64 * 1e-9;
    assert!(
        (7.0..10.0).contains(&grass_at),
        "grass first driven at {grass_at} s"
    );

    let pillars = &truth.pillars;
    let cell = |x: f64, y: f64| {
        let g = pillars.geometry();
        g.linear(g.index_of([x, y]).unwrap()).unwrap()
    };
    let path_only = 1u64 << path;
    let both = path_only | 1 << grass;
    // On the path ahead of the robot: traversable once the path is driven.
    let on_path = cell(14.05, 10.05);
    assert_eq!(pillars.classes(on_path), path_only);
    assert_eq!(pillars.label(on_path, path_only), Some(true));
    assert_eq!(pillars.label(on_path, 0), Some(false));
    // Lawn beside it: traversable only once the grass is driven too.
    let on_grass = cell(14.05, 14.05);
    assert_eq!(pillars.classes(on_grass), 1 << grass);
    assert_eq!(pillars.label(on_grass, path_only), Some(false));
    assert_eq!(pillars.label(on_grass, both), Some(true));
    // The rock's pillar holds rock points: never traversable.
    let on_rock = cell(10.05, 6.05);
    assert!(pillars.classes(on_rock) & 1 << rock != 0);
    assert_eq!(pillars.label(on_rock, both), Some(false));
    assert!(pillars.observed_cells() > 10_000);
}

#[test]
fn a_recording_without_ground_truth_is_refused_naming_what_is_missing() {
    let dir = std::env::temp_dir().join(format!("trav-eval-nogt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut bag = BagWriter::create(&dir).unwrap();
    bag.add_topic::<Bool>("/teleop", Durability::Volatile)
        .unwrap();
    bag.write("/teleop", 1, &Bool { data: true }).unwrap();
    bag.finish().unwrap();
    let err = ground_truth_from_bag(&dir, &TruthOptions::default()).unwrap_err();
    std::fs::remove_dir_all(&dir).ok();
    assert!(matches!(err, EvalError::Truth(_)));
    let text = err.to_string();
    assert!(
        text.contains("/sim/ground_truth") && text.contains("trav sim"),
        "{text}"
    );
    let bad = TruthOptions {
        resolution: 0.0,
        ..TruthOptions::default()
    };
    assert!(ground_truth_from_bag(&dir, &bad).is_err());
}

#[test]
fn only_ground_driven_while_learning_is_on_counts() {
    // Teleoperated for the first 5 s only: the path, not the grass reached at ~7.5 s.
    let dir = std::env::temp_dir().join(format!("trav-eval-gate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let options = RecordOptions {
        duration: Some(10.0),
        ..RecordOptions::default()
    };
    record(
        &world_with("teleop = [[0.0, 5.0]]"),
        &dir,
        &options,
        &mut |_, _| {},
    )
    .unwrap();
    let driven = |gate: DrivenGate| {
        let truth = ground_truth_from_bag(
            &dir,
            &TruthOptions {
                gate,
                ..TruthOptions::default()
            },
        )
        .unwrap();
        truth
            .timeline
            .first_drives()
            .iter()
            .map(|d| d.1)
            .collect::<Vec<u16>>()
    };
    let (grass, path) = (0u16, 1u16);
    assert_eq!(driven(DrivenGate::Always), [path, grass]);
    assert_eq!(driven(DrivenGate::Flag("/teleop".into())), [path]);
    assert_eq!(driven(DrivenGate::Spans(vec![[0.0, 5.0]])), [path]);
    // From 8.5 s the footprint (0.99 m long, heading north from y = 10) is past the
    // path's edge at y = 11.5.
    assert_eq!(driven(DrivenGate::Spans(vec![[8.5, 10.0]])), [grass]);
    std::fs::remove_dir_all(&dir).ok();
}
