//! 2-D shapes of a world file: polygons and polylines with a width.

use serde::{Deserialize, Serialize};

/// A point in the world's horizontal plane (metres, `map` frame).
pub type P2 = [f64; 2];

/// Where a material, water body or scatter lives.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum Area {
    /// A simple polygon (vertices in order, either orientation, implicitly closed).
    Polygon { polygon: Vec<P2> },
    /// A band of `width` metres centred on a polyline (paths, roads, shores, stripes).
    Band { polyline: Vec<P2>, width: f64 },
    /// A disc.
    Disc { center: P2, radius: f64 },
    /// Everywhere (the ground's default material).
    Everywhere { everywhere: bool },
}

impl Area {
    pub fn contains(&self, p: P2) -> bool {
        match self {
            Area::Polygon { polygon } => point_in_polygon(p, polygon),
            Area::Band { polyline, width } => distance_to_polyline(p, polyline) <= width / 2.0,
            Area::Disc { center, radius } => (p[0] - center[0]).hypot(p[1] - center[1]) <= *radius,
            Area::Everywhere { everywhere } => *everywhere,
        }
    }

    /// Distance to the boundary, positive inside and negative outside (for soft
    /// edges); `+∞` for `everywhere`.
    pub fn inside_distance(&self, p: P2) -> f64 {
        match self {
            Area::Polygon { polygon } => {
                let n = polygon.len();
                let d = (0..n)
                    .map(|i| distance_to_segment(p, polygon[i], polygon[(i + 1) % n]))
                    .fold(f64::INFINITY, f64::min);
                if point_in_polygon(p, polygon) {
                    d
                } else {
                    -d
                }
            }
            Area::Band { polyline, width } => width / 2.0 - distance_to_polyline(p, polyline),
            Area::Disc { center, radius } => radius - (p[0] - center[0]).hypot(p[1] - center[1]),
            Area::Everywhere { everywhere } => {
                if *everywhere {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                }
            }
        }
    }

    /// Axis-aligned bounds (min, max); `None` for `everywhere`.
    pub fn bounds(&self) -> Option<(P2, P2)> {
        let pts: Vec<P2> = match self {
            Area::Polygon { polygon } => polygon.clone(),
            Area::Band { polyline, width } => polyline
                .iter()
                .flat_map(|p| {
                    let h = width / 2.0;
                    [[p[0] - h, p[1] - h], [p[0] + h, p[1] + h]]
                })
                .collect(),
            Area::Disc { center, radius } => vec![
                [center[0] - radius, center[1] - radius],
                [center[0] + radius, center[1] + radius],
            ],
            Area::Everywhere { .. } => return None,
        };
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for p in pts {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Surface area in m², for scatter densities (bands: length × width; estimated
    /// on a 0.25 m grid when shapes overlap themselves).
    pub fn area(&self, world_min: P2, world_max: P2) -> f64 {
        match self {
            Area::Polygon { polygon } => trav_gridmap::iter::polygon_area(polygon).abs(),
            Area::Band { polyline, width } => {
                polyline
                    .windows(2)
                    .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
                    .sum::<f64>()
                    * width
            }
            Area::Disc { radius, .. } => std::f64::consts::PI * radius * radius,
            Area::Everywhere { .. } => {
                (world_max[0] - world_min[0]) * (world_max[1] - world_min[1])
            }
        }
    }

    /// Geometric sanity, with a message naming what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let finite = |ps: &[P2]| ps.iter().all(|p| p[0].is_finite() && p[1].is_finite());
        match self {
            Area::Polygon { polygon } if polygon.len() < 3 || !finite(polygon) => {
                Err("a polygon needs at least 3 finite vertices".into())
            }
            Area::Band { polyline, width }
                if polyline.len() < 2 || !finite(polyline) || width.is_nan() || *width <= 0.0 =>
            {
                Err(
                    "a band needs a polyline of at least 2 finite points and a positive width"
                        .into(),
                )
            }
            Area::Disc { center, radius }
                if !finite(&[*center]) || radius.is_nan() || *radius <= 0.0 =>
            {
                Err("a disc needs a finite centre and a positive radius".into())
            }
            _ => Ok(()),
        }
    }
}

/// Even–odd rule.
pub fn point_in_polygon(p: P2, poly: &[P2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

pub fn distance_to_segment(p: P2, a: P2, b: P2) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

pub fn distance_to_polyline(p: P2, line: &[P2]) -> f64 {
    line.windows(2)
        .map(|w| distance_to_segment(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_contain_what_they_should() {
        let square = Area::Polygon {
            polygon: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]],
        };
        assert!(square.contains([1.0, 1.0]) && !square.contains([2.5, 1.0]));
        assert_eq!(square.area([0.0; 2], [1.0; 2]), 4.0);
        let band = Area::Band {
            polyline: vec![[0.0, 0.0], [10.0, 0.0]],
            width: 2.0,
        };
        assert!(band.contains([5.0, 0.9]) && !band.contains([5.0, 1.1]));
        assert_eq!(band.area([0.0; 2], [1.0; 2]), 20.0);
        let disc = Area::Disc {
            center: [1.0, 1.0],
            radius: 1.0,
        };
        assert!(disc.contains([1.5, 1.5]) && !disc.contains([2.0, 2.0]));
    }
}
