//! Algorithm 1 on synthetic maps: what is learned is traversable, the rest is not, and
//! the incremental update equals a full recompute bit for bit.

use trav_birch::{Birch, BirchParams};
use trav_encoder::{Encoder, VaeEncoder};
use trav_gridmap::{GridGeometry, GridMap, Index, Region, Size};
use trav_mapping::elevation::{new_map, BLUE, ELEVATION, GREEN, RED};
use trav_traversability::{LayerConfig, Learner, TraversabilityLayer, TRAVERSABILITY};

/// Two textures, meeting at x = `split` cells: fine green stripes with a little relief
/// on the left, a coarse brown checkerboard on the right.
fn texture(ix: i64, iy: i64, split: i64) -> [f32; 4] {
    let h = 0.02 * (((ix * 7 + iy * 3) % 5) as f32);
    if ix < split {
        let stripe = ((ix + iy) / 2) % 2 == 0;
        if stripe {
            [0.25, 0.55, 0.2, h]
        } else {
            [0.35, 0.7, 0.25, h]
        }
    } else {
        let check = (ix.div_euclid(4) + iy.div_euclid(4)) % 2 == 0;
        if check {
            [0.55, 0.4, 0.25, 0.0]
        } else {
            [0.3, 0.2, 0.12, 0.0]
        }
    }
}

fn paint(map: &mut GridMap, origin_cells: (i64, i64), split: i64, only_unknown: bool) {
    let size = map.size();
    let mut layers = map.layers_data_mut(&[RED, GREEN, BLUE, ELEVATION]).unwrap();
    for iy in 0..size.ny {
        for ix in 0..size.nx {
            let c = iy * size.nx + ix;
            if only_unknown && !layers[3][c].is_nan() {
                continue;
            }
            let v = texture(
                ix as i64 + origin_cells.0,
                iy as i64 + origin_cells.1,
                split,
            );
            for k in 0..4 {
                layers[k][c] = v[k];
            }
        }
    }
}

fn window_at(ix: usize, iy: usize) -> Region {
    Region::new(Index::new(ix, iy), Size::new(16, 16))
}

fn mean_over(map: &GridMap, xs: std::ops::Range<usize>) -> f32 {
    let l = map.layer(TRAVERSABILITY).unwrap();
    let nx = map.size().nx;
    let (mut sum, mut n) = (0.0, 0);
    for iy in 10..map.size().ny - 10 {
        for ix in xs.clone() {
            let v = l.data()[iy * nx + ix];
            if !v.is_nan() {
                sum += v;
                n += 1;
            }
        }
    }
    sum / n as f32
}

fn model(encoder: &dyn Encoder) -> Birch {
    Birch::new(
        encoder.dim(),
        BirchParams {
            threshold: 0.3,
            ..BirchParams::default()
        },
    )
    .unwrap()
}

#[test]
fn the_learned_texture_is_traversable_the_other_not_until_it_is_learned() {
    let encoder = VaeEncoder::default_model().unwrap();
    let g = GridGeometry::new(0.1, Size::new(120, 80), [0.0, 0.0]).unwrap();
    let mut map = new_map(g, "map");
    paint(&mut map, (0, 0), 60, false);
    let config = LayerConfig::default();
    let learner = Learner::new(&config).unwrap();
    let mut experience = model(&encoder);
    // Drive along the left texture only.
    let left: Vec<Region> = (0..8).map(|k| window_at(4 + 4 * k, 30)).collect();
    let learned = learner
        .learn(&map, &left, &mut experience, &encoder)
        .unwrap();
    assert_eq!(learned.inserted, 8);
    let mut layer = TraversabilityLayer::new(config.clone()).unwrap();
    layer.update(&mut map, &experience, &encoder).unwrap();
    let (l, r) = (mean_over(&map, 10..50), mean_over(&map, 70..110));
    eprintln!("left learned: left {l:.3}, right {r:.3}");
    assert!(l >= config.tau, "the driven texture scores {l}");
    assert!(r < config.tau, "the other texture scores {r}");
    // Now drive the right texture too.
    let right: Vec<Region> = (0..8).map(|k| window_at(66 + 4 * k, 30)).collect();
    learner
        .learn(&map, &right, &mut experience, &encoder)
        .unwrap();
    layer.update(&mut map, &experience, &encoder).unwrap();
    let (l2, r2) = (mean_over(&map, 10..50), mean_over(&map, 70..110));
    eprintln!("both learned: left {l2:.3}, right {r2:.3}");
    assert!(l2 >= config.tau && r2 >= config.tau, "{l2} {r2}");
}

/// Bitwise equality of two layers (NaN where both are NaN).
fn same_layer(a: &GridMap, b: &GridMap) -> bool {
    let (x, y) = (
        a.layer(TRAVERSABILITY).unwrap(),
        b.layer(TRAVERSABILITY).unwrap(),
    );
    x.data()
        .iter()
        .zip(y.data())
        .all(|(p, q)| p.to_bits() == q.to_bits())
}

#[test]
fn incremental_updates_equal_a_full_recompute_bit_for_bit() {
    // The gap fill on and off, and a bound on the observed cells that binds.
    for config in [
        LayerConfig::default(),
        LayerConfig {
            fill_reach: 0,
            ..LayerConfig::default()
        },
        LayerConfig {
            min_observed: 0.8,
            step: 3,
            ..LayerConfig::default()
        },
    ] {
        incremental_equals_full(config);
    }
}

fn incremental_equals_full(config: LayerConfig) {
    let encoder = VaeEncoder::default_model().unwrap();
    let learner = Learner::new(&config).unwrap();
    let mut experience = model(&encoder);
    let g = GridGeometry::new(0.1, Size::new(100, 70), [0.0, 0.0]).unwrap();
    let mut map = new_map(g, "map");
    let mut origin = (0i64, 0i64);
    // Half the map seen at first; more appears as the "robot" moves.
    paint(&mut map, origin, 50, false);
    {
        let mut e = map.layer_mut(ELEVATION).unwrap();
        for iy in 0..70 {
            for ix in 75..100 {
                *e.get_mut(Index::new(ix, iy)).unwrap() = f32::NAN;
            }
        }
    }
    let mut layer = TraversabilityLayer::new(config.clone()).unwrap();
    let mut total_encoded = 0;
    for step in 0..8 {
        match step % 4 {
            // Learn a few windows under the robot.
            // Learn windows under the robot: both textures first, then the left one
            // again elsewhere (the right texture's subclusters stay as they were).
            0 => {
                let w: Vec<Region> = if step == 0 {
                    vec![
                        window_at(10, 20),
                        window_at(15, 20),
                        window_at(52, 20),
                        window_at(57, 20),
                    ]
                } else {
                    vec![window_at(20, 40), window_at(30, 44)]
                };
                let learned = learner.learn(&map, &w, &mut experience, &encoder).unwrap();
                assert_eq!(learned.inserted, w.len());
            }
            // The map follows the robot by 3 cells along x and 1 along y, then back by
            // 2 along x and 3 along y (windows leave the lattice on every side).
            1 => {
                let (dx, dy) = if step == 1 { (3, 1) } else { (-2, -3) };
                map.shift_by(dx, dy);
                origin = (origin.0 + dx, origin.1 + dy);
                paint(&mut map, origin, 50, true);
            }
            // A scan changes a patch of cells.
            2 => {
                let mut layers = map.layers_data_mut(&[RED, ELEVATION]).unwrap();
                for iy in 30..36 {
                    for ix in 40..47 {
                        layers[0][iy * 100 + ix] += 0.05;
                        layers[1][iy * 100 + ix] += 0.01;
                    }
                }
            }
            // Sub-millimetre drift, as a converged Kalman cell shows: below the
            // inputs' quantisation, so nothing needs re-encoding.
            _ => {
                let mut e = map.layer_mut(ELEVATION).unwrap();
                for v in e.data().iter_mut().take(3000) {
                    *v += 2e-5;
                }
            }
        }
        let stats = layer.update(&mut map, &experience, &encoder).unwrap();
        total_encoded += stats.encoded;
        let mut fresh_map = map.clone();
        let mut fresh = TraversabilityLayer::new(config.clone()).unwrap();
        let full = fresh.update(&mut fresh_map, &experience, &encoder).unwrap();
        eprintln!("step {step}: {stats:?}; full: encoded {}", full.encoded);
        assert!(
            same_layer(&map, &fresh_map),
            "step {step}: incremental differs from full"
        );
        if step == 0 {
            // Unknown cells (the unseen right part) stay NaN.
            let l = map.layer(TRAVERSABILITY).unwrap();
            assert!(l.data()[10 * 100 + 90].is_nan());
            assert!(l.data()[10 * 100 + 20] >= 0.0);
        }
        if step % 4 == 3 {
            assert_eq!(
                stats.encoded, 0,
                "no change above the quantisation, nothing re-encoded"
            );
            assert_eq!(stats.searched_all + stats.searched_changed, 0);
        }
        if step == 4 {
            assert!(
                stats.searched_changed > 0,
                "windows kept their nearest: {stats:?}"
            );
        }
        if step > 0 && step % 4 == 2 {
            assert!(
                stats.encoded < full.encoded / 3,
                "only the windows over the changed cells"
            );
        }
    }
    assert!(total_encoded > 0);
    let l = map.layer(TRAVERSABILITY).unwrap();
    assert!(l.data().iter().any(|v| *v > 0.0));
}

#[test]
fn impossible_layer_configurations_are_refused() {
    for (config, needle) in [
        (
            LayerConfig {
                window: 8,
                ..LayerConfig::default()
            },
            "window",
        ),
        (
            LayerConfig {
                step: 16,
                ..LayerConfig::default()
            },
            "step",
        ),
        (
            LayerConfig {
                epsilon: Some(0.0),
                ..LayerConfig::default()
            },
            "epsilon",
        ),
        (
            LayerConfig {
                max_unknown: 1.0,
                ..LayerConfig::default()
            },
            "max_unknown",
        ),
    ] {
        let e = TraversabilityLayer::new(config).err().unwrap();
        assert!(e.contains(needle), "{e}");
    }
    let encoder = VaeEncoder::default_model().unwrap();
    let wrong = Birch::new(3, BirchParams::default()).unwrap();
    let mut map = new_map(
        GridGeometry::new(0.1, Size::new(40, 40), [0.0, 0.0]).unwrap(),
        "map",
    );
    let mut layer = TraversabilityLayer::new(LayerConfig::default()).unwrap();
    let e = layer
        .update(&mut map, &wrong, &encoder)
        .unwrap_err()
        .to_string();
    assert!(e.contains("32-d") && e.contains("3-d"), "{e}");
}

/// The int8 engine reads heights in 1 cm steps: a few millimetres of change leave most
/// windows' input codes as they were, and those windows keep their latents — still
/// equal, bit for bit, to a full recompute.
#[test]
fn windows_whose_input_codes_did_not_change_keep_their_latents_exactly() {
    let encoder = trav_encoder::QuantisedVae::default_model().unwrap();
    let config = LayerConfig::default();
    let learner = Learner::new(&config).unwrap();
    let mut experience = model(&encoder);
    let g = GridGeometry::new(0.1, Size::new(90, 60), [0.0, 0.0]).unwrap();
    let mut map = new_map(g, "map");
    paint(&mut map, (0, 0), 45, false);
    let learned = learner
        .learn(
            &map,
            &[window_at(10, 20), window_at(50, 30)],
            &mut experience,
            &encoder,
        )
        .unwrap();
    assert_eq!(learned.inserted, 2);
    let mut layer = TraversabilityLayer::new(config.clone()).unwrap();
    layer.update(&mut map, &experience, &encoder).unwrap();
    let (mut reused, mut encoded) = (0, 0);
    for step in 0..6 {
        // A slow rise of 3 mm per update under part of the map: every window over it
        // changed, and its codes only every few steps.
        {
            let mut e = map.layer_mut(ELEVATION).unwrap();
            for iy in 15..40 {
                for ix in 20..60 {
                    *e.get_mut(Index::new(ix, iy)).unwrap() += 0.003 * ((ix % 3) as f32);
                }
            }
        }
        if step == 3 {
            map.shift_by(2, -1);
            paint(&mut map, (2, -1), 45, true);
        }
        let stats = layer.update(&mut map, &experience, &encoder).unwrap();
        let mut fresh_map = map.clone();
        TraversabilityLayer::new(config.clone())
            .unwrap()
            .update(&mut fresh_map, &experience, &encoder)
            .unwrap();
        eprintln!("step {step}: {stats:?}");
        assert!(
            same_layer(&map, &fresh_map),
            "step {step}: incremental differs from full"
        );
        reused += stats.reused;
        encoded += stats.encoded;
    }
    assert!(reused > 0, "no window kept its latent");
    assert!(encoded > 0, "no window's codes changed");
}
