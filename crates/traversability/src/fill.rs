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

#[cfg(test)]
mod tests {
    use super::*;

    const N: f32 = f32::NAN;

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
