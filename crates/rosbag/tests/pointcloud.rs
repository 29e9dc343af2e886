use crate::common;

use common::{fixtures, hex};
use trav_rosbag::msg::{Header, PointCloud2, PointField};
use trav_rosbag::pointcloud::{build_cloud, CloudError};
use trav_rosbag::RosMessage;

#[test]
fn reads_the_rosbags_cloud_by_field_name() {
    let doc = fixtures()
        .into_iter()
        .find(|d| d["type"] == "sensor_msgs/msg/PointCloud2")
        .unwrap();
    let cloud = PointCloud2::decode(&hex(doc["le"].as_str().unwrap())).unwrap();
    let view = cloud.view().unwrap();
    assert_eq!(view.len(), 3);
    let xyz: Vec<_> = view.xyz().unwrap().collect();
    assert_eq!(
        xyz,
        vec![[1.0, 0.5, 0.0], [2.5, 0.25, -1.5], [-3.0, 4.0, 2.0]]
    );
    let (intensity, ring) = (
        view.field("intensity").unwrap(),
        view.field("ring").unwrap(),
    );
    let values: Vec<_> = view
        .points()
        .map(|p| (view.value(p, intensity), view.value(p, ring)))
        .collect();
    assert_eq!(values, vec![(10.0, 0.0), (20.0, 7.0), (30.0, 15.0)]);
    assert_eq!(
        view.field("t").unwrap_err(),
        CloudError::MissingField("t".into())
    );
}

#[test]
fn organised_big_endian_clouds_with_padding_and_nan() {
    // 2 rows × 2 points, 12-byte points with 4 bytes of padding, rows padded to 28 bytes.
    let mut data = Vec::new();
    let pts = [[1.0f32, 2.0], [f32::NAN, 0.0], [3.0, -4.0], [5.5, 6.5]];
    for row in 0..2 {
        for col in 0..2 {
            let [x, y] = pts[row * 2 + col];
            data.extend_from_slice(&x.to_be_bytes());
            data.extend_from_slice(&y.to_be_bytes());
            data.extend_from_slice(&[0xAA; 4]);
        }
        data.extend_from_slice(&[0xEE; 4]);
    }
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    let cloud = PointCloud2 {
        header: Header::default(),
        height: 2,
        width: 2,
        fields: vec![field("x", 0), field("y", 4), field("z", 4)],
        is_bigendian: true,
        point_step: 12,
        row_step: 28,
        data,
        is_dense: false,
    };
    let view = cloud.view().unwrap();
    let xyz: Vec<_> = view.xyz().unwrap().collect();
    assert_eq!(
        xyz,
        vec![[1.0, 2.0, 2.0], [3.0, -4.0, -4.0], [5.5, 6.5, 6.5]],
        "NaN point skipped, rows padded"
    );

    let mut bad = cloud.clone();
    bad.row_step = 20;
    assert!(matches!(bad.view(), Err(CloudError::Layout(_))));
    let mut bad = cloud.clone();
    bad.data.truncate(40);
    assert!(bad.view().unwrap_err().to_string().contains("data bytes"));
    let mut bad = cloud.clone();
    bad.fields[1].offset = 10;
    assert!(bad
        .view()
        .unwrap_err()
        .to_string()
        .contains("beyond point_step"));
    // y (at 4) read as FLOAT64 runs over z: refused. (y and z at one offset with one
    // type, as above, are an alias.)
    let mut bad = cloud.clone();
    bad.fields[1].datatype = PointField::FLOAT64;
    bad.fields[2].offset = 8;
    let err = bad.view().unwrap_err().to_string();
    assert!(err.contains("`y` and `z` overlap"), "{err}");
    let mut bad = cloud;
    bad.fields[0].datatype = 42;
    assert!(bad
        .view()
        .unwrap_err()
        .to_string()
        .contains("unknown datatype"));
}

#[test]
fn built_clouds_round_trip_with_packed_colour() {
    let rgb = f64::from(0x00FF_8040u32);
    let values = [1.0, 2.0, 3.0, rgb, 7.0, -1.0, 0.5, 0.25, 0.0, 300.0];
    let fields = [
        ("x", PointField::FLOAT32),
        ("y", PointField::FLOAT32),
        ("z", PointField::FLOAT32),
        ("rgb", PointField::UINT32),
        ("label", PointField::UINT16),
    ];
    let cloud = build_cloud(Header::default(), &fields, &values).unwrap();
    assert_eq!(cloud.point_step, 18);
    let back = PointCloud2::decode(&cloud.encode()).unwrap();
    let view = back.view().unwrap();
    let colour = view.rgb_field().unwrap();
    let first = view.point(0);
    assert_eq!(view.rgb(first, colour), [0xFF, 0x80, 0x40]);
    assert_eq!(
        view.value(view.point(1), view.field("label").unwrap()),
        300.0
    );
    assert!(build_cloud(Header::default(), &fields, &values[..7]).is_err());
}
