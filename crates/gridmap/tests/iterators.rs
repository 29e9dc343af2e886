use std::collections::HashSet;

use proptest::prelude::*;
use trav_gridmap::{EdgePolicy, GridGeometry, Index, Region, Size, WindowSpec};

fn geometry(nx: usize, ny: usize) -> GridGeometry {
    GridGeometry::new(0.1, Size::new(nx, ny), [-1.0, 2.0]).unwrap()
}

fn all_unique_and_inside(cells: &[Index], g: &GridGeometry) -> Result<(), TestCaseError> {
    let set: HashSet<_> = cells.iter().collect();
    prop_assert_eq!(set.len(), cells.len(), "a cell was yielded twice");
    for c in cells {
        prop_assert!(g.contains_index(*c), "cell {:?} outside", c);
    }
    Ok(())
}

#[test]
fn cells_are_in_memory_order() {
    let g = geometry(3, 2);
    let cells: Vec<_> = g.cells().collect();
    let offsets: Vec<_> = cells.iter().map(|c| g.linear(*c).unwrap()).collect();
    assert_eq!(offsets, vec![0, 1, 2, 3, 4, 5]);
    assert_eq!(g.cells().len(), 6);
}

#[test]
fn bresenham_line_is_connected_and_has_both_ends() {
    let g = geometry(20, 20);
    let cells: Vec<_> =
        trav_gridmap::iter::LineIter::between_indices(&g, (1, 2), (15, 7)).collect();
    assert_eq!(cells.first(), Some(&Index::new(1, 2)));
    assert_eq!(cells.last(), Some(&Index::new(15, 7)));
    assert_eq!(cells.len(), 15, "one cell per step along the major axis");
    for w in cells.windows(2) {
        let (dx, dy) = (
            w[1].ix as i64 - w[0].ix as i64,
            w[1].iy as i64 - w[0].iy as i64,
        );
        assert!(dx.abs() <= 1 && dy.abs() <= 1 && (dx, dy) != (0, 0));
    }
}

#[test]
fn polygon_takes_cells_with_centre_inside() {
    let g = GridGeometry::new(1.0, Size::new(10, 10), [0.0, 0.0]).unwrap();
    // Triangle with the right angle at (0,0): centres (i+.5, j+.5) with i+j+1 < 6.
    let cells: HashSet<_> = g.polygon(&[[0.0, 0.0], [6.0, 0.0], [0.0, 6.0]]).collect();
    let expect: HashSet<_> = g.cells().filter(|c| (c.ix + c.iy + 1) < 6).collect();
    assert_eq!(cells, expect);
    assert_eq!(
        g.polygon(&[[0.0, 0.0], [1.0, 1.0]]).count(),
        0,
        "two vertices make no area"
    );
}

#[test]
fn sliding_windows_inside_match_the_reference_counts() {
    let g = geometry(1000, 1000);
    let spec = WindowSpec::square(16, 2, EdgePolicy::Inside);
    let windows = g.sliding_windows(spec).unwrap();
    assert_eq!(windows.grid_size(), (493, 493));
    assert_eq!(windows.count(), 493 * 493);
    assert!(g
        .sliding_windows(WindowSpec::square(16, 0, EdgePolicy::Inside))
        .is_err());
    assert_eq!(
        geometry(10, 10)
            .sliding_windows(WindowSpec::square(16, 2, EdgePolicy::Inside))
            .unwrap()
            .count(),
        0
    );
}

proptest! {
    #[test]
    fn region_iterator_covers_each_cell_once(nx in 1usize..40, ny in 1usize..40, x0 in 0usize..40, y0 in 0usize..40, w in 0usize..40, h in 0usize..40) {
        let g = geometry(nx, ny);
        let Some(clipped) = g.clip(trav_gridmap::SignedRegion { start_x: x0 as i64, start_y: y0 as i64, size: Size::new(w, h) }) else { return Ok(()); };
        let region: Region = clipped.region;
        let cells: Vec<_> = region.iter().collect();
        prop_assert_eq!(cells.len(), region.size.cells());
        prop_assert_eq!(region.iter().len(), region.size.cells());
        all_unique_and_inside(&cells, &g)?;
        prop_assert!(cells.iter().all(|c| region.contains(*c)));
    }

    #[test]
    fn circle_iterator_is_exact(nx in 1usize..60, ny in 1usize..60, cx in -2.0f64..5.0, cy in 1.0f64..8.0, r in 0.0f64..3.0) {
        let g = geometry(nx, ny);
        let cells: Vec<_> = g.circle([cx, cy], r).collect();
        all_unique_and_inside(&cells, &g)?;
        let brute: HashSet<_> = g.cells().filter(|c| {
            let p = g.cell_center(*c);
            (p[0] - cx).powi(2) + (p[1] - cy).powi(2) <= r * r
        }).collect();
        prop_assert_eq!(cells.into_iter().collect::<HashSet<_>>(), brute);
    }

    #[test]
    fn polygon_iterator_is_exact(nx in 1usize..50, ny in 1usize..50, pts in prop::collection::vec((-2.0f64..5.0, 1.0f64..8.0), 3..7)) {
        let g = geometry(nx, ny);
        let vertices: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let cells: Vec<_> = g.polygon(&vertices).collect();
        all_unique_and_inside(&cells, &g)?;
        // Brute force with an independent test: winding number ≠ 0 equals even-odd for
        // simple polygons only, so compare against crossing counts computed per cell.
        let brute: HashSet<_> = g.cells().filter(|c| {
            let p = g.cell_center(*c);
            let mut crossings = 0;
            for i in 0..vertices.len() {
                let a = vertices[i];
                let b = vertices[(i + 1) % vertices.len()];
                if (a[1] <= p[1]) != (b[1] <= p[1]) {
                    let t = (p[1] - a[1]) / (b[1] - a[1]);
                    if a[0] + t * (b[0] - a[0]) > p[0] { crossings += 1; }
                }
            }
            crossings % 2 == 1
        }).collect();
        let got: HashSet<_> = cells.into_iter().collect();
        // The two crossing rules differ only for centres exactly at a vertex's height.
        let differ: Vec<_> = got.symmetric_difference(&brute).filter(|c| {
            let p = g.cell_center(**c);
            !vertices.iter().any(|v| (v[1] - p[1]).abs() < 1e-9)
        }).collect();
        prop_assert!(differ.is_empty(), "differ at {:?}", differ);
    }

    #[test]
    fn line_iterator_stays_inside_and_is_unique(nx in 1usize..40, ny in 1usize..40, a in (-20i64..60, -20i64..60), b in (-20i64..60, -20i64..60)) {
        let g = geometry(nx, ny);
        let cells: Vec<_> = trav_gridmap::iter::LineIter::between_indices(&g, a, b).collect();
        all_unique_and_inside(&cells, &g)?;
        let steps = (a.0 - b.0).abs().max((a.1 - b.1).abs()) as usize + 1;
        prop_assert!(cells.len() <= steps);
        if let (Some(ia), Some(ib)) = (g.index_from_signed(a.0, a.1), g.index_from_signed(b.0, b.1)) {
            prop_assert_eq!(cells.first(), Some(&ia));
            prop_assert_eq!(cells.last(), Some(&ib));
            prop_assert_eq!(cells.len(), steps, "a line between inside cells stays inside (convex map)");
        }
    }

    #[test]
    fn sliding_windows_cover_the_map(nx in 1usize..50, ny in 1usize..50, n in 1usize..20, step in 1usize..20, policy in prop::sample::select(vec![EdgePolicy::Inside, EdgePolicy::Crop, EdgePolicy::Pad])) {
        let g = geometry(nx, ny);
        let windows: Vec<_> = g.sliding_windows(WindowSpec::square(n, step, policy)).unwrap().collect();
        let mut covered = vec![0usize; nx * ny];
        let mut lattice = HashSet::new();
        for w in &windows {
            prop_assert!(lattice.insert(w.lattice), "window position repeated");
            prop_assert_eq!(w.cells.start_x + w.offset.ix as i64, w.inside.start.ix as i64);
            prop_assert_eq!(w.cells.start_y + w.offset.iy as i64, w.inside.start.iy as i64);
            for c in w.inside.iter() {
                prop_assert!(g.contains_index(c));
                covered[g.linear(c).unwrap()] += 1;
            }
            match policy {
                EdgePolicy::Inside => prop_assert!(w.is_complete()),
                EdgePolicy::Crop => prop_assert_eq!(w.cells.size, w.inside.size),
                EdgePolicy::Pad => prop_assert_eq!(w.cells.size, Size::square(n)),
            }
        }
        // A cell is covered when some lattice window holds it; with step ≤ n that is
        // every cell for Crop and Pad, and every cell up to the last full window for Inside.
        let held = |c: usize, m: usize| match policy {
            EdgePolicy::Inside => n <= m && (0..=(m - n) / step).any(|k| k * step <= c && c < k * step + n),
            _ => c % step < n,
        };
        for c in g.cells() {
            let expect = held(c.ix, nx) && held(c.iy, ny);
            prop_assert_eq!(covered[g.linear(c).unwrap()] > 0, expect, "cell {:?}", c);
        }
        if step <= n && policy != EdgePolicy::Inside {
            prop_assert!(covered.iter().all(|&k| k > 0), "an edge cell was left uncovered");
        }
        // Windows with the same lattice position agree between policies.
        let pad: Vec<_> = g.sliding_windows(WindowSpec::square(n, step, EdgePolicy::Pad)).unwrap().collect();
        for w in windows.iter().filter(|w| w.is_complete()) {
            prop_assert!(pad.iter().any(|p| p.lattice == w.lattice && p.inside == w.inside));
        }
    }
}
