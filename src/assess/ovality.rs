//! Out-of-roundness of each pipe section from the unrolled surface.
//!
//! An ovalised tube's radius about its own centre is r̄ + a·cos 2θ + b·sin 2θ (the first even
//! harmonic; an ellipse to first order), so D_max − D_min = 4·√(a² + b²). Each clock row of a
//! section gives one point of its cross-section: the median radius and the median clock angle
//! of the row's points (defects found on it left out), so a defect does not pose as ovality.
//! The curve is fitted exactly, its centre free: the model's axis and radius have already
//! absorbed whatever of the shape a cylinder can take on the seen arc, and linearising the
//! centre's offset instead leaves second-order terms the short arc amplifies.
//!
//! On a short arc about the top cos 2θ is nearly 4·cos θ − 3, i.e. a radius change plus a
//! vertical shift; what separates them is 2·(1 − cos θ)², which the flanks carry. The seen arc
//! therefore sets how well ovality can be observed, and the reported uncertainty grows as it
//! shrinks; below `min_arc_deg` no ovality is reported.
use nalgebra::{Point3, SMatrix, SVector};
use serde::Serialize;

use super::defect::Defect;
use super::frame::{wrap180, PipeFrame, SectionCurve};
use super::median_mut;
use super::unroll::{pipe_points, PipePoint, UnrolledSurface};
use super::{Segment, SegmentKind};
use crate::error::{Error, Result};

/// Every tunable of [`section_ovality`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OvalityConfig {
    /// Smallest seen arc (largest minus smallest clock angle of the rows used) for which
    /// ovality is reported. Default 60°: below it the second harmonic is too close to a radius
    /// change plus an axis shift (its distinguishing part is under 1/15 of its amplitude at
    /// ±30°).
    pub min_arc_deg: f64,
    /// A clock row enters the fit when it holds data in at least this share of the section's
    /// searchable columns. Default 0.5 (its median is then not a defect's).
    pub min_row_coverage: f64,
    /// Least number of rows for a fit (five harmonic terms are fitted). Default 12.
    pub min_rows: usize,
    /// A section whose out-of-roundness exceeds this many of its standard errors is searched
    /// for defects about its fitted cross-section ([`Ovality::is_significant`]). Default 3: a
    /// round section's reading (about one σ) leaves it round, and with it every defect figure
    /// of the round-pipe scenarios.
    pub significant_sigmas: f64,
    /// Margin round a defect's outline within which points are left out, mm. Default 2 (the
    /// outline is where the deviation passes the detection threshold; the rim's foot lies a
    /// little beyond).
    pub defect_margin_mm: f64,
    /// The section is also fitted in this many axial blocks, whose scatter bounds the
    /// standard error from below. Default 4 (40 mm blocks of a 160 mm section).
    pub sigma_blocks: usize,
}

impl Default for OvalityConfig {
    fn default() -> Self {
        Self {
            min_arc_deg: 60.0,
            min_row_coverage: 0.5,
            min_rows: 12,
            significant_sigmas: 3.0,
            defect_margin_mm: 2.0,
            sigma_blocks: 4,
        }
    }
}

/// One section's ovality, as `report.json` gives it per segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ovality {
    /// D_max − D_min, mm.
    pub out_of_roundness_mm: f64,
    /// Standard error of `out_of_roundness_mm` from the fit's residuals, mm.
    pub out_of_roundness_sigma_mm: f64,
    /// `out_of_roundness_mm` over the section's diameter, % (the way ovality limits are
    /// stated).
    pub ovality_pct: f64,
    /// Clock angle of the major axis, deg in [0, 180) (0: the pipe is taller than wide).
    pub major_axis_clock_deg: f64,
    /// The seen arc the fit used, deg.
    pub arc_deg: f64,
    /// The fitted cross-section in the frame the surface was unrolled in.
    pub curve: SectionCurve,
}

impl Ovality {
    /// Whether the out-of-roundness stands clear of its own uncertainty.
    pub fn is_significant(&self, cfg: &OvalityConfig) -> bool {
        self.out_of_roundness_mm > cfg.significant_sigmas * self.out_of_roundness_sigma_mm
    }
}

/// The fitted cross-sections of the significantly out-of-round sections, for
/// [`super::frame::OvalSurfaceFrame`].
pub fn significant_curves(ovality: &[Option<Ovality>], cfg: &OvalityConfig) -> Vec<SectionCurve> {
    ovality
        .iter()
        .flatten()
        .filter(|o| o.is_significant(cfg))
        .map(|o| o.curve)
        .collect()
}

/// The ovality of each section of `segments` (`None` for flanges and for sections whose seen
/// arc is too short or too sparsely covered), in the segments' order. `points` and `frame`
/// are those `surface` was unrolled from; the surface gives the columns left out (steps,
/// flanges) and the clock rows. Points within the outlines of `defects` (grown by
/// `defect_margin_mm`) are left out: a defect covering a fifth of a row's length moves its
/// median by a few hundredths of a mm, which the short arc turns into tenths of ovality.
///
/// Errors: [`Error::Usage`] for an invalid `cfg`.
pub fn section_ovality(
    points: &[Point3<f64>],
    frame: &dyn PipeFrame,
    surface: &UnrolledSurface,
    segments: &[Segment],
    defects: &[Defect],
    cfg: &OvalityConfig,
) -> Result<Vec<Option<Ovality>>> {
    if !(cfg.min_arc_deg.is_finite() && cfg.min_arc_deg > 0.0 && cfg.min_arc_deg < 360.0) {
        return Err(Error::Usage(format!(
            "ovality: min_arc_deg must lie in (0, 360), got {}",
            cfg.min_arc_deg
        )));
    }
    if !(cfg.min_row_coverage > 0.0 && cfg.min_row_coverage <= 1.0) {
        return Err(Error::Usage(format!(
            "ovality: min_row_coverage must lie in (0, 1], got {}",
            cfg.min_row_coverage
        )));
    }
    let margin = cfg.defect_margin_mm;
    let arc = (margin / surface.section_radius_mm).to_degrees();
    let in_defect = |p: &PipePoint| {
        defects.iter().any(|d| {
            let [a0, a1] = d.outline_axial_mm;
            let [c0, c1] = d.outline_clock_deg;
            // Clockwise from c0 to c1, as the outline gives it.
            let span = (c1 - c0).rem_euclid(360.0) + 2.0 * arc;
            p.s >= a0 - margin
                && p.s <= a1 + margin
                && (p.clock - c0 + arc).rem_euclid(360.0) <= span
        })
    };
    let pts: Vec<PipePoint> = pipe_points(points, frame, surface.max_deviation_fraction)
        .into_iter()
        .filter(|p| !in_defect(p))
        .collect();
    Ok(segments
        .iter()
        .map(|s| match s.kind {
            SegmentKind::Section => fit_section(&pts, frame, surface, s, cfg),
            SegmentKind::Flange => None,
        })
        .collect())
}

/// One point of the cross-section per clock row, from the section's points with axial
/// position in `[from_mm, to_mm]`, and the seen arc (deg); `None` when too few rows or too short
/// an arc qualify.
fn cross_section(
    pts: &[PipePoint],
    frame: &dyn PipeFrame,
    s: &UnrolledSurface,
    (from_mm, to_mm): (f64, f64),
    cfg: &OvalityConfig,
) -> Option<(Vec<(f64, f64)>, f64)> {
    let in_range = |c: usize| !s.excluded[c] && s.axial_mm[c] >= from_mm && s.axial_mm[c] <= to_mm;
    let cols = (0..s.cols()).filter(|&c| in_range(c)).count();
    if cols == 0 {
        return None;
    }
    // Per clock row, its points' clock angles and radii. A row's cross-section point is the
    // median of each: the points' own angles, not the row's centre, because a row cut by the
    // edge of the seen arc is filled on one side only, and its leverage on the fit is largest.
    let mut rows: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); s.rows()];
    for p in pts {
        let Some(c) = s.col_of(p.s) else { continue };
        if !in_range(c) {
            continue;
        }
        let r = s.row_of(p.clock);
        rows[r].0.push(wrap180(p.clock).to_radians());
        rows[r]
            .1
            .push(frame.surface_radius_mm(p.s, p.clock) + p.dev);
    }
    let mut section: Vec<(f64, f64)> = Vec::new();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (r, (clocks, radii)) in rows.iter_mut().enumerate() {
        let covered = (0..s.cols())
            .filter(|&c| in_range(c) && s.count[s.idx(r, c)] > 0)
            .count();
        if clocks.is_empty() || (covered as f64) < cfg.min_row_coverage * cols as f64 {
            continue;
        }
        let t = median_mut(clocks);
        let rho = median_mut(radii);
        section.push((-rho * t.sin(), rho * t.cos()));
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let arc_deg = (hi - lo).to_degrees();
    (section.len() >= cfg.min_rows.max(6) && arc_deg >= cfg.min_arc_deg)
        .then_some((section, arc_deg))
}

fn fit_section(
    pts: &[PipePoint],
    frame: &dyn PipeFrame,
    s: &UnrolledSurface,
    seg: &Segment,
    cfg: &OvalityConfig,
) -> Option<Ovality> {
    let (section, arc_deg) = cross_section(pts, frame, s, (seg.start_mm, seg.end_mm), cfg)?;
    let x = fit_oval_curve(&section, s.section_radius_mm)?;
    let (a2, b2) = (x.params[3], x.params[4]);
    let amp = a2.hypot(b2);
    let c = &x.covariance;
    // d(amp) = (a2·da2 + b2·db2)/amp; at amp ≈ 0 the mean of both variances.
    let var_amp = if amp > 1e-9 {
        (a2 * a2 * c[(3, 3)] + 2.0 * a2 * b2 * c[(3, 4)] + b2 * b2 * c[(4, 4)]) / (amp * amp)
    } else {
        0.5 * (c[(3, 3)] + c[(4, 4)])
    };
    // The residuals see the noise only. The same fit on axial blocks of the section also sees
    // what varies along it (the reconstruction's shape errors, the motion's): the standard
    // error of the blocks' amplitudes along the full fit's direction, when it is larger.
    let k = cfg.sigma_blocks.max(1);
    let block_mm = (seg.end_mm - seg.start_mm) / k as f64;
    let along: Vec<f64> = (0..k)
        .filter_map(|i| {
            let from = seg.start_mm + i as f64 * block_mm;
            let (pts_k, _) = cross_section(pts, frame, s, (from, from + block_mm), cfg)?;
            let f = fit_oval_curve(&pts_k, s.section_radius_mm)?;
            let (ak, bk) = (f.params[3], f.params[4]);
            Some(if amp > 1e-9 {
                (ak * a2 + bk * b2) / amp
            } else {
                ak.hypot(bk)
            })
        })
        .collect();
    let var_blocks = if along.len() >= 3 {
        let n = along.len() as f64;
        let mean = along.iter().sum::<f64>() / n;
        along.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0) / n
    } else {
        0.0
    };
    let oor = 4.0 * amp;
    Some(Ovality {
        out_of_roundness_mm: oor,
        out_of_roundness_sigma_mm: 4.0 * var_amp.max(var_blocks).max(0.0).sqrt(),
        ovality_pct: 100.0 * oor / seg.diameter_mm,
        major_axis_clock_deg: (0.5 * b2.atan2(a2).to_degrees()).rem_euclid(180.0),
        arc_deg,
        curve: SectionCurve {
            start_mm: seg.start_mm,
            end_mm: seg.end_mm,
            // The fit's y is the clock's −right, its z the up.
            centre_up_mm: x.params[1],
            centre_right_mm: -x.params[0],
            mean_radius_mm: x.params[2],
            cos2_mm: a2,
            sin2_mm: b2,
        },
    })
}

struct CurveFit {
    /// Centre y, z; mean radius; cos 2θ and sin 2θ amplitudes (mm).
    params: SVector<f64, 5>,
    covariance: SMatrix<f64, 5, 5>,
}

/// Residual of a cross-section point from the curve r̄ + a·cos 2θ + b·sin 2θ about a free
/// centre, θ the clock angle about that centre (0 up, positive toward −y).
fn curve_residual(x: &SVector<f64, 5>, p: (f64, f64)) -> f64 {
    let (qy, qz) = (p.0 - x[0], p.1 - x[1]);
    let t = (-qy).atan2(qz);
    qy.hypot(qz) - x[2] - x[3] * (2.0 * t).cos() - x[4] * (2.0 * t).sin()
}

/// Gauss–Newton on the exact curve, not on deviations from the cylinder: linearising the
/// centre's offset leaves second-order terms that, on a short arc, the second harmonic
/// absorbs many times over (a 1 mm out-of-roundness on OD 50 read as 0.86 mm).
fn fit_oval_curve(points: &[(f64, f64)], radius_mm: f64) -> Option<CurveFit> {
    let mut x = SVector::<f64, 5>::new(0.0, 0.0, radius_mm, 0.0, 0.0);
    let h = 1e-6 * radius_mm.max(1.0);
    let jacobian_row = |x: &SVector<f64, 5>, p: (f64, f64)| {
        let mut row = SVector::<f64, 5>::zeros();
        for k in 0..5 {
            let (mut up, mut down) = (*x, *x);
            up[k] += h;
            down[k] -= h;
            row[k] = (curve_residual(&up, p) - curve_residual(&down, p)) / (2.0 * h);
        }
        row
    };
    let mut normal = SMatrix::<f64, 5, 5>::zeros();
    for _ in 0..50 {
        normal = SMatrix::zeros();
        let mut grad = SVector::<f64, 5>::zeros();
        for &p in points {
            let j = jacobian_row(&x, p);
            normal += j * j.transpose();
            grad += j * curve_residual(&x, p);
        }
        let step = normal.cholesky()?.solve(&grad);
        x -= step;
        if step.norm() < 1e-9 * radius_mm.max(1.0) {
            break;
        }
    }
    // A cross-section far from the model's (the centre off by half the radius, a mean radius
    // off by a fifth, a harmonic a quarter of the radius) is no section of this pipe: a
    // degenerate arc, not an ovality to report.
    let plausible = x.iter().all(|v| v.is_finite())
        && x[0].hypot(x[1]) < 0.5 * radius_mm
        && (x[2] - radius_mm).abs() < 0.2 * radius_mm
        && x[3].hypot(x[4]) < 0.25 * radius_mm;
    if !plausible {
        return None;
    }
    let rss: f64 = points.iter().map(|&p| curve_residual(&x, p).powi(2)).sum();
    let var = rss / (points.len() - 5) as f64;
    Some(CurveFit {
        params: x,
        covariance: normal.try_inverse()? * var,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points exactly on r̄ + a·cos 2θ + b·sin 2θ about an off-origin centre, over ±60°: the
    /// fit returns the curve (the model is the curve, so only rounding remains).
    #[test]
    fn the_curve_fit_recovers_an_exact_curve_on_a_short_arc() {
        let (yc, zc, r, a, b) = (0.3, -0.8, 25.0, 0.2, -0.1);
        let pts: Vec<(f64, f64)> = (0..=120)
            .map(|k| {
                let t = (-60.0 + k as f64).to_radians();
                let rho = r + a * (2.0 * t).cos() + b * (2.0 * t).sin();
                (yc - rho * t.sin(), zc + rho * t.cos())
            })
            .collect();
        let f = fit_oval_curve(&pts, 24.0).expect("fit");
        let want = [yc, zc, r, a, b];
        for (k, w) in want.iter().enumerate() {
            assert!(
                (f.params[k] - w).abs() < 1e-6,
                "{k}: {} vs {w}",
                f.params[k]
            );
        }
    }
}
