//! Training data: random 16×16 patches cut from texture images (or drawn procedurally),
//! augmented, with a synthesised height channel.
//!
//! Texture photos have no height, and the robot's maps do: every patch gets a relief
//! drawn from the shapes a ground surface has at 0.1 m cells — flat, slopes, steps,
//! bumps, roughness — on top of a random absolute offset (the encoder works on relative
//! height, and the offset checks it).

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use trav_encoder::synthetic::{jitter_colour, procedural, synthesise_height, turn_plane, Augment};
use trav_encoder::{PATCH_LEN, PATCH_SIZE};

/// Cells of one channel plane.
const PLANE: usize = PATCH_SIZE * PATCH_SIZE;

/// A decoded texture: 8-bit sRGB, row-major RGB (bytes, not floats: DTD's 5 640 images
/// would take 20 GB as f32).
#[derive(Clone, Debug)]
pub struct Texture {
    pub name: String,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// Longest side a texture keeps after loading; larger images are downscaled (Lanczos)
/// so a big dataset fits in memory. Patches sample at most 6 px per cell, so 512 px
/// still gives five patches across at the coarsest scale.
pub const MAX_TEXTURE_SIDE: u32 = 512;

impl Texture {
    pub fn from_image(name: String, img: &image::DynamicImage) -> Self {
        let img = if img.width().max(img.height()) > MAX_TEXTURE_SIDE {
            img.resize(
                MAX_TEXTURE_SIDE,
                MAX_TEXTURE_SIDE,
                image::imageops::FilterType::Lanczos3,
            )
        } else {
            img.clone()
        };
        let rgb = img.to_rgb8();
        Texture {
            name,
            width: rgb.width() as usize,
            height: rgb.height() as usize,
            rgb: rgb.into_raw(),
        }
    }

    /// Bilinear sample at pixel coordinates (clamped to the image).
    fn sample(&self, x: f32, y: f32, out: &mut [f32; 3]) {
        let x = x.clamp(0.0, (self.width - 1) as f32);
        let y = y.clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        for (c, o) in out.iter_mut().enumerate() {
            let p = |xx: usize, yy: usize| self.rgb[(yy * self.width + xx) * 3 + c] as f32 / 255.0;
            let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
            let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
            *o = top * (1.0 - fy) + bottom * fy;
        }
    }
}

/// Why a texture folder could not be used.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("cannot read texture folder {path}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("no readable .jpg/.jpeg/.png images under {0} (a folder of images, or DTD's images/<category>/*.jpg)")]
    Empty(PathBuf),
}

/// Every image under a folder, recursively (so DTD's `images/<category>/*.jpg` works
/// as is). Unreadable images are skipped and reported in `skipped`.
#[derive(Clone, Debug, Default)]
pub struct TextureSet {
    pub textures: Vec<Texture>,
    pub skipped: Vec<(PathBuf, String)>,
}

/// Images smaller than this cannot give a patch at the smallest scale.
const MIN_SIDE: usize = 16;

impl TextureSet {
    pub fn load_dir(root: &Path) -> Result<Self, DataError> {
        let mut files = Vec::new();
        collect_images(root, &mut files)?;
        files.sort();
        let mut set = TextureSet::default();
        for path in files {
            match image::open(&path) {
                Ok(img)
                    if img.width() as usize >= MIN_SIDE && img.height() as usize >= MIN_SIDE =>
                {
                    let name = path
                        .strip_prefix(root)
                        .unwrap_or(&path)
                        .display()
                        .to_string();
                    set.textures.push(Texture::from_image(name, &img));
                }
                Ok(img) => set.skipped.push((
                    path,
                    format!(
                        "{}×{} is smaller than {MIN_SIDE}×{MIN_SIDE}",
                        img.width(),
                        img.height()
                    ),
                )),
                Err(e) => set.skipped.push((path, e.to_string())),
            }
        }
        if set.textures.is_empty() {
            return Err(DataError::Empty(root.to_owned()));
        }
        Ok(set)
    }
}

fn collect_images(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), DataError> {
    let io = |source| DataError::Io {
        path: dir.to_owned(),
        source,
    };
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.is_dir() {
            collect_images(&path, out)?;
        } else if path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png"))
        {
            out.push(path);
        }
    }
    Ok(())
}

/// Draws one raw patch (the crate's patch contract: r, g, b in [0, 1], elevation in m).
/// The generator is seeded per patch by the caller, so batches are reproducible
/// whatever the thread count.
pub fn draw_patch(set: &TextureSet, aug: &Augment, seed: u64, out: &mut [f32]) {
    debug_assert_eq!(out.len(), PATCH_LEN);
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    if set.textures.is_empty() || rng.random::<f32>() < aug.procedural_fraction {
        procedural::draw(&mut rng, &mut out[..3 * PLANE]);
    } else {
        let tex = &set.textures[rng.random_range(0..set.textures.len())];
        cut_from_texture(tex, aug, &mut rng, &mut out[..3 * PLANE]);
    }
    jitter_colour(aug.colour_jitter, &mut rng, &mut out[..3 * PLANE]);
    synthesise_height(&mut rng, &mut out[3 * PLANE..]);
}

/// How the two views of one ground differ, for the invariance objective: what changes
/// between two looks at the same ground from a robot (where the window falls, the
/// heading, the distance's effect on scale, exposure and white balance, range noise).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewAugment {
    /// Largest relative scale change of a view (±): 0.2 is ±20 %.
    pub scale: f32,
    /// Uniform height noise added to each view independently (± metres).
    pub height_noise: f32,
}

impl Default for ViewAugment {
    fn default() -> Self {
        ViewAugment {
            scale: 0.2,
            height_noise: 0.01,
        }
    }
}

/// Draws two raw views of one ground into `a` and `b`: the same texture (or procedural
/// pattern) and the same relief, each cut at its own place, heading (rotation and
/// mirror), scale within `view.scale`, colour jitter and height noise.
pub fn draw_views(
    set: &TextureSet,
    aug: &Augment,
    view: &ViewAugment,
    seed: u64,
    a: &mut [f32],
    b: &mut [f32],
) {
    debug_assert_eq!((a.len(), b.len()), (PATCH_LEN, PATCH_LEN));
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let texture = (!set.textures.is_empty() && rng.random::<f32>() >= aug.procedural_fraction)
        .then(|| &set.textures[rng.random_range(0..set.textures.len())]);
    let scale = texture.map(|t| pick_scale(t, aug, &mut rng));
    let (pattern_seed, relief_seed): (u64, u64) = (rng.random(), rng.random());
    for out in [a, b] {
        let mut v = Pcg64Mcg::seed_from_u64(rng.random());
        let (rgb, h) = out.split_at_mut(3 * PLANE);
        match (texture, scale) {
            (Some(tex), Some(s)) => {
                let k = (1.0 + view.scale).ln();
                let s = s * v.random_range(-k..=k).exp();
                cut_at_scale(tex, s, &mut v, rgb);
            }
            _ => {
                procedural::draw(&mut Pcg64Mcg::seed_from_u64(pattern_seed), rgb);
                let (rot, flip) = (v.random_range(0..4u8), v.random::<bool>());
                for plane in rgb.chunks_exact_mut(PLANE) {
                    turn_plane(plane, rot, flip);
                }
            }
        }
        jitter_colour(aug.colour_jitter, &mut v, rgb);
        synthesise_height(&mut Pcg64Mcg::seed_from_u64(relief_seed), h);
        turn_plane(h, v.random_range(0..4u8), v.random::<bool>());
        if view.height_noise > 0.0 {
            for x in h.iter_mut() {
                *x += v.random_range(-view.height_noise..=view.height_noise);
            }
        }
    }
}

/// Source pixels per cell, log-uniform in the augmentation's range (capped so a patch
/// fits in the texture).
fn pick_scale(tex: &Texture, aug: &Augment, rng: &mut Pcg64Mcg) -> f32 {
    let max_scale = (tex.width.min(tex.height) as f32 / PATCH_SIZE as f32).max(0.25);
    let (lo, hi) = (aug.scale.0.min(max_scale), aug.scale.1.min(max_scale));
    (rng.random_range(lo.ln()..=hi.ln().max(lo.ln()))).exp()
}

fn cut_from_texture(tex: &Texture, aug: &Augment, rng: &mut Pcg64Mcg, out: &mut [f32]) {
    let scale = pick_scale(tex, aug, rng);
    cut_at_scale(tex, scale, rng, out);
}

/// Cuts a patch at `scale` source pixels per cell, at a random place, rotation and
/// mirror.
fn cut_at_scale(tex: &Texture, scale: f32, rng: &mut Pcg64Mcg, out: &mut [f32]) {
    let span = scale * PATCH_SIZE as f32;
    let x0 = rng.random_range(0.0..=(tex.width as f32 - span).max(0.0));
    let y0 = rng.random_range(0.0..=(tex.height as f32 - span).max(0.0));
    let rot = rng.random_range(0..4u8);
    let flip = rng.random::<bool>();
    // 2×2 samples per cell: a box filter that keeps down-scaled patches from aliasing.
    let taps = [0.25f32, 0.75];
    let mut px = [0.0f32; 3];
    for y in 0..PATCH_SIZE {
        for x in 0..PATCH_SIZE {
            let (mut u, mut v) = (x, y);
            if flip {
                u = PATCH_SIZE - 1 - u;
            }
            for _ in 0..rot {
                (u, v) = (PATCH_SIZE - 1 - v, u);
            }
            let mut acc = [0.0f32; 3];
            for ty in taps {
                for tx in taps {
                    tex.sample(
                        x0 + (u as f32 + tx) * scale,
                        y0 + (v as f32 + ty) * scale,
                        &mut px,
                    );
                    for c in 0..3 {
                        acc[c] += px[c] * 0.25;
                    }
                }
            }
            for c in 0..3 {
                out[c * PLANE + y * PATCH_SIZE + x] = acc[c];
            }
        }
    }
}
