//! Curved pipes: a smooth centreline fitted to the cloud, and lengths along it.
//!
//! The straight fit ([`super::fit_pipe`]) gives the seabed, the pipe points' clearance and a
//! rough axis (on a bent pipe, roughly its chord). Here:
//! 1. The pipe points are cut into short slices across that axis and a circle (free radius) is
//!    fitted robustly to each slice's visible arc. The section radius is the median slice
//!    radius; slices whose radius is off it (flanges, slices straddling an edge) do not steer
//!    the centreline.
//! 2. The slice centres are smoothed by a least-squares cubic B-spline in the chord frame
//!    (lateral and vertical offset as functions of the chord coordinate), robustly.
//! 3. A slice across the chord cuts a bent pipe obliquely, into an ellipse, which biases its
//!    circle; so the points are re-sliced in the planes normal to the fitted centreline and the
//!    fit repeated ([`CentrelineConfig::passes`]).
//! 4. When the centreline strays from its chord by less than
//!    [`CentrelineConfig::min_chord_deviation_mm`], the pipe is straight for every purpose here
//!    and the answer is `None`.
//! 5. Otherwise each point gets (arc length of its foot on the centreline, distance from it,
//!    clock), and the straight pipe's segmentation ([`super::segment`]: radius profile, flange
//!    runs, edge placement by surface-point counts or per profile) runs on those coordinates,
//!    so the sections, flanges and pipe ends are found along the centreline.
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Vector3};
use serde::Serialize;

use super::frame::{clock_deg, PipeFrame};
use super::segment::{segment_coords, ShellCoord};
use super::{median_mut, PipeFitConfig, PipeModel, RadiusProfile, Segment};
use crate::error::{Error, Result};

/// Settings of the centreline fit; every default is documented here.
#[derive(Debug, Clone, PartialEq)]
pub struct CentrelineConfig {
    /// The pipe counts as curved when its fitted centreline strays further than this from its
    /// chord, mm. Default 0.4. A straight frame off the pipe by d puts up to d of false
    /// deviation on the unrolled surface, and the defect search flags 0.25 mm: on
    /// pipeline-a-defects reconstructed with the fused poses, whose cloud sags 0.6 mm over the
    /// last section, the straight frame (at the former 3 mm) gave 3 false alarms and 1.9 mm of
    /// false out-of-roundness, the centreline none and 0.05 mm. Every rendered scenario at the
    /// known speed stays straight even at 0.25 mm (their slice centres scatter by ~0.05 mm).
    /// The length hardly cares: an arc of sagitta d over a chord c is 8d²/3c longer than the
    /// chord (0.05 mm for d = 3 mm over 0.5 m).
    pub min_chord_deviation_mm: f64,
    /// Length of a slice along the pipe, mm. Default 10: holds ~30 profiles of a 0.3 mm-spaced
    /// scan, and a 1 m bend turns only 0.6° over it.
    pub slice_mm: f64,
    /// Spacing of the slice centres, mm. Default 5 (slices overlap by half).
    pub slice_step_mm: f64,
    /// A slice with fewer points is not fitted. Default 30.
    pub min_slice_points: usize,
    /// A slice's circle counts for the centreline when its radius is within this fraction of
    /// the section radius. Default 0.1 (a flange is 60 % larger on pipeline A).
    pub radius_tolerance: f64,
    /// Share of the slice positions along the straight fit's length whose circles must count
    /// (within `radius_tolerance`) for the centreline to be trusted. Default 0.5: a bent pipe
    /// in view gives nearly all (curved-a 97 of 98); where most of the shell is hidden (a
    /// stretch buried to its cap) the circles through a few millimetres of arc are guesses,
    /// and a centreline through them bends at radii of centimetres (seabed-states-b: 8
    /// slices, a 60 mm bend radius and a 209 mm "diameter"). Below it the fit is an error and
    /// the pipe is taken as straight.
    pub min_slice_coverage: f64,
    /// A section slice steers the centreline only when it holds at least this fraction of
    /// the median section slice's inliers. Default 0.5: a slice reaching past a pipe end
    /// (curved-a's last, 23 % of the median) is half empty and carries the end face.
    pub min_slice_fill: f64,
    /// Knot spacing of the smoothing spline, mm. Default 40: a 0.5 m bend differs from a cubic
    /// over 40 mm by < 1 µm, and an S's change of curvature is smoothed over ~40 mm, which
    /// moves the centreline by ~0.1 mm and its length by < 1e-5 relative.
    pub knot_mm: f64,
    /// Slicing passes after the first (each re-slices normal to the last centreline).
    /// Default 2: the second changes the length by < 0.01 mm on the simulated bends.
    pub passes: usize,
    /// Robust (Tukey) constant of the circle and spline fits, in robust sigmas. Default 4.685.
    pub tukey_c: f64,
    /// Floor of the residual scale in the robust fits, mm. Default 0.02 (noise-free input).
    pub min_scale_mm: f64,
    /// Place the pipe ends per profile when the cloud carries frame indices (as
    /// [`super::fit_pipe_profiles`] does). Default false: a sheet across the chord crosses a
    /// bent pipe obliquely (14° at curved-a's ends), so one profile spans tan(yaw)·R·sin(clock)
    /// of arc length over the top window (±1.3 mm at 12° on a 25 mm radius), which the
    /// per-profile placement assumes away (it put curved-a's start 0.8 mm late); the
    /// surface-point count places the ends unbiased for evenly spaced profiles (constant-speed
    /// translation). A sweeping sheet's uneven spacing needs the per-profile placement.
    pub profile_ends: bool,
    /// The segmentation settings (profile bins, edge placement; see [`PipeFitConfig`]).
    /// Default: `PipeFitConfig::default()`, the straight fit's.
    pub segmentation: PipeFitConfig,
}

impl Default for CentrelineConfig {
    fn default() -> Self {
        Self {
            min_chord_deviation_mm: 0.4,
            slice_mm: 10.0,
            slice_step_mm: 5.0,
            min_slice_points: 30,
            radius_tolerance: 0.1,
            min_slice_coverage: 0.5,
            min_slice_fill: 0.5,
            knot_mm: 40.0,
            passes: 2,
            profile_ends: false,
            tukey_c: 4.685,
            min_scale_mm: 0.02,
            segmentation: PipeFitConfig::default(),
        }
    }
}

/// A fitted curved centreline with the pipe's sections and flanges along it.
#[derive(Debug, Clone, Serialize)]
pub struct CentrelineModel {
    /// Pipe length along the centreline, mm.
    pub length_mm: f64,
    /// Outer diameter of the sections (median slice circle), mm.
    pub diameter_mm: f64,
    /// Along the centreline from the pipe start; they tile `[0, length_mm]`.
    pub segments: Vec<Segment>,
    /// Largest distance of the centreline from its chord, mm.
    pub max_deviation_from_chord_mm: f64,
    /// Smallest bend radius of the fitted centreline over the pipe (its tangent's turn over
    /// 100 mm of arc), m; infinite for a straight stretch.
    pub min_bend_radius_m: f64,
    /// The centreline's ends (world, m): the chord is start → end.
    pub start: Point3<f64>,
    pub end: Point3<f64>,
    /// Distance between the ends, mm.
    pub chord_length_mm: f64,
    /// Robust (MAD) sigma of the section points' distance from the centreline minus the
    /// section radius, mm.
    pub sigma_mm: f64,
    /// Radius profile along the centreline (as [`PipeModel::profile`]).
    pub profile: RadiusProfile,
    /// Slice circles that steered the centreline (last pass).
    pub slices: usize,
    pub warnings: Vec<String>,
    #[serde(skip)]
    curve: Curve,
    /// Arc length (mm, table coordinates) of the pipe start.
    #[serde(skip)]
    s_start_mm: f64,
}

/// Fits a curved centreline to a pipe cloud (world m, z up) given the straight fit of the same
/// cloud. `frames` (each point's camera frame, as for [`super::fit_pipe_profiles`]) lets the
/// pipe ends be placed per profile. `Ok(None)` when the pipe is straight: its centreline stays
/// within [`CentrelineConfig::min_chord_deviation_mm`] of its chord.
///
/// Errors: [`Error::Usage`] for a bad config or `frames` of the wrong length;
/// [`Error::Input`] when too few slices of the pipe can be fitted or the segmentation finds
/// no pipe along the centreline.
pub fn fit_centreline(
    points: &[Point3<f64>],
    frames: Option<&[u32]>,
    straight: &PipeModel,
    cfg: &CentrelineConfig,
) -> Result<Option<CentrelineModel>> {
    check_config(cfg)?;
    if let Some(f) = frames {
        if f.len() != points.len() {
            return Err(Error::Usage(format!(
                "fit_centreline: {} points but {} frame indices",
                points.len(),
                f.len()
            )));
        }
    }
    let mut warnings = Vec::new();
    let frame_of = |i: usize| frames.map_or(0, |f| f[i]);
    let finite = |p: &Point3<f64>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
    let clearance = straight.clearance_mm * 1e-3;
    let mut cand: Vec<(Point3<f64>, u32)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| finite(p) && p.z - straight.seabed.height_at(p.x, p.y) > clearance)
        .map(|(i, p)| (*p, frame_of(i)))
        .collect();
    if cand.len() < straight.pipe_points / 2 {
        // The straight fit took the whole cloud as pipe (no clear seabed); so does this.
        cand = points
            .iter()
            .enumerate()
            .filter(|(_, p)| finite(p))
            .map(|(i, p)| (*p, frame_of(i)))
            .collect();
    }
    let pts: Vec<Point3<f64>> = cand.iter().map(|c| c.0).collect();

    let chord = ChordFrame::new(straight);
    let local: Vec<Vector3<f64>> = pts.iter().map(|p| chord.to_local(p)).collect();
    let r_hint = 0.5 * straight.diameter_mm * 1e-3;

    // Pass 0: slices across the straight axis.
    let mut slices = slice_circles_across(&local, cfg);
    let mut radius = section_radius(&slices).unwrap_or(r_hint);
    let mut curve = fit_curve(&slices, radius, cfg).ok_or_else(|| too_few(slices.len()))?;
    for _ in 0..cfg.passes {
        slices = slice_circles_normal(&local, &curve, Some(radius), cfg);
        radius = section_radius(&slices).unwrap_or(radius);
        curve = fit_curve(&slices, radius, cfg).ok_or_else(|| too_few(slices.len()))?;
    }
    let used = slices
        .iter()
        .filter(|s| (s.r - radius).abs() <= cfg.radius_tolerance * radius)
        .count();
    // Feet of the pipe points on the centreline.
    let feet: Vec<Option<Foot>> = {
        use rayon::prelude::*;
        local.par_iter().map(|q| curve.foot(q)).collect()
    };
    let (x_lo, x_hi) = (curve.x_lo, curve.x_hi);
    let deviation = curve.max_chord_deviation(x_lo, x_hi);
    if deviation * 1e3 < cfg.min_chord_deviation_mm {
        return Ok(None);
    }
    let positions = (straight.length_mm / cfg.slice_step_mm).max(1.0);
    if (used as f64) < cfg.min_slice_coverage * positions {
        return Err(Error::input(
            "point cloud",
            format!(
                "only {used} of {positions:.0} slices along the pipe fit a circle within {:.0} % of their common radius ({:.1} mm; the straight fit's is {:.1} mm): too little of the shell is seen for a centreline",
                cfg.radius_tolerance * 100.0,
                radius * 1e3,
                r_hint * 1e3
            ),
        ));
    }

    let mut coords = Vec::with_capacity(pts.len());
    let mut resid = Vec::new();
    for ((f, c), q) in feet.iter().zip(&cand).zip(&local) {
        let Some(f) = f else { continue };
        let rho = f.offset.norm();
        if rho.is_nan() || rho <= 0.0 {
            continue;
        }
        let up_n = curve.up_normal(&f.tangent);
        let cos_clock = f.offset.dot(&up_n) / rho;
        coords.push(ShellCoord {
            axial_mm: f.s * 1e3,
            radius_mm: rho * 1e3,
            frame: c.1,
            cos_clock,
        });
        if (rho - radius).abs() < 0.1 * radius && q.x >= x_lo && q.x <= x_hi {
            resid.push((rho - radius).abs() * 1e3);
        }
    }
    let sigma_mm = 1.4826 * median_mut(&mut resid);
    let step = (points.len() / 200_000).max(1);
    let mut scan: Vec<f64> = points
        .iter()
        .step_by(step)
        .filter(|p| finite(p))
        .map(|p| curve.arc_length_of(&chord.to_local(p)) * 1e3)
        .collect();
    let has_frames = frames.is_some() && cfg.profile_ends;
    let seg = segment_coords(
        coords,
        has_frames,
        radius * 1e3,
        if sigma_mm.is_finite() { sigma_mm } else { 0.0 },
        &mut scan,
        &cfg.segmentation,
        &mut warnings,
    )?;
    let s0 = seg.start_mm * 1e-3;
    let s1 = seg.end_mm * 1e-3;
    let (xa, xb) = (curve.x_at_arc(s0), curve.x_at_arc(s1));
    let start = chord.to_world(&curve.point(xa));
    let end = chord.to_world(&curve.point(xb));
    let max_dev = curve.max_chord_deviation(xa, xb);
    let min_bend = curve.min_bend_radius(xa, xb);
    Ok(Some(CentrelineModel {
        length_mm: seg.end_mm - seg.start_mm,
        diameter_mm: 2e3 * radius,
        segments: seg.segments,
        max_deviation_from_chord_mm: max_dev * 1e3,
        min_bend_radius_m: min_bend,
        start,
        end,
        chord_length_mm: (end - start).norm() * 1e3,
        sigma_mm,
        profile: seg.profile,
        slices: used,
        warnings,
        curve: Curve { chord, ..curve },
        s_start_mm: seg.start_mm,
    }))
}

fn too_few(n: usize) -> Error {
    Error::input(
        "point cloud",
        format!("centreline fit: only {n} slices of the pipe could be fitted with a circle"),
    )
}

fn check_config(cfg: &CentrelineConfig) -> Result<()> {
    for (name, v) in [
        ("min_chord_deviation_mm", cfg.min_chord_deviation_mm),
        ("slice_mm", cfg.slice_mm),
        ("slice_step_mm", cfg.slice_step_mm),
        ("radius_tolerance", cfg.radius_tolerance),
        ("min_slice_coverage", cfg.min_slice_coverage),
        ("min_slice_fill", cfg.min_slice_fill),
        ("knot_mm", cfg.knot_mm),
        ("tukey_c", cfg.tukey_c),
        ("min_scale_mm", cfg.min_scale_mm),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!(
                "centreline fit: {name} must be a positive number, got {v}"
            )));
        }
    }
    if cfg.min_slice_points < 5 {
        return Err(Error::Usage(format!(
            "centreline fit: min_slice_points must be at least 5, got {}",
            cfg.min_slice_points
        )));
    }
    Ok(())
}

/// The straight fit's axis as a frame: x along it from its start, y to its left, z up.
#[derive(Debug, Clone, Default)]
struct ChordFrame {
    origin: Point3<f64>,
    /// Columns x, y, z in world.
    rot: Matrix3<f64>,
}

impl ChordFrame {
    fn new(straight: &PipeModel) -> ChordFrame {
        let u = straight
            .axis
            .direction
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::x);
        let mut up = Vector3::z() - u * u.z;
        if up.norm() < 1e-9 {
            up = Vector3::y() - u * u.y;
        }
        let up = up.normalize();
        let left = up.cross(&u);
        ChordFrame {
            origin: straight.axis.point,
            rot: Matrix3::from_columns(&[u, left, up]),
        }
    }
    fn to_local(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rot.transpose() * (p - self.origin)
    }
    fn to_world(&self, l: &Vector3<f64>) -> Point3<f64> {
        self.origin + self.rot * l
    }
}

/// One slice's circle: centre in chord-frame coordinates, radius (m), points that fit.
#[derive(Debug, Clone, Copy)]
struct SliceCircle {
    centre: Vector3<f64>,
    r: f64,
    inliers: usize,
}

/// Robust circle through 2-D points (m): Kåsa's algebraic fit, then Gauss–Newton on the
/// geometric residuals with Tukey weights. (centre a, centre b, radius, inliers).
fn fit_circle(pts: &[(f64, f64)], cfg: &CentrelineConfig) -> Option<(f64, f64, f64, usize)> {
    if pts.len() < cfg.min_slice_points {
        return None;
    }
    // Kåsa: a² + b² = 2·a·ca + 2·b·cb + c, linear least squares (centred for conditioning).
    let n = pts.len() as f64;
    let (ma, mb) = pts
        .iter()
        .fold((0.0, 0.0), |s, p| (s.0 + p.0 / n, s.1 + p.1 / n));
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for &(a, b) in pts {
        let (a, b) = (a - ma, b - mb);
        let row = Vector3::new(2.0 * a, 2.0 * b, 1.0);
        ata += row * row.transpose();
        atb += row * (a * a + b * b);
    }
    let sol = ata.lu().solve(&atb)?;
    let (ca, cb) = (sol.x + ma, sol.y + mb);
    let r = (sol.z + sol.x * sol.x + sol.y * sol.y).max(0.0).sqrt();
    if !(r.is_finite() && r > 0.0) {
        return None;
    }
    let (ca, cb, r, inliers) = refine_circle(pts, (ca, cb, r), true, cfg)?;
    (r.is_finite() && r > 0.0 && inliers >= cfg.min_slice_points / 2)
        .then_some((ca, cb, r, inliers))
}

/// The centre of a circle of known radius through 2-D points (m), robustly, from a start
/// near it (the free fit's centre). A downward-looking scanner sees only the top arc of a
/// slice, where a free fit trades radius for height (±0.2 mm of radius moved curved-a's slice
/// centres by as much); the section radius is known from all slices together, so fixing it
/// pins each centre.
fn fit_centre_fixed_radius(
    pts: &[(f64, f64)],
    start: (f64, f64),
    r: f64,
    cfg: &CentrelineConfig,
) -> Option<(f64, f64)> {
    let (ca, cb, _, _) = refine_circle(pts, (start.0, start.1, r), false, cfg)?;
    (ca.is_finite() && cb.is_finite()).then_some((ca, cb))
}

/// Gauss–Newton on a circle's geometric residuals with Tukey weights, from (centre a,
/// centre b, radius); the radius stays fixed unless `free_radius`. (a, b, radius, inliers).
fn refine_circle(
    pts: &[(f64, f64)],
    start: (f64, f64, f64),
    free_radius: bool,
    cfg: &CentrelineConfig,
) -> Option<(f64, f64, f64, usize)> {
    let (mut ca, mut cb, mut r) = start;
    let floor = cfg.min_scale_mm * 1e-3;
    let mut inliers = 0;
    for _ in 0..15 {
        let e: Vec<f64> = pts
            .iter()
            .map(|&(a, b)| (a - ca).hypot(b - cb) - r)
            .collect();
        let mut abs: Vec<f64> = e.iter().map(|v| v.abs()).collect();
        let scale = (1.4826 * median_mut(&mut abs)).max(floor);
        let c = cfg.tukey_c * scale;
        let mut jtj = Matrix3::zeros();
        let mut jte = Vector3::zeros();
        inliers = 0;
        for (&(a, b), ei) in pts.iter().zip(&e) {
            if ei.abs() >= c {
                continue;
            }
            inliers += 1;
            let w = (1.0 - (*ei / c).powi(2)).powi(2);
            let d = (a - ca).hypot(b - cb).max(1e-12);
            let j = Vector3::new(-(a - ca) / d, -(b - cb) / d, -1.0);
            jtj += j * j.transpose() * w;
            jte += j * (*ei * w);
        }
        if inliers < 3 {
            return None;
        }
        if !free_radius {
            // The radius row and column become the identity with a zero right-hand side:
            // its step is zero and the centre's steps are those of the 2-unknown problem.
            for k in 0..2 {
                jtj[(k, 2)] = 0.0;
                jtj[(2, k)] = 0.0;
            }
            jtj[(2, 2)] = 1.0;
            jte.z = 0.0;
        }
        let step = jtj.lu().solve(&(-jte))?;
        ca += step.x;
        cb += step.y;
        r += step.z;
        if step.norm() < 1e-10 {
            break;
        }
    }
    Some((ca, cb, r, inliers))
}

/// Pass 0: slices across the chord frame's x; circles in its (y, z) plane.
fn slice_circles_across(local: &[Vector3<f64>], cfg: &CentrelineConfig) -> Vec<SliceCircle> {
    let mut order: Vec<usize> = (0..local.len()).collect();
    order.sort_unstable_by(|&a, &b| local[a].x.total_cmp(&local[b].x));
    let xs: Vec<f64> = order.iter().map(|&i| local[i].x).collect();
    let (Some(&lo), Some(&hi)) = (xs.first(), xs.last()) else {
        return Vec::new();
    };
    let (w, step) = (cfg.slice_mm * 1e-3, cfg.slice_step_mm * 1e-3);
    let n = (((hi - lo) / step).ceil() as usize).min(1_000_000);
    let fits: Vec<Option<SliceCircle>> = {
        use rayon::prelude::*;
        (0..=n)
            .into_par_iter()
            .map(|k| {
                let xc = lo + k as f64 * step;
                let a = xs.partition_point(|x| *x < xc - 0.5 * w);
                let b = xs.partition_point(|x| *x < xc + 0.5 * w);
                let p2: Vec<(f64, f64)> = order[a..b]
                    .iter()
                    .map(|&i| (local[i].y, local[i].z))
                    .collect();
                fit_circle(&p2, cfg).map(|(cy, cz, r, m)| SliceCircle {
                    centre: Vector3::new(xc, cy, cz),
                    r,
                    inliers: m,
                })
            })
            .collect()
    };
    fits.into_iter().flatten().collect()
}

/// Later passes: slices along the fitted centreline's arc length, each point's offset from its
/// foot taken in the normal plane there; the circle centre moves the centreline point. With
/// `section_radius` (m), a slice whose free circle is a section's (within
/// `radius_tolerance`) takes its centre from a circle of that radius.
fn slice_circles_normal(
    local: &[Vector3<f64>],
    curve: &Curve,
    section_radius: Option<f64>,
    cfg: &CentrelineConfig,
) -> Vec<SliceCircle> {
    use rayon::prelude::*;
    let feet: Vec<(f64, f64, f64)> = local
        .par_iter()
        .filter_map(|q| {
            let f = curve.foot(q)?;
            let up_n = curve.up_normal(&f.tangent);
            let left_n = up_n.cross(&f.tangent);
            Some((f.s, f.offset.dot(&left_n), f.offset.dot(&up_n)))
        })
        .collect();
    let mut feet = feet;
    feet.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let (Some(lo), Some(hi)) = (feet.first().map(|f| f.0), feet.last().map(|f| f.0)) else {
        return Vec::new();
    };
    let (w, step) = (cfg.slice_mm * 1e-3, cfg.slice_step_mm * 1e-3);
    let n = (((hi - lo) / step).ceil() as usize).min(1_000_000);
    let fits: Vec<Option<SliceCircle>> = (0..=n)
        .into_par_iter()
        .map(|k| {
            let sc = lo + k as f64 * step;
            let a = feet.partition_point(|f| f.0 < sc - 0.5 * w);
            let b = feet.partition_point(|f| f.0 < sc + 0.5 * w);
            let p2: Vec<(f64, f64)> = feet[a..b].iter().map(|f| (f.1, f.2)).collect();
            let (mut ca, mut cb, r, m) = fit_circle(&p2, cfg)?;
            if let Some(rs) = section_radius {
                if (r - rs).abs() <= cfg.radius_tolerance * rs {
                    (ca, cb) = fit_centre_fixed_radius(&p2, (ca, cb), rs, cfg)?;
                }
            }
            let x = curve.x_at_arc(sc);
            let t = curve.tangent(x);
            let up_n = curve.up_normal(&t);
            let left_n = up_n.cross(&t);
            let centre = curve.point(x) + left_n * ca + up_n * cb;
            Some(SliceCircle {
                centre,
                r,
                inliers: m,
            })
        })
        .collect();
    fits.into_iter().flatten().collect()
}

/// Median slice radius, flange slices being few.
fn section_radius(slices: &[SliceCircle]) -> Option<f64> {
    let mut r: Vec<f64> = slices.iter().map(|s| s.r).collect();
    let m = median_mut(&mut r);
    m.is_finite().then_some(m)
}

/// Uniform cubic B-spline weights (value, d/du, d²/du²) on an interval's local u ∈ [0, 1].
fn bspline(u: f64) -> ([f64; 4], [f64; 4], [f64; 4]) {
    let v = 1.0 - u;
    let (u2, u3) = (u * u, u * u * u);
    const S: f64 = 1.0 / 6.0;
    (
        [
            v * v * v * S,
            (3.0 * u3 - 6.0 * u2 + 4.0) * S,
            (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) * S,
            u3 * S,
        ],
        [
            -0.5 * v * v,
            1.5 * u2 - 2.0 * u,
            -1.5 * u2 + u + 0.5,
            0.5 * u2,
        ],
        [v, 3.0 * u - 2.0, -3.0 * u + 1.0, u],
    )
}

/// Where a point's nearest centreline point lies.
#[derive(Debug, Clone, Copy)]
struct Foot {
    /// Arc length (table coordinates), m.
    s: f64,
    /// Unit tangent (chord frame).
    tangent: Vector3<f64>,
    /// Point − foot (chord frame), m.
    offset: Vector3<f64>,
}

/// The centreline in the chord frame: (x, y(x), z(x)), y and z cubic B-splines on
/// [x_lo, x_hi] continued along their end tangents, with its arc length tabulated.
#[derive(Debug, Clone, Default)]
struct Curve {
    chord: ChordFrame,
    x_lo: f64,
    x_hi: f64,
    h: f64,
    cy: Vec<f64>,
    cz: Vec<f64>,
    /// Arc length at x_lo + k·table_dx (table range extends `TABLE_PAD` beyond the ends).
    table_x0: f64,
    table_dx: f64,
    table_s: Vec<f64>,
}

/// Arc over which the bend radius is measured, m.
const BEND_WINDOW: f64 = 0.1;

/// The arc-length table and the feet reach this far beyond the fitted span, m.
const TABLE_PAD: f64 = 0.05;

impl Curve {
    /// (y, z), first and second derivatives in x.
    fn eval(&self, x: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let m = self.cy.len().saturating_sub(3);
        if m == 0 {
            return (Vector3::new(x, 0.0, 0.0), Vector3::x(), Vector3::zeros());
        }
        let xc = x.clamp(self.x_lo, self.x_hi);
        let g = (xc - self.x_lo) / self.h;
        let i = (g.floor() as usize).min(m - 1);
        let (w, dw, d2w) = bspline(g - i as f64);
        let mut v = [0.0; 6];
        for j in 0..4 {
            v[0] += w[j] * self.cy[i + j];
            v[1] += w[j] * self.cz[i + j];
            v[2] += dw[j] * self.cy[i + j];
            v[3] += dw[j] * self.cz[i + j];
            v[4] += d2w[j] * self.cy[i + j];
            v[5] += d2w[j] * self.cz[i + j];
        }
        let (dy, dz) = (v[2] / self.h, v[3] / self.h);
        let ext = x - xc;
        if ext != 0.0 {
            // Straight on beyond the fitted span.
            return (
                Vector3::new(x, v[0] + dy * ext, v[1] + dz * ext),
                Vector3::new(1.0, dy, dz),
                Vector3::zeros(),
            );
        }
        let h2 = self.h * self.h;
        (
            Vector3::new(x, v[0], v[1]),
            Vector3::new(1.0, dy, dz),
            Vector3::new(0.0, v[4] / h2, v[5] / h2),
        )
    }

    fn point(&self, x: f64) -> Vector3<f64> {
        self.eval(x).0
    }

    fn tangent(&self, x: f64) -> Vector3<f64> {
        self.eval(x).1.normalize()
    }

    /// World up (the chord frame's z) made normal to a tangent.
    fn up_normal(&self, t: &Vector3<f64>) -> Vector3<f64> {
        (Vector3::z() - t * t.z)
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::y)
    }

    fn arc_length(&self, x: f64) -> f64 {
        let g = (x - self.table_x0) / self.table_dx;
        let last = self.table_s.len().saturating_sub(1);
        if last == 0 {
            return x;
        }
        let i = (g.floor().max(0.0) as usize).min(last - 1);
        let f = g - i as f64;
        self.table_s[i] + f * (self.table_s[i + 1] - self.table_s[i])
    }

    fn x_at_arc(&self, s: f64) -> f64 {
        let k = self.table_s.partition_point(|v| *v < s);
        let i = k.clamp(1, self.table_s.len().max(2) - 1);
        let (s0, s1) = (self.table_s[i - 1], self.table_s[i]);
        let f = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
        self.table_x0 + (i as f64 - 1.0 + f) * self.table_dx
    }

    /// The foot of a chord-frame point: Newton on (c(x) − q)·c'(x) = 0 from x = q.x.
    fn foot(&self, q: &Vector3<f64>) -> Option<Foot> {
        let mut x = q.x;
        for _ in 0..8 {
            let (c, d1, d2) = self.eval(x);
            let r = c - q;
            let f = r.dot(&d1);
            let df = d1.norm_squared() + r.dot(&d2);
            if df <= 1e-9 {
                break;
            }
            let step = f / df;
            x -= step;
            if step.abs() < 1e-12 {
                break;
            }
        }
        let (lo, hi) = (self.x_lo - TABLE_PAD, self.x_hi + TABLE_PAD);
        if !(x >= lo && x <= hi) {
            return None;
        }
        let (c, d1, _) = self.eval(x);
        Some(Foot {
            s: self.arc_length(x),
            tangent: d1.normalize(),
            offset: q - c,
        })
    }

    /// Arc length of a point's foot, continued linearly beyond the table.
    fn arc_length_of(&self, q: &Vector3<f64>) -> f64 {
        match self.foot(q) {
            Some(f) => f.s,
            None => {
                let s_lo = self.table_s.first().copied().unwrap_or(0.0);
                let s_hi = self.table_s.last().copied().unwrap_or(0.0);
                if q.x < self.x_lo {
                    s_lo - (self.x_lo - TABLE_PAD - q.x)
                } else {
                    s_hi + (q.x - self.x_hi - TABLE_PAD)
                }
            }
        }
    }

    /// Largest distance of the centreline over [xa, xb] from the line through its ends there.
    fn max_chord_deviation(&self, xa: f64, xb: f64) -> f64 {
        let (a, b) = (self.point(xa), self.point(xb));
        let u = (b - a).try_normalize(1e-12).unwrap_or_else(Vector3::x);
        (0..=200)
            .map(|k| {
                let p = self.point(xa + (xb - xa) * k as f64 / 200.0) - a;
                (p - u * p.dot(&u)).norm()
            })
            .fold(0.0, f64::max)
    }

    /// Smallest bend radius over [xa, xb]: the tangent's turn over `BEND_WINDOW` of arc
    /// (the spline's second derivative alone carries the slice centres' noise, ±12 % on
    /// curved-a's 1 m bend).
    fn min_bend_radius(&self, xa: f64, xb: f64) -> f64 {
        let (sa, sb) = (self.arc_length(xa), self.arc_length(xb));
        let w = BEND_WINDOW.min(sb - sa);
        if w.is_nan() || w <= 0.0 {
            return f64::INFINITY;
        }
        let n = (((sb - sa - w) / 0.01).ceil() as usize).clamp(1, 10_000);
        (0..=n)
            .map(|k| {
                let s = sa + (sb - sa - w) * k as f64 / n as f64;
                let t0 = self.tangent(self.x_at_arc(s));
                let t1 = self.tangent(self.x_at_arc(s + w));
                let turn = t0.cross(&t1).norm().atan2(t0.dot(&t1));
                w / turn.max(1e-12)
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// The slices that steer the centreline: a section's circle (within `radius_tolerance`)
/// over a whole slice. A slice reaching past a pipe end holds a fraction of the points and
/// the end face's rim among them; its centre came out 0.3–0.7 mm high on curved-a, the
/// spline's end tilted up 2.9° by it, the feet of points on the pipe top there moved 1.2 mm
/// outward along the axis, and the far end came out 0.5 mm long.
fn section_slices<'a>(
    slices: &'a [SliceCircle],
    radius: f64,
    cfg: &CentrelineConfig,
) -> Vec<&'a SliceCircle> {
    let sections: Vec<&SliceCircle> = slices
        .iter()
        .filter(|s| (s.r - radius).abs() <= cfg.radius_tolerance * radius)
        .collect();
    let mut counts: Vec<f64> = sections.iter().map(|s| s.inliers as f64).collect();
    let min_inliers = cfg.min_slice_fill * median_mut(&mut counts);
    sections
        .into_iter()
        .filter(|s| s.inliers as f64 >= min_inliers)
        .collect()
}

/// Robust least-squares spline through the section slices' centres.
fn fit_curve(slices: &[SliceCircle], radius: f64, cfg: &CentrelineConfig) -> Option<Curve> {
    let good = section_slices(slices, radius, cfg);
    if good.len() < 4 {
        return None;
    }
    let x_lo = good
        .iter()
        .map(|s| s.centre.x)
        .fold(f64::INFINITY, f64::min);
    let x_hi = good
        .iter()
        .map(|s| s.centre.x)
        .fold(f64::NEG_INFINITY, f64::max);
    let span = x_hi - x_lo;
    if span.is_nan() || span <= 0.0 {
        return None;
    }
    let m = ((span / (cfg.knot_mm * 1e-3)).ceil() as usize).clamp(1, 10_000);
    let h = span / m as f64;
    let nc = m + 3;
    let mut weight: Vec<f64> = good.iter().map(|s| (s.inliers as f64).sqrt()).collect();
    let mut cy = vec![0.0; nc];
    let mut cz = vec![0.0; nc];
    let floor = cfg.min_scale_mm * 1e-3;
    for round in 0..4 {
        let mut ata = DMatrix::<f64>::zeros(nc, nc);
        let mut aty = DVector::<f64>::zeros(nc);
        let mut atz = DVector::<f64>::zeros(nc);
        for (s, &w) in good.iter().zip(&weight) {
            if w <= 0.0 {
                continue;
            }
            let g = (s.centre.x - x_lo) / h;
            let i = (g.floor() as usize).min(m - 1);
            let (b, _, _) = bspline(g - i as f64);
            for a in 0..4 {
                aty[i + a] += w * b[a] * s.centre.y;
                atz[i + a] += w * b[a] * s.centre.z;
                for c in 0..4 {
                    ata[(i + a, i + c)] += w * b[a] * b[c];
                }
            }
        }
        // A light second-difference penalty keeps coefficients without data (gaps under a
        // flange, the spline's end coefficients) determined; it is 1e-6 of the data's weight.
        let lambda = 1e-6 * (0..nc).map(|i| ata[(i, i)]).sum::<f64>() / nc as f64;
        for i in 0..nc.saturating_sub(2) {
            let d = [1.0, -2.0, 1.0];
            for a in 0..3 {
                for c in 0..3 {
                    ata[(i + a, i + c)] += lambda * d[a] * d[c];
                }
            }
        }
        let chol = ata.cholesky()?;
        let sy = chol.solve(&aty);
        let sz = chol.solve(&atz);
        cy = sy.iter().copied().collect();
        cz = sz.iter().copied().collect();
        if round == 3 {
            break;
        }
        // Reweight: slices far off the smooth curve (a sand bump, a half-seen edge) drop out.
        let curve = Curve {
            x_lo,
            x_hi,
            h,
            cy: cy.clone(),
            cz: cz.clone(),
            ..Curve::default()
        };
        let res: Vec<f64> = good
            .iter()
            .map(|s| (curve.point(s.centre.x) - s.centre).norm())
            .collect();
        let mut abs = res.clone();
        let scale = (1.4826 * median_mut(&mut abs)).max(floor);
        let c = cfg.tukey_c * scale;
        for ((w, s), e) in weight.iter_mut().zip(&good).zip(&res) {
            *w = if *e < c {
                (s.inliers as f64).sqrt() * (1.0 - (e / c).powi(2)).powi(2)
            } else {
                0.0
            };
        }
    }
    let mut curve = Curve {
        x_lo,
        x_hi,
        h,
        cy,
        cz,
        ..Curve::default()
    };
    // Arc length by 3-point Gauss–Legendre per 0.5 mm step.
    let dx = 0.5e-3;
    let x0 = x_lo - TABLE_PAD;
    let n = (((x_hi + TABLE_PAD - x0) / dx).ceil() as usize).clamp(2, 10_000_000);
    let speed = |x: f64| curve.eval(x).1.norm();
    let (g, wg) = (
        0.5 * (3.0f64 / 5.0).sqrt(),
        [5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0],
    );
    let mut s = Vec::with_capacity(n + 1);
    let mut acc = 0.0;
    s.push(0.0);
    for k in 0..n {
        let mid = x0 + (k as f64 + 0.5) * dx;
        acc +=
            dx * (wg[0] * speed(mid - g * dx) + wg[1] * speed(mid) + wg[2] * speed(mid + g * dx));
        s.push(acc);
    }
    curve.table_x0 = x0;
    curve.table_dx = dx;
    curve.table_s = s;
    Some(curve)
}

impl CentrelineModel {
    /// The centreline point `axial_mm` from the pipe start (world, m).
    pub fn point_at(&self, axial_mm: f64) -> Point3<f64> {
        let x = self.curve.x_at_arc((axial_mm + self.s_start_mm) * 1e-3);
        self.curve.chord.to_world(&self.curve.point(x))
    }

    /// Unit tangent of the centreline `axial_mm` from the pipe start (world).
    pub fn tangent_at(&self, axial_mm: f64) -> Vector3<f64> {
        let x = self.curve.x_at_arc((axial_mm + self.s_start_mm) * 1e-3);
        self.curve.chord.rot * self.curve.tangent(x)
    }
}

impl PipeFrame for CentrelineModel {
    fn to_pipe(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let q = self.curve.chord.to_local(p);
        let f = self.curve.foot(&q)?;
        let r = f.offset.norm();
        if !(r > 0.0 && r.is_finite()) {
            return None;
        }
        let up_n = self.curve.up_normal(&f.tangent);
        let right = f.tangent.cross(&up_n);
        let clock = clock_deg(f.offset.dot(&up_n), f.offset.dot(&right));
        Some((f.s * 1e3 - self.s_start_mm, clock, r * 1e3))
    }

    fn nominal_radius_mm(&self, axial_mm: f64) -> f64 {
        self.segments
            .iter()
            .find(|g| axial_mm >= g.start_mm && axial_mm <= g.end_mm)
            .map(|g| 0.5 * g.diameter_mm)
            .unwrap_or(0.5 * self.diameter_mm)
    }

    fn length_mm(&self) -> f64 {
        self.length_mm
    }
}
