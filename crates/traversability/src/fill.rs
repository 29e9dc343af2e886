//! Filling the gaps of the fused map before its windows are read.
//!
//! Why: beyond a few metres a spinning LiDAR's rings hit the ground metres apart, so
//! most 16 × 16 windows there have a band of unknown cells between two rings, and a
//! window with more than a few unknown cells cannot be encoded. The reference
//! implementation inpaints the sub-map; trav fills each channel's unknown cells from
//! their known neighbours, ring by ring outwards ("onion peeling"): every unknown cell
//! with a known 8-neighbour takes the mean of its known 8-neighbours, then the cells
//! next to those, up to `reach` rings. A gap up to 2 · `reach` cells wide closes from
//! both sides; ground further than `reach` cells from anything observed stays unknown.
//!
//! Only the encoder's input is filled: the layer is still written on observed cells
//! only. The fill is a pure function of the layer (each ring reads only the cells
//! known before it), so an incremental update that compares filled inputs stays equal
//! to a full recompute.

/// Fills `layer`'s NaN cells (an `nx`-wide row-major grid) within `reach` rings of a
/// known cell; the others stay NaN.
pub fn fill_gaps(layer: &mut [f32], nx: usize, reach: usize) {
    fill_alike(&mut [layer], nx, reach);
}

/// [`fill_gaps`] of several layers at once: layers with the same unknown cells (the
/// colour channels, seen by the same camera) share their rings, which are most of the
/// work. Each layer gets the bits `fill_gaps` alone would give it.
pub fn fill_layers(layers: &mut [&mut [f32]], nx: usize, reach: usize) {
    use rayon::prelude::*;
    // Layers holding an infinity fill alone: a mean over ±∞ can be NaN, which leaves
    // that cell unknown in that layer only.
    let infinite: Vec<bool> = layers
        .par_iter()
        .map(|l| l.iter().any(|v| v.is_infinite()))
        .collect();
    // Each layer's group: the first earlier layer it shares its unknown cells with.
    let mut group_of: Vec<usize> = Vec::with_capacity(layers.len());
    for k in 0..layers.len() {
        let shares = |g: usize| !infinite[g] && !infinite[k] && same_unknown(layers[g], layers[k]);
        let leader = (0..k).find(|&g| group_of[g] == g && shares(g)).unwrap_or(k);
        group_of.push(leader);
    }
    let mut groups: Vec<Vec<&mut [f32]>> = (0..layers.len()).map(|_| Vec::new()).collect();
    for (layer, &g) in layers.iter_mut().zip(&group_of) {
        groups[g].push(&mut **layer);
    }
    groups
        .into_par_iter()
        .filter(|g| !g.is_empty())
        .for_each(|mut g| fill_alike(&mut g, nx, reach));
}

/// Whether `a` and `b` are unknown (NaN) at the same cells.
fn same_unknown(a: &[f32], b: &[f32]) -> bool {
    use rayon::prelude::*;
    const CELLS: usize = 1 << 14;
    a.len() == b.len()
        && a.par_chunks(CELLS).zip(b.par_chunks(CELLS)).all(|(a, b)| {
            a.iter()
                .zip(b)
                .fold(true, |same, (x, y)| same & (x.is_nan() == y.is_nan()))
        })
}

/// The onion peeling of layers whose unknown cells are the same and stay the same as
/// they fill (the first layer's cells decide).
fn fill_alike(layers: &mut [&mut [f32]], nx: usize, reach: usize) {
    let Some(first) = layers.first() else {
        return;
    };
    if reach == 0 || nx == 0 || first.is_empty() {
        return;
    }
    let (len, ny) = (first.len(), first.len() / nx);
    let mut known: Vec<bool> = first.iter().map(|v| !v.is_nan()).collect();
    // The first ring: unknown cells with a known neighbour.
    let mut ring: Vec<u32> = (0..len)
        .filter(|&i| {
            let mut near = false;
            !known[i] && {
                each_neighbour(i, nx, ny, |j| near |= known[j]);
                near
            }
        })
        .map(|i| i as u32)
        .collect();
    // Cells already in a ring, so that the next ring lists each cell once.
    let mut queued = vec![false; len];
    for &i in &ring {
        queued[i as usize] = true;
    }
    let mut values = Vec::with_capacity(ring.len());
    for pass in 0..reach {
        if ring.is_empty() {
            break;
        }
        for layer in layers.iter_mut() {
            values.clear();
            values.extend(
                ring.iter()
                    .map(|&i| neighbour_mean(layer, i as usize, nx, ny)),
            );
            for (&i, &v) in ring.iter().zip(&values) {
                layer[i as usize] = v;
            }
        }
        for &i in &ring {
            known[i as usize] = !layers[0][i as usize].is_nan();
        }
        if pass + 1 == reach {
            break;
        }
        let mut next = Vec::with_capacity(ring.len() + 8);
        for &i in &ring {
            each_neighbour(i as usize, nx, ny, |j| {
                if !known[j] && !queued[j] {
                    queued[j] = true;
                    next.push(j as u32);
                }
            });
        }
        // Cell order, so that the result does not depend on the order of discovery
        // (it does not anyway: each ring reads only earlier rings).
        next.sort_unstable();
        ring = next;
    }
}

/// The mean of cell `i`'s known 8-neighbours, summed in `f64` in neighbour order.
#[inline(always)]
fn neighbour_mean(layer: &[f32], i: usize, nx: usize, ny: usize) -> f32 {
    let (mut sum, mut n) = (0.0f64, 0u32);
    each_neighbour(i, nx, ny, |j| {
        let v = layer[j];
        if !v.is_nan() {
            sum += v as f64;
            n += 1;
        }
    });
    (sum / n.max(1) as f64) as f32
}

/// Calls `f` on the 8-neighbours of cell `i` inside the grid, row above first, left to
/// right (the order the means are summed in).
#[inline(always)]
fn each_neighbour(i: usize, nx: usize, ny: usize, mut f: impl FnMut(usize)) {
    let (x, y) = (i % nx, i / nx);
    if x > 0 && y > 0 && x + 1 < nx && y + 1 < ny {
        let (up, down) = (i - nx, i + nx);
        for j in [up - 1, up, up + 1, i - 1, i + 1, down - 1, down, down + 1] {
            f(j);
        }
        return;
    }
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (a, b) = (x as i64 + dx, y as i64 + dy);
            if (dx, dy) != (0, 0) && a >= 0 && b >= 0 && a < nx as i64 && b < ny as i64 {
                f(b as usize * nx + a as usize);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: f32 = f32::NAN;

    /// The fill as first written (one layer, generic neighbour iterator): the
    /// reference the fast paths must equal bit for bit.
    /// Fills `layer`'s NaN cells (an `nx`-wide row-major grid) within `reach` rings of a
    /// known cell; the others stay NaN.
    fn reference_fill(layer: &mut [f32], nx: usize, reach: usize) {
        if reach == 0 || nx == 0 || layer.is_empty() {
            return;
        }
        let ny = layer.len() / nx;
        let unknown = |v: f32| v.is_nan();
        // The first ring: unknown cells with a known neighbour.
        let mut ring: Vec<u32> = (0..layer.len())
            .filter(|&i| unknown(layer[i]) && neighbours(i, nx, ny).any(|j| !unknown(layer[j])))
            .map(|i| i as u32)
            .collect();
        // Cells already in a ring, so that the next ring lists each cell once.
        let mut queued = vec![false; layer.len()];
        for &i in &ring {
            queued[i as usize] = true;
        }
        let mut values = Vec::with_capacity(ring.len());
        for pass in 0..reach {
            if ring.is_empty() {
                break;
            }
            values.clear();
            values.extend(ring.iter().map(|&i| {
                let (sum, n) = neighbours(i as usize, nx, ny)
                    .map(|j| layer[j])
                    .filter(|v| !v.is_nan())
                    .fold((0.0f64, 0u32), |(s, n), v| (s + v as f64, n + 1));
                (sum / n.max(1) as f64) as f32
            }));
            for (&i, &v) in ring.iter().zip(&values) {
                layer[i as usize] = v;
            }
            if pass + 1 == reach {
                break;
            }
            let mut next = Vec::with_capacity(ring.len() + 8);
            for &i in &ring {
                for j in neighbours(i as usize, nx, ny) {
                    if unknown(layer[j]) && !queued[j] {
                        queued[j] = true;
                        next.push(j as u32);
                    }
                }
            }
            // Cell order, so that the result does not depend on the order of discovery
            // (it does not anyway: each ring reads only earlier rings).
            next.sort_unstable();
            ring = next;
        }
    }

    /// The 8-neighbours of cell `i` inside the grid.
    fn neighbours(i: usize, nx: usize, ny: usize) -> impl Iterator<Item = usize> {
        let (x, y) = ((i % nx) as i64, (i / nx) as i64);
        (-1i64..=1)
            .flat_map(move |dy| (-1i64..=1).map(move |dx| (x + dx, y + dy)))
            .filter(move |&(a, b)| {
                (a, b) != (x, y) && a >= 0 && b >= 0 && a < nx as i64 && b < ny as i64
            })
            .map(move |(a, b)| b as usize * nx + a as usize)
    }

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Random maps with LiDAR-like gaps (random rows and blobs unknown), several
    /// layers sharing a mask or not, one with infinities: every layer equals the
    /// reference fill of it alone, bit for bit.
    #[test]
    fn fill_layers_equals_filling_each_layer_alone() {
        let mut seed = 3u64;
        for (nx, ny, reach) in [(37, 23, 16), (16, 16, 3), (64, 41, 1), (5, 1, 4), (1, 7, 2)] {
            let mask: Vec<bool> = (0..nx * ny)
                .map(|i| (i / nx) % 5 == 2 || lcg(&mut seed) < 0.55)
                .collect();
            let mut layers: Vec<Vec<f32>> = (0..5)
                .map(|k| {
                    (0..nx * ny)
                        .map(|i| {
                            let own = k == 3 && lcg(&mut seed) < 0.1;
                            if mask[i] || own {
                                N
                            } else {
                                100.0 * lcg(&mut seed) - 50.0
                            }
                        })
                        .collect()
                })
                .collect();
            if let Some(v) = layers[4].iter_mut().find(|v| !v.is_nan()) {
                *v = f32::INFINITY;
            }
            if let Some(v) = layers[4].iter_mut().rev().find(|v| !v.is_nan()) {
                *v = f32::NEG_INFINITY;
            }
            let want: Vec<Vec<f32>> = layers
                .iter()
                .map(|l| {
                    let mut l = l.clone();
                    reference_fill(&mut l, nx, reach);
                    l
                })
                .collect();
            let mut views: Vec<&mut [f32]> = layers.iter_mut().map(|l| &mut l[..]).collect();
            fill_layers(&mut views, nx, reach);
            for (k, (got, want)) in layers.iter().zip(&want).enumerate() {
                let bits = |l: &[f32]| l.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(got),
                    bits(want),
                    "layer {k} of {nx}×{ny}, reach {reach}"
                );
            }
        }
    }

    /// A gap of three columns between two "rings" of constant value closes from both
    /// sides: the outer columns take their neighbours' values, the middle one their
    /// mean.
    #[test]
    fn a_gap_between_rings_closes_from_both_sides() {
        let nx = 5;
        let mut layer = vec![];
        for _ in 0..3 {
            layer.extend_from_slice(&[1.0, N, N, N, 3.0]);
        }
        fill_gaps(&mut layer, nx, 2);
        for row in layer.chunks(nx) {
            assert_eq!(row, [1.0, 1.0, 2.0, 3.0, 3.0]);
        }
    }

    /// Cells further than `reach` rings from anything known stay unknown; with reach 0
    /// nothing is filled.
    #[test]
    fn fill_stops_after_reach_rings() {
        let nx = 6;
        let mut layer = vec![N; 6];
        layer[0] = 5.0;
        let mut none = layer.clone();
        fill_gaps(&mut none, nx, 0);
        assert!(none[1..].iter().all(|v| v.is_nan()));
        fill_gaps(&mut layer, nx, 3);
        assert_eq!(&layer[..4], [5.0, 5.0, 5.0, 5.0]);
        assert!(layer[4].is_nan() && layer[5].is_nan());
    }

    /// A known cell is never changed, and a cell whose known neighbours differ takes
    /// their mean (diagonals included).
    #[test]
    fn known_cells_stay_and_holes_take_the_mean_of_their_known_neighbours() {
        let nx = 3;
        let mut layer = vec![1.0, 2.0, 3.0, 4.0, N, 6.0, 7.0, 8.0, 9.0];
        let before = layer.clone();
        fill_gaps(&mut layer, nx, 4);
        assert_eq!(layer[4], 5.0);
        for (k, (a, b)) in layer.iter().zip(&before).enumerate() {
            if k != 4 {
                assert_eq!(a, b);
            }
        }
    }
}
