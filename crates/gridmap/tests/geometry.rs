use proptest::prelude::*;
use trav_gridmap::{GridGeometry, Index, SignedRegion, Size};

fn geometry() -> impl Strategy<Value = GridGeometry> {
    (
        prop::sample::select(vec![0.01, 0.05, 0.1, 0.2, 0.25, 1.0, 0.3]),
        1usize..200,
        1usize..200,
        -1000.0f64..1000.0,
        -1000.0f64..1000.0,
    )
        .prop_map(|(r, nx, ny, ox, oy)| GridGeometry::new(r, Size::new(nx, ny), [ox, oy]).unwrap())
}

#[test]
fn border_points_belong_to_the_larger_index() {
    let g = GridGeometry::new(0.1, Size::new(10, 5), [0.0, 0.0]).unwrap();
    // 0.3 / 0.1 = 2.9999999999999996 in f64: still the border of cell 3.
    assert_eq!(g.index_of([0.3, 0.0]), Some(Index::new(3, 0)));
    assert_eq!(g.index_of([0.0, 0.0]), Some(Index::new(0, 0)));
    assert_eq!(g.index_of([0.2999, 0.0999]), Some(Index::new(2, 0)));
    // Max edges are outside, min edges inside.
    assert_eq!(g.index_of([1.0, 0.2]), None);
    assert_eq!(g.index_of([0.5, 0.5]), None);
    assert_eq!(g.index_of([0.99999, 0.49999]), Some(Index::new(9, 4)));
    assert_eq!(
        g.index_of([-1e-12, 0.0]),
        Some(Index::new(0, 0)),
        "within tolerance of the border"
    );
    assert_eq!(g.index_of([-1e-6, 0.0]), None);
    assert_eq!(g.index_of([f64::NAN, 0.0]), None);
    assert!(g.is_inside([0.05, 0.45]));
}

#[test]
fn from_center_matches_grid_map_placement() {
    let g = GridGeometry::from_center([1.0, -2.0], [4.0, 2.0], 0.1).unwrap();
    assert_eq!(g.size(), Size::new(40, 20));
    let o = g.origin();
    assert!((o[0] - -1.0).abs() < 1e-12 && (o[1] - -3.0).abs() < 1e-12);
    let c = g.center();
    assert!((c[0] - 1.0).abs() < 1e-12 && (c[1] + 2.0).abs() < 1e-12);
    assert!(GridGeometry::from_center([0.0, 0.0], [0.01, 1.0], 0.1).is_err());
    assert!(GridGeometry::new(0.0, Size::new(1, 1), [0.0, 0.0]).is_err());
    assert!(GridGeometry::new(f64::NAN, Size::new(1, 1), [0.0, 0.0]).is_err());
    assert!(GridGeometry::new(0.1, Size::new(0, 1), [0.0, 0.0]).is_err());
    assert!(GridGeometry::new(0.1, Size::new(1, 1), [f64::INFINITY, 0.0]).is_err());
}

#[test]
fn region_around_is_placed_on_cells() {
    let g = GridGeometry::new(0.1, Size::new(100, 100), [0.0, 0.0]).unwrap();
    // Window edges on cell borders: exactly the cells between them.
    let c = g.region_around([5.0, 5.0], [1.6, 1.6]).unwrap();
    assert_eq!(c.region.start, Index::new(42, 42));
    assert_eq!(c.region.size, Size::square(16));
    assert!(!c.was_clipped());
    // Near the min corner: clipped, with the offset of the part kept.
    let c = g.region_around([0.2, 9.95], [1.0, 1.0]).unwrap();
    assert!(c.was_clipped());
    assert_eq!(c.region.start, Index::new(0, 95));
    assert_eq!(c.region.size, Size::new(7, 5));
    assert_eq!(c.offset, Index::new(3, 0));
    assert!(g.region_around([50.0, 50.0], [1.0, 1.0]).is_none());
}

proptest! {
    #[test]
    fn index_position_round_trip(g in geometry(), fx in 0.0f64..1.0, fy in 0.0f64..1.0) {
        let size = g.size();
        let index = Index::new(((size.nx as f64) * fx) as usize % size.nx, ((size.ny as f64) * fy) as usize % size.ny);
        prop_assert_eq!(g.index_of(g.cell_center(index)), Some(index));
        // The min corner belongs to the cell (border rule).
        prop_assert_eq!(g.index_of(g.cell_min_corner(index)), Some(index));
        // Just below the min corner is the previous cell, or outside.
        let below = g.cell_min_corner(index);
        let eps = g.resolution() * 1e-6;
        let expect = (index.ix > 0).then(|| Index::new(index.ix - 1, index.iy));
        prop_assert_eq!(g.index_of([below[0] - eps, g.cell_center(index)[1]]), expect);
        let linear = g.linear(index).unwrap();
        prop_assert_eq!(g.index_of_linear(linear), Some(index));
    }

    #[test]
    fn any_inside_point_lies_in_its_cell(g in geometry(), fx in 0.0f64..1.0, fy in 0.0f64..1.0) {
        let o = g.origin();
        let l = g.length();
        let p = [o[0] + fx * l[0] * 0.999_999, o[1] + fy * l[1] * 0.999_999];
        let index = g.index_of(p).expect("inside");
        let lo = g.cell_min_corner(index);
        let r = g.resolution();
        let tol = r * 1e-8;
        prop_assert!(p[0] >= lo[0] - tol && p[0] < lo[0] + r + tol);
        prop_assert!(p[1] >= lo[1] - tol && p[1] < lo[1] + r + tol);
    }

    #[test]
    fn clip_keeps_exactly_the_inside_cells(g in geometry(), sx in -300i64..300, sy in -300i64..300, nx in 1usize..300, ny in 1usize..300) {
        let req = SignedRegion { start_x: sx, start_y: sy, size: Size::new(nx, ny) };
        let inside_count = |s: i64, n: usize, m: usize| (s.max(0)..(s + n as i64).min(m as i64)).count();
        let expect = inside_count(sx, nx, g.size().nx) * inside_count(sy, ny, g.size().ny);
        match g.clip(req) {
            None => prop_assert_eq!(expect, 0),
            Some(c) => {
                prop_assert_eq!(c.region.size.cells(), expect);
                prop_assert_eq!(c.region.start.ix as i64, sx + c.offset.ix as i64);
                prop_assert_eq!(c.region.start.iy as i64, sy + c.offset.iy as i64);
                prop_assert!(c.region.end().ix <= g.size().nx && c.region.end().iy <= g.size().ny);
            }
        }
    }
}
