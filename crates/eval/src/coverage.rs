//! How much of what the robot saw near its drive a method judged: the share of
//! observed cells within a radius of the driven cells that have a value.
//!
//! Why this figure: beyond a dozen metres a LiDAR sees the ground in sparse rings and
//! no method can be asked to judge it, but a planner needs an answer on the ground the
//! robot is about to drive, which lies near where it has driven.

/// Judged / observed cells within `radius` cells (Euclidean) of a driven cell, on an
/// `nx`-wide row-major grid; `None` when no observed cell is that near. A cell is
/// observed where `observed` is not NaN, judged where `values` is not NaN, driven
/// where `driven` is 1.
pub fn coverage_near_drive(
    nx: usize,
    observed: &[f32],
    values: &[f32],
    driven: &[f32],
    radius: f64,
) -> Option<f64> {
    let d2 = squared_distance_to(nx, driven, |v| v == 1.0);
    let r2 = radius * radius;
    let (mut seen, mut judged) = (0u64, 0u64);
    for i in 0..observed.len() {
        if d2[i] <= r2 && !observed[i].is_nan() {
            seen += 1;
            judged += u64::from(!values[i].is_nan());
        }
    }
    (seen > 0).then(|| judged as f64 / seen as f64)
}

/// The exact squared Euclidean distance (in cells) of every cell to the nearest cell
/// where `source` holds; ∞ where none does. Felzenszwalb and Huttenlocher's two
/// passes of lower envelopes of parabolas, O(cells).
fn squared_distance_to(nx: usize, layer: &[f32], source: impl Fn(f32) -> bool) -> Vec<f64> {
    let ny = layer.len().checked_div(nx).unwrap_or(0);
    let mut d: Vec<f64> = layer
        .iter()
        .map(|&v| if source(v) { 0.0 } else { f64::INFINITY })
        .collect();
    let mut line = Vec::new();
    for x in 0..nx {
        line.clear();
        line.extend((0..ny).map(|y| d[y * nx + x]));
        let out = envelope(&line);
        for (y, v) in out.into_iter().enumerate() {
            d[y * nx + x] = v;
        }
    }
    for row in d.chunks_mut(nx.max(1)) {
        let out = envelope(row);
        row.copy_from_slice(&out);
    }
    d
}

/// One dimension of the transform: out[q] = min_p (q − p)² + f[p].
fn envelope(f: &[f64]) -> Vec<f64> {
    let n = f.len();
    let mut out = vec![f64::INFINITY; n];
    let finite: Vec<usize> = (0..n).filter(|&p| f[p].is_finite()).collect();
    if finite.is_empty() {
        return out;
    }
    // The parabolas of the lower envelope (their roots v) and where each one starts
    // to be the lowest (z[k], with z[k + 1] its end).
    let meet = |q: usize, p: usize| -> f64 {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    let mut v: Vec<usize> = vec![finite[0]];
    let mut z: Vec<f64> = vec![f64::NEG_INFINITY, f64::INFINITY];
    for &q in &finite[1..] {
        let mut s = meet(q, v[v.len() - 1]);
        while s <= z[v.len() - 1] {
            v.pop();
            z.pop();
            s = meet(q, v[v.len() - 1]);
        }
        z.pop();
        v.push(q);
        z.push(s);
        z.push(f64::INFINITY);
    }
    let mut k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        *o = (q as f64 - p as f64).powi(2) + f[p];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against brute force on a small grid with a few driven cells.
    #[test]
    fn distances_equal_brute_force() {
        let (nx, ny) = (13usize, 9usize);
        let mut layer = vec![f32::NAN; nx * ny];
        for &(x, y) in &[(2usize, 3usize), (10, 1), (7, 7), (12, 8)] {
            layer[y * nx + x] = 1.0;
        }
        let d = squared_distance_to(nx, &layer, |v| v == 1.0);
        for y in 0..ny {
            for x in 0..nx {
                let brute = (0..nx * ny)
                    .filter(|&j| layer[j] == 1.0)
                    .map(|j| {
                        ((j % nx) as f64 - x as f64).powi(2) + ((j / nx) as f64 - y as f64).powi(2)
                    })
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(d[y * nx + x], brute, "cell ({x}, {y})");
            }
        }
    }

    /// One driven cell in a row of five observed cells, radius 2: the four cells within
    /// reach (and the driven one), of which three are judged.
    #[test]
    fn coverage_counts_observed_cells_within_the_radius() {
        let nx = 6;
        let driven = [1.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN, f32::NAN];
        let observed = [0.0, 0.0, 0.0, 0.0, 0.0, f32::NAN];
        let values = [0.5, f32::NAN, 0.2, 0.9, 0.9, 0.9];
        // Within 2 cells: cells 0, 1, 2 observed; judged 0 and 2.
        let c = coverage_near_drive(nx, &observed, &values, &driven, 2.0).unwrap();
        assert!((c - 2.0 / 3.0).abs() < 1e-12);
        let none = [f32::NAN; 6];
        assert!(coverage_near_drive(nx, &observed, &values, &none, 2.0).is_none());
    }
}
