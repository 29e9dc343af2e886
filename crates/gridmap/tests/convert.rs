use proptest::prelude::*;
use trav_gridmap::convert::{GridMapMsgData, OccupancyGridData, Pose};
use trav_gridmap::{ColorMap, GridGeometry, GridMap, Index, Size};

fn ramp_map(nx: usize, ny: usize) -> GridMap {
    let g = GridGeometry::new(0.1, Size::new(nx, ny), [2.0, -1.0]).unwrap();
    let mut map = GridMap::new(g, "map");
    map.set_timestamp_ns(42);
    map.add_layer("value", f32::NAN);
    for c in g.cells() {
        map.set("value", c, (c.iy * nx + c.ix) as f32).unwrap();
    }
    map
}

#[test]
fn occupancy_grid_puts_data0_at_the_min_corner() {
    let mut map = ramp_map(4, 3);
    map.set("value", Index::new(3, 2), f32::NAN).unwrap();
    let msg = map.to_occupancy_grid("value", 0.0, 10.0).unwrap();
    assert_eq!((msg.width, msg.height), (4, 3));
    assert_eq!(msg.origin.position, [2.0, -1.0, 0.0]);
    assert_eq!(msg.origin.orientation, [0.0, 0.0, 0.0, 1.0]);
    assert_eq!(
        msg.data,
        vec![0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, -1]
    );
    assert_eq!(msg.stamp_ns, 42);
    let inv = map.to_occupancy_grid_inverted("value", 0.0, 10.0).unwrap();
    assert_eq!(&inv.data[..3], &[100, 90, 80]);
    assert!(map.to_occupancy_grid("value", 1.0, 1.0).is_err());
    assert!(map.to_occupancy_grid("missing", 0.0, 1.0).is_err());

    let back = GridMap::from_occupancy_grid(&msg, "value", 0.0, 10.0).unwrap();
    assert_eq!(
        back.resolution(),
        0.1,
        "f32 resolution comes back as the decimal meant"
    );
    assert_eq!(back.geometry().origin(), [2.0, -1.0]);
    assert_eq!(back.get("value", Index::new(2, 1)).unwrap(), 6.0);
    assert!(back.get("value", Index::new(3, 2)).unwrap().is_nan());
}

#[test]
fn malformed_occupancy_grids_are_refused() {
    let msg = ramp_map(4, 3)
        .to_occupancy_grid("value", 0.0, 10.0)
        .unwrap();
    let mut short = msg.clone();
    short.data.pop();
    let err = GridMap::from_occupancy_grid(&short, "v", 0.0, 1.0)
        .unwrap_err()
        .to_string();
    assert!(err.contains("11 values"), "{err}");
    let mut rotated = msg.clone();
    rotated.origin.orientation = [0.0, 0.0, 0.38268343, 0.92387953];
    assert!(GridMap::from_occupancy_grid(&rotated, "v", 0.0, 1.0).is_err());
    let mut bad_value = msg.clone();
    bad_value.data[5] = 101;
    let err = GridMap::from_occupancy_grid(&bad_value, "v", 0.0, 1.0)
        .unwrap_err()
        .to_string();
    assert!(err.contains("data[5]"), "{err}");
    let mut bad_res = msg;
    bad_res.resolution = 0.0;
    assert!(GridMap::from_occupancy_grid(&bad_res, "v", 0.0, 1.0).is_err());
}

#[test]
fn grid_map_msg_uses_grid_maps_layout() {
    // 3 cells along x, 2 along y. grid_map's (i, j) = (0, 0) is the max-x, max-y cell.
    let map = ramp_map(3, 2);
    let msg = map.to_grid_map_msg(None).unwrap();
    assert_eq!(msg.layers, vec!["value"]);
    let arr = &msg.data[0];
    assert_eq!(arr.dims[0].label, "column_index");
    assert_eq!((arr.dims[0].size, arr.dims[0].stride), (2, 6));
    assert_eq!(arr.dims[1].label, "row_index");
    assert_eq!((arr.dims[1].size, arr.dims[1].stride), (3, 3));
    // Our values: row y=0: 0 1 2, row y=1: 3 4 5. Column j=0 is y=1 walked from max x.
    assert_eq!(arr.data, vec![5.0, 4.0, 3.0, 2.0, 1.0, 0.0]);
    assert!(
        (msg.pose.position[0] - 2.15).abs() < 1e-12 && (msg.pose.position[1] + 0.9).abs() < 1e-12
    );
    assert!((msg.length_x - 0.3).abs() < 1e-12 && (msg.length_y - 0.2).abs() < 1e-12);
}

#[test]
fn grid_map_msg_start_indices_unwrap_the_circular_buffer() {
    let map = ramp_map(3, 2);
    let mut msg = map.to_grid_map_msg(None).unwrap();
    // Rotate the buffer as grid_map would after a move: buffer index = (i + outer, j + inner).
    let (outer, inner) = (1usize, 1usize);
    let plain = msg.data[0].data.clone();
    let mut rotated = vec![0.0; 6];
    for j in 0..2 {
        for i in 0..3 {
            rotated[(i + outer) % 3 + ((j + inner) % 2) * 3] = plain[i + j * 3];
        }
    }
    msg.data[0].data = rotated;
    msg.outer_start_index = outer as u16;
    msg.inner_start_index = inner as u16;
    let back = GridMap::from_grid_map_msg(&msg).unwrap();
    assert_eq!(
        back.layer("value").unwrap().data(),
        map.layer("value").unwrap().data()
    );
    msg.outer_start_index = 3;
    assert!(GridMap::from_grid_map_msg(&msg).is_err());
}

#[test]
fn malformed_grid_map_msgs_are_refused() {
    let good = ramp_map(3, 2).to_grid_map_msg(None).unwrap();
    let check = |f: &dyn Fn(&mut GridMapMsgData), needle: &str| {
        let mut m = good.clone();
        f(&mut m);
        let err = GridMap::from_grid_map_msg(&m).unwrap_err().to_string();
        assert!(err.contains(needle), "`{err}` should mention `{needle}`");
    };
    check(
        &|m| m.data[0].data.pop().map(|_| ()).unwrap_or(()),
        "values",
    );
    check(&|m| m.data[0].dims[0].label = "x".into(), "layout");
    check(&|m| m.length_x = 0.5, "layout is");
    check(&|m| m.layers.push("extra".into()), "data arrays");
    check(&|m| m.basic_layers.push("nope".into()), "basic layers");
    check(&|m| m.resolution = -1.0, "resolution");
    check(
        &|m| {
            m.pose = Pose {
                position: [0.0; 3],
                orientation: [
                    0.0,
                    0.0,
                    std::f64::consts::FRAC_1_SQRT_2,
                    std::f64::consts::FRAC_1_SQRT_2,
                ],
            }
        },
        "rotated",
    );
}

#[test]
fn png_export_is_a_top_view() {
    let map = ramp_map(4, 3);
    let img = map
        .layer_image("value", ColorMap::Gray, Some((0.0, 11.0)))
        .unwrap();
    assert_eq!(img.dimensions(), (4, 3));
    // Image row 0 is the max-y row: cell (0, 2) = 8 → 8/11·255.
    assert_eq!(img.get_pixel(0, 0).0, [185, 185, 185, 255]);
    assert_eq!(img.get_pixel(0, 2).0, [0, 0, 0, 255]);
    let mut rgb = map.clone();
    for (name, v) in [("r", 1.0), ("g", 0.5), ("b", 0.0)] {
        rgb.add_layer(name, v);
    }
    rgb.set("g", Index::new(1, 0), f32::NAN).unwrap();
    let img = rgb.color_image(["r", "g", "b"]).unwrap();
    assert_eq!(img.get_pixel(0, 0).0, [255, 128, 0, 255]);
    assert_eq!(img.get_pixel(1, 2).0[3], 0, "unknown is transparent");
    let dir = std::env::temp_dir().join(format!("trav-gridmap-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("value.png");
    map.save_layer_png(&path, "value", ColorMap::Viridis, None)
        .unwrap();
    let decoded = image::open(&path).unwrap().to_rgba8();
    assert_eq!(decoded.dimensions(), (4, 3));
    let err = map
        .save_layer_png(
            dir.join("missing/dir/x.png"),
            "value",
            ColorMap::Turbo,
            None,
        )
        .unwrap_err();
    assert!(err.to_string().contains("missing/dir/x.png"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

proptest! {
    #[test]
    fn grid_map_msg_round_trip(nx in 1usize..30, ny in 1usize..30, cx in -50.0f64..50.0, cy in -50.0f64..50.0) {
        let g = GridGeometry::from_center([cx, cy], [nx as f64 * 0.05, ny as f64 * 0.05], 0.05).unwrap();
        let mut map = GridMap::new(g, "odom");
        map.add_layer("a", f32::NAN);
        map.add_layer("b", 0.0);
        for c in g.cells() {
            map.set("a", c, (c.ix * 7 + c.iy * 13) as f32).unwrap();
        }
        map.set_basic_layers(&["a"]).unwrap();
        let back = GridMap::from_grid_map_msg(&map.to_grid_map_msg(None).unwrap()).unwrap();
        prop_assert_eq!(back.size(), map.size());
        prop_assert_eq!(back.basic_layers(), map.basic_layers());
        for l in ["a", "b"] {
            prop_assert_eq!(back.layer(l).unwrap().data(), map.layer(l).unwrap().data());
        }
        let (o1, o2) = (back.geometry().origin(), map.geometry().origin());
        prop_assert!((o1[0] - o2[0]).abs() < 1e-9 && (o1[1] - o2[1]).abs() < 1e-9);
    }

    #[test]
    fn occupancy_round_trip_within_quantisation(nx in 1usize..30, ny in 1usize..30) {
        let map = ramp_map(nx, ny);
        let max = (nx * ny) as f32;
        let msg: OccupancyGridData = map.to_occupancy_grid("value", 0.0, max).unwrap();
        let back = GridMap::from_occupancy_grid(&msg, "value", 0.0, max).unwrap();
        for c in map.geometry().cells() {
            let (a, b) = (map.get("value", c).unwrap(), back.get("value", c).unwrap());
            prop_assert!((a - b).abs() <= max / 200.0 + 1e-4);
        }
    }
}
