//! Camera intrinsics from checkerboard views: Zhang's closed-form start, then
//! Levenberg–Marquardt over K, Brown–Conrady distortion and every board pose, with robust
//! per-corner outlier rejection, parameter standard deviations, and explicit checks that the
//! views actually constrain the intrinsics.
//!
//! Projection model: pixel = K · distort(ray.normalized(R·X + t)), with `distort` exactly as
//! `crate::camera::PinholeBrown::distort` (OpenCV order k1 k2 p1 p2 k3) and pixel centres at
//! integer coordinates (OpenCV convention).
use super::lm::{Bundle, BundleView, IntrinsicLayout, Intrinsics, Pose};
use super::zhang;
use crate::camera::PinholeBrown;
use crate::error::{Error, Result};
use nalgebra::{Matrix2x3, Matrix3, Rotation3, Vector2, Vector3};

/// Maps a point in the camera frame (metres) to the ideal (undistorted) normalised
/// coordinates of the air-side ray that images it.
/// Air: (x/z, y/z). Behind a flat port: the air-side direction after refraction.
pub trait RayModel: Sync {
    fn normalized(&self, p_cam: &Vector3<f64>) -> Option<Vector2<f64>>;

    /// d(normalised)/d(tan angle in the scene) near the axis: 1 in air, ≈ n_water behind a
    /// flat port. Used to turn a pinhole (Zhang) initial focal length into this model's.
    fn paraxial_magnification(&self) -> f64 {
        1.0
    }

    /// `normalized` and its Jacobian with respect to the camera-frame point. The default uses
    /// central differences (steps of 1e-6 of the point's distance, where rounding and
    /// truncation errors are both ~1e-10 relative); models with a closed form may override it.
    fn normalized_with_jacobian(
        &self,
        p_cam: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let n = self.normalized(p_cam)?;
        let h = 1e-6 * p_cam.norm().max(1e-6);
        let mut j = Matrix2x3::zeros();
        for axis in 0..3 {
            let mut plus = *p_cam;
            let mut minus = *p_cam;
            plus[axis] += h;
            minus[axis] -= h;
            let d = (self.normalized(&plus)? - self.normalized(&minus)?) / (2.0 * h);
            j[(0, axis)] = d.x;
            j[(1, axis)] = d.y;
        }
        Some((n, j))
    }
}

/// Straight rays through the optical centre (a camera in air, or the SVP approximation).
#[derive(Debug, Clone, Copy, Default)]
pub struct Pinhole;

impl RayModel for Pinhole {
    fn normalized(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        (p.z > 0.0).then(|| Vector2::new(p.x / p.z, p.y / p.z))
    }

    fn normalized_with_jacobian(&self, p: &Vector3<f64>) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        if p.z <= 0.0 {
            return None;
        }
        let iz = 1.0 / p.z;
        let j = Matrix2x3::new(iz, 0.0, -p.x * iz * iz, 0.0, iz, -p.y * iz * iz);
        Some((Vector2::new(p.x * iz, p.y * iz), j))
    }
}

/// One board view: corresponding board points and detected pixels.
#[derive(Debug, Clone)]
pub struct ViewObservations {
    pub name: String,
    /// Board frame, metres, all with z = 0.
    pub object: Vec<[f64; 3]>,
    /// Pixels, OpenCV convention: pixel centre = integer.
    pub image: Vec<[f64; 2]>,
}

impl ViewObservations {
    /// The corners a board detection found, with their points on the board.
    pub fn from_detection(
        name: &str,
        detection: &super::detect::BoardDetection,
        spec: &super::detect::BoardSpec,
    ) -> Self {
        ViewObservations {
            name: name.to_string(),
            object: detection
                .corners
                .iter()
                .map(|c| spec.object_point(c.col, c.row))
                .collect(),
            image: detection.corners.iter().map(|c| c.px).collect(),
        }
    }
}

/// Settings of the intrinsics calibration. Every default is in `Default` below.
#[derive(Debug, Clone)]
pub struct IntrinsicsConfig {
    /// Force fy = fx (square pixels). Default false.
    pub fix_aspect_ratio: bool,
    /// Keep skew at zero (all modern sensors). Default true.
    pub fix_skew: bool,
    /// Keep k3 at zero. Default false (estimated, as OpenCV does by default).
    pub fix_k3: bool,
    /// Keep p1 = p2 = 0. Default false.
    pub fix_tangential: bool,
    /// A corner is an outlier when its residual norm exceeds this many robust sigmas
    /// (σ = median residual norm / 1.1774, the Rayleigh median, so MAD-like). Default 5.0:
    /// for Gaussian corner noise a false drop then has probability e^(−12.5) ≈ 4e-6.
    pub outlier_sigma: f64,
    /// The outlier threshold never goes below this (pixels), so an almost exact fit does not
    /// call its rounding noise outliers. Default 0.5 px.
    pub min_outlier_threshold_px: f64,
    /// Rounds of "drop outliers, re-optimise" at most. Default 5.
    pub max_outlier_rounds: usize,
    /// Levenberg–Marquardt iterations per round at most. Default 200.
    pub max_iterations: usize,
    /// Unreliable when the largest angle between two board normals is below this (degrees):
    /// parallel boards do not determine the focal length (Zhang's degenerate case).
    /// Default 10°.
    pub min_tilt_spread_deg: f64,
    /// Unreliable when the fraction of a 10×10 grid of image cells that contain an inlier
    /// corner is below this: distortion and principal point are then extrapolated.
    /// Default 0.15.
    pub min_coverage: f64,
    /// Unreliable when σ(fx)/fx, σ(fy)/fy, σ(cx)/width or σ(cy)/height exceeds this.
    /// Default 0.05.
    pub max_relative_std: f64,
    /// The standard deviations used for the reliability test assume at least this corner
    /// noise (pixels), so an exact fit of an ill-conditioned set is not called reliable.
    /// (The reported standard deviations use the fitted noise alone.) Default 0.1 px.
    pub reliability_noise_floor_px: f64,
    /// Plausible horizontal field of view (degrees), from 2·atan(width / 2fx).
    /// Default 1° to 140° (a pinhole–Brown model beyond that is not a credible lens model).
    pub plausible_fov_deg: (f64, f64),
    /// Plausible fx/fy. Default 0.5 to 2.0: wide enough for images resized to another aspect
    /// (the real dreameer data2 set gives fy/fx ≈ 1.29), narrow enough to catch a collapse.
    pub plausible_aspect_ratio: (f64, f64),
    /// Unreliable when the ratio of the two smallest singular values of Zhang's B system is
    /// below this: B (hence K) is then not singled out by the homographies at all. Default
    /// 1.5, the clear case only (a good 18-view set gives ~11, 15 parallel views with 0.05 px
    /// noise ~2); the standard-deviation test judges the cases in between.
    pub min_zhang_null_space_ratio: f64,
}

impl Default for IntrinsicsConfig {
    fn default() -> Self {
        IntrinsicsConfig {
            fix_aspect_ratio: false,
            fix_skew: true,
            fix_k3: false,
            fix_tangential: false,
            outlier_sigma: 5.0,
            min_outlier_threshold_px: 0.5,
            max_outlier_rounds: 5,
            max_iterations: 200,
            min_tilt_spread_deg: 10.0,
            min_coverage: 0.15,
            max_relative_std: 0.05,
            reliability_noise_floor_px: 0.1,
            plausible_fov_deg: (1.0, 140.0),
            plausible_aspect_ratio: (0.5, 2.0),
            min_zhang_null_space_ratio: 1.5,
        }
    }
}

#[derive(Debug, Clone)]
pub struct ViewResult {
    pub name: String,
    /// As `IntrinsicsResult::rms_px`, over this view's inlier corners.
    pub rms_px: f64,
    /// Board → camera.
    pub rotation: Rotation3<f64>,
    pub translation: Vector3<f64>,
    pub corners_used: usize,
    pub outliers: usize,
    /// Per input corner, pixels (predicted − observed); outliers included.
    pub residuals: Vec<[f64; 2]>,
    pub inlier: Vec<bool>,
}

/// Figures behind the reliability verdict.
#[derive(Debug, Clone, serde::Serialize)]
pub struct IntrinsicsDiagnostics {
    /// Largest angle between two board normals (degrees).
    pub tilt_spread_deg: f64,
    /// Fraction of a 10×10 image grid holding an inlier corner.
    pub coverage: f64,
    /// Second smallest over smallest singular value of Zhang's B system.
    pub zhang_null_space_ratio: f64,
    /// Whether Zhang's closed form gave a positive definite B.
    pub zhang_closed_form_ok: bool,
    /// Fitted corner noise σ̂ (pixels), sqrt(SSE / (2N − parameters)).
    pub sigma_px: f64,
    /// Horizontal field of view of the result (degrees).
    pub fov_deg: f64,
}

#[derive(Debug, Clone)]
pub struct IntrinsicsResult {
    /// fx fy cx cy skew.
    pub k: [f64; 5],
    /// k1 k2 p1 p2 k3 (OpenCV order).
    pub dist: [f64; 5],
    /// sqrt(mean over inlier corners of |predicted − observed|²), pixels: OpenCV's figure
    /// (√2 σ for isotropic corner noise σ per axis).
    pub rms_px: f64,
    /// One per view that was used (views skipped as unusable are named in `warnings`).
    pub views: Vec<ViewResult>,
    /// Standard deviations; 0 for fixed parameters, infinite when not determined.
    pub std_dev_k: [f64; 5],
    pub std_dev_dist: [f64; 5],
    pub outliers_dropped: usize,
    pub iterations: usize,
    pub converged: bool,
    /// False when the views do not constrain the intrinsics; `warnings` says why.
    pub reliable: bool,
    pub warnings: Vec<String>,
    pub diagnostics: IntrinsicsDiagnostics,
}

/// Fewest corners a view needs for a homography.
const MIN_VIEW_CORNERS: usize = 4;
/// Rayleigh median: median of |r| for 2-D Gaussian r with per-axis σ is 1.1774·σ.
const RAYLEIGH_MEDIAN: f64 = 1.177_410_022_515_474_7;
/// Side of the image grid used for the coverage figure.
const COVERAGE_GRID: usize = 10;

const VIEWS_PATH: &str = "calibration views";

fn check_observations(obs: &ViewObservations) -> Result<()> {
    if obs.object.len() != obs.image.len() {
        return Err(Error::input(
            &obs.name,
            format!(
                "{} board points but {} image points",
                obs.object.len(),
                obs.image.len()
            ),
        ));
    }
    for (i, (x, u)) in obs.object.iter().zip(&obs.image).enumerate() {
        if !x.iter().chain(u.iter()).all(|v| v.is_finite()) {
            return Err(Error::input(
                &obs.name,
                format!("corner {i} is not finite (board {x:?}, image {u:?})"),
            ));
        }
    }
    let extent = obs
        .object
        .iter()
        .map(|x| x[0].abs().max(x[1].abs()))
        .fold(0.0, f64::max);
    if let Some((i, x)) = obs
        .object
        .iter()
        .enumerate()
        .find(|(_, x)| x[2].abs() > 1e-9 * extent.max(1.0))
    {
        return Err(Error::input(
            &obs.name,
            format!(
                "board point {i} has z = {} (a planar board needs z = 0)",
                x[2]
            ),
        ));
    }
    Ok(())
}

fn to_bundle_view(obs: &ViewObservations) -> BundleView {
    BundleView {
        object: obs
            .object
            .iter()
            .map(|x| Vector3::new(x[0], x[1], x[2]))
            .collect(),
        image: obs.image.iter().map(|u| Vector2::new(u[0], u[1])).collect(),
        active: vec![true; obs.object.len()],
    }
}

fn full_intrinsics(k: &[f64; 5], dist: &[f64; 5]) -> Intrinsics {
    [
        k[0], k[1], k[2], k[3], k[4], dist[0], dist[1], dist[2], dist[3], dist[4],
    ]
}

/// Residuals (predicted − observed) of every corner of a view; None where unprojectable.
fn view_residuals(
    model: &dyn RayModel,
    k: &Intrinsics,
    pose: &Pose,
    view: &BundleView,
) -> Vec<Option<Vector2<f64>>> {
    view.object
        .iter()
        .zip(&view.image)
        .map(|(x, obs)| super::lm::predict(model, k, pose, x).map(|p| p - obs))
        .collect()
}

/// The warnings gathered so far, appended to an error so it says which views failed and why.
fn reasons(warnings: &[String]) -> String {
    if warnings.is_empty() {
        String::new()
    } else {
        format!(" ({})", warnings.join("; "))
    }
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let m = values.len() / 2;
    if values.len() % 2 == 1 {
        values[m]
    } else {
        0.5 * (values[m - 1] + values[m])
    }
}

/// Calibrates a camera's intrinsics from planar board views.
///
/// Errors (`Error::Input`) for mismatched point counts, non-finite values, non-planar board
/// points, a zero image size, or fewer than 3 usable views. A set that does not constrain the
/// intrinsics is not an error: the result comes back with `reliable == false` and warnings
/// naming each failed criterion with its figures.
pub fn calibrate_intrinsics(
    views: &[ViewObservations],
    width: u32,
    height: u32,
    model: &dyn RayModel,
    cfg: &IntrinsicsConfig,
) -> Result<IntrinsicsResult> {
    if width == 0 || height == 0 {
        return Err(Error::input(
            VIEWS_PATH,
            format!("image size {width}×{height} is empty"),
        ));
    }
    if !(cfg.outlier_sigma > 0.0 && cfg.outlier_sigma.is_finite()) {
        return Err(Error::Usage(format!(
            "outlier_sigma must be positive and finite, got {}",
            cfg.outlier_sigma
        )));
    }
    let magnification = model.paraxial_magnification();
    if !(magnification > 0.0 && magnification.is_finite()) {
        return Err(Error::Internal(format!(
            "ray model paraxial magnification {magnification} is not positive"
        )));
    }
    for v in views {
        check_observations(v)?;
    }
    let mut warnings = Vec::new();

    // Views with a homography are usable; the rest are named and skipped.
    let mut used: Vec<(usize, Matrix3<f64>)> = Vec::new();
    for (i, v) in views.iter().enumerate() {
        if v.object.len() < MIN_VIEW_CORNERS {
            warnings.push(format!(
                "view {} skipped: {} corners, at least {MIN_VIEW_CORNERS} needed",
                v.name,
                v.object.len()
            ));
            continue;
        }
        let from: Vec<[f64; 2]> = v.object.iter().map(|x| [x[0], x[1]]).collect();
        match zhang::homography_dlt(&from, &v.image) {
            Some(h) => used.push((i, h)),
            None => warnings.push(format!(
                "view {} skipped: its corners are collinear or coincide (no homography)",
                v.name
            )),
        }
    }
    if used.len() < 3 {
        return Err(Error::input(
            VIEWS_PATH,
            format!(
                "{} usable view(s) of {}; intrinsics need at least 3 board views{}",
                used.len(),
                views.len(),
                reasons(&warnings)
            ),
        ));
    }

    let homographies: Vec<Matrix3<f64>> = used.iter().map(|(_, h)| *h).collect();
    let init = zhang::intrinsics_from_homographies(
        &homographies,
        width,
        height,
        cfg.fix_skew,
        cfg.fix_aspect_ratio,
    );
    if !init.closed_form_ok {
        warnings.push(format!(
            "Zhang's closed form failed (B not positive definite; null-space ratio {:.3}): \
             started from the image centre as principal point",
            init.null_space_ratio
        ));
    }
    let k_inv = init
        .k
        .try_inverse()
        .ok_or_else(|| Error::Internal("initial camera matrix is singular".into()))?;
    let mut k: Intrinsics = [
        init.k[(0, 0)] / magnification,
        init.k[(1, 1)] / magnification,
        init.k[(0, 2)],
        init.k[(1, 2)],
        if cfg.fix_skew {
            0.0
        } else {
            init.k[(0, 1)] / magnification
        },
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ];
    if cfg.fix_aspect_ratio {
        let f = 0.5 * (k[0] + k[1]);
        k[0] = f;
        k[1] = f;
    }

    // Per used view: its data, pose, and whether it is in the joint fit.
    struct Slot {
        input: usize,
        data: BundleView,
        pose: Pose,
        in_fit: bool,
    }
    let mut slots: Vec<Slot> = Vec::new();
    for (input, h) in &used {
        let name = &views[*input].name;
        let Some((rotation, translation)) = zhang::pose_from_homography(&k_inv, h) else {
            warnings.push(format!("view {name} skipped: no pose from its homography"));
            continue;
        };
        let pose = Pose {
            rotation,
            translation,
        };
        let data = to_bundle_view(&views[*input]);
        if view_residuals(model, &k, &pose, &data)
            .iter()
            .any(|r| r.is_none())
        {
            warnings.push(format!(
                "view {name} skipped: its initial pose puts corners where the ray model cannot project them"
            ));
            continue;
        }
        slots.push(Slot {
            input: *input,
            data,
            pose,
            in_fit: true,
        });
    }
    if slots.len() < 3 {
        return Err(Error::input(
            VIEWS_PATH,
            format!(
                "{} view(s) with an initial pose; intrinsics need at least 3{}",
                slots.len(),
                reasons(&warnings)
            ),
        ));
    }

    let layout = IntrinsicLayout::new(
        cfg.fix_aspect_ratio,
        cfg.fix_skew,
        cfg.fix_k3,
        cfg.fix_tangential,
    );
    let mut iterations = 0;
    let mut converged = false;
    for round in 0..=cfg.max_outlier_rounds {
        let fit_idx: Vec<usize> = (0..slots.len()).filter(|&i| slots[i].in_fit).collect();
        let bundle = Bundle {
            model,
            layout: layout.clone(),
            views: fit_idx.iter().map(|&i| slots[i].data.clone()).collect(),
        };
        let mut poses: Vec<Pose> = fit_idx.iter().map(|&i| slots[i].pose).collect();
        let outcome = bundle.optimise(&mut k, &mut poses, cfg.max_iterations);
        iterations += outcome.iterations;
        converged = outcome.converged;
        for (&i, p) in fit_idx.iter().zip(&poses) {
            slots[i].pose = *p;
        }
        if round == cfg.max_outlier_rounds {
            break;
        }
        // Robust scale from every corner of the fitted views (outliers included: the median
        // ignores them), then a fresh inlier set; stop when it no longer changes.
        let residuals: Vec<Vec<Option<Vector2<f64>>>> = fit_idx
            .iter()
            .map(|&i| view_residuals(model, &k, &slots[i].pose, &slots[i].data))
            .collect();
        let mut norms: Vec<f64> = residuals
            .iter()
            .flatten()
            .flatten()
            .map(|r| r.norm())
            .collect();
        let sigma = median(&mut norms) / RAYLEIGH_MEDIAN;
        let threshold = (cfg.outlier_sigma * sigma).max(cfg.min_outlier_threshold_px);
        let mut changed = false;
        for (&i, res) in fit_idx.iter().zip(&residuals) {
            let active: Vec<bool> = res
                .iter()
                .map(|r| r.is_some_and(|r| r.norm() <= threshold))
                .collect();
            let n_in = active.iter().filter(|&&a| a).count();
            if n_in < MIN_VIEW_CORNERS.max(active.len().div_ceil(2)) {
                warnings.push(format!(
                    "view {} left out of the fit: only {n_in} of {} corners within {threshold:.3} px",
                    views[slots[i].input].name,
                    active.len()
                ));
                slots[i].in_fit = false;
                changed = true;
                continue;
            }
            if active != slots[i].data.active {
                slots[i].data.active = active;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        if slots.iter().filter(|s| s.in_fit).count() < 3 {
            break;
        }
    }
    if !converged {
        warnings.push(format!(
            "optimisation did not converge within {} iterations",
            cfg.max_iterations
        ));
    }

    // Views left out of the joint fit get a pose for the final intrinsics, for reporting.
    let dist_now = [k[5], k[6], k[7], k[8], k[9]];
    let k5 = [k[0], k[1], k[2], k[3], k[4]];
    for s in slots.iter_mut().filter(|s| !s.in_fit) {
        s.data.active = vec![false; s.data.object.len()];
        if let Ok((rotation, translation, _)) =
            estimate_board_pose(&k5, &dist_now, model, &views[s.input])
        {
            s.pose = Pose {
                rotation,
                translation,
            };
        }
    }

    let fit_idx: Vec<usize> = (0..slots.len()).filter(|&i| slots[i].in_fit).collect();
    let bundle = Bundle {
        model,
        layout: layout.clone(),
        views: fit_idx.iter().map(|&i| slots[i].data.clone()).collect(),
    };
    let poses: Vec<Pose> = fit_idx.iter().map(|&i| slots[i].pose).collect();
    let sse = bundle.cost(&k, &poses);
    let n_inliers = bundle.active_corners();
    let n_params = layout.n_free() + 6 * poses.len();
    let dof = (2 * n_inliers) as f64 - n_params as f64;
    let sigma_hat = if dof > 0.0 {
        (sse / dof).sqrt()
    } else {
        f64::INFINITY
    };
    let cov = bundle.intrinsic_covariance_unscaled(&k, &poses);
    let std_of = |sigma: f64| -> Intrinsics {
        let mut out = [0.0; 10];
        for (full, o) in out.iter_mut().enumerate() {
            if let Some(j) = layout.free_index_of(full) {
                *o = match &cov {
                    Some(c) if dof > 0.0 => c[(j, j)].max(0.0).sqrt() * sigma,
                    _ => f64::INFINITY,
                };
            }
        }
        out
    };
    let std_full = std_of(sigma_hat);
    let std_floor = std_of(sigma_hat.max(cfg.reliability_noise_floor_px));
    if cov.is_none() {
        warnings.push("UNRELIABLE: the normal equations are singular: the views do not determine the intrinsics".into());
    }
    if dof <= 0.0 {
        warnings.push(format!(
            "UNRELIABLE: {n_inliers} inlier corners give {} residuals for {n_params} parameters",
            2 * n_inliers
        ));
    }

    // Per-view results.
    let mut view_results = Vec::with_capacity(slots.len());
    let mut outliers_dropped = 0;
    let mut grid = [false; COVERAGE_GRID * COVERAGE_GRID];
    for s in &slots {
        let res = view_residuals(model, &k, &s.pose, &s.data);
        let inlier = s.data.active.clone();
        let mut sse_v = 0.0;
        let mut n_v = 0;
        for ((r, &on), u) in res.iter().zip(&inlier).zip(&s.data.image) {
            if let (Some(r), true) = (r, on) {
                sse_v += r.norm_squared();
                n_v += 1;
                let gx = ((u.x + 0.5) / width as f64 * COVERAGE_GRID as f64).floor();
                let gy = ((u.y + 0.5) / height as f64 * COVERAGE_GRID as f64).floor();
                if (0.0..COVERAGE_GRID as f64).contains(&gx)
                    && (0.0..COVERAGE_GRID as f64).contains(&gy)
                {
                    grid[gy as usize * COVERAGE_GRID + gx as usize] = true;
                }
            }
        }
        let n_out = inlier.len() - n_v;
        outliers_dropped += n_out;
        let rms_px = if n_v > 0 {
            (sse_v / n_v as f64).sqrt()
        } else {
            // A view left out of the fit: its RMS over all corners, for the table.
            let all: Vec<f64> = res
                .iter()
                .map(|r| r.map_or(f64::INFINITY, |r| r.norm_squared()))
                .collect();
            (all.iter().sum::<f64>() / all.len().max(1) as f64).sqrt()
        };
        view_results.push(ViewResult {
            name: views[s.input].name.clone(),
            rms_px,
            rotation: s.pose.rotation,
            translation: s.pose.translation,
            corners_used: n_v,
            outliers: n_out,
            residuals: res
                .iter()
                .map(|r| r.map_or([f64::INFINITY; 2], |r| [r.x, r.y]))
                .collect(),
            inlier,
        });
    }
    let rms_px = if n_inliers > 0 {
        (sse / n_inliers as f64).sqrt()
    } else {
        f64::INFINITY
    };

    // Reliability criteria, each with its figures.
    let mut reliable = cov.is_some() && dof > 0.0;
    let fitted: Vec<&Slot> = slots.iter().filter(|s| s.in_fit).collect();
    if fitted.len() < 3 {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: only {} view(s) remain in the fit after outlier rejection (3 needed)",
            fitted.len()
        ));
    }
    let normals: Vec<Vector3<f64>> = fitted
        .iter()
        .map(|s| s.pose.rotation.matrix().column(2).into_owned())
        .collect();
    let mut tilt_spread: f64 = 0.0;
    for (a, na) in normals.iter().enumerate() {
        for nb in &normals[a + 1..] {
            tilt_spread = tilt_spread.max(na.dot(nb).clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    if tilt_spread < cfg.min_tilt_spread_deg {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: the boards are nearly parallel: largest angle between two board normals is \
             {tilt_spread:.2}° (< {:.1}°); tilt the board in different directions between views",
            cfg.min_tilt_spread_deg
        ));
    }
    let coverage = grid.iter().filter(|&&g| g).count() as f64 / grid.len() as f64;
    if coverage < cfg.min_coverage {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: the corners cover {:.0} % of the image ({COVERAGE_GRID}×{COVERAGE_GRID} cells; \
             < {:.0} %); move the board towards the edges and corners",
            100.0 * coverage,
            100.0 * cfg.min_coverage
        ));
    }
    if init.null_space_ratio < cfg.min_zhang_null_space_ratio {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: Zhang's linear system does not single out K (ratio of its two smallest \
             singular values {:.3} < {:.1})",
            init.null_space_ratio, cfg.min_zhang_null_space_ratio
        ));
    }
    let noise_used = sigma_hat.max(cfg.reliability_noise_floor_px);
    let rel = [
        ("fx", std_floor[0] / k[0].abs(), std_full[0], "fx"),
        ("fy", std_floor[1] / k[1].abs(), std_full[1], "fy"),
        ("cx", std_floor[2] / width as f64, std_full[2], "width"),
        ("cy", std_floor[3] / height as f64, std_full[3], "height"),
    ];
    for (name, r, std_fit, rel_to) in rel {
        // NaN (undetermined) counts as poorly determined.
        if r.is_nan() || r > cfg.max_relative_std {
            reliable = false;
            warnings.push(format!(
                "UNRELIABLE: {name} is poorly determined: σ({name})/{rel_to} = {:.1} % at {noise_used:.3} px \
                 corner noise (> {:.1} %; fitted σ({name}) = {std_fit:.3} px)",
                100.0 * r,
                100.0 * cfg.max_relative_std
            ));
        }
    }
    let fov_deg = 2.0 * (0.5 * width as f64 / k[0].abs()).atan().to_degrees();
    if !(fov_deg >= cfg.plausible_fov_deg.0 && fov_deg <= cfg.plausible_fov_deg.1)
        || k[0] <= 0.0
        || k[1] <= 0.0
    {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: fx = {:.2} px, fy = {:.2} px on a {width}-px-wide image is a {fov_deg:.1}° field of view, \
             outside the plausible {:.0}°–{:.0}°",
            k[0], k[1], cfg.plausible_fov_deg.0, cfg.plausible_fov_deg.1
        ));
    }
    let aspect = k[0] / k[1];
    if !(aspect >= cfg.plausible_aspect_ratio.0 && aspect <= cfg.plausible_aspect_ratio.1) {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: fx/fy = {aspect:.3} is outside the plausible {:.2}–{:.2}",
            cfg.plausible_aspect_ratio.0, cfg.plausible_aspect_ratio.1
        ));
    }
    if !(0.0..=width as f64).contains(&k[2]) || !(0.0..=height as f64).contains(&k[3]) {
        reliable = false;
        warnings.push(format!(
            "UNRELIABLE: principal point ({:.1}, {:.1}) lies outside the {width}×{height} image",
            k[2], k[3]
        ));
    }

    Ok(IntrinsicsResult {
        k: [k[0], k[1], k[2], k[3], k[4]],
        dist: [k[5], k[6], k[7], k[8], k[9]],
        rms_px,
        views: view_results,
        std_dev_k: [
            std_full[0],
            std_full[1],
            std_full[2],
            std_full[3],
            std_full[4],
        ],
        std_dev_dist: [
            std_full[5],
            std_full[6],
            std_full[7],
            std_full[8],
            std_full[9],
        ],
        outliers_dropped,
        iterations,
        converged,
        reliable,
        warnings,
        diagnostics: IntrinsicsDiagnostics {
            tilt_spread_deg: tilt_spread,
            coverage,
            zhang_null_space_ratio: init.null_space_ratio,
            zhang_closed_form_ok: init.closed_form_ok,
            sigma_px: sigma_hat,
            fov_deg,
        },
    })
}

/// Board pose for fixed intrinsics (for laser-plane calibration later): homography on the
/// undistorted rays for the start, then Levenberg–Marquardt on the reprojection error.
/// Returns board → camera rotation, translation, and the RMS reprojection error (pixels).
pub fn estimate_board_pose(
    k: &[f64; 5],
    dist: &[f64; 5],
    model: &dyn RayModel,
    obs: &ViewObservations,
) -> Result<(Rotation3<f64>, Vector3<f64>, f64)> {
    check_observations(obs)?;
    if !k.iter().chain(dist).all(|v| v.is_finite()) || k[0] <= 0.0 || k[1] <= 0.0 {
        return Err(Error::input(
            &obs.name,
            format!("camera intrinsics {k:?} / {dist:?} are not a valid camera"),
        ));
    }
    if obs.object.len() < MIN_VIEW_CORNERS {
        return Err(Error::input(
            &obs.name,
            format!(
                "{} corners; a board pose needs at least {MIN_VIEW_CORNERS}",
                obs.object.len()
            ),
        ));
    }
    let magnification = model.paraxial_magnification();
    let lens = PinholeBrown {
        fx: k[0],
        fy: k[1],
        cx: k[2],
        cy: k[3],
        skew: k[4],
        k1: dist[0],
        k2: dist[1],
        p1: dist[2],
        p2: dist[3],
        k3: dist[4],
    };
    let from: Vec<[f64; 2]> = obs.object.iter().map(|x| [x[0], x[1]]).collect();
    // Paraxially the scene-side tangent is the air-side one over the magnification.
    let rays: Vec<[f64; 2]> = obs
        .image
        .iter()
        .map(|u| {
            let n = lens.pixel_to_normalized(u[0], u[1]) / magnification;
            [n.x, n.y]
        })
        .collect();
    let h = zhang::homography_dlt(&from, &rays).ok_or_else(|| {
        Error::input(
            &obs.name,
            "board corners are collinear or coincide: no pose",
        )
    })?;
    let (rotation, translation) = zhang::pose_from_homography(&Matrix3::identity(), &h)
        .ok_or_else(|| Error::input(&obs.name, "no board pose from the corners' homography"))?;
    let bundle = Bundle {
        model,
        layout: IntrinsicLayout::poses_only(),
        views: vec![to_bundle_view(obs)],
    };
    let kf = full_intrinsics(k, dist);
    let mut poses = vec![Pose {
        rotation,
        translation,
    }];
    let outcome = bundle.optimise(&mut kf.clone(), &mut poses, 100);
    if !outcome.cost.is_finite() {
        return Err(Error::input(
            &obs.name,
            "the board pose puts corners where the ray model cannot project them",
        ));
    }
    let rms = (outcome.cost / obs.object.len() as f64).sqrt();
    Ok((poses[0].rotation, poses[0].translation, rms))
}
