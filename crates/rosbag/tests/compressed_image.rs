use image::{ImageFormat, Rgb, RgbImage};
use trav_rosbag::msg::CompressedImage;

fn encoded(format: ImageFormat) -> Vec<u8> {
    let img = RgbImage::from_fn(32, 16, |x, y| {
        if x < 16 {
            Rgb([200, 40, 10])
        } else {
            Rgb([10, 60, (y * 8) as u8])
        }
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, format).unwrap();
    out.into_inner()
}

#[test]
fn jpeg_and_png_payloads_decode_to_rgb() {
    let png = CompressedImage {
        format: "png".into(),
        data: encoded(ImageFormat::Png),
        ..Default::default()
    };
    let img = png.decode_rgb().unwrap();
    assert_eq!(img.dimensions(), (32, 16));
    assert_eq!(img.get_pixel(3, 3).0, [200, 40, 10]);
    assert_eq!(img.get_pixel(20, 5).0, [10, 60, 40]);
    let jpeg = CompressedImage {
        format: "rgb8; jpeg compressed bgr8".into(),
        data: encoded(ImageFormat::Jpeg),
        ..Default::default()
    };
    let img = jpeg.decode_rgb().unwrap();
    let p = img.get_pixel(4, 8).0;
    assert!(p[0] > 170 && p[1] < 80 && p[2] < 50, "{p:?}");
    let broken = CompressedImage {
        format: "jpeg".into(),
        data: vec![0xFF, 0xD8, 0xFF, 0x00, 1, 2, 3],
        ..Default::default()
    };
    assert!(broken.decode_rgb().is_err());
    assert!(CompressedImage::default().decode_rgb().is_err());
}
