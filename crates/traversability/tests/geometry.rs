//! The geometric check on elevation layers of known shape.

use trav_traversability::{geometric_traversability, GeometricLimits};

const N: usize = 40;
const RES: f64 = 0.1;

fn layer(height: impl Fn(f64, f64) -> f32) -> Vec<f32> {
    let mut z = vec![0.0; N * N];
    for iy in 0..N {
        for ix in 0..N {
            z[iy * N + ix] = height(ix as f64 * RES, iy as f64 * RES);
        }
    }
    z
}

fn at(v: &[f32], ix: usize, iy: usize) -> f32 {
    v[iy * N + ix]
}

#[test]
fn a_gentle_incline_is_traversable_and_a_steep_one_is_not() {
    let limits = GeometricLimits::default();
    for (deg, expected) in [(0.0f64, 1.0), (10.0, 1.0), (30.0, 0.0)] {
        let t = deg.to_radians().tan();
        let g = geometric_traversability(&layer(|x, _| (x * t) as f32), N, N, RES, &limits);
        assert!(
            (at(&g.slope_deg, 20, 20) - deg as f32).abs() < 0.01,
            "slope {} for {deg}°",
            at(&g.slope_deg, 20, 20)
        );
        assert!(at(&g.roughness, 20, 20) < 1e-4);
        assert_eq!(at(&g.traversable, 20, 20), expected, "{deg}°");
    }
}

#[test]
fn a_kerb_blocks_the_cells_within_the_radius_of_it() {
    let limits = GeometricLimits::default();
    let z = layer(|x, _| if x >= 2.0 { 0.25 } else { 0.0 });
    let g = geometric_traversability(&z, N, N, RES, &limits);
    let r = (limits.radius / RES).round() as usize;
    // The step lies between columns 19 and 20.
    assert_eq!(at(&g.traversable, 19 - r, 20), 0.0);
    assert_eq!(at(&g.traversable, 20 + r, 20), 0.0);
    assert!((at(&g.step, 20 + r, 20) - 0.25).abs() < 1e-6);
    assert_eq!(at(&g.traversable, 21 + r, 20), 1.0);
    assert_eq!(at(&g.traversable, 18 - r, 20), 1.0);
}

#[test]
fn rough_ground_is_not_traversable() {
    let limits = GeometricLimits::default();
    // ±0.1 m checkerboard: RMS 0.1 m about the plane; every step is 0.2 m too.
    let z = layer(|x, y| {
        if ((x / RES).round() as i64 + (y / RES).round() as i64) % 2 == 0 {
            0.1
        } else {
            -0.1
        }
    });
    let g = geometric_traversability(&z, N, N, RES, &limits);
    assert!((at(&g.roughness, 20, 20) - 0.1).abs() < 0.01);
    assert_eq!(at(&g.traversable, 20, 20), 0.0);
}

#[test]
fn unknown_cells_stay_unknown_and_sparse_surroundings_are_not_judged() {
    let limits = GeometricLimits::default();
    let mut z = layer(|_, _| 0.0);
    z[20 * N + 20] = f32::NAN;
    // A lone known cell in an unknown region.
    for iy in 0..12 {
        for ix in 0..12 {
            z[iy * N + ix] = f32::NAN;
        }
    }
    z[5 * N + 5] = 0.0;
    let g = geometric_traversability(&z, N, N, RES, &limits);
    assert!(at(&g.traversable, 20, 20).is_nan());
    assert_eq!(at(&g.traversable, 21, 20), 1.0);
    assert!(at(&g.traversable, 5, 5).is_nan());
}
