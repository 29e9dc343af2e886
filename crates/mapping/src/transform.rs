//! Rigid transforms and a TF buffer: static and dynamic transforms, lookups along the
//! frame tree at a time with interpolation, a bounded cache, and errors that say what
//! is missing. Free of ROS types: adapters insert what `/tf` and `/tf_static` carry.

use std::collections::{HashMap, VecDeque};

/// A rigid transform: `p' = rotation · p + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Isometry {
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
    pub translation: [f64; 3],
}

impl Default for Isometry {
    fn default() -> Self {
        Self::IDENTITY
    }
}

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn normalize(q: [f64; 4]) -> [f64; 4] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 0.0 && n.is_finite() {
        q.map(|v| v / n)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

/// Why a transform read from a message cannot be used. A real localiser or driver
/// publishes these when it fails (a zero quaternion before it has a fix, NaN after a
/// division by zero); using them would move every later point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BadTransform {
    #[error("a translation or rotation value is NaN or infinite")]
    NotFinite,
    #[error("the rotation quaternion's norm is below {QUATERNION_MIN_NORM}: no rotation can be read from it")]
    ZeroQuaternion,
    #[error("the translation is more than {MAX_TRANSLATION_M} m from the frame's origin")]
    TooFar,
}

/// Below this norm a quaternion is taken as unset rather than normalised.
pub const QUATERNION_MIN_NORM: f64 = 1e-6;

/// Farther than this (100 km) no robot's transform is plausible: such a value is a
/// unit or encoding error, and would put the map's cells beyond `f32` precision.
pub const MAX_TRANSLATION_M: f64 = 1e5;

impl Isometry {
    pub const IDENTITY: Isometry = Isometry {
        rotation: [0.0, 0.0, 0.0, 1.0],
        translation: [0.0; 3],
    };

    /// From a message's translation and quaternion (x, y, z, w), refused when either
    /// cannot be a robot's pose (see [`BadTransform`]); the quaternion is normalised.
    pub fn checked(translation: [f64; 3], rotation: [f64; 4]) -> Result<Self, BadTransform> {
        if !translation.iter().chain(&rotation).all(|v| v.is_finite()) {
            return Err(BadTransform::NotFinite);
        }
        let norm = rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm < QUATERNION_MIN_NORM {
            return Err(BadTransform::ZeroQuaternion);
        }
        if translation.iter().map(|v| v * v).sum::<f64>().sqrt() > MAX_TRANSLATION_M {
            return Err(BadTransform::TooFar);
        }
        Ok(Self::new(translation, rotation))
    }

    /// From a translation and a quaternion (x, y, z, w), normalised (a zero or
    /// non-finite quaternion becomes the identity rotation).
    pub fn new(translation: [f64; 3], rotation: [f64; 4]) -> Self {
        Self {
            rotation: normalize(rotation),
            translation,
        }
    }

    /// The rotation as a row-major 3 × 3 matrix (for transforming many points).
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let [x, y, z, w] = self.rotation;
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }

    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let q = self.rotation;
        let p = quat_mul(
            quat_mul(q, [v[0], v[1], v[2], 0.0]),
            [-q[0], -q[1], -q[2], q[3]],
        );
        [p[0], p[1], p[2]]
    }

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        [
            r[0] + self.translation[0],
            r[1] + self.translation[1],
            r[2] + self.translation[2],
        ]
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Isometry) -> Isometry {
        let t = self.apply(other.translation);
        Isometry {
            rotation: normalize(quat_mul(self.rotation, other.rotation)),
            translation: t,
        }
    }

    pub fn inverse(&self) -> Isometry {
        let q = self.rotation;
        let inv = Isometry {
            rotation: [-q[0], -q[1], -q[2], q[3]],
            translation: [0.0; 3],
        };
        let t = inv.rotate(self.translation);
        Isometry {
            rotation: inv.rotation,
            translation: [-t[0], -t[1], -t[2]],
        }
    }

    /// Linear interpolation of the translation, slerp of the rotation (`s` in [0, 1]).
    pub fn interpolate(&self, other: &Isometry, s: f64) -> Isometry {
        let t = std::array::from_fn(|i| {
            self.translation[i] + (other.translation[i] - self.translation[i]) * s
        });
        let (a, mut b) = (self.rotation, other.rotation);
        let mut cos = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>();
        if cos < 0.0 {
            b = b.map(|v| -v);
            cos = -cos;
        }
        let rotation = if cos > 0.9995 {
            normalize(std::array::from_fn(|i| a[i] + (b[i] - a[i]) * s))
        } else {
            let theta = cos.clamp(-1.0, 1.0).acos();
            let (wa, wb) = (
                ((1.0 - s) * theta).sin() / theta.sin(),
                (s * theta).sin() / theta.sin(),
            );
            normalize(std::array::from_fn(|i| wa * a[i] + wb * b[i]))
        };
        Isometry {
            rotation,
            translation: t,
        }
    }
}

/// Why a lookup failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    #[error("frame `{0}` is not in the TF tree")]
    UnknownFrame(String),
    #[error("frames `{target}` and `{from}` are not connected in the TF tree")]
    NotConnected { target: String, from: String },
    #[error("transform {parent} → {child} at {time_ns} ns is outside the buffered {first_ns}–{last_ns} ns")]
    Extrapolation {
        parent: String,
        child: String,
        time_ns: u64,
        first_ns: u64,
        last_ns: u64,
    },
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    /// Static edges hold one sample and hold at every time.
    is_static: bool,
    samples: VecDeque<(u64, Isometry)>,
}

/// Transforms between frames over time, as tf2's buffer keeps them.
#[derive(Debug, Clone)]
pub struct TfBuffer {
    cache_ns: u64,
    /// Edges by child frame: every frame has at most one parent.
    edges: HashMap<String, Edge>,
}

impl Default for TfBuffer {
    fn default() -> Self {
        Self::new(10_000_000_000)
    }
}

impl TfBuffer {
    /// A buffer keeping `cache_ns` of dynamic transforms behind the newest (tf2: 10 s).
    pub fn new(cache_ns: u64) -> Self {
        Self {
            cache_ns,
            edges: HashMap::new(),
        }
    }

    /// Adds the transform taking points in `child` to `parent` at `stamp_ns`
    /// (`/tf_static` ones with `is_static`). Samples older than the cache behind the
    /// newest are dropped; out-of-order samples are inserted in order; a leading `/`
    /// on a frame name is ignored; empty or self-parented frames are ignored.
    pub fn insert(
        &mut self,
        parent: &str,
        child: &str,
        stamp_ns: u64,
        iso: Isometry,
        is_static: bool,
    ) {
        let child = child.trim_start_matches('/').to_owned();
        let parent = parent.trim_start_matches('/').to_owned();
        if child.is_empty() || parent.is_empty() || child == parent {
            return;
        }
        let stamp = stamp_ns;
        let edge = self.edges.entry(child).or_insert_with(|| Edge {
            parent: parent.clone(),
            is_static,
            samples: VecDeque::new(),
        });
        if edge.parent != parent || edge.is_static != is_static {
            // Re-parented (or static/dynamic changed): the new edge replaces the old.
            *edge = Edge {
                parent,
                is_static,
                samples: VecDeque::new(),
            };
        }
        if is_static {
            edge.samples.clear();
            edge.samples.push_back((stamp, iso));
            return;
        }
        let pos = edge.samples.partition_point(|(s, _)| *s <= stamp);
        if pos > 0 && edge.samples[pos - 1].0 == stamp {
            edge.samples[pos - 1].1 = iso;
        } else {
            edge.samples.insert(pos, (stamp, iso));
        }
        let newest = edge.samples.back().map_or(stamp, |s| s.0);
        while edge
            .samples
            .front()
            .is_some_and(|(s, _)| newest.saturating_sub(*s) > self.cache_ns)
        {
            edge.samples.pop_front();
        }
    }

    pub fn has_frame(&self, frame: &str) -> bool {
        self.edges.contains_key(frame) || self.edges.values().any(|e| e.parent == frame)
    }

    fn edge_at(&self, child: &str, time_ns: u64) -> Result<Isometry, TfError> {
        let e = &self.edges[child];
        let err = || TfError::Extrapolation {
            parent: e.parent.clone(),
            child: child.to_owned(),
            time_ns,
            first_ns: e.samples.front().map_or(0, |s| s.0),
            last_ns: e.samples.back().map_or(0, |s| s.0),
        };
        if e.is_static {
            return e.samples.front().map(|s| s.1).ok_or_else(err);
        }
        let pos = e.samples.partition_point(|(s, _)| *s < time_ns);
        match (pos.checked_sub(1).map(|i| e.samples[i]), e.samples.get(pos)) {
            (_, Some(&(s, iso))) if s == time_ns => Ok(iso),
            (Some((s0, a)), Some(&(s1, b))) => {
                Ok(a.interpolate(&b, (time_ns - s0) as f64 / (s1 - s0) as f64))
            }
            _ => Err(err()),
        }
    }

    /// `frame`, its parent, its grandparent, … up to its root.
    fn ancestors(&self, frame: &str) -> Vec<String> {
        let mut chain = vec![frame.to_owned()];
        let mut here = frame;
        while let Some(e) = self.edges.get(here) {
            if chain.len() > self.edges.len() + 1 {
                break; // a cycle in bad data: stop rather than loop
            }
            chain.push(e.parent.clone());
            here = &e.parent;
        }
        chain
    }

    /// The transform taking points in `source` to `target` at `time_ns` (tf2's
    /// `lookupTransform(target, source, time)`).
    pub fn lookup(&self, target: &str, source: &str, time_ns: u64) -> Result<Isometry, TfError> {
        let (target, source) = (
            target.trim_start_matches('/'),
            source.trim_start_matches('/'),
        );
        for f in [target, source] {
            if !self.has_frame(f) {
                return Err(TfError::UnknownFrame(f.to_owned()));
            }
        }
        let up_source = self.ancestors(source);
        let up_target = self.ancestors(target);
        let Some(common) = up_source.iter().find(|f| up_target.contains(f)).cloned() else {
            return Err(TfError::NotConnected {
                target: target.to_owned(),
                from: source.to_owned(),
            });
        };
        // source → common: compose parent ∘ child going up.
        let mut source_to_common = Isometry::IDENTITY;
        for f in up_source.iter().take_while(|f| **f != common) {
            source_to_common = self.edge_at(f, time_ns)?.compose(&source_to_common);
        }
        let mut target_to_common = Isometry::IDENTITY;
        for f in up_target.iter().take_while(|f| **f != common) {
            target_to_common = self.edge_at(f, time_ns)?.compose(&target_to_common);
        }
        Ok(target_to_common.inverse().compose(&source_to_common))
    }
}
