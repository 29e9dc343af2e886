//! Discrimination figures of the encoders on held-out ground textures (README).
//!
//! `cargo run --release -p trav-encoder --example discrimination -- data/textures/sim \
//!    [--weights A.safetensors ...] [--subset all|select|report] [--json]`
//!
//! The textures (0 A.D., `index.json` gives each one's class) were never seen in
//! training. Patches are cut on a grid at 4 px per cell from the top half of every
//! image (class centroids) and from the bottom half (test), so the test patches are
//! ground the centroids never saw. Two experiments:
//! - **texture**: classes are the ground materials, height flat;
//! - **geometry**: classes are flat / 20° slope / 0.2 m step / 3 cm roughness, with the
//!   colour of a random held-out texture as a nuisance.
//!
//! Metrics: nearest-centroid accuracy on the test patches, and the ratio of the mean
//! distance between class centroids to the mean distance of a test patch to its own
//! class centroid (scale-free, higher separates better).
//!
//! Robustness: the mean distance between a test patch and a copy of it turned a
//! quarter, cut ±20 % larger or smaller, relit (brightness ×0.7 and ×1.3) or
//! white-balanced (red and blue gains 0.9 / 1.1), divided by the mean distance between
//! the texture classes' centroids (scale-free, lower is more invariant).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use trav_encoder::{Encoder, HandcraftedEncoder, VaeEncoder, VaeWeights, PATCH_LEN};

const PX_PER_CELL: usize = 4;
const SPAN: usize = 16 * PX_PER_CELL;
const STRIDE: usize = 16;

struct Image {
    class: String,
    width: usize,
    height: usize,
    rgb: Vec<f32>,
}

/// `subset`: `all`, or `select` / `report` — the even / odd entries of each class, so
/// that choices made while looking at one half (β, widths, steps) are reported on the
/// other.
fn load(dir: &Path, subset: &str) -> Result<Vec<Image>, Box<dyn std::error::Error>> {
    let index: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("index.json"))?)?;
    let mut out = Vec::new();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for entry in index {
        let class = entry["class"].as_str().unwrap_or_default().to_owned();
        let k = seen.entry(class).or_insert(0);
        *k += 1;
        let keep = match subset {
            "select" => *k % 2 == 1,
            "report" => (*k).is_multiple_of(2),
            _ => true,
        };
        if !keep {
            continue;
        }
        let file = entry["file"].as_str().ok_or("index entry without file")?;
        let img = image::open(dir.join(file))?.to_rgb8();
        out.push(Image {
            class: entry["class"]
                .as_str()
                .ok_or("index entry without class")?
                .to_owned(),
            width: img.width() as usize,
            height: img.height() as usize,
            rgb: img.as_raw().iter().map(|&v| v as f32 / 255.0).collect(),
        });
    }
    Ok(out)
}

/// Box-filtered colour of a 16×16-cell patch whose top-left pixel is (x0, y0).
fn cut(img: &Image, x0: usize, y0: usize, out: &mut [f32]) {
    for cy in 0..16 {
        for cx in 0..16 {
            let mut acc = [0.0f32; 3];
            for py in 0..PX_PER_CELL {
                for px in 0..PX_PER_CELL {
                    let (x, y) = (x0 + cx * PX_PER_CELL + px, y0 + cy * PX_PER_CELL + py);
                    for (c, a) in acc.iter_mut().enumerate() {
                        *a += img.rgb[(y * img.width + x) * 3 + c];
                    }
                }
            }
            for (c, a) in acc.iter().enumerate() {
                out[c * 256 + cy * 16 + cx] = a / (PX_PER_CELL * PX_PER_CELL) as f32;
            }
        }
    }
}

/// Point-sampled colour of a patch cut at `px` pixels per cell around the centre of
/// the 16 × 16-cell patch at (x0, y0) (4 samples per cell and axis).
fn cut_scaled(img: &Image, x0: usize, y0: usize, px: f32, out: &mut [f32]) {
    let centre = (x0 as f32 + SPAN as f32 / 2.0, y0 as f32 + SPAN as f32 / 2.0);
    for cy in 0..16 {
        for cx in 0..16 {
            let mut acc = [0.0f32; 3];
            for sy in 0..4 {
                for sx in 0..4 {
                    let u = centre.0 + (cx as f32 - 8.0 + (sx as f32 + 0.5) / 4.0) * px;
                    let v = centre.1 + (cy as f32 - 8.0 + (sy as f32 + 0.5) / 4.0) * px;
                    let x = (u.max(0.0) as usize).min(img.width - 1);
                    let y = (v.max(0.0) as usize).min(img.height - 1);
                    for (c, a) in acc.iter_mut().enumerate() {
                        *a += img.rgb[(y * img.width + x) * 3 + c] / 16.0;
                    }
                }
            }
            for (c, a) in acc.iter().enumerate() {
                out[c * 256 + cy * 16 + cx] = *a;
            }
        }
    }
}

/// The robustness transformations: name and what they do to a flat test patch.
type Transform = fn(&Image, usize, usize, &mut [f32]);
const TRANSFORMS: [(&str, Transform); 4] = [
    ("quarter turn", |img, x, y, out| {
        let mut p = vec![0.0f32; PATCH_LEN];
        cut(img, x, y, &mut p);
        for c in 0..4 {
            for r in 0..16 {
                for q in 0..16 {
                    out[c * 256 + r * 16 + q] = p[c * 256 + q * 16 + (15 - r)];
                }
            }
        }
    }),
    ("scale ±20 %", |img, x, y, out| {
        let px = PX_PER_CELL as f32
            * if (x / STRIDE + y / STRIDE).is_multiple_of(2) {
                1.2
            } else {
                0.8
            };
        cut_scaled(img, x, y, px, out);
    }),
    ("brightness ×0.7 / ×1.3", |img, x, y, out| {
        cut(img, x, y, out);
        let f = if (x / STRIDE + y / STRIDE).is_multiple_of(2) {
            1.3
        } else {
            0.7
        };
        for v in &mut out[..768] {
            *v = (*v * f).min(1.0);
        }
    }),
    ("white balance ±10 %", |img, x, y, out| {
        cut(img, x, y, out);
        let (r, b) = if (x / STRIDE + y / STRIDE).is_multiple_of(2) {
            (1.1, 0.9)
        } else {
            (0.9, 1.1)
        };
        for v in &mut out[..256] {
            *v = (*v * r).min(1.0);
        }
        for v in &mut out[512..768] {
            *v = (*v * b).min(1.0);
        }
    }),
];

/// Per transformation: mean latent distance between a test patch and its transformed
/// copy over the mean distance between texture class centroids.
fn robustness(enc: &dyn Encoder, images: &[Image], between: f64) -> Vec<f64> {
    let dim = enc.dim();
    TRANSFORMS
        .iter()
        .map(|(_, transform)| {
            let (mut plain, mut changed) = (Vec::new(), Vec::new());
            for img in images {
                for (x, y) in positions(img, true) {
                    let (mut a, mut b) = (vec![0.0f32; PATCH_LEN], vec![0.0f32; PATCH_LEN]);
                    cut(img, x, y, &mut a);
                    transform(img, x, y, &mut b);
                    // Flat ground at one height for both (the heights are not what changes).
                    a[768..].fill(0.0);
                    b[768..].fill(0.0);
                    plain.extend(a);
                    changed.extend(b);
                }
            }
            let (za, zb) = (
                enc.encode(&plain).expect("encode"),
                enc.encode(&changed).expect("encode"),
            );
            let n = za.len() / dim;
            let total: f64 = za
                .chunks_exact(dim)
                .zip(zb.chunks_exact(dim))
                .map(|(p, q)| dist(p, q))
                .sum();
            total / n.max(1) as f64 / between
        })
        .collect()
}

/// Grid positions in the top (fit) or bottom (test) half of an image.
fn positions(img: &Image, test: bool) -> Vec<(usize, usize)> {
    let half = img.height / 2;
    let (ylo, yhi) = if test {
        (half, img.height - SPAN)
    } else {
        (0, half - SPAN)
    };
    let mut v = Vec::new();
    let mut y = ylo;
    while y <= yhi {
        let mut x = 0;
        while x + SPAN <= img.width {
            v.push((x, y));
            x += STRIDE;
        }
        y += STRIDE;
    }
    v
}

fn relief(kind: usize, rng: &mut Pcg64Mcg, h: &mut [f32]) {
    let offset = rng.random_range(-20.0..20.0f32);
    let a = rng.random_range(0.0..std::f32::consts::TAU);
    let (dx, dy) = (a.cos(), a.sin());
    for y in 0..16 {
        for x in 0..16 {
            let s = (x as f32 - 7.5) * dx + (y as f32 - 7.5) * dy;
            h[y * 16 + x] = offset
                + match kind {
                    0 => 0.0,
                    1 => 20f32.to_radians().tan() * 0.1 * s,
                    2 => {
                        if s > 0.0 {
                            0.2
                        } else {
                            0.0
                        }
                    }
                    _ => 0.03 * 3f32.sqrt() * rng.random_range(-1.0..1.0f32),
                };
        }
    }
}

struct Dataset {
    fit: (Vec<f32>, Vec<usize>),
    test: (Vec<f32>, Vec<usize>),
    classes: Vec<String>,
}

fn texture_dataset(images: &[Image]) -> Dataset {
    let classes: Vec<String> = images
        .iter()
        .map(|i| i.class.clone())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let mut split = |test: bool| {
        let (mut p, mut l) = (Vec::new(), Vec::new());
        for img in images {
            let label = classes.iter().position(|c| *c == img.class).unwrap_or(0);
            for (x, y) in positions(img, test) {
                let mut patch = vec![0.0f32; PATCH_LEN];
                cut(img, x, y, &mut patch);
                relief(0, &mut rng, &mut patch[768..]);
                p.extend(patch);
                l.push(label);
            }
        }
        (p, l)
    };
    let fit = split(false);
    let test = split(true);
    Dataset { fit, test, classes }
}

fn geometry_dataset(images: &[Image]) -> Dataset {
    let classes = ["flat", "slope 20°", "step 0.2 m", "rough 3 cm"];
    let mut rng = Pcg64Mcg::seed_from_u64(12);
    let mut split = |test: bool| {
        let (mut p, mut l) = (Vec::new(), Vec::new());
        for (k, img) in images.iter().enumerate() {
            for (j, (x, y)) in positions(img, test).into_iter().enumerate() {
                let label = (k + j) % classes.len();
                let mut patch = vec![0.0f32; PATCH_LEN];
                cut(img, x, y, &mut patch);
                relief(label, &mut rng, &mut patch[768..]);
                p.extend(patch);
                l.push(label);
            }
        }
        (p, l)
    };
    let fit = split(false);
    let test = split(true);
    Dataset {
        fit,
        test,
        classes: classes.iter().map(|s| s.to_string()).collect(),
    }
}

fn dist(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((x - y) as f64).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// (accuracy, between/within ratio, per-class accuracy, mean distance between class
/// centroids).
fn score(enc: &dyn Encoder, d: &Dataset) -> (f64, f64, Vec<f64>, f64) {
    let dim = enc.dim();
    let fit = enc.encode(&d.fit.0).expect("encode fit set");
    let test = enc.encode(&d.test.0).expect("encode test set");
    let k = d.classes.len();
    let mut centroids = vec![0.0f64; k * dim];
    let mut counts = vec![0usize; k];
    for (v, &l) in fit.chunks_exact(dim).zip(&d.fit.1) {
        counts[l] += 1;
        for (c, x) in centroids[l * dim..(l + 1) * dim].iter_mut().zip(v) {
            *c += *x as f64;
        }
    }
    let centroids: Vec<f32> = centroids
        .chunks_exact(dim)
        .zip(&counts)
        .flat_map(|(c, &n)| c.iter().map(move |x| (x / n.max(1) as f64) as f32))
        .collect();
    let (mut right, mut within) = (vec![0usize; k], 0.0f64);
    let mut total = vec![0usize; k];
    for (v, &l) in test.chunks_exact(dim).zip(&d.test.1) {
        let nearest = (0..k)
            .min_by(|&a, &b| {
                dist(v, &centroids[a * dim..(a + 1) * dim])
                    .total_cmp(&dist(v, &centroids[b * dim..(b + 1) * dim]))
            })
            .unwrap_or(0);
        total[l] += 1;
        right[l] += usize::from(nearest == l);
        within += dist(v, &centroids[l * dim..(l + 1) * dim]);
    }
    within /= d.test.1.len() as f64;
    let mut between = (0.0, 0usize);
    for a in 0..k {
        for b in a + 1..k {
            between.0 += dist(
                &centroids[a * dim..(a + 1) * dim],
                &centroids[b * dim..(b + 1) * dim],
            );
            between.1 += 1;
        }
    }
    let acc = right.iter().sum::<usize>() as f64 / d.test.1.len() as f64;
    let per_class = right
        .iter()
        .zip(&total)
        .map(|(&r, &t)| r as f64 / t.max(1) as f64)
        .collect();
    let between = between.0 / between.1 as f64;
    (acc, between / within, per_class, between)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut dir = None;
    let mut weights: Vec<PathBuf> = Vec::new();
    let mut json = false;
    let mut subset = String::from("all");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--subset" => subset = args.next().ok_or("--subset needs all|select|report")?,
            "--weights" => weights.push(args.next().ok_or("--weights needs a file")?.into()),
            "--json" => json = true,
            _ => dir = Some(PathBuf::from(a)),
        }
    }
    let dir = dir.ok_or("usage: discrimination SIM_TEXTURE_DIR [--weights FILE]... [--json]")?;
    let images = load(&dir, &subset)?;
    let texture = texture_dataset(&images);
    let geometry = geometry_dataset(&images);

    let mut encoders: Vec<(String, Box<dyn Encoder>)> = Vec::new();
    if weights.is_empty() {
        encoders.push((
            "vae (shipped)".into(),
            Box::new(VaeEncoder::default_model()?),
        ));
    }
    for w in &weights {
        let enc = VaeEncoder::from_weights(&VaeWeights::load(w)?)?;
        let a = enc.arch();
        encoders.push((
            format!("vae {:?}→{} ({})", a.channels, a.latent, w.display()),
            Box::new(enc),
        ));
    }
    encoders.push((
        "handcrafted".into(),
        Box::new(HandcraftedEncoder::default()),
    ));

    let mut report = BTreeMap::new();
    if !json {
        println!(
            "held-out textures ({subset}): {} images, {} classes; {} fit / {} test patches per experiment\n",
            images.len(),
            texture.classes.len(),
            texture.fit.1.len(),
            texture.test.1.len()
        );
        println!("| encoder | texture accuracy | texture between/within | geometry accuracy | geometry between/within |");
        println!("|---|---|---|---|---|");
    }
    let mut robust = Vec::new();
    for (name, enc) in &encoders {
        let (ta, tr, tpc, between) = score(enc.as_ref(), &texture);
        let (ga, gr, gpc, _) = score(enc.as_ref(), &geometry);
        if !json {
            println!("| {name} | {ta:.3} | {tr:.2} | {ga:.3} | {gr:.2} |");
        }
        let r = robustness(enc.as_ref(), &images, between);
        robust.push((name.clone(), r.clone()));
        report.insert(
            name.clone(),
            serde_json::json!({
                "texture": {"accuracy": ta, "between_within": tr,
                            "per_class": texture.classes.iter().zip(tpc).collect::<BTreeMap<_, _>>()},
                "geometry": {"accuracy": ga, "between_within": gr,
                             "per_class": geometry.classes.iter().zip(gpc).collect::<BTreeMap<_, _>>()},
                "robustness": TRANSFORMS.iter().map(|t| t.0).zip(r).collect::<BTreeMap<_, _>>(),
            }),
        );
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "\nchance: texture {:.3}, geometry {:.3}",
            1.0 / texture.classes.len() as f64,
            0.25
        );
        println!(
            "\nRobustness: distance to a transformed copy / distance between texture classes (lower is more invariant):\n"
        );
        let head: Vec<&str> = TRANSFORMS.iter().map(|t| t.0).collect();
        println!("| encoder | {} |", head.join(" | "));
        println!("|---|{}", "---|".repeat(head.len()));
        for (name, r) in &robust {
            let cells: Vec<String> = r.iter().map(|v| format!("{v:.2}")).collect();
            println!("| {name} | {} |", cells.join(" | "));
        }
    }
    Ok(())
}
