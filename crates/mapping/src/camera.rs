//! The pinhole camera of `sensor_msgs/CameraInfo`: intrinsics, `plumb_bob`,
//! `rational_polynomial` and `equidistant` (fisheye) distortion, binning and region of interest, as ROS's
//! `image_geometry::PinholeCameraModel` interprets them.
//!
//! Points are projected into the **raw** (distorted) image the camera publishes: the
//! optical-frame point (z forward, x right, y down) is normalised, distorted, mapped
//! by K to full-resolution pixels, then cropped to the ROI and divided by the binning.
//! Pixel coordinates are continuous, with pixel (i, j) covering [i, i+1) × [j, j+1).

/// What `CameraInfo` carries, in plain types (adapters copy the message's fields).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct CameraIntrinsics {
    /// Size of the delivered image (after ROI and binning) as the message states it.
    pub width: u32,
    pub height: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    /// Row-major 3 × 3 intrinsics of the full-resolution raw image.
    pub k: [f64; 9],
    /// Row-major 3 × 4 projection of the rectified image (kept for users; raw images
    /// are projected through K and D).
    pub p: [f64; 12],
    /// 0 and 1 both mean no binning.
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: Roi,
}

/// Region of interest in full-resolution pixels (all zero: the full image).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Roi {
    pub x_offset: u32,
    pub y_offset: u32,
    pub width: u32,
    pub height: u32,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("camera info: {0}")]
    Invalid(String),
    #[error("camera info: distortion model `{0}` is not supported (plumb_bob, rational_polynomial, equidistant, or none)")]
    UnsupportedModel(String),
}

/// Lens distortion (OpenCV's models).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Distortion {
    None,
    /// k1, k2, p1, p2, k3.
    PlumbBob([f64; 5]),
    /// k1, k2, p1, p2, k3, k4, k5, k6.
    RationalPolynomial([f64; 8]),
    /// k1, k2, k3, k4 of ROS's `equidistant` (OpenCV's fisheye model): a ray at angle θ
    /// off the axis lands at radius θ·(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸) in normalised
    /// coordinates.
    Equidistant([f64; 4]),
}

impl Distortion {
    /// Distorts normalised image coordinates.
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let (k, p1, p2) = match *self {
            Distortion::None => return (x, y),
            Distortion::Equidistant(k) => {
                let r = (x * x + y * y).sqrt();
                if r < 1e-12 {
                    return (x, y);
                }
                let theta = r.atan();
                let scale = equidistant_radius(&k, theta) / r;
                return (x * scale, y * scale);
            }
            Distortion::PlumbBob(d) => ([d[0], d[1], d[4], 0.0, 0.0, 0.0], d[2], d[3]),
            Distortion::RationalPolynomial(d) => ([d[0], d[1], d[4], d[5], d[6], d[7]], d[2], d[3]),
        };
        let r2 = x * x + y * y;
        let (r4, r6) = (r2 * r2, r2 * r2 * r2);
        let radial =
            (1.0 + k[0] * r2 + k[1] * r4 + k[2] * r6) / (1.0 + k[3] * r2 + k[4] * r4 + k[5] * r6);
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Inverts [`apply`](Self::apply) by Newton's method (numerical Jacobian); `None`
    /// if it does not converge.
    pub fn remove(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        match *self {
            Distortion::None => return Some((xd, yd)),
            Distortion::Equidistant(k) => return equidistant_remove(&k, xd, yd),
            _ => {}
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (fx, fy) = self.apply(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.abs() < 1e-14 && ey.abs() < 1e-14 {
                return Some((x, y));
            }
            let h = 1e-7;
            let (ax, ay) = self.apply(x + h, y);
            let (bx, by) = self.apply(x, y + h);
            let (j00, j10, j01, j11) = ((ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h);
            let det = j00 * j11 - j01 * j10;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            x -= (j11 * ex - j01 * ey) / det;
            y -= (-j10 * ex + j00 * ey) / det;
        }
        let (fx, fy) = self.apply(x, y);
        ((fx - xd).abs() < 1e-9 && (fy - yd).abs() < 1e-9).then_some((x, y))
    }
}

/// The distorted radius of a ray `theta` off the axis: θ·(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸).
fn equidistant_radius(k: &[f64; 4], theta: f64) -> f64 {
    let t2 = theta * theta;
    theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
}

/// The undistorted normalised point of (xd, yd) under the equidistant model: θ solved
/// from the distorted radius (one unknown, where [`Distortion::remove`]'s general
/// Newton needs two) by Newton's method kept inside a bracket that bisection shrinks;
/// `None` when no ray in front of the camera (θ < 90°) lands there, or where the lens
/// polynomial turns back (no unique ray).
fn equidistant_remove(k: &[f64; 4], xd: f64, yd: f64) -> Option<(f64, f64)> {
    let rd = (xd * xd + yd * yd).sqrt();
    if rd < 1e-12 {
        return Some((xd, yd));
    }
    let slope = |theta: f64| {
        let t2 = theta * theta;
        1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])))
    };
    let (mut lo, mut hi) = (0.0, std::f64::consts::FRAC_PI_2 * (1.0 - 1e-9));
    if equidistant_radius(k, hi) < rd {
        return None;
    }
    let mut theta = rd.min(hi * 0.5);
    for _ in 0..100 {
        let f = equidistant_radius(k, theta) - rd;
        if f.abs() < 1e-13 {
            break;
        }
        if f > 0.0 {
            hi = theta;
        } else {
            lo = theta;
        }
        let d = slope(theta);
        let newton = theta - f / d;
        theta = if d > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
    }
    let converged = (equidistant_radius(k, theta) - rd).abs() < 1e-9;
    (converged && slope(theta) > 0.0).then(|| {
        let scale = theta.tan() / rd;
        (xd * scale, yd * scale)
    })
}

/// The largest |x/z| an equidistant lens can image without folding: tan θ at the first
/// angle where its radius stops growing, at most 89.9°.
fn equidistant_view_bound(k: &[f64; 4]) -> f64 {
    let limit = 89.9f64.to_radians();
    let steps = 4096;
    let mut last = 0.0;
    for i in 1..=steps {
        let theta = limit * i as f64 / steps as f64;
        let r = equidistant_radius(k, theta);
        if r <= last {
            return (limit * (i - 1) as f64 / steps as f64).tan();
        }
        last = r;
    }
    limit.tan()
}

/// A camera ready to project points.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraModel {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
    distortion: Distortion,
    binning: [f64; 2],
    offset: [f64; 2],
    /// Bound on |x/z| and |y/z| of points that can be in view: beyond it a lens
    /// polynomial may fold far-off points back into the image.
    max_tan: [f64; 2],
}

/// The lens distortion CameraInfo describes, its coefficient count checked.
fn distortion_of(info: &CameraIntrinsics) -> Result<Distortion, CameraError> {
    let bad = |m: String| CameraError::Invalid(m);
    let coeff = |n: usize| -> Result<Vec<f64>, CameraError> {
        if info.d.len() > n || (info.d.len() < n && info.d.len() != 4) {
            return Err(bad(format!(
                "{} needs {n} distortion coefficients, D has {}",
                info.distortion_model,
                info.d.len()
            )));
        }
        let mut d = info.d.clone();
        d.resize(n, 0.0);
        Ok(d)
    };
    let distortion = match info.distortion_model.as_str() {
        // (Not for the fisheye: with D = 0 it is still r = θ, not the pinhole's tan θ.)
        m if m != "equidistant" && info.d.iter().all(|&v| v == 0.0) => Distortion::None,
        "plumb_bob" => {
            let d = coeff(5)?;
            Distortion::PlumbBob([d[0], d[1], d[2], d[3], d[4]])
        }
        "rational_polynomial" => {
            let d = coeff(8)?;
            Distortion::RationalPolynomial([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]])
        }
        "equidistant" => {
            // Four coefficients; drivers that pad D to five or eight with zeros are
            // read too.
            if info.d.len() < 4 || info.d[4..].iter().any(|&v| v != 0.0) {
                return Err(bad(format!(
                    "equidistant needs 4 distortion coefficients (k1..k4), D has {}",
                    info.d.len()
                )));
            }
            Distortion::Equidistant([info.d[0], info.d[1], info.d[2], info.d[3]])
        }
        "" | "none" => Distortion::None,
        other => return Err(CameraError::UnsupportedModel(other.into())),
    };
    Ok(distortion)
}

/// Bound on |x/z| and |y/z| of points that can be in view: the corners and edge
/// midpoints of the image, undistorted, with a margin (and within a fisheye's fold).
fn view_bound(model: &CameraModel, info: &CameraIntrinsics) -> Result<[f64; 2], CameraError> {
    let bad = |m: String| CameraError::Invalid(m);
    let (binning, offset) = (model.binning, model.offset);
    let (fx, fy, cx, cy, skew) = (model.fx, model.fy, model.cx, model.cy, model.skew);
    // The view's extent: undistort the corners and edge midpoints of the image.
    let (w, h) = (
        info.width as f64 * binning[0],
        info.height as f64 * binning[1],
    );
    let fold = match model.distortion {
        Distortion::Equidistant(k) => Some(equidistant_view_bound(&k)),
        _ => None,
    };
    let mut max_tan = [0.0f64; 2];
    for (u, v) in [
        (0.0, 0.0),
        (w, 0.0),
        (0.0, h),
        (w, h),
        (w / 2.0, 0.0),
        (w / 2.0, h),
        (0.0, h / 2.0),
        (w, h / 2.0),
    ] {
        let (u, v) = (u + offset[0], v + offset[1]);
        let yd = (v - cy) / fy;
        let xd = (u - cx - skew * yd) / fx;
        let (x, y) = match (model.distortion.remove(xd, yd), fold) {
            (Some(p), _) => p,
            // A fisheye's corners may lie beyond 90° (or outside its image circle).
            (None, Some(bound)) => (bound, bound),
            (None, None) => {
                return Err(bad(
                    "the distortion cannot be inverted at the image corners".into(),
                ))
            }
        };
        max_tan = [max_tan[0].max(x.abs()), max_tan[1].max(y.abs())];
    }
    let mut bound_tan = [max_tan[0] * 1.1 + 1e-3, max_tan[1] * 1.1 + 1e-3];
    if let Some(bound) = fold {
        bound_tan = bound_tan.map(|t| t.min(bound));
    }
    Ok(bound_tan)
}

impl CameraModel {
    pub fn new(info: &CameraIntrinsics) -> Result<Self, CameraError> {
        let bad = |m: String| CameraError::Invalid(m);
        if info.width == 0 || info.height == 0 {
            return Err(bad(format!("image size {}×{}", info.width, info.height)));
        }
        let k = &info.k;
        let (fx, fy, cx, cy, skew) = (k[0], k[4], k[2], k[5], k[1]);
        if !(fx > 0.0
            && fy > 0.0
            && fx.is_finite()
            && fy.is_finite()
            && cx.is_finite()
            && cy.is_finite()
            && skew.is_finite())
        {
            return Err(bad(format!(
                "K has fx = {fx}, fy = {fy}: both must be positive"
            )));
        }
        if !info.d.iter().all(|v| v.is_finite()) {
            return Err(bad("D has a non-finite coefficient".into()));
        }
        let distortion = distortion_of(info)?;
        let binning = [info.binning_x.max(1) as f64, info.binning_y.max(1) as f64];
        let roi = info.roi;
        let offset = [roi.x_offset as f64, roi.y_offset as f64];
        let mut model = CameraModel {
            width: info.width,
            height: info.height,
            fx,
            fy,
            cx,
            cy,
            skew,
            distortion,
            binning,
            offset,
            max_tan: [f64::INFINITY; 2],
        };
        model.max_tan = view_bound(&model, info)?;
        Ok(model)
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn distortion(&self) -> Distortion {
        self.distortion
    }

    /// Continuous pixel coordinates of an optical-frame point in the delivered image,
    /// or `None` behind the camera, outside the lens's view or outside the image.
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p[2].is_nan() || p[2] <= 1e-6 {
            return None;
        }
        let (x, y) = (p[0] / p[2], p[1] / p[2]);
        if x.abs() > self.max_tan[0] || y.abs() > self.max_tan[1] {
            return None;
        }
        let (xd, yd) = self.distortion.apply(x, y);
        let u = ((self.fx * xd + self.skew * yd + self.cx) - self.offset[0]) / self.binning[0];
        let v = ((self.fy * yd + self.cy) - self.offset[1]) / self.binning[1];
        (u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64).then_some([u, v])
    }

    /// The optical-frame ray (normalised to z = 1) through a delivered-image pixel
    /// position: the inverse of [`project`](Self::project).
    pub fn unproject(&self, pixel: [f64; 2]) -> Option<[f64; 3]> {
        let u = pixel[0] * self.binning[0] + self.offset[0];
        let v = pixel[1] * self.binning[1] + self.offset[1];
        let yd = (v - self.cy) / self.fy;
        let xd = (u - self.cx - self.skew * yd) / self.fx;
        let (x, y) = self.distortion.remove(xd, yd)?;
        // Only rays `project` accepts (a fisheye's last tenth of a degree before 90°).
        (x.abs() <= self.max_tan[0] && y.abs() <= self.max_tan[1]).then_some([x, y, 1.0])
    }
}
