//! The bounds that spare rays their ground march never change an answer: a ray the
//! horizon or the sun bound clears is one the march finds no ground for.

use crate::common;

use common::uniform_from;
use trav_sim::horizon::{Horizon, ShadowMarch, SunClearance};
use trav_sim::raycast::{cast, NearbyParts, Sight, LANES};
use trav_sim::{Ray, Scene, SurfaceRaster, WorldSpec};

/// Steep hills (a 35° flank), rolling noise and rough small-scale relief, with trees:
/// rising rays meet hillsides, and shadow rays climb them.
const WORLD: &str = r#"
name = "relief"
extent = { min = [0.0, 0.0], max = [60.0, 50.0] }
[[classes]]
name = "grass"
[[classes]]
name = "tree"
obstacle = true
[[materials]]
name = "lawn"
texture = "a.jpg"
class = "grass"
roughness = 0.04
[[regions]]
material = "lawn"
everywhere = true
[[scatter]]
kind = "tree"
density = 1.0
everywhere = true
[terrain]
noise = [{ amplitude = 1.0, wavelength = 12.0 }, { amplitude = 0.1, wavelength = 1.5 }]
hills = [{ center = [42.0, 30.0], radius = 9.0, height = 8.0 }, { center = [15.0, 12.0], max_slope = 35.0, height = 5.0 }]
"#;

fn world() -> (Scene, SurfaceRaster) {
    let scene = Scene::build(&WorldSpec::from_toml(WORLD, "relief").unwrap()).unwrap();
    let surface = SurfaceRaster::new(&scene, 0.05);
    (scene, surface)
}

fn direction(az: f64, el: f64) -> [f64; 3] {
    [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
}

#[test]
fn a_ray_the_horizon_clears_meets_no_ground() {
    let (_, surface) = world();
    let mut uniform = uniform_from(0x2545_f491_4f6c_dd1du64);
    let (mut cleared, mut rising_hits, mut rising) = (0, 0, 0);
    for _ in 0..80 {
        let (x, y) = (2.0 + 56.0 * uniform(), 2.0 + 46.0 * uniform());
        let z = surface.height_at(x, y).unwrap() + 0.3 + 1.5 * uniform();
        let horizon = Horizon::around(&surface, [x, y, z]);
        for _ in 0..400 {
            // Mostly just above the horizontal, where hillsides are met.
            let el = uniform().powi(2) * 0.9;
            let ray = Ray {
                origin: [x, y, z],
                dir: direction(std::f64::consts::TAU * uniform(), el),
            };
            let ground = surface.cast(&ray, 200.0);
            rising += 1;
            rising_hits += usize::from(ground.is_some());
            if horizon.clears(&ray.dir) {
                cleared += 1;
                assert_eq!(ground, None, "cleared ray {ray:?} meets the ground");
            }
        }
    }
    eprintln!("{cleared} of {rising} rising rays cleared, {rising_hits} meet the ground");
    // Both kinds occur: rays the bound clears, and rising rays that do meet hillsides
    // (most of which the bound must not clear, as checked above).
    assert!(cleared > rising / 2, "{cleared} of {rising} cleared");
    assert!(rising_hits > rising / 20, "{rising_hits} of {rising} hit");
}

#[test]
fn casting_through_a_sight_gives_the_plain_casts() {
    let (scene, surface) = world();
    let mut uniform = uniform_from(0x9e37_79b9_7f4a_7c15u64);
    for _ in 0..40 {
        let (x, y) = (2.0 + 56.0 * uniform(), 2.0 + 46.0 * uniform());
        let z = surface.height_at(x, y).unwrap() + 0.3 + 1.5 * uniform();
        let parts = NearbyParts::gather(&scene, [x, y], 80.0);
        let sight = Sight::new(&surface, &parts, [x, y, z]);
        for _ in 0..40 {
            let rays: [Ray; LANES] = std::array::from_fn(|_| Ray {
                origin: [x, y, z],
                dir: direction(std::f64::consts::TAU * uniform(), (uniform() - 0.5) * 1.2),
            });
            let together = sight.cast_lanes(&rays, 80.0);
            for (ray, got) in rays.iter().zip(together) {
                let want = cast(&surface, &parts, ray, 80.0);
                assert_eq!(got, want, "ray {ray:?}");
                assert_eq!(sight.cast(ray, 80.0), want, "ray {ray:?}");
            }
        }
    }
}

#[test]
fn the_sun_bound_answers_as_the_full_march() {
    let (_, surface) = world();
    let mut uniform = uniform_from(0x1234_5678_9abc_def1u64);
    // A low, a middling and a high sun, from several sides.
    for (az, el) in [(0.3f64, 15.0f64), (2.2, 35.0), (4.0, 35.0), (5.5, 60.0)] {
        let sun = direction(az, el.to_radians());
        let bound = SunClearance::new(&surface, sun, 60.0);
        let mut seen = [0usize; 3];
        let (mut hidden, mut total) = (0, 0);
        for _ in 0..20_000 {
            let (x, y) = (60.0 * uniform(), 50.0 * uniform());
            let Some(ground) = surface.height_at(x, y) else {
                continue;
            };
            // Where shading starts its shadow rays (2 cm off the ground), and higher.
            let lift = if uniform() < 0.8 {
                0.02
            } else {
                0.5 * uniform()
            };
            let ray = Ray {
                origin: [x, y, ground + lift],
                dir: sun,
            };
            let want = surface.cast(&ray, 60.0).is_some();
            assert_eq!(
                bound.ground_hides(&surface, &ray, 60.0),
                want,
                "sun {sun:?} from {:?}",
                ray.origin
            );
            seen[match bound.march_needed(&surface, ray.origin) {
                ShadowMarch::None => 0,
                ShadowMarch::Near(_) => 1,
                ShadowMarch::Full => 2,
            }] += 1;
            hidden += usize::from(want);
            total += 1;
        }
        // The shortcuts are taken, and a low sun is hidden by hills somewhere.
        assert!(seen[0] + seen[1] > total / 2, "sun {el}°: {seen:?}");
        assert!(hidden < total, "sun {el}°: {hidden} of {total}");
        if el < 40.0 {
            assert!(hidden > total / 50, "sun {el}°: {hidden} of {total}");
        }
        eprintln!("sun {el}°: {seen:?} (none, near, full), {hidden} of {total} hidden");
    }
}
