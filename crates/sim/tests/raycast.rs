//! The interleaved ray casts give exactly what one ray at a time gives.

use crate::common;

use common::uniform_from;
use trav_sim::raycast::{cast, cast_lanes, NearbyParts, LANES};
use trav_sim::{Hit, Ray, Scene, SurfaceRaster, WorldSpec};

const WORLD: &str = r#"
name = "lanes"
extent = { min = [0.0, 0.0], max = [60.0, 60.0] }
[[classes]]
name = "grass"
[[classes]]
name = "tree"
obstacle = true
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
roughness = 0.03
[[regions]]
material = "lawn"
everywhere = true
[[scatter]]
kind = "tree"
density = 4.0
everywhere = true
[terrain]
noise = [{ amplitude = 0.8, wavelength = 15.0 }, { amplitude = 0.1, wavelength = 2.0 }]
hills = [{ center = [40.0, 40.0], radius = 12.0, height = 5.0 }]
"#;

#[test]
fn cast_lanes_equals_cast_ray_by_ray() {
    let scene = Scene::build(&WorldSpec::from_toml(WORLD, "lanes").unwrap()).unwrap();
    let surface = SurfaceRaster::new(&scene, 0.05);
    let mut uniform = uniform_from(0x2545_f491_4f6c_dd1du64);
    let (mut hits, mut ground, mut total) = (0, 0, 0);
    for _ in 0..60 {
        let (x, y) = (5.0 + 50.0 * uniform(), 5.0 + 50.0 * uniform());
        let z = surface.height_at(x, y).unwrap() + 0.3 + 2.0 * uniform();
        let parts = NearbyParts::gather(&scene, [x, y], 40.0);
        for _ in 0..40 {
            // Directions all round, mostly near the horizon (grazing rays march longest),
            // some steeply up or down.
            let rays: [Ray; LANES] = std::array::from_fn(|_| {
                let az = std::f64::consts::TAU * uniform();
                let el = (uniform() - 0.6) * if uniform() < 0.8 { 0.5 } else { 3.0 };
                Ray {
                    origin: [x, y, z],
                    dir: [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()],
                }
            });
            let together = cast_lanes(&surface, &parts, &rays, 40.0);
            for (ray, got) in rays.iter().zip(together) {
                let want = cast(&surface, &parts, ray, 40.0);
                assert_eq!(got, want, "ray {ray:?}");
                total += 1;
                hits += usize::from(want.is_some());
                ground += usize::from(want.is_some_and(|h| h.instance == 0));
            }
        }
    }
    // The rays met both the ground and the trees, and some met nothing.
    assert!(
        ground > total / 4 && hits > ground && hits < total,
        "{ground} {hits} {total}"
    );
}

/// The obstacle grid's walk (cell tops, the parts' extent, the ceiling) finds what
/// testing every part of the world finds.
#[test]
fn obstacle_walk_finds_the_nearest_part_of_all() {
    let scene = Scene::build(&WorldSpec::from_toml(WORLD, "lanes").unwrap()).unwrap();
    let mut uniform = uniform_from(0x9e37_79b9_7f4a_7c15u64);
    let mut hits = 0;
    for _ in 0..30 {
        // Sensors inside the world and outside it, looking every way.
        let (x, y) = (-20.0 + 100.0 * uniform(), -20.0 + 100.0 * uniform());
        let z = 0.5 + 4.0 * uniform();
        let parts = NearbyParts::gather(&scene, [x, y], 60.0);
        for _ in 0..300 {
            let az = std::f64::consts::TAU * uniform();
            let el = (uniform() - 0.4) * 1.2;
            let ray = Ray {
                origin: [x, y, z],
                dir: [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()],
            };
            let got = parts.cast(&ray, 60.0).map(|h| (h.instance, h.part, h.t));
            let mut want: Option<(u32, u16, f64)> = None;
            for o in &scene.obstacles {
                for (k, p) in o.parts.iter().enumerate() {
                    let limit = want.map_or(60.0, |w| w.2);
                    if let Some((t, _)) = p.intersect(&ray, 1e-6, limit) {
                        want = Some((o.instance, k as u16, t));
                    }
                }
            }
            match (got, want) {
                (Some(g), Some(w)) => {
                    assert!((g.2 - w.2).abs() < 1e-9, "ray {ray:?}: {g:?} vs {w:?}");
                    hits += 1;
                }
                (g, w) => assert_eq!(g, w, "ray {ray:?}"),
            }
        }
    }
    assert!(hits > 500, "{hits} hits");
}

/// Chains of rays as a camera's strip casts them (bottom row first, each ray's march
/// begun after its lower neighbour's clearance) find what each ray cast alone from
/// the viewpoint finds: the same surface, at the same distance up to the march's
/// own sampling.
#[test]
fn chained_casts_find_what_lone_casts_find() {
    use trav_sim::raycast::{Clearance, Sight};
    let scene = Scene::build(&WorldSpec::from_toml(WORLD, "lanes").unwrap()).unwrap();
    let surface = SurfaceRaster::new(&scene, 0.05);
    let mut uniform = uniform_from(0xd1b5_4a32_d192_ed03u64);
    let (mut ground, mut total, mut started, mut far) = (0usize, 0usize, 0usize, 0usize);
    let mut rising_ground = 0usize;
    let mut swapped = 0usize;
    let mut worst: f64 = 0.0;
    let mut diffs = Vec::new();
    for _ in 0..40 {
        let (x, y) = (5.0 + 50.0 * uniform(), 5.0 + 50.0 * uniform());
        let z = surface.height_at(x, y).unwrap() + 0.4 + 1.5 * uniform();
        let parts = NearbyParts::gather(&scene, [x, y], 100.0);
        let sight = Sight::new(&surface, &parts, [x, y, z]);
        // Half of them face the hill, whose slopes rising rays meet.
        let az0 = if uniform() < 0.5 {
            (40.0 - y).atan2(40.0 - x)
        } else {
            std::f64::consts::TAU * uniform()
        };
        // A tilted camera: along a column the azimuth drifts with the elevation. And
        // every other viewpoint zigzags, each ray 0.3 rad off the one before: there
        // the ground under the two differs too much for a clearance to carry over.
        let tilt = 0.4 * (uniform() - 0.5);
        let zigzag = if uniform() < 0.5 { 0.3 } else { 0.0 };
        let mut row = 0;
        let mut after: [Option<Clearance>; LANES] = [None; LANES];
        let mut el = -1.2;
        // Up past the horizon: rising rays meet the hill and carry clearances too.
        while el < 0.4 {
            let rays: [Ray; LANES] = std::array::from_fn(|j| {
                let az = az0 + 0.003 * j as f64 + tilt * el + zigzag * (row % 2) as f64;
                Ray {
                    origin: [x, y, z],
                    dir: [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()],
                }
            });
            let found = sight.cast_lanes_after(&rays, &after, 80.0);
            for (j, (ray, (got, clearance))) in rays.iter().zip(found).enumerate() {
                let want = cast(&surface, &parts, ray, 80.0);
                total += 1;
                let chained = after[j].is_some();
                started += usize::from(chained);
                after[j] = clearance;
                // At the raster's edge a march may step off it before the ground it
                // would meet there: compare hits inside the world only.
                let at_edge = |h: &Option<Hit>| {
                    h.is_some_and(|h| h.point[..2].iter().any(|&c| !(1.0..=59.0).contains(&c)))
                };
                if at_edge(&got) || at_edge(&want) {
                    continue;
                }
                match (got, want) {
                    (Some(g), Some(w)) if g.instance == w.instance => {
                        if w.instance == 0 {
                            ground += 1;
                            rising_ground += usize::from(ray.dir[2] > 0.0 && chained);
                            let d = (g.t - w.t).abs();
                            diffs.push(d);
                            worst = worst.max(d);
                            far += usize::from(d > 0.05);
                        } else {
                            assert_eq!(g, w, "ray {ray:?}");
                        }
                    }
                    (None, None) => {}
                    // Where the ground meets a trunk or a rock, the march's sampling
                    // decides which of two nearly equal distances is nearer.
                    (Some(g), Some(w)) if (g.t - w.t).abs() < 0.05 => swapped += 1,
                    (g, w) => panic!("ray {ray:?}: chained {g:?}, alone {w:?}"),
                }
            }
            el += 0.003;
            row += 1;
        }
    }
    diffs.sort_by(f64::total_cmp);
    eprintln!(
        "{ground} ground hits of {total}; {started} chained; median {:.2e}, 99% {:.2e}, worst {worst:.3} m; {far} > 5 cm; {swapped} swapped; {rising_ground} rising ground hits chained",
        diffs[diffs.len() / 2],
        diffs[diffs.len() * 99 / 100]
    );
    assert!(
        ground > total / 2 && started > total / 2,
        "{ground} {started} {total}"
    );
    assert!(
        rising_ground > 1000,
        "{rising_ground} chained rising rays met the ground"
    );
    // Either march can step over a ridge thinner than its stride (a rough world:
    // 0.1 m bumps every 2 m); that, and only rarely, is where they part.
    assert!(diffs[diffs.len() / 2] < 1e-3 && diffs[diffs.len() * 99 / 100] < 5e-3);
    assert!(
        far * 2000 < ground && swapped * 2000 < total,
        "{far} {swapped}"
    );
}
