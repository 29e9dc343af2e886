//! Writes a contact sheet of training patches (colour above, relative height below) so
//! the augmentation can be checked by eye:
//! `cargo run --release -p trav-encoder-train --example sample_patches -- data/textures/train out.png`

use trav_encoder::{relative_height, PATCH_LEN};
use trav_encoder_train::{draw_patch, Augment, TextureSet};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (dir, out) = match args.as_slice() {
        [_, dir, out] => (dir, out),
        _ => return Err("usage: sample_patches TEXTURE_DIR OUT.png".into()),
    };
    let set = TextureSet::load_dir(std::path::Path::new(dir))?;
    let (cols, rows, scale) = (16u32, 8u32, 4u32);
    let cell = 16 * scale + 4;
    let mut img = image::RgbImage::new(cols * cell, rows * cell * 2);
    let mut patch = vec![0.0f32; PATCH_LEN];
    for i in 0..cols * rows {
        draw_patch(&set, &Augment::default(), 1000 + i as u64, &mut patch);
        let h0 = relative_height(&patch);
        let (ox, oy) = ((i % cols) * cell, (i / cols) * cell * 2);
        for y in 0..16 * scale {
            for x in 0..16 * scale {
                let k = ((y / scale) * 16 + x / scale) as usize;
                let rgb = [0, 1, 2].map(|c| (patch[c * 256 + k] * 255.0) as u8);
                img.put_pixel(ox + x, oy + y, image::Rgb(rgb));
                let h = ((patch[768 + k] - h0) / 0.5 * 127.0 + 128.0).clamp(0.0, 255.0) as u8;
                img.put_pixel(ox + x, oy + cell + y - 2, image::Rgb([h, h, h]));
            }
        }
    }
    img.save(out)?;
    Ok(())
}
