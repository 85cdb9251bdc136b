//! Image-aided odometry: the camera's motion between two frames, measured from the ambient-lit
//! scene texture and scaled by the range the laser stripe gives.
//!
//! A [`Keyframe`] triangulates the stripe, takes textured patches in a band on both sides of it
//! (outside a mask around the stripe itself) and gives each the 3D position the stripe's depth
//! profile implies: the surface is taken as extruded along the camera's y axis, the direction
//! of travel, which is exact on a straight pipe section and first-order on the sand. Patches on
//! opposite sides of the stripe see opposite slopes, so a sloping surface's depth error cancels
//! to first order in the scale. [`track`] finds each patch in a later frame (a coarse search at
//! quarter resolution or the prior's prediction, an integer NCC search, then Lucas–Kanade to
//! sub-pixel), and solves the camera's relative pose from point-to-ray constraints through the
//! refractive camera model, with Huber weights and a MAD scale.
//!
//! What is estimated: translation and the rotation about the optical axis. Pitch and roll are
//! taken from the prior (the IMU) or held at zero: with a narrow field of view a tilt of δ moves
//! the whole image like a translation of z·δ, and only the depth spread between the pipe top
//! and the seabed (≈ 15 %) tells them apart; a
//! 6-DOF solve on simulated pipeline A lost the translation entirely (errors ≈ 100 % of a 5 mm
//! displacement, `docs/IMAGE-AID.md`). Without a prior the tilt is held at zero and its
//! unknown change enters the covariance.
mod image;

use crate::camera::{intersect_plane, CameraModel, Ray};
use crate::log::GrayFrame;
use crate::nav::types::VisualDisplacement;
use crate::scan::StripePoint;
use image::{dot, frame_size, ncc_surface, Image, NccScratch, Rect};
use nalgebra::{
    Isometry3, Matrix2x4, Matrix3, Matrix4, Point3, Translation3, UnitQuaternion, Vector2, Vector3,
    Vector4,
};

/// σ reported for a rotation component the solve does not estimate (pitch and roll): large enough that a filter gives the component no weight, finite
/// so no filter arithmetic turns it into NaN.
pub const UNMEASURED_ROTATION_SIGMA_RAD: f64 = 1.0;

/// Every default of image-aided odometry, in one place.
#[derive(Debug, Clone, PartialEq)]
pub struct VisualConfig {
    /// Half-size of a texture patch, px (15×15 patches). The sim's texture has energy down to
    /// ~1 mm (2 px at 640×480 and 0.375 m); 15 px hold enough of it for a well-conditioned
    /// Lucas–Kanade step.
    pub patch_half_px: usize,
    /// Both images are smoothed by a Gaussian of this σ before matching, px. The sim's texture
    /// carries its contrast at scales of several pixels while shot and read noise (≈ 2 DN) is
    /// white: at σ 1.2 px the noise's gradient energy drops ~20×, the texture's ~2×.
    pub smoothing_sigma_px: f64,
    /// Spacing of candidate patch centres, px (patches overlap by a few pixels at most).
    pub grid_step_px: usize,
    /// Half-width of the mask around the stripe's centre row, px: the stripe's σ is 1–2 px
    /// after scattering, and the in-scattered glow around it a few px more; 8 px is > 4 σ.
    pub stripe_mask_px: f64,
    /// Patches are taken up to this many rows beyond the mask on each side, px. Further away
    /// the extruded depth profile is an extrapolation: on the sand's slopes (≈ 0.05) 40 px at
    /// 0.375 m and f = 768 px is a ≈ 1 mm depth error per patch (cancelling between the sides).
    pub band_px: f64,
    /// Minimum smaller eigenvalue of the patch's mean structure tensor on the smoothed image,
    /// DN². Uniform gray with σ 2 DN noise stays below 0.1 DN² after smoothing; the sim's sand
    /// gives 0.4–2 DN², so 0.3 DN² keeps ~85 % of the sand patches and rejects pure noise.
    pub min_texture_dn2: f64,
    /// A patch whose footprint (± its half-width, widened by 50 %) spans more depth than this
    /// on the stripe profile straddles a depth discontinuity (the pipe's silhouette, a flange
    /// face) and is dropped, m.
    pub max_depth_step_m: f64,
    /// Stripe columns with a depth needed for a keyframe: fewer is "no depth".
    pub min_stripe_points: usize,
    /// Textured, depth-valid patches needed for a keyframe.
    pub min_patches: usize,
    /// Matched patches needed to accept a pose.
    pub min_inliers: usize,
    /// Without a prior, the coarse search covers ± this many px in u and v (full resolution).
    pub search_px: usize,
    /// With a prior, the coarse search covers ± this many px around the prior's prediction
    /// (a DVL prediction over 30 frames is good to a few %; 24 px allows 30 % of 80 px of travel).
    pub prior_search_px: usize,
    /// Integer search radius around each patch's prediction before sub-pixel refinement, px.
    pub refine_search_px: usize,
    /// Lucas–Kanade iterations (translation-only, stops earlier on a 0.005 px step).
    pub lk_iterations: usize,
    /// A match whose normalised cross-correlation after refinement is below this is dropped.
    pub min_ncc: f64,
    /// Huber threshold in units of the robust residual scale.
    pub huber_k: f64,
    /// Residuals beyond this many robust scales are outliers and leave the solve.
    pub outlier_k: f64,
    /// Without a prior, pitch and roll are held at zero and their change over the interval is
    /// taken to have this σ per second of interval, rad/s, added to the lateral and
    /// along-track variance as (rate·Δt·depth)². A swaying platform like the sim's (0.02°
    /// amplitude over 6–13 s periods) turns at up to 3.5e-4 rad/s.
    pub unknown_tilt_rate_rad_s: f64,
    /// Relative depth uncertainty of the keyframe's patches that the residuals cannot show
    /// (the extrusion model on uneven sand, stripe triangulation bias), added to the
    /// translation covariance as (σ·t)(σ·t)ᵀ. Measured on simulated pipeline A (IMAGE-AID.md).
    pub depth_scale_sigma: f64,
    /// Keyframe policy: a new keyframe at least every this many frames…
    pub keyframe_every: usize,
    /// …or as soon as the keyframe's patches have moved this far in the image, px: beyond it
    /// patches from the side approaching the stripe start to be covered by it, and every pixel
    /// of travel costs 2 px of band at the image border.
    pub keyframe_max_shift_px: f64,
}

impl Default for VisualConfig {
    fn default() -> Self {
        VisualConfig {
            patch_half_px: 7,
            smoothing_sigma_px: 1.2,
            grid_step_px: 12,
            stripe_mask_px: 8.0,
            band_px: 40.0,
            min_texture_dn2: 0.3,
            max_depth_step_m: 0.002,
            min_stripe_points: 30,
            min_patches: 20,
            min_inliers: 15,
            search_px: 32,
            prior_search_px: 24,
            refine_search_px: 3,
            lk_iterations: 10,
            min_ncc: 0.8,
            huber_k: 1.345,
            outlier_k: 3.0,
            unknown_tilt_rate_rad_s: 5e-4,
            depth_scale_sigma: 1e-3,
            keyframe_every: 30,
            keyframe_max_shift_px: 30.0,
        }
    }
}

/// Why no displacement was measured; the pipeline counts these by kind.
#[derive(Debug, Clone, PartialEq)]
pub enum VisualFailure {
    /// The scene beside the stripe has too little texture to track.
    Textureless { patches: usize },
    /// The stripe gave too few depths to scale the motion.
    NoDepth { stripe_points: usize },
    /// Too few patches have both texture and a valid depth (e.g. all across discontinuities).
    TooFewPatches { patches: usize },
    /// Too few patches were found again in the later frame (blur, occlusion, a large motion).
    TooFewMatches { matched: usize },
    /// The image moved further than the search covers.
    OutOfRange { shift_px: f64 },
    /// The geometry does not constrain the pose (near-singular normal equations).
    Degenerate,
    /// The two frames differ in size or the camera model does not match them.
    BadInput(String),
}

impl VisualFailure {
    /// Short name for counting in reports.
    pub fn kind(&self) -> &'static str {
        match self {
            VisualFailure::Textureless { .. } => "textureless",
            VisualFailure::NoDepth { .. } => "no-depth",
            VisualFailure::TooFewPatches { .. } => "too-few-patches",
            VisualFailure::TooFewMatches { .. } => "too-few-matches",
            VisualFailure::OutOfRange { .. } => "out-of-range",
            VisualFailure::Degenerate => "degenerate",
            VisualFailure::BadInput(_) => "bad-input",
        }
    }
}

impl std::fmt::Display for VisualFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VisualFailure::Textureless { patches } => write!(
                f,
                "textureless: only {patches} textured patch(es) beside the stripe"
            ),
            VisualFailure::NoDepth { stripe_points } => write!(
                f,
                "no depth: only {stripe_points} stripe point(s) triangulated"
            ),
            VisualFailure::TooFewPatches { patches } => write!(
                f,
                "too few patches: {patches} textured patch(es) with a valid depth"
            ),
            VisualFailure::TooFewMatches { matched } => {
                write!(f, "too few matches: {matched} patch(es) found again")
            }
            VisualFailure::OutOfRange { shift_px } => {
                write!(f, "motion out of search range (≥ {shift_px:.0} px)")
            }
            VisualFailure::Degenerate => write!(f, "degenerate geometry: pose not constrained"),
            VisualFailure::BadInput(m) => write!(f, "bad input: {m}"),
        }
    }
}

impl std::error::Error for VisualFailure {}

/// Half-size of the window compared in the coarse search, quarter-resolution cells (5×5 cells,
/// 20×20 px at full resolution).
const COARSE_HALF: usize = 2;

/// One texture patch of a keyframe.
#[derive(Debug, Clone)]
struct Patch {
    /// Integer centre in the keyframe, px.
    u: usize,
    v: usize,
    /// Scene point at the patch centre, keyframe camera frame, m.
    point: Point3<f64>,
    /// Template pixels, row-major (2h+1)², mean removed, and their gradients.
    template: Vec<f32>,
    grad_u: Vec<f32>,
    grad_v: Vec<f32>,
    /// Inverse of the 2×2 Gauss–Newton matrix of the template gradients (fixed per keyframe:
    /// inverse-compositional Lucas–Kanade).
    hessian_inv: [[f64; 2]; 2],
    template_norm: f64,
    /// The coarse search's template: the quarter-resolution cells around the patch's cell,
    /// mean removed, and Σ of their squares; None near the frame border.
    coarse: Option<(Vec<f32>, f64)>,
}

/// A reference frame for tracking: its textured patches with their 3D positions.
#[derive(Debug, Clone)]
pub struct Keyframe {
    pub stamp_ns: i64,
    width: usize,
    height: usize,
    patches: Vec<Patch>,
}

impl Keyframe {
    pub fn new(
        frame: &GrayFrame,
        stripe: &[StripePoint],
        camera: &CameraModel,
        laser_plane: &[f64; 4],
        cfg: &VisualConfig,
    ) -> Result<Keyframe, VisualFailure> {
        let (w, hgt) = frame_size(frame)?;
        check_camera(camera, w, hgt)?;
        let profile = DepthProfile::from_stripe(camera, laser_plane, stripe);
        if profile.points.len() < cfg.min_stripe_points {
            return Err(VisualFailure::NoDepth {
                stripe_points: profile.points.len(),
            });
        }
        let px_angle = pixel_angle(camera, w, hgt)?;
        let rows = StripeRows::new(stripe, w);
        let h = cfg.patch_half_px;
        let step = cfg.grid_step_px.max(1);
        let mut candidates = Vec::new();
        for u in (h + 1..w.saturating_sub(h + 1)).step_by(step) {
            let Some(sv) = rows.row_strict(u) else {
                continue;
            };
            let first = cfg.stripe_mask_px + h as f64 + 1.0;
            for side in [-1.0, 1.0] {
                let mut off = first;
                while off <= first + cfg.band_px {
                    let vf = sv + side * off;
                    off += step as f64;
                    if vf < (h + 1) as f64 || vf >= (hgt - h - 1) as f64 {
                        continue;
                    }
                    let v = vf.round() as usize;
                    if rows.clear_of(u, v, h, cfg.stripe_mask_px) {
                        candidates.push((u, v));
                    }
                }
            }
        }
        // Only the band is smoothed: the patches with their gradients' pixel, and the
        // coarse template's cells.
        let margin = (h + 2).max(4 * COARSE_HALF + 4) as f64;
        let rect = Rect::around(
            candidates.iter().map(|&(u, v)| (u as f64, v as f64)),
            margin,
            w,
            hgt,
        );
        let img = rect.map(|r| Image::smoothed(frame, cfg.smoothing_sigma_px, r));
        let coarse = img.as_ref().map(Image::quarter);
        let (mut textured, mut patches) = (0usize, Vec::new());
        for (img, coarse) in img.iter().zip(&coarse) {
            for &(u, v) in &candidates {
                if !img.covers(u as i64, v as i64, h as i64 + 1) {
                    continue;
                }
                if img.min_eigen(u, v, h) < cfg.min_texture_dn2 {
                    continue;
                }
                textured += 1;
                let Some(ray) = camera.back_project(u as f64, v as f64) else {
                    continue;
                };
                let Some(point) = profile.extrude(&ray, h as f64, px_angle, cfg.max_depth_step_m)
                else {
                    continue;
                };
                if let Some(p) = Patch::new(img, coarse, u, v, h, point) {
                    patches.push(p);
                }
            }
        }
        if textured < cfg.min_patches {
            return Err(VisualFailure::Textureless { patches: textured });
        }
        if patches.len() < cfg.min_patches {
            return Err(VisualFailure::TooFewPatches {
                patches: patches.len(),
            });
        }
        Ok(Keyframe {
            stamp_ns: frame.stamp_ns,
            width: w,
            height: hgt,
            patches,
        })
    }

    /// Number of patches the keyframe tracks.
    pub fn patch_count(&self) -> usize {
        self.patches.len()
    }

    /// Median image shift of the keyframe's patches if the camera moved by `t_from_to`, px
    /// (None when no patch projects). The pipeline compares it with
    /// [`VisualConfig::keyframe_max_shift_px`] to decide when to start a new keyframe.
    pub fn image_shift_px(&self, camera: &CameraModel, t_from_to: &Isometry3<f64>) -> Option<f64> {
        let inv = t_from_to.inverse();
        let mut shifts: Vec<f64> = self
            .patches
            .iter()
            .filter_map(|p| {
                let q = project(camera, &(inv * p.point), (p.u as f64, p.v as f64))?;
                Some((q - Vector2::new(p.u as f64, p.v as f64)).norm())
            })
            .collect();
        median(&mut shifts)
    }
}

/// Whether a new keyframe should start after a frame `frames_since` frames past the current
/// keyframe whose patches moved `shift_px` (measured or predicted).
pub fn needs_keyframe(frames_since: usize, shift_px: f64, cfg: &VisualConfig) -> bool {
    frames_since >= cfg.keyframe_every || shift_px >= cfg.keyframe_max_shift_px
}

/// The camera's motion from the keyframe to `frame`. `prior` is the predicted T_from_to (the
/// camera at `frame` in the keyframe's camera frame); its pitch and roll are kept, its
/// translation and yaw only seed the search. `stripe` is the later frame's stripe, masked out.
pub fn track(
    key: &Keyframe,
    frame: &GrayFrame,
    stripe: &[StripePoint],
    camera: &CameraModel,
    prior: Option<&Isometry3<f64>>,
    cfg: &VisualConfig,
) -> Result<VisualDisplacement, VisualFailure> {
    let (w, hgt) = frame_size(frame)?;
    if w != key.width || hgt != key.height {
        return Err(VisualFailure::BadInput(format!(
            "frame is {}×{}, keyframe {}×{}",
            w, hgt, key.width, key.height
        )));
    }
    check_camera(camera, w, hgt)?;
    let h = cfg.patch_half_px;
    // Each patch's predicted position: the prior's projection (or no motion), then one common
    // correction found by the coarse search, which absorbs the prior's error.
    let base: Vec<Option<Vector2<f64>>> = match prior {
        Some(t) => {
            let inv = t.inverse();
            key.patches
                .iter()
                .map(|p| project(camera, &(inv * p.point), (p.u as f64, p.v as f64)))
                .collect()
        }
        None => key
            .patches
            .iter()
            .map(|p| Some(Vector2::new(p.u as f64, p.v as f64)))
            .collect(),
    };
    let range = if prior.is_some() {
        cfg.prior_search_px
    } else {
        cfg.search_px
    };
    let coarse_range = range.div_ceil(4).max(1);
    // Smoothed only where the searches can reach: every prediction moved by up to the coarse
    // range, with the coarse window, the fine search and Lucas–Kanade's drift around it.
    let margin = (4 * (coarse_range + COARSE_HALF + 1) + h + cfg.refine_search_px + 4) as f64;
    let Some(rect) = Rect::around(base.iter().flatten().map(|b| (b.x, b.y)), margin, w, hgt) else {
        return Err(VisualFailure::OutOfRange {
            shift_px: (4 * coarse_range) as f64,
        });
    };
    let img = Image::smoothed(frame, cfg.smoothing_sigma_px, rect);
    let shift = coarse_shift(key, &img.quarter(), &base, coarse_range)?;
    let predictions: Vec<Option<Vector2<f64>>> =
        base.iter().map(|b| b.map(|b| b + shift)).collect();
    let rows = StripeRows::new(stripe, w);
    let mut matches: Vec<(usize, Vector2<f64>)> = Vec::new();
    let mut inside = 0usize;
    let mut scratch = MatchScratch::default();
    for (i, (p, pred)) in key.patches.iter().zip(&predictions).enumerate() {
        let Some(pred) = pred else { continue };
        let margin = (h + cfg.refine_search_px + 2) as f64;
        if pred.x < margin
            || pred.y < margin
            || pred.x >= w as f64 - margin
            || pred.y >= hgt as f64 - margin
        {
            continue;
        }
        inside += 1;
        let Some(m) = match_patch(&img, p, pred, cfg, &mut scratch) else {
            continue;
        };
        let (cu, cv) = (m.x.round() as usize, m.y.round() as usize);
        if !rows.clear_of(cu, cv, h, cfg.stripe_mask_px) {
            continue;
        }
        matches.push((i, m));
    }
    if inside * 2 < key.patches.len() && inside < cfg.min_inliers {
        return Err(VisualFailure::OutOfRange {
            shift_px: key.width.max(key.height) as f64 * 0.5,
        });
    }
    if matches.len() < cfg.min_inliers {
        return Err(VisualFailure::TooFewMatches {
            matched: matches.len(),
        });
    }
    let observations: Vec<Observation> = matches
        .iter()
        .filter_map(|(i, m)| {
            let ray = camera.back_project(m.x, m.y)?;
            let p = &key.patches[*i];
            Some(Observation::new(p.point, (p.u, p.v), ray))
        })
        .collect();
    let base = prior.copied().unwrap_or_else(Isometry3::identity);
    let reach = 2 * h + (3.0 * cfg.smoothing_sigma_px).ceil() as usize;
    let mut solution = solve_pose(&observations, &base, reach, cfg)?;
    if prior.is_none() {
        // Nothing else knows the tilt: held at zero, the vehicle's sway over the interval
        // moves the image like a lateral translation of depth × tilt, which the residuals
        // cannot show, so its variance is added here.
        let dt = (frame.stamp_ns - key.stamp_ns).unsigned_abs() as f64 * 1e-9;
        let mut depths: Vec<f64> = observations.iter().map(|o| o.point.z).collect();
        let z = median(&mut depths).unwrap_or(0.0);
        let s = cfg.unknown_tilt_rate_rad_s * dt * z;
        solution.translation_cov[(0, 0)] += s * s;
        solution.translation_cov[(1, 1)] += s * s;
    }
    if solution.inliers < cfg.min_inliers {
        return Err(VisualFailure::TooFewMatches {
            matched: solution.inliers,
        });
    }
    Ok(VisualDisplacement {
        tilt_jacobian: nalgebra::Matrix3x2::zeros(),
        from_ns: key.stamp_ns,
        to_ns: frame.stamp_ns,
        translation_m: solution.pose.translation.vector,
        rotation: solution.pose.rotation,
        translation_cov: solution.translation_cov,
        rotation_sigma_rad: solution.rotation_sigma,
        inliers: solution.inliers,
    })
}

fn check_camera(camera: &CameraModel, w: usize, h: usize) -> Result<(), VisualFailure> {
    if camera.width as usize != w || camera.height as usize != h {
        return Err(VisualFailure::BadInput(format!(
            "camera model is {}×{}, frame {}×{}",
            camera.width, camera.height, w, h
        )));
    }
    Ok(())
}

/// Angle in water between the rays of two neighbouring pixels at the image centre, rad.
fn pixel_angle(camera: &CameraModel, w: usize, h: usize) -> Result<f64, VisualFailure> {
    let (u, v) = (0.5 * w as f64, 0.5 * h as f64);
    let a = camera.back_project(u, v);
    let b = camera.back_project(u + 1.0, v);
    match (a, b) {
        (Some(a), Some(b)) if a.dir.angle(&b.dir) > 0.0 => Ok(a.dir.angle(&b.dir)),
        _ => Err(VisualFailure::BadInput(
            "camera model does not back-project the image centre".into(),
        )),
    }
}

impl Patch {
    /// The patch at (u, v) of the smoothed keyframe `img`, which covers it and one pixel
    /// around; `coarse` is the keyframe's quarter-resolution image.
    fn new(
        img: &Image,
        coarse: &Image,
        u: usize,
        v: usize,
        h: usize,
        point: Point3<f64>,
    ) -> Option<Patch> {
        let side = 2 * h + 1;
        let mut template = Vec::with_capacity(side * side);
        let mut grad_u = Vec::with_capacity(side * side);
        let mut grad_v = Vec::with_capacity(side * side);
        for r in v - h..=v + h {
            for c in u - h..=u + h {
                template.push(img.at(c, r));
                grad_u.push(0.5 * (img.at(c + 1, r) - img.at(c - 1, r)));
                grad_v.push(0.5 * (img.at(c, r + 1) - img.at(c, r - 1)));
            }
        }
        let mean = template.iter().sum::<f32>() / template.len() as f32;
        template.iter_mut().for_each(|t| *t -= mean);
        let norm = template
            .iter()
            .map(|&t| (t as f64) * (t as f64))
            .sum::<f64>()
            .sqrt();
        let (mut a, mut b, mut c) = (0.0f64, 0.0f64, 0.0f64);
        for (&gx, &gy) in grad_u.iter().zip(&grad_v) {
            a += (gx * gx) as f64;
            b += (gx * gy) as f64;
            c += (gy * gy) as f64;
        }
        let det = a * c - b * b;
        let conditioned = det > 1e-9 * (a + c).powi(2);
        if !conditioned || norm <= 0.0 {
            return None;
        }
        let (cu, cv, ch) = ((u / 4) as i64, (v / 4) as i64, COARSE_HALF as i64);
        let coarse = coarse.covers(cu, cv, ch).then(|| {
            let mut t: Vec<f32> = (-ch..=ch)
                .flat_map(|dv| (-ch..=ch).map(move |du| (du, dv)))
                .map(|(du, dv)| coarse.at((cu + du) as usize, (cv + dv) as usize))
                .collect();
            let m = t.iter().sum::<f32>() / t.len() as f32;
            t.iter_mut().for_each(|x| *x -= m);
            let norm2 = t.iter().map(|&x| (x * x) as f64).sum::<f64>();
            (t, norm2)
        });
        Some(Patch {
            u,
            v,
            point,
            template,
            grad_u,
            grad_v,
            hessian_inv: [[c / det, -b / det], [-b / det, a / det]],
            template_norm: norm,
            coarse,
        })
    }
}

/// Per-call buffers of [`match_patch`], reused across the patches of a frame.
#[derive(Default)]
struct MatchScratch {
    ncc: NccScratch,
    surface: Vec<f64>,
    window: Vec<f32>,
}

/// Integer NCC search around the prediction, then inverse-compositional Lucas–Kanade on the
/// gain- and offset-normalised window. None when the match is weak or runs off the image.
fn match_patch(
    img: &Image,
    p: &Patch,
    pred: &Vector2<f64>,
    cfg: &VisualConfig,
    scratch: &mut MatchScratch,
) -> Option<Vector2<f64>> {
    let h = cfg.patch_half_px;
    let side = 2 * h + 1;
    let r = cfg.refine_search_px;
    // The integer search runs on whole pixels (no interpolation): the sub-pixel part of the
    // prediction is recovered by Lucas–Kanade.
    let (pu, pv) = (pred.x.round() as i64, pred.y.round() as i64);
    let norm2 = p.template_norm * p.template_norm;
    let surface = &mut scratch.surface;
    ncc_surface(
        img,
        &p.template,
        norm2,
        side,
        (pu, pv),
        r,
        &mut scratch.ncc,
        surface,
    )?;
    let n = 2 * r + 1;
    let (mut best, mut best_at) = (f64::MIN, *pred);
    for (k, &s) in surface.iter().enumerate() {
        if s > best {
            best = s;
            best_at = Vector2::new(
                (pu + (k % n) as i64 - r as i64) as f64,
                (pv + (k / n) as i64 - r as i64) as f64,
            );
        }
    }
    let window = &mut scratch.window;
    let mut at = best_at;
    for _ in 0..cfg.lk_iterations {
        img.window(at.x, at.y, h, window)?;
        let wn = centre(window);
        if wn <= 0.0 {
            return None;
        }
        // Gain and offset normalised residual, in place.
        let gain = (p.template_norm / wn) as f32;
        for (x, &t) in window.iter_mut().zip(&p.template) {
            *x = *x * gain - t;
        }
        let bu = dot(&p.grad_u, window) as f64;
        let bv = dot(&p.grad_v, window) as f64;
        let du = p.hessian_inv[0][0] * bu + p.hessian_inv[0][1] * bv;
        let dv = p.hessian_inv[1][0] * bu + p.hessian_inv[1][1] * bv;
        // Inverse compositional: the template moved by (du, dv), so the image point moves back.
        at -= Vector2::new(du, dv);
        if du * du + dv * dv < 0.005 * 0.005 {
            break;
        }
    }
    img.window(at.x, at.y, h, window)?;
    let wn = centre(window);
    if wn <= 0.0 {
        return None;
    }
    let score = dot(window, &p.template) as f64 / (wn * p.template_norm);
    ((at - best_at).norm() <= 1.5 && score >= cfg.min_ncc).then_some(at)
}

/// Removes the mean from `x`; returns the root of the centred Σx².
fn centre(x: &mut [f32]) -> f64 {
    let mean = x.iter().sum::<f32>() / x.len().max(1) as f32;
    x.iter_mut().for_each(|v| *v -= mean);
    (dot(x, x) as f64).sqrt()
}

/// The correction to the predicted positions common to the whole band, found at quarter
/// resolution: every patch's centre 5×5 compared at its prediction plus each candidate shift
/// within ± `r` cells, the summed NCC maximised. A best shift on the border of the search
/// means the motion is out of range.
fn coarse_shift(
    key: &Keyframe,
    img: &Image,
    predicted: &[Option<Vector2<f64>>],
    r: usize,
) -> Result<Vector2<f64>, VisualFailure> {
    let ri = r as i64;
    let ch = COARSE_HALF as i64;
    let fits = |u: i64, v: i64, w: usize, h: usize| {
        u - ch - ri >= 0 && v - ch - ri >= 0 && u + ch + ri < w as i64 && v + ch + ri < h as i64
    };
    let (kw, kh) = (key.width / 4, key.height / 4);
    let side = 2 * COARSE_HALF + 1;
    let n = 2 * r + 1;
    let mut total = vec![0.0f64; n * n];
    let mut scratch = NccScratch::default();
    let mut surface = Vec::with_capacity(n * n);
    let mut pairs = 0usize;
    for (p, q) in key.patches.iter().zip(predicted) {
        let (Some(q), Some((template, norm2))) = (q, &p.coarse) else {
            continue;
        };
        let a = ((p.u / 4) as i64, (p.v / 4) as i64);
        let b = ((q.x / 4.0).round() as i64, (q.y / 4.0).round() as i64);
        if !(fits(a.0, a.1, kw, kh) && fits(b.0, b.1, img.frame_w, img.frame_h)) {
            continue;
        }
        if ncc_surface(
            img,
            template,
            *norm2,
            side,
            b,
            r,
            &mut scratch,
            &mut surface,
        )
        .is_none()
        {
            continue;
        }
        pairs += 1;
        for (t, &s) in total.iter_mut().zip(&surface) {
            if s.is_finite() {
                *t += s;
            }
        }
    }
    if pairs == 0 {
        return Err(VisualFailure::OutOfRange {
            shift_px: (4 * r) as f64,
        });
    }
    let (mut best, mut best_at) = (f64::MIN, (0i64, 0i64));
    for (k, &t) in total.iter().enumerate() {
        if t > best {
            best = t;
            best_at = ((k % n) as i64 - ri, (k / n) as i64 - ri);
        }
    }
    if best_at.0.abs() == ri || best_at.1.abs() == ri {
        return Err(VisualFailure::OutOfRange {
            shift_px: (4 * r) as f64,
        });
    }
    // The rounding of each prediction to the quarter grid is undone per patch by the fine
    // search, which starts from prediction + this shift.
    Ok(Vector2::new(4.0 * best_at.0 as f64, 4.0 * best_at.1 as f64))
}

/// The stripe's centre row per image column, for masking.
struct StripeRows {
    rows: Vec<Option<f64>>,
}

impl StripeRows {
    fn new(stripe: &[StripePoint], width: usize) -> StripeRows {
        let mut rows = vec![None; width];
        for s in stripe {
            let c = s.u.round();
            if c >= 0.0 && (c as usize) < width && s.v.is_finite() {
                rows[c as usize] = Some(s.v);
            }
        }
        StripeRows { rows }
    }

    /// The stripe row at column u when the stripe was found there and at both neighbours.
    fn row_strict(&self, u: usize) -> Option<f64> {
        let at = |c: usize| self.rows.get(c).copied().flatten();
        at(u.checked_sub(1)?)?;
        at(u + 1)?;
        at(u)
    }

    /// Whether the (2h+1)² window centred at (u, v) stays more than `mask` rows from the stripe
    /// in each of its columns (columns without a stripe centre take the nearest found within
    /// 16 px, since a stripe rejected as saturated is still there).
    fn clear_of(&self, u: usize, v: usize, h: usize, mask: f64) -> bool {
        let (top, bottom) = (v as f64 - h as f64, v as f64 + h as f64);
        (u.saturating_sub(h)..=u + h).all(|c| match self.nearest(c, 16) {
            Some(r) => r < top - mask || r > bottom + mask,
            None => true,
        })
    }

    fn nearest(&self, c: usize, reach: usize) -> Option<f64> {
        (0..=reach).find_map(|d| {
            let left = c
                .checked_sub(d)
                .and_then(|i| self.rows.get(i).copied().flatten());
            left.or_else(|| self.rows.get(c + d).copied().flatten())
        })
    }
}

/// The stripe's cross-section of the scene: (x, z) of triangulated stripe points in the camera
/// frame, sorted by x.
struct DepthProfile {
    points: Vec<(f64, f64)>,
}

/// Rays meeting the light plane at less than this cosine amplify stripe noise too much.
const MIN_RAY_PLANE_COS: f64 = 0.05;

impl DepthProfile {
    fn from_stripe(camera: &CameraModel, plane: &[f64; 4], stripe: &[StripePoint]) -> Self {
        let mut points: Vec<(f64, f64)> = stripe
            .iter()
            .filter_map(|s| {
                let ray = camera.back_project(s.u, s.v)?;
                let p = intersect_plane(&ray, plane, MIN_RAY_PLANE_COS)?;
                (p.z > 0.0 && p.coords.iter().all(|c| c.is_finite())).then_some((p.x, p.z))
            })
            .collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        DepthProfile { points }
    }

    /// Depth at camera x by linear interpolation between the neighbouring stripe points, and
    /// the depth range of the profile over [x − reach, x + reach]. None where the profile has a
    /// gap wider than `reach` around x.
    fn depth_at(&self, x: f64, reach: f64) -> Option<(f64, f64)> {
        let i = self.points.partition_point(|p| p.0 < x);
        if i == 0 || i >= self.points.len() {
            return None;
        }
        let (a, b) = (self.points[i - 1], self.points[i]);
        if b.0 - a.0 > reach {
            return None;
        }
        let f = if b.0 > a.0 {
            (x - a.0) / (b.0 - a.0)
        } else {
            0.5
        };
        let z = a.1 + f * (b.1 - a.1);
        let lo = self.points.partition_point(|p| p.0 < x - reach);
        let hi = self.points.partition_point(|p| p.0 <= x + reach);
        let (mut zmin, mut zmax) = (z, z);
        for p in &self.points[lo..hi] {
            zmin = zmin.min(p.1);
            zmax = zmax.max(p.1);
        }
        // A one-sided neighbourhood (the profile ends inside the reach) cannot show a step.
        if lo == 0 || hi >= self.points.len() {
            return None;
        }
        Some((z, zmax - zmin))
    }

    /// Where a patch ray meets the surface extruded from the profile along camera y: fixed
    /// point iteration on depth (the ray is near vertical, so it converges in a few steps).
    fn extrude(
        &self,
        ray: &Ray,
        half_px: f64,
        px_angle: f64,
        max_step: f64,
    ) -> Option<Point3<f64>> {
        if ray.dir.z <= 1e-6 {
            return None;
        }
        let mid = self.points[self.points.len() / 2].1;
        let mut z = mid;
        let mut range = 0.0;
        for _ in 0..6 {
            let s = (z - ray.origin.z) / ray.dir.z;
            let x = ray.origin.x + s * ray.dir.x;
            // The patch's half-width in metres at this depth, widened 50 % for the blur.
            let reach = 1.5 * half_px * px_angle * z.max(0.0);
            let (zn, r) = self.depth_at(x, reach)?;
            range = r;
            if (zn - z).abs() < 1e-7 {
                z = zn;
                break;
            }
            z = zn;
        }
        if range > max_step {
            return None;
        }
        let s = (z - ray.origin.z) / ray.dir.z;
        Some(ray.origin + ray.dir * s)
    }
}

/// Pixel where a camera-frame point images, by Newton iteration on back-projection (the flat
/// port has no closed-form forward model): the ray through the pixel must pass the point.
fn project(camera: &CameraModel, p: &Point3<f64>, start: (f64, f64)) -> Option<Vector2<f64>> {
    if p.z <= 0.0 {
        return None;
    }
    let miss = |u: f64, v: f64| -> Option<Vector2<f64>> {
        let r = camera.back_project(u, v)?;
        // Where the ray reaches the point's depth, minus the point, in x and y.
        let s = (p.z - r.origin.z) / r.dir.z;
        Some(Vector2::new(
            r.origin.x + s * r.dir.x - p.x,
            r.origin.y + s * r.dir.y - p.y,
        ))
    };
    let mut q = Vector2::new(start.0, start.1);
    let eps = 0.5;
    for _ in 0..8 {
        let e = miss(q.x, q.y)?;
        let ju = (miss(q.x + eps, q.y)? - e) / eps;
        let jv = (miss(q.x, q.y + eps)? - e) / eps;
        let j = nalgebra::Matrix2::from_columns(&[ju, jv]);
        let step = j.try_inverse()? * e;
        q -= step;
        if !(q.x.is_finite() && q.y.is_finite()) {
            return None;
        }
        if step.norm() < 1e-4 {
            break;
        }
    }
    Some(q)
}

/// A keyframe point and the ray it was seen on in the later frame.
struct Observation {
    point: Point3<f64>,
    /// The patch's centre in the keyframe, px (which patches share pixels).
    key_px: (usize, usize),
    origin: Point3<f64>,
    dir: Vector3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
}

impl Observation {
    fn new(point: Point3<f64>, key_px: (usize, usize), ray: Ray) -> Observation {
        let d = ray.dir.normalize();
        let helper = if d.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let e1 = d.cross(&helper).normalize();
        let e2 = d.cross(&e1);
        Observation {
            point,
            key_px,
            origin: ray.origin,
            dir: d,
            e1,
            e2,
        }
    }

    /// Angular miss (rad, two components across the ray) of the point under T_from_to.
    fn residual(&self, t_to_from: &Isometry3<f64>) -> Vector2<f64> {
        let q = t_to_from * self.point - self.origin;
        let along = q.dot(&self.dir).max(1e-6);
        Vector2::new(q.dot(&self.e1), q.dot(&self.e2)) / along
    }
}

struct PoseSolution {
    pose: Isometry3<f64>,
    translation_cov: Matrix3<f64>,
    rotation_sigma: Vector3<f64>,
    inliers: usize,
}

/// Pose parameters: δt (m, in the from frame) then ψ (rad).
type Params = Vector4<f64>;

/// T_from_to = base · (translation δt, rotation about the optical axis ψ).
fn pose_of(base: &Isometry3<f64>, x: &Params) -> Isometry3<f64> {
    let omega = Vector3::new(0.0, 0.0, x[3]);
    let rotation = base.rotation * UnitQuaternion::from_scaled_axis(omega);
    let translation = base.translation.vector + Vector3::new(x[0], x[1], x[2]);
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

fn residuals_into(
    obs: &[Observation],
    base: &Isometry3<f64>,
    x: &Params,
    out: &mut Vec<Vector2<f64>>,
) {
    let t = pose_of(base, x).inverse();
    out.clear();
    out.extend(obs.iter().map(|o| o.residual(&t)));
}

/// Robust Gauss–Newton on the point-to-ray residuals (numeric Jacobian), then the covariance
/// from the inliers' residual scale and the Jacobian, inflated for residuals correlated between
/// patches within `neighbour_px` of each other in the keyframe, plus the depth-scale term.
fn solve_pose(
    obs: &[Observation],
    base: &Isometry3<f64>,
    neighbour_px: usize,
    cfg: &VisualConfig,
) -> Result<PoseSolution, VisualFailure> {
    let n_par = 4;
    let mut x = Params::zeros();
    let mut active = vec![true; obs.len()];
    let mut scale = f64::INFINITY;
    let mut normal = Matrix4::<f64>::zeros();
    let (mut r, mut jac) = (Vec::with_capacity(obs.len()), Vec::with_capacity(obs.len()));
    let mut scratch = JacobianScratch::default();
    let mut norms = Vec::with_capacity(obs.len());
    for iteration in 0..12 {
        residuals_into(obs, base, &x, &mut r);
        norms.clear();
        norms.extend(
            r.iter()
                .zip(&active)
                .filter(|(_, &a)| a)
                .map(|(r, _)| r.norm()),
        );
        // Median of a 2D Gaussian's norm is 1.1774 σ.
        let s = median(&mut norms).ok_or(VisualFailure::Degenerate)? / 1.1774;
        scale = s.max(1e-9);
        if iteration >= 3 {
            for (a, ri) in active.iter_mut().zip(&r) {
                *a = ri.norm() <= cfg.outlier_k * scale;
            }
        }
        numeric_jacobian(obs, base, &x, &mut scratch, &mut jac);
        normal = Matrix4::zeros();
        let mut rhs = Params::zeros();
        for ((ri, ji), _) in r.iter().zip(&jac).zip(&active).filter(|(_, &a)| a) {
            let w = huber_weight(ri.norm() / scale, cfg.huber_k);
            normal += w * ji.transpose() * ji;
            rhs += w * ji.transpose() * ri;
        }
        let chol = normal.cholesky().ok_or(VisualFailure::Degenerate)?;
        let step = chol.solve(&rhs);
        x -= step;
        if step.iter().all(|s| s.abs() < 1e-9) && iteration >= 4 {
            break;
        }
    }
    residuals_into(obs, base, &x, &mut r);
    let inliers: Vec<usize> = (0..obs.len())
        .filter(|&i| active[i] && r[i].norm() <= cfg.outlier_k * scale)
        .collect();
    let dof = (2 * inliers.len()).saturating_sub(n_par);
    if dof == 0 {
        return Err(VisualFailure::Degenerate);
    }
    let sigma2 = inliers.iter().map(|&i| r[i].norm_squared()).sum::<f64>() / dof as f64;
    // Conditioning check in units of the parameters: a near-singular normal matrix means the
    // points do not pin the pose down (all patches in one small cluster).
    let eig = normal.symmetric_eigen();
    let (emin, emax) = eig
        .eigenvalues
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
    let constrained = emin > emax * 1e-12;
    if !constrained {
        return Err(VisualFailure::Degenerate);
    }
    let inflation = correlation_inflation(obs, &r, &inliers, neighbour_px);
    let cov = normal.try_inverse().ok_or(VisualFailure::Degenerate)? * (sigma2 * inflation);
    let pose = pose_of(base, &x);
    let t = pose.translation.vector;
    let mut translation_cov = cov.fixed_view::<3, 3>(0, 0).into_owned();
    translation_cov += (cfg.depth_scale_sigma * cfg.depth_scale_sigma) * t * t.transpose();
    let rotation_sigma = Vector3::new(
        UNMEASURED_ROTATION_SIGMA_RAD,
        UNMEASURED_ROTATION_SIGMA_RAD,
        cov[(3, 3)].sqrt(),
    );
    Ok(PoseSolution {
        pose,
        translation_cov,
        rotation_sigma,
        inliers: inliers.len(),
    })
}

/// Variance inflation for residuals that are correlated between neighbouring patches (their
/// windows, after smoothing, share pixels and so noise and texture): the design effect
/// 1 + ρ̂·2P/N of N inliers with P neighbour pairs of mean residual correlation ρ̂, which the
/// residuals themselves estimate. Never below 1: an estimated anti-correlation is noise.
fn correlation_inflation(
    obs: &[Observation],
    r: &[Vector2<f64>],
    inliers: &[usize],
    neighbour_px: usize,
) -> f64 {
    let n = inliers.len();
    let power = inliers.iter().map(|&i| r[i].norm_squared()).sum::<f64>() / n.max(1) as f64;
    let (mut pairs, mut cross) = (0usize, 0.0f64);
    for (k, &i) in inliers.iter().enumerate() {
        for &j in &inliers[k + 1..] {
            let (a, b) = (obs[i].key_px, obs[j].key_px);
            if a.0.abs_diff(b.0) <= neighbour_px && a.1.abs_diff(b.1) <= neighbour_px {
                pairs += 1;
                cross += r[i].dot(&r[j]);
            }
        }
    }
    if pairs == 0 || power <= 0.0 {
        return 1.0;
    }
    let rho = cross / pairs as f64 / power;
    (1.0 + rho * 2.0 * pairs as f64 / n as f64).max(1.0)
}

#[derive(Default)]
struct JacobianScratch {
    plus: Vec<Vector2<f64>>,
    minus: Vec<Vector2<f64>>,
}

/// Central differences of every residual with respect to the four parameters.
fn numeric_jacobian(
    obs: &[Observation],
    base: &Isometry3<f64>,
    x: &Params,
    scratch: &mut JacobianScratch,
    jac: &mut Vec<Matrix2x4<f64>>,
) {
    jac.clear();
    jac.resize(obs.len(), Matrix2x4::zeros());
    // 1 µm and 1 µrad: far below the motion, far above rounding at these magnitudes.
    let h = 1e-6;
    for k in 0..4 {
        let (mut xp, mut xm) = (*x, *x);
        xp[k] += h;
        xm[k] -= h;
        residuals_into(obs, base, &xp, &mut scratch.plus);
        residuals_into(obs, base, &xm, &mut scratch.minus);
        for ((j, rp), rm) in jac.iter_mut().zip(&scratch.plus).zip(&scratch.minus) {
            j.set_column(k, &((rp - rm) / (2.0 * h)));
        }
    }
}

fn huber_weight(z: f64, k: f64) -> f64 {
    if z <= k {
        1.0
    } else {
        k / z
    }
}

/// The median (the upper one of an even count), reordering `v`; None when empty.
pub(super) fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some(v[mid])
}
