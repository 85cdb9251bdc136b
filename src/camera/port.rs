//! Refraction through a flat port (paper section 4.1): the single-viewpoint (SVP) approximation
//! and its error, and the exact inverse of the port for projecting points.
//!
//! Angles follow Snell's law at both faces, measured from the port normal: α in air, β in the
//! glass, δ in the water, with sin α = n_g sin β = n_w sin δ. The paper's eq. (1) writes
//! `d'_0 = tan δ (d_0 tan α + d_1 tan β)`, which is only dimensionally right with its δ taken
//! from the glass plane; with all three angles from the normal it reads
//! `d'_0 = (d_0 tan α + d_1 tan β) / tan δ`, the distance behind the outer face at which the
//! water ray, extended back, crosses the optical axis (the virtual centre O'_C), and
//! `Δd = (d_0 + d_1) − d'_0` is how far the virtual centre sits in front of the real one.
use super::{CameraModel, PinholeBrown, Ray};
use crate::calib::FlatPort;
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector, Point3, Vector2, Vector3};

/// The glass and the water; the lens-to-glass distance d0 is what [`optimal_d0`] chooses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PortSpec {
    pub glass_thickness_m: f64,
    pub n_glass: f64,
    pub n_water: f64,
}

impl PortSpec {
    fn validate(&self) -> Result<()> {
        let bad = |field: &str, v: f64, need: &str| {
            Err(Error::Usage(format!(
                "port {field} must be {need}, got {v}"
            )))
        };
        if !(self.glass_thickness_m.is_finite() && self.glass_thickness_m >= 0.0) {
            return bad(
                "glass_thickness_m",
                self.glass_thickness_m,
                "a finite length ≥ 0",
            );
        }
        if !(self.n_glass.is_finite() && self.n_glass >= 1.0) {
            return bad("n_glass", self.n_glass, "a finite index ≥ 1");
        }
        if !(self.n_water.is_finite() && self.n_water >= 1.0) {
            return bad("n_water", self.n_water, "a finite index ≥ 1");
        }
        Ok(())
    }
}

/// Eq. (1) for one ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefractionOffset {
    pub alpha_rad: f64,
    pub beta_rad: f64,
    pub delta_rad: f64,
    /// Outer face to the virtual centre along the axis, m.
    pub d0_prime_m: f64,
    /// Real centre to virtual centre along the axis (positive: virtual centre in front), m.
    pub delta_d_m: f64,
}

/// Δd = d0·a(α) + d1·b(α): the two coefficients, written with cosines so that α = 0 (where
/// the tangent ratios are 0/0) needs no special case.
fn offset_coefficients(spec: &PortSpec, alpha: f64) -> (f64, f64) {
    let s = alpha.sin();
    let cos_of = |n: f64| (1.0 - (s / n).powi(2)).max(0.0).sqrt();
    let (cos_a, cos_b, cos_d) = (alpha.cos(), cos_of(spec.n_glass), cos_of(spec.n_water));
    // tan α / tan δ = n_w cos δ / cos α and tan β / tan δ = (n_w / n_g) cos δ / cos β.
    let a = 1.0 - spec.n_water * cos_d / cos_a;
    let b = 1.0 - spec.n_water / spec.n_glass * cos_d / cos_b;
    (a, b)
}

/// The paper's eq. (1) for an air-side ray at `alpha_rad` from the port normal.
pub fn refraction_offset(spec: &PortSpec, d0_m: f64, alpha_rad: f64) -> Result<RefractionOffset> {
    spec.validate()?;
    if !(0.0..std::f64::consts::FRAC_PI_2).contains(&alpha_rad) {
        return Err(Error::Usage(format!(
            "air angle must be in [0, 90°), got {alpha_rad} rad"
        )));
    }
    let (a, b) = offset_coefficients(spec, alpha_rad);
    let delta_d = d0_m * a + spec.glass_thickness_m * b;
    let s = alpha_rad.sin();
    Ok(RefractionOffset {
        alpha_rad,
        beta_rad: (s / spec.n_glass).asin(),
        delta_rad: (s / spec.n_water).asin(),
        d0_prime_m: d0_m + spec.glass_thickness_m - delta_d,
        delta_d_m: delta_d,
    })
}

/// What "variation of Δd" [`optimal_d0`] minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpreadCriterion {
    /// max − min over the samples.
    Range,
    /// Sum of squared deviations from the mean ("least squares", as the paper says).
    LeastSquares,
}

/// SVP fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvpConfig {
    /// Default [`SpreadCriterion::LeastSquares`], the paper's wording.
    pub criterion: SpreadCriterion,
    /// Air angles sampled uniformly in [0, half FOV] by [`optimal_d0`]. Default 2001: the
    /// optimum moves by < 1e-9 m beyond a few hundred.
    pub angle_samples: usize,
    /// Pixel grid step of [`optimal_d0_for_image`]. Default 8 px (the last row and column
    /// always included), ~20k samples at 1280×960.
    pub grid_step_px: u32,
}

impl Default for SvpConfig {
    fn default() -> Self {
        SvpConfig {
            criterion: SpreadCriterion::LeastSquares,
            angle_samples: 2001,
            grid_step_px: 8,
        }
    }
}

/// The chosen lens-to-glass distance and the spread of Δd it leaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvpFit {
    pub d0_m: f64,
    pub delta_d_min_m: f64,
    pub delta_d_max_m: f64,
    pub delta_d_mean_m: f64,
    /// Standard deviation of Δd over the samples.
    pub delta_d_std_m: f64,
    /// Largest air angle sampled (the half field of view used), rad.
    pub max_air_angle_rad: f64,
    pub criterion: SpreadCriterion,
}

/// The d0 that minimises the spread of Δd over air angles uniform in [0, `half_fov_rad`].
pub fn optimal_d0(spec: &PortSpec, half_fov_rad: f64, cfg: &SvpConfig) -> Result<SvpFit> {
    spec.validate()?;
    if !(half_fov_rad > 0.0 && half_fov_rad < std::f64::consts::FRAC_PI_2) {
        return Err(Error::Usage(format!(
            "half field of view must be in (0, 90°), got {half_fov_rad} rad"
        )));
    }
    let n = cfg.angle_samples.max(2);
    let angles: Vec<f64> = (0..n)
        .map(|i| half_fov_rad * i as f64 / (n - 1) as f64)
        .collect();
    Ok(fit_d0(spec, &angles, cfg.criterion))
}

/// The d0 that minimises the spread of Δd over the air angles of the image's pixels (every
/// `grid_step_px`-th, through the lens's undistortion): the paper's "different image points".
pub fn optimal_d0_for_image(
    spec: &PortSpec,
    lens: &PinholeBrown,
    width: u32,
    height: u32,
    cfg: &SvpConfig,
) -> Result<SvpFit> {
    spec.validate()?;
    if width == 0 || height == 0 {
        return Err(Error::Usage(format!(
            "image size must be positive, got {width}×{height}"
        )));
    }
    let step = cfg.grid_step_px.max(1) as usize;
    let us: Vec<u32> = (0..width).step_by(step).chain([width - 1]).collect();
    let vs: Vec<u32> = (0..height).step_by(step).chain([height - 1]).collect();
    let mut angles = Vec::with_capacity(us.len() * vs.len());
    for &v in &vs {
        for &u in &us {
            let x = lens.pixel_to_normalized(u as f64, v as f64);
            let a = x.norm().atan();
            if a.is_finite() {
                angles.push(a);
            }
        }
    }
    if angles.is_empty() {
        return Err(Error::Usage(
            "no pixel of the image gives a finite ray".into(),
        ));
    }
    Ok(fit_d0(spec, &angles, cfg.criterion))
}

fn fit_d0(spec: &PortSpec, angles: &[f64], criterion: SpreadCriterion) -> SvpFit {
    let d1 = spec.glass_thickness_m;
    let coeffs: Vec<(f64, f64)> = angles
        .iter()
        .map(|&a| offset_coefficients(spec, a))
        .collect();
    let m = coeffs.len() as f64;
    let (mean_a, mean_b) = coeffs
        .iter()
        .fold((0.0, 0.0), |(sa, sb), (a, b)| (sa + a / m, sb + b / m));
    let (mut var_a, mut cov_ab) = (0.0, 0.0);
    for (a, b) in &coeffs {
        var_a += (a - mean_a).powi(2);
        cov_ab += (a - mean_a) * (b - mean_b);
    }
    // Δd is linear in d0 per sample, so its variance is a parabola in d0 with this vertex; a
    // flat a(α) (no field, or n_w = 1) leaves d0 free and the nearest physical value is 0.
    let least_squares = if var_a > 1e-300 {
        (-d1 * cov_ab / var_a).max(0.0)
    } else {
        0.0
    };
    let spread = |d0: f64| {
        coeffs
            .iter()
            .map(|(a, b)| d0 * a + d1 * b)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    let d0 = match criterion {
        SpreadCriterion::LeastSquares => least_squares,
        SpreadCriterion::Range => {
            // max − min of functions linear in d0 is convex: golden section on a bracket that
            // holds the least-squares optimum with room on both sides.
            let range = |d0: f64| {
                let (lo, hi) = spread(d0);
                hi - lo
            };
            let (mut lo, mut hi) = (0.0, 4.0 * least_squares + d1 + 1e-3);
            let g = 0.5 * (5f64.sqrt() - 1.0);
            for _ in 0..200 {
                let c = hi - g * (hi - lo);
                let d = lo + g * (hi - lo);
                if range(c) < range(d) {
                    hi = d;
                } else {
                    lo = c;
                }
            }
            0.5 * (lo + hi)
        }
    };
    let values: Vec<f64> = coeffs.iter().map(|(a, b)| d0 * a + d1 * b).collect();
    let mean = values.iter().sum::<f64>() / m;
    let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / m).sqrt();
    let (lo, hi) = spread(d0);
    SvpFit {
        d0_m: d0,
        delta_d_min_m: lo,
        delta_d_max_m: hi,
        delta_d_mean_m: mean,
        delta_d_std_m: std,
        max_air_angle_rad: angles.iter().cloned().fold(0.0, f64::max),
        criterion,
    }
}

/// The unit air-side direction from the camera centre whose continuation through the glass
/// and the water passes through `p_cam` (camera frame, m); None when `p_cam` is not beyond the
/// outer face or no ray reaches it.
///
/// The path stays in the plane of the normal and the point, so this is one unknown. It is
/// solved for the water-side slope q = tan δ, in which the lateral offset
/// `ρ(q) = D q + d1 tan β + d0 tan α` (D the depth of the point past the outer face) is
/// dominated by the linear water term: increasing, convex, and nearly straight, so Newton from
/// the paraxial guess converges in a few steps; a bisection bracket guards the rest.
pub fn air_direction(port: &FlatPort, p_cam: &Vector3<f64>) -> Option<Vector3<f64>> {
    let n = Vector3::from(port.normal).try_normalize(1e-12)?;
    let (d0, d1, ng, nw) = (
        port.d0_m,
        port.glass_thickness_m,
        port.n_glass,
        port.n_water,
    );
    if !(p_cam.iter().all(|v| v.is_finite()) && d0 >= 0.0 && d1 >= 0.0 && ng >= 1.0 && nw >= 1.0) {
        return None;
    }
    let along = p_cam.dot(&n);
    let depth = along - d0 - d1;
    if depth <= 0.0 {
        return None;
    }
    let lateral = p_cam - along * n;
    let rho = lateral.norm();
    if rho <= 1e-15 * along {
        return Some(n);
    }
    let e = lateral / rho;
    // Air sine s(q) = n_w q / √(1+q²) must stay below 1 for the air ray to exist.
    let sine = |q: f64| nw * q / (1.0 + q * q).sqrt();
    let tan_in = |s: f64, index: f64| {
        let sigma = s / index;
        let c2 = 1.0 - sigma * sigma;
        (sigma / c2.sqrt(), 1.0 / (index * c2 * c2.sqrt()))
    };
    let miss = |q: f64| {
        let s = sine(q);
        let ds_dq = nw / (1.0 + q * q).powf(1.5);
        let (tg, dtg) = tan_in(s, ng);
        let (ta, dta) = tan_in(s, 1.0);
        (
            depth * q + d1 * tg + d0 * ta - rho,
            depth + (d1 * dtg + d0 * dta) * ds_dq,
        )
    };
    // All three terms are ≥ 0, so the water term alone reaching ρ bounds q from above.
    let q_limit = if nw > 1.0 {
        (1.0 - 1e-15) / (nw * nw - 1.0).sqrt()
    } else {
        f64::INFINITY
    };
    let mut hi = (rho / depth).min(q_limit);
    let (f_hi, _) = miss(hi);
    if f_hi < 0.0 {
        return None; // beyond the widest cone the port lets through
    }
    let mut lo = 0.0;
    let mut q = (rho / (depth + d1 * nw / ng + d0 * nw)).clamp(lo, hi);
    for _ in 0..100 {
        let (f, df) = miss(q);
        if !f.is_finite() {
            hi = q;
            q = 0.5 * (lo + hi);
            continue;
        }
        if f.abs() <= 1e-16 * rho.max(1e-3) {
            break;
        }
        if f > 0.0 {
            hi = q;
        } else {
            lo = q;
        }
        let newton = q - f / df;
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - q).abs() <= 1e-17 * q.max(1e-300) {
            q = next;
            break;
        }
        q = next;
    }
    let s = sine(q);
    Some((1.0 - s * s).sqrt() * n + s * e)
}

/// A single-viewpoint pinhole standing in for lens + port: rays from the camera centre, with
/// water-side normalised coordinates x_w mapped to the lens's air-side ones by
/// `x_a = x_w (c0 + c1 r_w² + c2 r_w⁴ + …)`: c0 is the effective focal-length scale, the rest
/// the radial distortion an in-water calibration would absorb.
#[derive(Debug, Clone, PartialEq)]
pub struct SvpPinhole {
    pub lens: PinholeBrown,
    pub radial: Vec<f64>,
}

impl SvpPinhole {
    fn scale(&self, r2: f64) -> (f64, f64) {
        let (mut v, mut dv, mut pow) = (0.0, 0.0, 1.0);
        for (k, c) in self.radial.iter().enumerate() {
            v += c * pow;
            if k + 1 < self.radial.len() {
                dv += (k + 1) as f64 * self.radial[k + 1] * pow;
            }
            pow *= r2;
        }
        (v, dv)
    }

    pub fn project(&self, p: &Point3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        let xw = Vector2::new(p.x / p.z, p.y / p.z);
        let xa = xw * self.scale(xw.norm_squared()).0;
        Some(self.lens.distorted_to_pixel(self.lens.distort(xa)))
    }

    /// The SVP ray from the camera centre through pixel (u, v).
    pub fn back_project(&self, u: f64, v: f64) -> Option<Ray> {
        let xa = self.lens.pixel_to_normalized(u, v);
        let ra = xa.norm();
        let c0 = *self.radial.first()?;
        // Radial 1-D Newton on r_w·scale(r_w²) = r_a, from the focal-only guess.
        let mut rw = ra / c0;
        for _ in 0..30 {
            let (s, ds) = self.scale(rw * rw);
            let f = rw * s - ra;
            let df = s + 2.0 * rw * rw * ds;
            if df.is_nan() || df.abs() <= 1e-12 {
                return None;
            }
            let step = f / df;
            rw -= step;
            if step.abs() <= 1e-16 {
                break;
            }
        }
        let xw = if ra > 0.0 { xa * (rw / ra) } else { xa };
        let dir = Vector3::new(xw.x, xw.y, 1.0).try_normalize(1e-300)?;
        Some(Ray {
            origin: Point3::origin(),
            dir,
        })
    }
}

/// Where the exact ray through pixel (u, v) is at depth z (camera frame).
fn exact_point_at_depth(exact: &CameraModel, u: f64, v: f64, z: f64) -> Option<Point3<f64>> {
    let ray = exact.back_project(u, v)?;
    (ray.dir.z > 0.0).then(|| ray.origin + ray.dir * ((z - ray.origin.z) / ray.dir.z))
}

fn image_grid(width: u32, height: u32, step_px: u32) -> Vec<(f64, f64)> {
    let step = step_px.max(1) as usize;
    let us: Vec<u32> = (0..width)
        .step_by(step)
        .chain([width.saturating_sub(1)])
        .collect();
    let vs: Vec<u32> = (0..height)
        .step_by(step)
        .chain([height.saturating_sub(1)])
        .collect();
    vs.iter()
        .flat_map(|&v| us.iter().map(move |&u| (u as f64, v as f64)))
        .collect()
}

/// Fits an [`SvpPinhole`] to the exact camera at one depth: linear least squares of the air
/// coordinates on the water ones of the exact ray's point at `reference_depth_m`, over a
/// pixel grid. `radial_terms` = 0 fits the effective focal scale only.
pub fn fit_svp_pinhole(
    exact: &CameraModel,
    reference_depth_m: f64,
    radial_terms: usize,
    grid_step_px: u32,
) -> Result<SvpPinhole> {
    if !(reference_depth_m.is_finite() && reference_depth_m > 0.0) || radial_terms > 6 {
        return Err(Error::Usage(format!(
            "SVP fit needs a positive reference depth and ≤ 6 radial terms, got {reference_depth_m} m and {radial_terms}"
        )));
    }
    let cols = radial_terms + 1;
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
    for (u, v) in image_grid(exact.width, exact.height, grid_step_px) {
        let Some(p) = exact_point_at_depth(exact, u, v, reference_depth_m) else {
            continue;
        };
        let xw = Vector2::new(p.x / p.z, p.y / p.z);
        let xa = exact.lens.pixel_to_normalized(u, v);
        let r2 = xw.norm_squared();
        for (w, a) in [(xw.x, xa.x), (xw.y, xa.y)] {
            rows.push(((0..cols).map(|k| w * r2.powi(k as i32)).collect(), a));
        }
    }
    if rows.len() < 2 * cols {
        return Err(Error::Usage(
            "too few pixels reach the reference depth".into(),
        ));
    }
    let a = DMatrix::from_fn(rows.len(), cols, |i, j| rows[i].0[j]);
    let b = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
    let c = a
        .svd(true, true)
        .solve(&b, 1e-14)
        .map_err(|e| Error::Internal(format!("SVP least squares: {e}")))?;
    Ok(SvpPinhole {
        lens: exact.lens,
        radial: c.iter().cloned().collect(),
    })
}

/// The SVP model's error at one pixel and depth, against the exact model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvpError {
    /// |SVP ray's point at the true depth − true point|, m.
    pub error_3d_m: f64,
    /// |SVP projection of the true point − the pixel|, px.
    pub reprojection_px: f64,
}

/// Error of `svp` at pixel (u, v) for the scene point at depth `depth_m` on its exact ray.
pub fn svp_error(
    exact: &CameraModel,
    svp: &SvpPinhole,
    u: f64,
    v: f64,
    depth_m: f64,
) -> Option<SvpError> {
    let truth = exact_point_at_depth(exact, u, v, depth_m)?;
    let ray = svp.back_project(u, v)?;
    let at_depth = ray.origin + ray.dir * ((depth_m - ray.origin.z) / ray.dir.z);
    let px = svp.project(&truth)?;
    Some(SvpError {
        error_3d_m: (at_depth - truth).norm(),
        reprojection_px: (px - Vector2::new(u, v)).norm(),
    })
}

/// Largest [`svp_error`] over an image grid at one depth.
pub fn svp_worst_error(
    exact: &CameraModel,
    svp: &SvpPinhole,
    depth_m: f64,
    grid_step_px: u32,
) -> SvpError {
    image_grid(exact.width, exact.height, grid_step_px)
        .into_iter()
        .filter_map(|(u, v)| svp_error(exact, svp, u, v, depth_m))
        .fold(
            SvpError {
                error_3d_m: 0.0,
                reprojection_px: 0.0,
            },
            |w, e| SvpError {
                error_3d_m: w.error_3d_m.max(e.error_3d_m),
                reprojection_px: w.reprojection_px.max(e.reprojection_px),
            },
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quartz() -> PortSpec {
        PortSpec {
            glass_thickness_m: 5e-3,
            n_glass: 1.458,
            n_water: 1.333,
        }
    }

    /// The simulator's camera (pipeline-a: fx = 1.2·1280, principal point offset, mild lens).
    fn sim_lens() -> PinholeBrown {
        PinholeBrown {
            fx: 1536.0,
            fy: 1536.0,
            cx: 639.5 + 0.006 * 1280.0,
            cy: 479.5 - 0.005 * 960.0,
            skew: 0.0,
            k1: -0.12,
            k2: 0.08,
            p1: 5e-4,
            p2: -3e-4,
            k3: 0.0,
        }
    }

    fn flat(normal: [f64; 3]) -> FlatPort {
        FlatPort {
            normal,
            d0_m: 0.545e-3,
            glass_thickness_m: 5e-3,
            n_glass: 1.458,
            n_water: 1.333,
        }
    }

    #[test]
    fn eq1_matches_a_traced_ray() {
        // Trace one ray through the faces by hand and find where its water part crosses the axis.
        let spec = quartz();
        let (d0, alpha) = (0.545e-3, 0.5f64);
        let off = refraction_offset(&spec, d0, alpha).unwrap();
        let (sa, beta) = (alpha.sin(), (alpha.sin() / 1.458).asin());
        let delta = (sa / 1.333).asin();
        let rho_out = d0 * alpha.tan() + 5e-3 * beta.tan();
        let axis_z = d0 + 5e-3 - rho_out / delta.tan();
        assert!(
            (off.delta_d_m - axis_z).abs() < 1e-15,
            "{} vs {axis_z}",
            off.delta_d_m
        );
        assert!((off.delta_rad - delta).abs() < 1e-15);
        // Paraxial limit: Δd → d0 (1 − n_w) + d1 (1 − n_w / n_g).
        let p = refraction_offset(&spec, d0, 0.0).unwrap();
        let expect = d0 * (1.0 - 1.333) + 5e-3 * (1.0 - 1.333 / 1.458);
        assert!((p.delta_d_m - expect).abs() < 1e-15);
    }

    #[test]
    fn optimal_d0_reproduces_the_papers_0_545_mm_at_a_46_degree_half_field() {
        // Least squares over air angles uniform to 45°: 0.5555 mm; the paper's 0.545 mm needs
        // a 46.26° half field (43.23° when the range is minimised instead).
        let fit = optimal_d0(&quartz(), 45f64.to_radians(), &SvpConfig::default()).unwrap();
        assert!(
            (fit.d0_m - 0.5555e-3).abs() < 0.0005e-3,
            "{} mm",
            fit.d0_m * 1e3
        );
        let fit = optimal_d0(&quartz(), 46.26f64.to_radians(), &SvpConfig::default()).unwrap();
        assert!(
            (fit.d0_m - 0.545e-3).abs() < 0.0005e-3,
            "{} mm",
            fit.d0_m * 1e3
        );
        let by_range = SvpConfig {
            criterion: SpreadCriterion::Range,
            ..SvpConfig::default()
        };
        let r = optimal_d0(&quartz(), 43.23f64.to_radians(), &by_range).unwrap();
        assert!((r.d0_m - 0.545e-3).abs() < 0.0005e-3, "{} mm", r.d0_m * 1e3);
        // The optimum really minimises the spread: nudging d0 either way widens it.
        let spread = |d0: f64| {
            let v: Vec<f64> = (0..=200)
                .map(|i| {
                    refraction_offset(&quartz(), d0, 46.26f64.to_radians() * i as f64 / 200.0)
                        .unwrap()
                        .delta_d_m
                })
                .collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            v.iter().map(|x| (x - m).powi(2)).sum::<f64>()
        };
        assert!(spread(fit.d0_m) < spread(fit.d0_m + 0.02e-3));
        assert!(spread(fit.d0_m) < spread(fit.d0_m - 0.02e-3));
        // The range criterion's optimum leaves a narrower range than least squares', and
        // least squares' a smaller spread than the range criterion's.
        let r = optimal_d0(&quartz(), 46.26f64.to_radians(), &by_range).unwrap();
        assert!(r.delta_d_max_m - r.delta_d_min_m < fit.delta_d_max_m - fit.delta_d_min_m);
        assert!(fit.delta_d_std_m < r.delta_d_std_m);
    }

    #[test]
    fn optimal_d0_tends_to_the_paraxial_closed_form_for_a_narrow_field() {
        // The next term is ≈ −0.4 α² relative, 2e-6 at 2 mrad.
        let fit = optimal_d0(&quartz(), 0.002, &SvpConfig::default()).unwrap();
        let (nw, ng) = (1.333f64, 1.458f64);
        let paraxial = 5e-3 * (nw / ng) * (1.0 / (nw * nw) - 1.0 / (ng * ng)) / (nw - 1.0 / nw);
        assert!(
            (fit.d0_m - paraxial).abs() < 1e-8,
            "{} vs {paraxial}",
            fit.d0_m
        );
    }

    #[test]
    fn bad_port_values_are_usage_errors() {
        let bad = PortSpec {
            n_glass: 0.9,
            ..quartz()
        };
        assert!(
            matches!(optimal_d0(&bad, 0.5, &SvpConfig::default()), Err(Error::Usage(m)) if m.contains("n_glass"))
        );
        assert!(optimal_d0(&quartz(), 2.0, &SvpConfig::default()).is_err());
    }

    #[test]
    fn air_direction_is_inverted_by_back_projection_over_the_field_and_ranges() {
        for normal in [[0.0, 0.0, 1.0], [0.06, -0.04, 1.0]] {
            let port = flat(normal);
            let unit = Vector3::from(normal).normalize();
            let cam = CameraModel {
                lens: sim_lens(),
                port: Some(FlatPort {
                    normal: unit.into(),
                    ..port.clone()
                }),
                width: 1280,
                height: 960,
            };
            let mut worst: f64 = 0.0;
            let mut count = 0;
            // Directions across (and past) the 1280×960 field, at depths 0.05–2 m.
            for i in -6..=6 {
                for j in -6..=6 {
                    let dir = Vector3::new(0.45 * i as f64 / 6.0, 0.33 * j as f64 / 6.0, 1.0);
                    for range in [0.05, 0.1, 0.3, 1.0, 2.0] {
                        let p = dir * (range / dir.z);
                        let air = air_direction(&port, &p).expect("reachable");
                        let Some(px) = cam.lens.project(&Point3::from(air)) else {
                            panic!()
                        };
                        let ray = cam.back_project(px.x, px.y).unwrap();
                        let to_p = p - ray.origin.coords;
                        let miss = (to_p - ray.dir * to_p.dot(&ray.dir)).norm();
                        worst = worst.max(miss);
                        count += 1;
                    }
                }
            }
            assert_eq!(count, 845);
            assert!(worst < 1e-9, "normal {normal:?}: worst miss {worst} m");
        }
    }

    #[test]
    fn air_direction_rejects_points_inside_the_housing() {
        let port = flat([0.0, 0.0, 1.0]);
        assert!(air_direction(&port, &Vector3::new(0.0, 0.0, 0.004)).is_none());
        assert!(air_direction(&port, &Vector3::new(1.0, 0.0, -0.5)).is_none());
        let on_axis = air_direction(&port, &Vector3::new(0.0, 0.0, 0.5)).unwrap();
        assert!((on_axis - Vector3::z()).norm() < 1e-15);
    }

    #[test]
    fn svp_error_is_range_independent_only_for_a_true_single_viewpoint() {
        // Glass at the lens centre with no thickness: every water ray starts at the centre, so
        // the SVP fitted at one depth is as good at any other.
        let thin = CameraModel {
            lens: sim_lens(),
            port: Some(FlatPort {
                d0_m: 0.0,
                glass_thickness_m: 0.0,
                ..flat([0.0, 0.0, 1.0])
            }),
            width: 1280,
            height: 960,
        };
        let svp = fit_svp_pinhole(&thin, 0.25, 3, 32).unwrap();
        let near = svp_worst_error(&thin, &svp, 0.1, 32);
        let far = svp_worst_error(&thin, &svp, 1.0, 32);
        assert!((near.reprojection_px - far.reprojection_px).abs() < 1e-9);
        // The real port is not one: its SVP drifts away from the reference depth.
        let real = CameraModel {
            port: Some(flat([0.0, 0.0, 1.0])),
            ..thin.clone()
        };
        let svp = fit_svp_pinhole(&real, 0.25, 3, 32).unwrap();
        let at_ref = svp_worst_error(&real, &svp, 0.25, 32);
        let near = svp_worst_error(&real, &svp, 0.1, 32);
        assert!(
            near.reprojection_px > 3.0 * at_ref.reprojection_px,
            "{near:?} vs {at_ref:?}"
        );
    }
}
