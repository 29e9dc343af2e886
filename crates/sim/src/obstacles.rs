//! Obstacles: trees, bushes, rocks, fallen trunks, lamp posts, walls and buildings,
//! made of a few primitives that rays can hit exactly.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::ground::Ground;
use crate::shapes::{Area, P2};
use crate::world::{ObstacleKind, WorldSpec};

/// A ray: origin and unit direction.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: [f64; 3],
    pub dir: [f64; 3],
}

impl Ray {
    pub fn at(&self, t: f64) -> [f64; 3] {
        [
            self.origin[0] + t * self.dir[0],
            self.origin[1] + t * self.dir[1],
            self.origin[2] + t * self.dir[2],
        ]
    }
}

/// A solid shape in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    /// Upright cylinder: axis at `center`, from `z0` to `z1`.
    Cylinder {
        center: P2,
        radius: f64,
        z0: f64,
        z1: f64,
    },
    /// Axis-aligned (in its own yawed frame) ellipsoid.
    Ellipsoid {
        center: [f64; 3],
        radii: [f64; 3],
        yaw: f64,
    },
    /// A box: half extents along its yawed x and y, from `z0` to `z1`.
    Cuboid {
        center: P2,
        half: [f64; 2],
        yaw: f64,
        z0: f64,
        z1: f64,
    },
    /// A horizontal cylinder (a log) along `yaw`, axis at height `z`.
    Log {
        center: P2,
        half_length: f64,
        radius: f64,
        yaw: f64,
        z: f64,
    },
}

/// A yaw about z, its sine and cosine taken once per intersection (they were taken
/// for every vector turned, up to three per intersection; libm's `sincos` was 2.4 % of
/// a forest run's perf samples, the LiDAR's beam directions included).
#[derive(Clone, Copy)]
struct Turn {
    sin: f64,
    cos: f64,
    none: bool,
}

impl Turn {
    fn by(yaw: f64) -> Self {
        // Round canopies and posts have yaw 0: no trigonometry per ray.
        let (sin, cos) = if yaw == 0.0 {
            (0.0, 1.0)
        } else {
            yaw.sin_cos()
        };
        Turn {
            sin,
            cos,
            none: yaw == 0.0,
        }
    }

    /// A world vector in the yawed local frame (rotated by −yaw).
    fn to_local(self, v: [f64; 3]) -> [f64; 3] {
        if self.none {
            return v;
        }
        let (s, c) = (self.sin, self.cos);
        [c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]]
    }

    /// A local vector back in the world (rotated by +yaw).
    fn to_world(self, v: [f64; 3]) -> [f64; 3] {
        if self.none {
            return v;
        }
        let (s, c) = (self.sin, self.cos);
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
    }
}

/// Both real roots of a·t² + b·t + c = 0, smaller first (the larger is the exit, the
/// hit for a ray that starts inside the shape).
fn quadratic(a: f64, b: f64, c: f64) -> Option<(f64, f64)> {
    if a.abs() < 1e-300 {
        return None;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    // Numerically stable pair.
    let q = -0.5 * (b + b.signum() * sq);
    let (t0, t1) = if q != 0.0 { (q / a, c / q) } else { (0.0, 0.0) };
    Some((t0.min(t1), t0.max(t1)))
}

/// An upright cylinder's side or caps.
#[inline]
fn hit_cylinder(
    ray: &Ray,
    (t_min, t_max): (f64, f64),
    center: [f64; 2],
    radius: f64,
    (z0, z1): (f64, f64),
) -> Option<(f64, [f64; 3])> {
    let (ox, oy) = (ray.origin[0] - center[0], ray.origin[1] - center[1]);
    let (dx, dy) = (ray.dir[0], ray.dir[1]);
    let mut best: Option<(f64, [f64; 3])> = None;
    if let Some((t0, t1)) = quadratic(
        dx * dx + dy * dy,
        2.0 * (ox * dx + oy * dy),
        ox * ox + oy * oy - radius * radius,
    ) {
        for t in [t0, t1] {
            let z = ray.origin[2] + t * ray.dir[2];
            if t > t_min && t < t_max && z >= z0 && z <= z1 {
                let n = [(ox + t * dx) / radius, (oy + t * dy) / radius, 0.0];
                best = Some((t, n));
                break;
            }
        }
    }
    // The caps.
    if ray.dir[2].abs() > 1e-12 {
        for (z, nz) in [(z1, 1.0), (z0, -1.0)] {
            let t = (z - ray.origin[2]) / ray.dir[2];
            let (x, y) = (ox + t * dx, oy + t * dy);
            if t > t_min
                && t < t_max
                && x * x + y * y <= radius * radius
                && best.is_none_or(|b| t < b.0)
            {
                best = Some((t, [0.0, 0.0, nz]));
            }
        }
    }
    best
}

#[inline]
fn hit_ellipsoid(
    ray: &Ray,
    (t_min, t_max): (f64, f64),
    center: [f64; 3],
    radii: [f64; 3],
    yaw: f64,
) -> Option<(f64, [f64; 3])> {
    let pick = |t0: f64, t1: f64| [t0, t1].into_iter().find(|&t| t > t_min && t < t_max);
    let turn = Turn::by(yaw);
    let o = turn.to_local([
        ray.origin[0] - center[0],
        ray.origin[1] - center[1],
        ray.origin[2] - center[2],
    ]);
    let d = turn.to_local(ray.dir);
    let os = [o[0] / radii[0], o[1] / radii[1], o[2] / radii[2]];
    let ds = [d[0] / radii[0], d[1] / radii[1], d[2] / radii[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (t0, t1) = quadratic(dot(ds, ds), 2.0 * dot(os, ds), dot(os, os) - 1.0)?;
    let t = pick(t0, t1)?;
    let p = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
    let nl = [
        p[0] / (radii[0] * radii[0]),
        p[1] / (radii[1] * radii[1]),
        p[2] / (radii[2] * radii[2]),
    ];
    let nw = turn.to_world(nl);
    let len = dot(nw, nw).sqrt();
    Some((t, [nw[0] / len, nw[1] / len, nw[2] / len]))
}

/// A box turned by `yaw` about its centre, from `z0` to `z1` (slab test).
#[inline]
fn hit_cuboid(
    ray: &Ray,
    (t_min, t_max): (f64, f64),
    (center, yaw): ([f64; 2], f64),
    half: [f64; 2],
    (z0, z1): (f64, f64),
) -> Option<(f64, [f64; 3])> {
    let turn = Turn::by(yaw);
    let o = turn.to_local([
        ray.origin[0] - center[0],
        ray.origin[1] - center[1],
        ray.origin[2],
    ]);
    let d = turn.to_local(ray.dir);
    let lo = [-half[0], -half[1], z0];
    let hi = [half[0], half[1], z1];
    let (mut t_near, mut t_far, mut axis, mut sign) = (f64::NEG_INFINITY, f64::INFINITY, 0, 0.0);
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        let (ta, tb, s) = if a < b { (a, b, -1.0) } else { (b, a, 1.0) };
        if ta > t_near {
            t_near = ta;
            axis = k;
            sign = s;
        }
        t_far = t_far.min(tb);
    }
    if t_near > t_far || !(t_near > t_min && t_near < t_max) {
        return None;
    }
    let mut nl = [0.0; 3];
    nl[axis] = sign;
    Some((t_near, turn.to_world(nl)))
}

/// A lying cylinder along its local x, its axis at height `z`.
#[inline]
fn hit_log(
    ray: &Ray,
    (t_min, t_max): (f64, f64),
    (center, yaw, z): ([f64; 2], f64, f64),
    half_length: f64,
    radius: f64,
) -> Option<(f64, [f64; 3])> {
    // Local frame: x along the log.
    let turn = Turn::by(yaw);
    let o = turn.to_local([
        ray.origin[0] - center[0],
        ray.origin[1] - center[1],
        ray.origin[2] - z,
    ]);
    let d = turn.to_local(ray.dir);
    let (t0, t1) = quadratic(
        d[1] * d[1] + d[2] * d[2],
        2.0 * (o[1] * d[1] + o[2] * d[2]),
        o[1] * o[1] + o[2] * o[2] - radius * radius,
    )?;
    for t in [t0, t1] {
        let x = o[0] + t * d[0];
        if t > t_min && t < t_max && x.abs() <= half_length {
            let nl = [0.0, (o[1] + t * d[1]) / radius, (o[2] + t * d[2]) / radius];
            return Some((t, turn.to_world(nl)));
        }
    }
    None
}

impl Primitive {
    /// First hit at distance in (`t_min`, `t_max`): distance and outward normal.
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<(f64, [f64; 3])> {
        let span = (t_min, t_max);
        match *self {
            Primitive::Cylinder {
                center,
                radius,
                z0,
                z1,
            } => hit_cylinder(ray, span, center, radius, (z0, z1)),
            Primitive::Ellipsoid { center, radii, yaw } => {
                hit_ellipsoid(ray, span, center, radii, yaw)
            }
            Primitive::Cuboid {
                center,
                half,
                yaw,
                z0,
                z1,
            } => hit_cuboid(ray, span, (center, yaw), half, (z0, z1)),
            Primitive::Log {
                center,
                half_length,
                radius,
                yaw,
                z,
            } => hit_log(ray, span, (center, yaw, z), half_length, radius),
        }
    }

    /// The lowest point of the shape.
    pub fn bottom(&self) -> f64 {
        match *self {
            Primitive::Cylinder { z0, .. } | Primitive::Cuboid { z0, .. } => z0,
            Primitive::Ellipsoid { center, radii, .. } => center[2] - radii[2],
            Primitive::Log { radius, z, .. } => z - radius,
        }
    }

    /// Horizontal bounds (min, max) and top height.
    pub fn bounds(&self) -> (P2, P2, f64) {
        match *self {
            Primitive::Cylinder {
                center, radius, z1, ..
            } => (
                [center[0] - radius, center[1] - radius],
                [center[0] + radius, center[1] + radius],
                z1,
            ),
            Primitive::Ellipsoid { center, radii, .. } => {
                let r = radii[0].max(radii[1]);
                (
                    [center[0] - r, center[1] - r],
                    [center[0] + r, center[1] + r],
                    center[2] + radii[2],
                )
            }
            Primitive::Cuboid {
                center, half, z1, ..
            } => {
                let r = half[0].hypot(half[1]);
                (
                    [center[0] - r, center[1] - r],
                    [center[0] + r, center[1] + r],
                    z1,
                )
            }
            Primitive::Log {
                center,
                half_length,
                radius,
                z,
                ..
            } => {
                let r = half_length + radius;
                (
                    [center[0] - r, center[1] - r],
                    [center[0] + r, center[1] + r],
                    z + radius,
                )
            }
        }
    }

    /// The point of the shape's vertical axis (or, for a log, its axis segment) nearest
    /// to `p` in the horizontal plane: with the cell centre, the class map samples
    /// this point clamped into the cell, so a post thinner than a cell is not missed.
    pub fn axis_point(&self, p: P2) -> P2 {
        match *self {
            Primitive::Cylinder { center, .. } | Primitive::Cuboid { center, .. } => center,
            Primitive::Ellipsoid { center, .. } => [center[0], center[1]],
            Primitive::Log {
                center,
                half_length,
                yaw,
                ..
            } => {
                let (s, c) = yaw.sin_cos();
                let along = ((p[0] - center[0]) * c + (p[1] - center[1]) * s)
                    .clamp(-half_length, half_length);
                [center[0] + along * c, center[1] + along * s]
            }
        }
    }

    /// Whether the vertical line through `p` meets the shape below height `below`
    /// (the class map's test: a canopy high above the ground does not block). An
    /// upward ray from far below enters a convex shape at its lowest point on the
    /// line; the shape reaches below `below` iff that entry is under it. (A ray from
    /// `below` itself would start inside a building and see no entry.)
    pub fn covers(&self, p: P2, below: f64) -> bool {
        const DEPTH: f64 = 1.0e4;
        let up = Ray {
            origin: [p[0], p[1], below - DEPTH],
            dir: [0.0, 0.0, 1.0],
        };
        self.intersect(&up, 0.0, DEPTH).is_some()
    }
}

/// One obstacle of the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    pub kind: ObstacleKind,
    /// Ground-truth class id.
    pub class: u16,
    /// Instance id, unique in the world (1, 2, …; 0 is "no instance", the ground).
    pub instance: u32,
    pub parts: Vec<Primitive>,
}

/// The primitives of an obstacle of `kind` standing on ground at height `z`.
pub fn build(
    kind: ObstacleKind,
    at: P2,
    z: f64,
    scale: f64,
    yaw: f64,
    length: Option<f64>,
) -> Vec<Primitive> {
    let s = scale;
    match kind {
        ObstacleKind::Tree => pole_with_head(at, z, 0.15 * s, 3.2 * s, 3.8 * s, [1.8 * s, 1.4 * s]),
        ObstacleKind::Bush => vec![Primitive::Ellipsoid {
            center: [at[0], at[1], z + 0.35 * s],
            radii: [0.7 * s, 0.6 * s, 0.55 * s],
            yaw,
        }],
        ObstacleKind::Rock => vec![Primitive::Ellipsoid {
            center: [at[0], at[1], z + 0.1 * s],
            radii: [0.55 * s, 0.4 * s, 0.4 * s],
            yaw,
        }],
        ObstacleKind::FallenTrunk => vec![Primitive::Log {
            center: at,
            half_length: length.unwrap_or(4.0 * s) / 2.0,
            radius: 0.2 * s,
            yaw,
            z: z + 0.15 * s,
        }],
        ObstacleKind::LampPost => {
            pole_with_head(at, z, 0.07 * s, 4.0 * s, 4.1 * s, [0.25 * s, 0.15 * s])
        }
        ObstacleKind::Wall => vec![Primitive::Cuboid {
            center: at,
            half: [length.unwrap_or(5.0) / 2.0, 0.15 * s],
            yaw,
            z0: z - 0.5,
            z1: z + 1.5 * s,
        }],
        ObstacleKind::Building => {
            let side = length.unwrap_or(8.0);
            vec![Primitive::Cuboid {
                center: at,
                half: [side / 2.0, side * 0.4],
                yaw,
                z0: z - 0.5,
                z1: z + 4.0 * s,
            }]
        }
    }
}

/// An upright pole (trunk, lamp post) sunk 0.3 m into the ground, with a head (canopy,
/// lamp) round in plan: `head` = [horizontal, vertical] radii, centred `head_z` up.
/// The head's yaw is 0 — any yaw gives the same shape, and 0 spares the rotation per ray.
fn pole_with_head(
    at: P2,
    z: f64,
    radius: f64,
    height: f64,
    head_z: f64,
    head: [f64; 2],
) -> Vec<Primitive> {
    vec![
        Primitive::Cylinder {
            center: at,
            radius,
            z0: z - 0.3,
            z1: z + height,
        },
        Primitive::Ellipsoid {
            center: [at[0], at[1], z + head_z],
            radii: [head[0], head[0], head[1]],
            yaw: 0.0,
        },
    ]
}

/// Every obstacle of a world: the placed ones, then each scatter's, seeded.
pub fn place_all(spec: &WorldSpec, ground: &Ground) -> Vec<Obstacle> {
    let mut out: Vec<Obstacle> = Vec::new();
    // Standing on the ground under it, numbered in order of placement.
    let mut add = |kind: ObstacleKind,
                   class: Option<&str>,
                   at: P2,
                   scale: f64,
                   yaw: f64,
                   length: Option<f64>| {
        let instance = out.len() as u32 + 1;
        out.push(Obstacle {
            kind,
            class: spec.class_id(class.unwrap_or(kind.name())).unwrap_or(0),
            instance,
            parts: build(kind, at, ground.ground_height(at), scale, yaw, length),
        });
    };
    for o in &spec.obstacles {
        add(
            o.kind,
            o.class.as_deref(),
            o.position,
            o.scale,
            o.yaw.to_radians(),
            o.length,
        );
    }
    // Scattered obstacles keep `clearance` from every band region (paths, roads) and
    // from the robot's drive (its footprint's diagonal wide), so no drive goes
    // through a rock.
    let drive = spec.trajectory.as_ref().map(|t| Area::Band {
        polyline: t.waypoints.clone(),
        width: spec.robot.length.hypot(spec.robot.width),
    });
    let bands: Vec<&Area> = spec
        .regions
        .iter()
        .map(|r| &r.area)
        .filter(|a| matches!(a, Area::Band { .. }))
        .chain(drive.as_ref())
        .collect();
    for (k, s) in spec.scatter.iter().enumerate() {
        let mut rng = Pcg64Mcg::seed_from_u64(spec.seed ^ (0x5CA7_7E00 + k as u64));
        let (lo, hi) = s
            .area
            .bounds()
            .unwrap_or((spec.extent.min, spec.extent.max));
        let (lo, hi) = (
            [lo[0].max(spec.extent.min[0]), lo[1].max(spec.extent.min[1])],
            [hi[0].min(spec.extent.max[0]), hi[1].min(spec.extent.max[1])],
        );
        if !(lo[0] < hi[0] && lo[1] < hi[1]) {
            continue;
        }
        let expected = s.density / 100.0 * s.area.area(spec.extent.min, spec.extent.max);
        let count = expected.round() as usize;
        let mut placed = 0;
        let mut tries = 0;
        while placed < count && tries < count * 50 + 100 {
            tries += 1;
            let p = [
                rng.random_range(lo[0]..hi[0]),
                rng.random_range(lo[1]..hi[1]),
            ];
            let scale = rng.random_range(s.scale[0]..=s.scale[1]);
            let yaw = rng.random_range(0.0..std::f64::consts::TAU);
            if !s.area.contains(p) || bands.iter().any(|b| b.inside_distance(p) > -s.clearance) {
                continue;
            }
            add(s.kind, s.class.as_deref(), p, scale, yaw, None);
            placed += 1;
        }
    }
    out
}
