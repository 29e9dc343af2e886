use proptest::prelude::*;
use trav_gridmap::{
    EdgePolicy, GridGeometry, GridMap, GridMapError, Index, Region, Size, WindowSpec,
};

/// A smooth world function so that any placement of the map samples the same values.
fn world(p: [f64; 2]) -> f32 {
    ((p[0] * 0.37).sin() * 3.0 + (p[1] * 0.21).cos() * 2.0 + p[0] * 0.01) as f32
}

fn filled(geometry: GridGeometry) -> GridMap {
    let mut map = GridMap::new(geometry, "map");
    map.add_layer("elevation", f32::NAN);
    map.add_layer("index", f32::NAN);
    for c in geometry.cells() {
        let p = geometry.cell_center(c);
        map.set("elevation", c, world(p)).unwrap();
        map.set("index", c, (c.iy * 1000 + c.ix) as f32).unwrap();
    }
    map
}

#[test]
fn layers_are_named_and_bounds_checked() {
    let g = GridGeometry::new(0.5, Size::new(4, 3), [0.0, 0.0]).unwrap();
    let mut map = GridMap::new(g, "odom");
    map.add_layer("elevation", 1.5);
    map.add_layer("r", f32::NAN);
    assert_eq!(map.layer_names().collect::<Vec<_>>(), ["elevation", "r"]);
    assert_eq!(map.get("elevation", Index::new(3, 2)).unwrap(), 1.5);
    assert!(matches!(
        map.get("elevation", Index::new(4, 0)),
        Err(GridMapError::OutOfBounds { .. })
    ));
    assert!(matches!(
        map.get("nope", Index::new(0, 0)),
        Err(GridMapError::UnknownLayer(_))
    ));
    assert!(map.insert_layer("bad", vec![0.0; 11]).is_err());
    assert_eq!(
        map.at_position("elevation", [1.99, 1.49]).unwrap(),
        Some(1.5)
    );
    assert_eq!(map.at_position("elevation", [2.0, 0.0]).unwrap(), None);

    // Validity follows the basic layers, or all layers when none are set.
    assert!(!map.is_valid(Index::new(0, 0)), "r is unknown");
    map.set_basic_layers(&["elevation"]).unwrap();
    assert!(map.is_valid(Index::new(0, 0)));
    assert!(map.set_basic_layers(&["missing"]).is_err());
    map.remove_layer("elevation");
    assert!(
        map.basic_layers().is_empty(),
        "removing a layer drops its basic mark"
    );
    map.set("r", Index::new(1, 1), 0.5).unwrap();
    assert!(map.is_valid(Index::new(1, 1)));
    map.clear_all();
    assert!(map.get("r", Index::new(1, 1)).unwrap().is_nan());
    assert!(map
        .clear_region(Region::new(Index::new(3, 0), Size::new(2, 1)))
        .is_err());
}

#[test]
fn view_and_copy_agree() {
    let g = GridGeometry::new(0.1, Size::new(30, 20), [1.0, 1.0]).unwrap();
    let map = filled(g);
    let region = Region::new(Index::new(5, 7), Size::new(10, 4));
    let view = map.view(region).unwrap();
    let copy = map.submap(region).unwrap();
    assert_eq!(copy.size(), Size::new(10, 4));
    for c in copy.geometry().cells() {
        let parent = Index::new(c.ix + 5, c.iy + 7);
        assert_eq!(
            copy.get("index", c).unwrap(),
            map.get("index", parent).unwrap()
        );
        assert_eq!(
            view.get("index", c).unwrap(),
            map.get("index", parent).unwrap()
        );
        // Same position in the frame.
        let (a, b) = (copy.geometry().cell_center(c), g.cell_center(parent));
        assert!((a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9);
    }
    assert!(map
        .view(Region::new(Index::new(25, 0), Size::new(10, 1)))
        .is_err());
    assert!(view.get("index", Index::new(10, 0)).is_err());
    let (clipped_map, clip) = map.submap_at([1.0, 1.0], [1.0, 1.0]).unwrap();
    assert!(clip.was_clipped());
    assert_eq!(clipped_map.size(), Size::new(5, 5));
}

#[test]
fn patch_reader_pads_outside_cells_with_nan() {
    let g = GridGeometry::new(0.1, Size::new(20, 20), [0.0, 0.0]).unwrap();
    let map = filled(g);
    let reader = map.patch_reader(&["index", "elevation"]).unwrap();
    let windows: Vec<_> = g
        .sliding_windows(WindowSpec::square(8, 4, EdgePolicy::Pad))
        .unwrap()
        .collect();
    let mut buf = Vec::new();
    for w in &windows {
        buf.resize(reader.patch_len(w), 0.0);
        reader.read(w, &mut buf).unwrap();
        for ly in 0..8 {
            for lx in 0..8 {
                let (x, y) = (w.cells.start_x + lx, w.cells.start_y + ly);
                let got = buf[(ly * 8 + lx) as usize];
                match g.index_from_signed(x, y) {
                    Some(i) => assert_eq!(got, map.get("index", i).unwrap()),
                    None => assert!(got.is_nan()),
                }
                let second = buf[64 + (ly * 8 + lx) as usize];
                assert_eq!(second.is_nan(), got.is_nan());
            }
        }
    }
    assert!(reader.read(&windows[0], &mut [0.0; 3]).is_err());
    assert!(map.patch_reader(&["index", "nope"]).is_err());
}

fn move_case() -> impl Strategy<Value = (usize, usize, f64, f64, f64, f64)> {
    (
        1usize..40,
        1usize..40,
        -5.0f64..5.0,
        -5.0f64..5.0,
        -6.0f64..6.0,
        -6.0f64..6.0,
    )
}

proptest! {
    #[test]
    fn submap_matches_parent(nx in 1usize..40, ny in 1usize..40, x0 in 0usize..40, y0 in 0usize..40, w in 1usize..40, h in 1usize..40) {
        let g = GridGeometry::new(0.25, Size::new(nx, ny), [-3.0, 4.0]).unwrap();
        let map = filled(g);
        let region = Region::new(Index::new(x0, y0), Size::new(w, h));
        let inside = x0 + w <= nx && y0 + h <= ny;
        let sub = map.submap(region);
        prop_assert_eq!(sub.is_ok(), inside);
        if let Ok(sub) = sub {
            for c in sub.geometry().cells() {
                let p = sub.geometry().cell_center(c);
                prop_assert_eq!(Some(sub.get("index", c).unwrap()), map.at_position("index", p).unwrap());
            }
        }
    }

    /// Moving keeps what both placements see and clears the rest: the same as
    /// building the map from scratch at the new place from the overlap.
    #[test]
    fn move_equals_rebuild((nx, ny, cx, cy, mx, my) in move_case()) {
        let g = GridGeometry::from_center([cx, cy], [nx as f64 * 0.2, ny as f64 * 0.2], 0.2).unwrap();
        let old = filled(g);
        let mut moved = old.clone();
        let result = moved.move_to([cx + mx, cy + my]);
        let expected_geometry = GridGeometry::new(0.2, g.size(), [
            g.origin()[0] + result.shift.0 as f64 * 0.2,
            g.origin()[1] + result.shift.1 as f64 * 0.2,
        ]).unwrap();
        prop_assert_eq!(moved.geometry(), &expected_geometry);
        prop_assert!((result.shift.0 as f64 * 0.2 - mx).abs() <= 0.1 + 1e-9);
        let rebuilt = filled(expected_geometry);
        for c in expected_geometry.cells() {
            let p = expected_geometry.cell_center(c);
            let seen_before = g.is_inside(p);
            for layer in ["elevation", "index"] {
                let got = moved.get(layer, c).unwrap();
                if !seen_before {
                    prop_assert!(got.is_nan(), "cell {:?} should be cleared", c);
                } else if layer == "elevation" {
                    // Positions of the two placements differ by f64 rounding only.
                    prop_assert!((got - rebuilt.get(layer, c).unwrap()).abs() < 1e-4);
                } else {
                    prop_assert_eq!(Some(got), old.at_position(layer, p).unwrap());
                }
            }
        }
    }
}

#[test]
fn several_layers_borrow_mutably_in_the_order_asked() {
    let g = GridGeometry::new(1.0, Size::new(3, 2), [0.0, 0.0]).unwrap();
    let mut map = GridMap::new(g, "map");
    map.add_layer("a", 1.0);
    map.add_layer("b", 2.0);
    map.add_layer("c", 3.0);
    {
        let mut layers = map.layers_data_mut(&["c", "a"]).unwrap();
        assert_eq!((layers[0][0], layers[1][0]), (3.0, 1.0));
        layers[0][5] = 30.0;
        layers[1][0] = 10.0;
    }
    assert_eq!(map.layer("c").unwrap().data()[5], 30.0);
    assert_eq!(map.layer("a").unwrap().data()[0], 10.0);
    assert_eq!(map.layer("b").unwrap().data()[0], 2.0);
    assert!(matches!(
        map.layers_data_mut(&["a", "zz"]),
        Err(GridMapError::UnknownLayer(n)) if n == "zz"
    ));
    assert!(matches!(
        map.layers_data_mut(&["a", "a"]),
        Err(GridMapError::DuplicateLayer(_))
    ));
}
