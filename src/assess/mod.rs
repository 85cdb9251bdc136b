//! Pipe model from a registered world-frame point cloud: seabed surface, robust cylinder fit,
//! axial extent, radius profile and the section / flange segmentation.
//!
//! The cloud comes from a downward-looking scanner, so only the upper arc of the pipe is present
//! and the seabed surrounds it. Stages: seabed fit → pipe candidates (clearly above the seabed) →
//! robust cylinder → per-point axial coordinate and radius → profile → segments with edges
//! refined from the points themselves (not from bin centres).
pub mod block;
pub mod centreline;
mod cylinder;
pub mod defect;
pub mod frame;
pub mod ovality;
mod seabed;
mod segment;
pub mod state;
pub mod unroll;

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::error::{Error, Result};

pub use block::{measure_block, BlockConfig, BlockMeasurement, Dimension};
pub use centreline::{fit_centreline, CentrelineConfig, CentrelineModel};
pub use defect::{
    find_defects, Defect, DefectConfig, DefectFindings, DefectKind, DefectUncertainty,
};
pub use frame::{OvalSurfaceFrame, PipeFrame, SectionCurve, StraightFrame};
pub use ovality::{section_ovality, significant_curves, Ovality, OvalityConfig};
pub use seabed::SeabedModel;
pub use state::{assess_states, SeabedState, StateAssessment, StateConfig};
pub use unroll::{unroll, UnrollConfig, UnrolledSurface};

/// The straight cylinder fit's warning when it stops at its iteration limit. On a bent pipe it
/// usually does (no one line fits an arc), and the centreline that replaces it withdraws it.
pub const CYLINDER_NOT_CONVERGED: &str = "cylinder fit did not converge within the iteration limit";

/// Every tunable of [`fit_pipe`]. The defaults are chosen for inspection-class clouds
/// (pipe OD 20–500 mm, noise ≤ 1 mm, point spacing ≤ a few mm); see each field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PipeFitConfig {
    /// Seabed grid cell size. Default 20 mm: small enough to follow sand ripples, large enough
    /// that every cell beside the pipe holds plenty of sand points.
    pub seabed_cell_mm: f64,
    /// Height quantile of a cell's points that stands for the seabed in that cell. Default 0.1:
    /// cells half covered by the pipe still report sand, and 1–2 % low outliers cannot pull it.
    pub seabed_quantile: f64,
    /// The smooth seabed surface is corrected by a level per slice this thick across the
    /// cloud's long direction, when some slice's sand stands more than the clearance off it
    /// (sand terraces where a pipe is buried along one stretch and spans free along the
    /// next; a quadratic follows neither). Default 5 mm: a step's mixed slice leaves a strip
    /// at most this wide of upper-terrace sand among the pipe candidates.
    pub seabed_slice_mm: f64,
    /// Quantile of a slice's residuals about the smooth surface taken as its level. Default
    /// 0.25: the pipe covers at most about a third of the seen width (OD 110 mm in a 0.3 m
    /// swath), so the lower quarter is sand.
    pub seabed_slice_quantile: f64,
    /// A point belongs to the pipe candidates when it is this far above the seabed surface.
    /// Default 8 mm: above sand relief of a few mm, far below the lowest visible pipe point
    /// (≈ 0.66 R above the pipe bottom for a ±70° visible arc).
    pub pipe_clearance_mm: f64,
    /// The clearance is raised to this many seabed-fit sigmas when the sand is rougher than the
    /// default assumes. Default 4.
    pub clearance_seabed_sigmas: f64,
    /// Fewer candidate points than this: no pipe. Default 200 (a cylinder has 5 parameters;
    /// a few hundred points keep stray outliers from posing as a pipe).
    pub min_pipe_points: usize,
    /// Fewer cylinder inliers than this raises a warning. Default 5000.
    pub warn_pipe_points: usize,
    /// Minimum share of candidate points that must fit the cylinder for it to count as a pipe.
    /// Default 0.3: flanges and defects are a small share; scattered outliers fit nothing.
    pub min_inlier_fraction: f64,
    /// Gauss–Newton / IRLS iteration cap of the cylinder fit. Default 60.
    pub max_iterations: usize,
    /// Points used for the coarse cylinder iterations (the final ones use all). Default 60 000.
    pub coarse_points: usize,
    /// Tukey biweight constant in robust sigmas. Default 4.685 (95 % Gaussian efficiency);
    /// flanges, dents and growths lie many sigmas off and get zero weight.
    pub tukey_c: f64,
    /// Inlier threshold of the cylinder fit, in robust sigmas. Default 3.
    pub inlier_sigmas: f64,
    /// Floor of the robust residual scale. Default 0.01 mm (avoids a zero scale on
    /// noise-free synthetic data).
    pub min_scale_mm: f64,
    /// Radius profile bin width along the axis. Default 0.5 mm.
    pub profile_bin_mm: f64,
    /// Points between these multiples of the pipe radius from the axis form the profile
    /// and the segmentation. Default 0.5 (deep dents stay in) …
    pub shell_min_factor: f64,
    /// … and 2.5 (flanges up to 2.5× the pipe OD stay in; seabed points are already gone).
    pub shell_max_factor: f64,
    /// Points further round the pipe from its top than this clock angle are not pipe surface
    /// (a downward-looking scanner sees ±70–90° at most; beyond, it is sand beside the pipe).
    /// Default 110°.
    pub max_clock_deg: f64,
    /// A bin is flange when its median radius exceeds the pipe radius by this much. Default
    /// 5 mm: a flange is a full-circumference step of ≥ 10 mm on inspection pipes; local growths
    /// do not move a bin's median, and coatings or welds of 2–3 mm stay sections.
    pub flange_min_excess_mm: f64,
    /// Shorter flange-like runs are ignored. Default 2 mm.
    pub flange_min_length_mm: f64,
    /// Floor of the half-width of the radial band that assigns a point to a surface (section or
    /// flange) when refining edges; the band itself is 5 robust sigmas of the cylinder fit.
    /// Default 0.25 mm: it only keeps the band open on near noise-free clouds. A wider floor
    /// would admit points many sigmas off the surface — on real stripes, the clipped-sheet
    /// centres piled up along a shadowed rim, which sit 0.3–1.3 mm off it and push the edge
    /// outward (a 1 mm floor cost ≈ 0.4 mm per shadowed flange edge on simulated Pipeline A).
    pub surface_band_mm: f64,
    /// Axial window outside a coarse edge searched for that surface's points. Default 3 mm
    /// (a few bins plus the flange shadow and the noise).
    pub edge_window_mm: f64,
    /// Margin inside a coarse edge before the plateau density is measured. Default 1.5 mm.
    pub edge_margin_mm: f64,
    /// Plateau length used to measure the point density beside a pipe end. Default 10 mm.
    pub density_span_mm: f64,
    /// At a pipe end, points up to this far outward beyond the surface band still count as the
    /// end section's surface. Where the end lies in the laser's shadow the sheet straddles the
    /// rim and the rim's stripe fragment, a truncated Gaussian, triangulates ~0.6 mm above the
    /// surface; left out, it moved that end ~0.5 mm inward on simulated Pipeline A. Default 1 mm.
    pub end_rim_mm: f64,
    /// A profile bin counts as pipe when it holds at least this share of the median bin count;
    /// the pipe starts at the first run of such bins. Default 0.2.
    pub end_min_density_fraction: f64,
    /// Bins in a row needed to start (or end) the pipe. Default 4 (2 mm at 0.5 mm bins).
    pub end_min_run_bins: usize,
    /// With frame indices ([`fit_pipe_profiles`]) edges are placed per profile from the points
    /// within this clock angle of the pipe top. Default 12°: a sheet inclined along the axis
    /// (≈ 17° on Pipeline A) crosses the curved top at axial positions that differ by
    /// tan(incline)·R·(1 − cos clock), ≈ 0.17 mm at 12° on a 25 mm radius against ≈ 5 mm over
    /// the whole visible arc, while ±12° still holds ~20 points of a 640-px profile.
    ///
    /// Why only the top: a per-profile edge is off by up to half the local profile spacing
    /// depending on where the edge falls between two profiles, and clock slices further round
    /// the pipe would sample the edge at other phases (an inclined sheet crosses them at other
    /// axial positions) and average that out; but on simulated Pipeline A the flanks lose the
    /// profiles next to the shadowed start (stripe columns rejected where the sheet straddles
    /// the rim) and their edges came out 0.3–1 mm inward, against ≤ 0.3 mm at the top.
    pub profile_top_clock_deg: f64,
    /// A profile is whole (it crosses the surface rather than ending on it) when it holds at
    /// least this share of the median points of the plateau's profiles. Default 0.5: a
    /// profile straddling a rim keeps a handful of columns, a whole one with a few dropped
    /// columns keeps most.
    pub profile_full_fraction: f64,
    /// Fewer points than this and a profile does not count at an edge. Default 3 (one or two
    /// are strays or the last columns of a stripe fading out).
    pub profile_min_points: usize,
    /// A steady pass's pipe ends are placed from where the sheet crossed the rim
    /// (`segment::straddled_end`) only when its profiles lie at most this far apart. Default
    /// 0.5 mm: the sheet (σ ≈ 0.3–0.4 mm on the simulated rig; a real rig's is on its
    /// datasheet) then straddles the rim over two or more profiles and the crossings are
    /// resolved. Sparser, a profile goes from whole to gone between two frames: at 1 mm
    /// (Pipeline A at 10 mm/s, 10 fps, fused poses) interpolating across that jump moved the
    /// far end 0.21 mm out, and at 0.6 mm (pipeline-a-variable, 5 fps) 0.18 mm in; there the
    /// middle of the gap to the next profile is kept.
    pub straddle_max_spacing_mm: f64,
    /// The poses are a translation at a known constant speed (`uwsld reconstruct --speed`), so
    /// each frame's sheet lies one steady spacing further along the pipe and the profiles
    /// straddling a pipe end can be placed from their frame index
    /// (`straddle_max_spacing_mm`). Default false. With fused poses the profiles' positions
    /// do not follow their frame index to the 0.1 mm this needs: on pipeline-a-variable (5 fps,
    /// its speed fluctuating) the rule moved the ends 0.2–0.6 mm the wrong way.
    pub steady_pass: bool,
    /// Points below the clearance still join the pipe when they lie on the fitted cylinder
    /// within this clock angle of its top. Default 45°: a partly buried pipe keeps the part of
    /// its top that shows; the cylinder extended beyond the pipe's ends meets sand lower round
    /// its sides unless the sand stands above 0.85 OD there.
    pub shell_top_clock_deg: f64,
    /// When out-of-round sections leave the round ones to carry the axis
    /// ([`refit_axis_about_round_sections`]), points this close to a round section's ends do
    /// not steer it. Default 3 mm: the faces and shadows of the flanges beside it. The flanges
    /// themselves steer nothing then: with the oval sections left out, a 10 mm flange of OD 80
    /// beside a 120 mm section of OD 50 was enough to draw the fit to a 56 mm cylinder 20 mm
    /// off the axis.
    pub round_axis_end_margin_mm: f64,
    /// That refit is taken only when it moves some round section's diameter by more than
    /// this. Default 0.1 mm, twice the diameter error on the round-pipe scenarios: it rests on
    /// fewer points and a shorter lever than the common fit, and on a cloud whose sections
    /// read out of round for another reason (pipeline-a-variable with the fused poses: two
    /// round sections at 3–4 σ, the third moved 0.04 mm) it only moved the ends (length
    /// −0.073 → −0.131 %) and added false alarms. On ovality-a it moves section 1 by 0.33 mm.
    pub round_axis_min_change_mm: f64,
}

impl Default for PipeFitConfig {
    fn default() -> Self {
        Self {
            seabed_cell_mm: 20.0,
            seabed_quantile: 0.1,
            seabed_slice_mm: 5.0,
            seabed_slice_quantile: 0.25,
            pipe_clearance_mm: 8.0,
            clearance_seabed_sigmas: 4.0,
            min_pipe_points: 200,
            warn_pipe_points: 5000,
            min_inlier_fraction: 0.3,
            max_iterations: 60,
            coarse_points: 60_000,
            tukey_c: 4.685,
            inlier_sigmas: 3.0,
            min_scale_mm: 0.01,
            profile_bin_mm: 0.5,
            shell_min_factor: 0.5,
            shell_max_factor: 2.5,
            max_clock_deg: 110.0,
            flange_min_excess_mm: 5.0,
            flange_min_length_mm: 2.0,
            surface_band_mm: 0.25,
            edge_window_mm: 2.5,
            edge_margin_mm: 1.5,
            density_span_mm: 10.0,
            end_rim_mm: 1.0,
            end_min_density_fraction: 0.2,
            end_min_run_bins: 4,
            profile_top_clock_deg: 12.0,
            profile_full_fraction: 0.5,
            profile_min_points: 3,
            straddle_max_spacing_mm: 0.5,
            steady_pass: false,
            shell_top_clock_deg: 45.0,
            round_axis_end_margin_mm: 3.0,
            round_axis_min_change_mm: 0.1,
        }
    }
}

/// The pipe axis in the world frame (metres). `point` is on the axis at the pipe start, so
/// every axial position in the model (`*_mm`) is measured from the pipe start.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Axis {
    pub point: Point3<f64>,
    /// Unit vector, oriented toward world +x (toward +y when the pipe runs exactly across x).
    pub direction: Vector3<f64>,
}

/// Serialised as `"section"` / `"flange"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentKind {
    Section,
    Flange,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Segment {
    pub kind: SegmentKind,
    /// Axial positions from the pipe start.
    pub start_mm: f64,
    pub end_mm: f64,
    pub length_mm: f64,
    /// Sections: twice the median of the profile bins' median radii inside the section (away
    /// from its edges), so local defects do not move it. Flanges: twice the median radius of
    /// the flange's outer-surface points.
    pub diameter_mm: f64,
}

/// One bin of the radius profile (surface points only, seabed and far strays excluded).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProfileBin {
    /// Bin centre, from the pipe start (negative / beyond `length_mm` outside the pipe).
    pub axial_mm: f64,
    /// Median distance of the bin's points from the axis; NaN (serialised as null) when empty.
    pub median_radius_mm: f64,
    pub count: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RadiusProfile {
    pub bin_mm: f64,
    pub bins: Vec<ProfileBin>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PipeModel {
    /// Outer diameter of the sections (the cylinder fit, flanges and defects excluded).
    pub diameter_mm: f64,
    pub axis: Axis,
    /// RMS radial residual of the cylinder inliers.
    pub rmse_mm: f64,
    /// Robust (MAD) sigma of the radial residuals.
    pub sigma_mm: f64,
    pub inliers: usize,
    /// Points clearly above the seabed (the cylinder fit's input).
    pub pipe_points: usize,
    /// Height above the seabed surface that made a point a pipe candidate (the configured
    /// clearance, raised on rough sand).
    pub clearance_mm: f64,
    /// Finite input points.
    pub points: usize,
    /// Distance between the pipe's start and end along the axis.
    pub length_mm: f64,
    pub seabed: SeabedModel,
    pub profile: RadiusProfile,
    /// In order from the start; they tile `[0, length_mm]`.
    pub segments: Vec<Segment>,
    pub warnings: Vec<String>,
}

/// Fits the pipe model to a world-frame cloud (metres, z up). Non-finite points are skipped.
///
/// Errors: [`Error::Input`] when the cloud holds no pipe (nothing clearly above the seabed, or
/// nothing there that a cylinder fits); [`Error::Usage`] for an invalid `cfg`. Never panics on
/// any input; the cost is a few linear passes plus one sort of the pipe points (≈ 0.1 s for
/// 1 M points on two cores).
pub fn fit_pipe(points: &[Point3<f64>], cfg: &PipeFitConfig) -> Result<PipeModel> {
    fit(points, None, None, cfg)
}

/// [`fit_pipe`] for a scanner's cloud whose points carry the camera frame (the profile) they
/// came from: the pipe ends and the flange edges are then placed per profile, which holds for
/// any spacing of the profiles along the axis (a sweeping sheet spaces them unevenly);
/// [`fit_pipe`] places them from the point density, which assumes even spacing.
///
/// Errors: as [`fit_pipe`]; [`Error::Usage`] when `frames` and `points` differ in length.
pub fn fit_pipe_profiles(
    points: &[Point3<f64>],
    frames: &[u32],
    cfg: &PipeFitConfig,
) -> Result<PipeModel> {
    if frames.len() != points.len() {
        return Err(Error::Usage(format!(
            "fit_pipe_profiles: {} points but {} frame indices",
            points.len(),
            frames.len()
        )));
    }
    fit(points, Some(frames), None, cfg)
}

/// [`fit_pipe`] (`frames` None) or [`fit_pipe_profiles`] with the cylinder (axis and radius)
/// fitted only to the pipe points marked in `axis_from`; the seabed, the ends and the segments
/// come from every point as before. For a pipe some of whose sections are out of round
/// ([`refit_axis_about_round_sections`]). When fewer than `min_pipe_points` candidates are
/// marked, every candidate steers the fit.
///
/// Errors: as [`fit_pipe_profiles`]; [`Error::Usage`] when `axis_from` (or `frames`) and
/// `points` differ in length.
pub fn fit_pipe_with_axis_from(
    points: &[Point3<f64>],
    frames: Option<&[u32]>,
    axis_from: &[bool],
    cfg: &PipeFitConfig,
) -> Result<PipeModel> {
    if frames.is_some_and(|f| f.len() != points.len()) || axis_from.len() != points.len() {
        return Err(Error::Usage(format!(
            "fit_pipe_with_axis_from: {} points but {} frame indices and {} axis marks",
            points.len(),
            frames.map_or(points.len(), <[u32]>::len),
            axis_from.len()
        )));
    }
    fit(points, frames, Some(axis_from), cfg)
}

/// The pipe refitted with its axis taken from the round sections alone, when some of its
/// sections are significantly out of round ([`Ovality::is_significant`], read about `model`'s
/// axis with nothing left out) and at least one measured section is not, and the refit moves
/// some round section's diameter by more than `cfg.round_axis_min_change_mm`; `None`
/// otherwise (nothing to mend, no round section to take the axis from, or no measurable
/// pull). With it, the indices of the out-of-round sections in `model.segments`.
///
/// Why: the cylinder fit assumes round sections. Over the top arc a scanner sees, a section
/// flattened by 1 mm looks like a larger one whose axis lies lower; ovality-a's round section 1
/// read 50.348 mm in diameter against 50.010 mm on the same pipe without the out-of-round
/// sections. The axis of a straight pipe is one line, so the round sections carry it.
///
/// Errors: those of [`fit_pipe_with_axis_from`], [`unroll`] and [`section_ovality`].
pub fn refit_axis_about_round_sections(
    points: &[Point3<f64>],
    frames: Option<&[u32]>,
    model: &PipeModel,
    cfg: &PipeFitConfig,
    unroll_cfg: &UnrollConfig,
    ovality_cfg: &OvalityConfig,
) -> Result<Option<(PipeModel, Vec<usize>)>> {
    // One section cannot be both the round one and an out-of-round one: no need to look.
    let sections = model
        .segments
        .iter()
        .filter(|seg| seg.kind == SegmentKind::Section)
        .count();
    if sections < 2 {
        return Ok(None);
    }
    let frame = StraightFrame::new(model);
    let surface = unroll(points, &frame, unroll_cfg)?;
    let ovality = section_ovality(points, &frame, &surface, &model.segments, &[], ovality_cfg)?;
    let out_of_round: Vec<usize> = ovality
        .iter()
        .enumerate()
        .filter(|(_, o)| o.is_some_and(|o| o.is_significant(ovality_cfg)))
        .map(|(i, _)| i)
        .collect();
    let round_seen = ovality
        .iter()
        .any(|o| o.is_some_and(|o| !o.is_significant(ovality_cfg)));
    if out_of_round.is_empty() || !round_seen {
        return Ok(None);
    }
    let round: Vec<&Segment> = model
        .segments
        .iter()
        .enumerate()
        .filter(|(i, seg)| seg.kind == SegmentKind::Section && !out_of_round.contains(i))
        .map(|(_, seg)| seg)
        .collect();
    let margin = cfg.round_axis_end_margin_mm;
    let axis_from: Vec<bool> = points
        .iter()
        .map(|p| {
            frame.to_pipe(p).is_some_and(|(s, _, _)| {
                round
                    .iter()
                    .any(|seg| s >= seg.start_mm + margin && s <= seg.end_mm - margin)
            })
        })
        .collect();
    let mut refit = fit_pipe_with_axis_from(points, frames, &axis_from, cfg)?;
    // How far the refit moves each round section's diameter (its segment holding the
    // section's middle).
    let moved = round
        .iter()
        .filter_map(|seg| {
            let mid = 0.5 * (seg.start_mm + seg.end_mm);
            refit
                .segments
                .iter()
                .find(|r| r.kind == SegmentKind::Section && r.start_mm <= mid && mid <= r.end_mm)
                .map(|r| (r.diameter_mm - seg.diameter_mm).abs())
        })
        .fold(0.0, f64::max);
    if moved <= cfg.round_axis_min_change_mm {
        return Ok(None);
    }
    // Named without figures: the reported out-of-roundness is read again about the new axis,
    // with the defects left out.
    let named: Vec<String> = out_of_round.iter().map(|i| (i + 1).to_string()).collect();
    refit.warnings.push(format!(
        "segment(s) {} out of round (see the segment table): the pipe axis is fitted to the \
         round sections alone",
        named.join(", ")
    ));
    Ok(Some((refit, out_of_round)))
}

fn fit(
    points: &[Point3<f64>],
    frames: Option<&[u32]>,
    axis_from: Option<&[bool]>,
    cfg: &PipeFitConfig,
) -> Result<PipeModel> {
    check_config(cfg)?;
    let mut warnings = Vec::new();
    let finite = |p: &Point3<f64>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
    let is_finite: Vec<bool> = points.iter().map(finite).collect();
    let pts: Vec<Point3<f64>> = kept(points, &is_finite);
    let pts_frames: Option<Vec<u32>> = frames.map(|f| kept(f, &is_finite));
    let pts_axis_from: Option<Vec<bool>> = axis_from.map(|f| kept(f, &is_finite));
    if pts.len() < points.len() {
        warnings.push(format!(
            "{} non-finite points skipped",
            points.len() - pts.len()
        ));
    }
    let n = pts.len();
    if n == 0 {
        return Err(no_pipe(n, 0, cfg.pipe_clearance_mm, ""));
    }

    let seabed = seabed::fit_seabed(&pts, pts_frames.as_deref(), cfg, &mut warnings);
    let clearance_mm = cfg
        .pipe_clearance_mm
        .max(cfg.clearance_seabed_sigmas * seabed.sigma_mm);
    let clearance = clearance_mm * 1e-3;
    let above: Vec<bool> = {
        use rayon::prelude::*;
        pts.par_iter()
            .map(|p| p.z - seabed.height_at(p.x, p.y) > clearance)
            .collect()
    };
    let mut cand: Vec<Point3<f64>> = kept(&pts, &above);
    let mut cand_frames: Option<Vec<u32>> = pts_frames.as_ref().map(|f| kept(f, &above));
    let mut cand_axis_from: Option<Vec<bool>> = pts_axis_from.as_ref().map(|f| kept(f, &above));
    // A cloud already cropped to the pipe has no seabed: its "seabed" fit lands on the pipe's
    // flanks with a large scatter, and nothing stands clear of it. Then the whole cloud is the
    // pipe (the cylinder fit's own robustness and inlier test still apply).
    let no_seabed = seabed.sigma_mm > 0.5 * cfg.pipe_clearance_mm
        && cand.len() < cfg.min_pipe_points.max(pts.len() / 20);
    if no_seabed {
        warnings.push(format!(
            "no clear seabed (surface scatter {:.1} mm): the whole cloud is taken as pipe",
            seabed.sigma_mm
        ));
        cand = pts.clone();
        cand_frames = pts_frames.clone();
        cand_axis_from = pts_axis_from.clone();
    }
    if cand.is_empty() {
        return Err(no_pipe(n, 0, clearance_mm, ""));
    }
    if cand.len() < cfg.min_pipe_points {
        return Err(no_pipe(
            n,
            cand.len(),
            clearance_mm,
            &format!(", fewer than the {} a pipe needs", cfg.min_pipe_points),
        ));
    }

    let steering: Option<Vec<Point3<f64>>> = cand_axis_from
        .map(|marks| kept(&cand, &marks))
        .filter(|s| s.len() >= cfg.min_pipe_points);
    let fit_set = steering.as_deref().unwrap_or(&cand);
    let cyl = cylinder::fit_cylinder(fit_set, cfg)
        .ok_or_else(|| no_pipe(n, cand.len(), clearance_mm, ", and no cylinder fits them"))?;
    if (cyl.inliers as f64) < cfg.min_inlier_fraction * fit_set.len() as f64
        || cyl.inliers < cfg.min_pipe_points
    {
        return Err(no_pipe(
            n,
            cand.len(),
            clearance_mm,
            &format!(
                ", but only {} of them lie on one cylinder (radius {:.1} mm)",
                cyl.inliers,
                cyl.radius * 1e3
            ),
        ));
    }
    if cyl.inliers < cfg.warn_pipe_points {
        warnings.push(format!(
            "only {} points on the pipe surface: diameter and lengths are less certain",
            cyl.inliers
        ));
    }
    if !cyl.converged {
        warnings.push(CYLINDER_NOT_CONVERGED.into());
    }
    let yaw_deg = cyl.direction.x.clamp(-1.0, 1.0).acos().to_degrees();
    if yaw_deg > 30.0 {
        warnings.push(format!(
            "pipe axis is {yaw_deg:.1}° off the world x axis (direction of travel)"
        ));
    }

    // A partly buried pipe shows only its top above sand that stands high around it, so the
    // seabed surface (one smooth fit over the whole scan) puts much of it below the clearance.
    // Once the cylinder is known, points on its top within the band of its own residuals are
    // pipe wherever they lie; the top arc only, since the cylinder extended past the pipe's
    // ends meets the sand lower round its sides.
    let shell_extra = points_on_cylinder_top(&pts, &above, &cyl, cfg);
    if !shell_extra.is_empty() {
        let before = cand.len();
        for &i in &shell_extra {
            cand.push(pts[i]);
            if let (Some(cf), Some(pf)) = (cand_frames.as_mut(), pts_frames.as_ref()) {
                cf.push(pf[i]);
            }
        }
        if shell_extra.len() * 20 > before {
            warnings.push(format!(
                "{} points on the pipe's top lie within {:.0} mm of the seabed surface: the \
                 pipe is partly buried there",
                shell_extra.len(),
                clearance_mm
            ));
        }
    }

    let seg = segment::segment_pipe(
        &cand,
        cand_frames.as_deref(),
        &pts,
        &cyl,
        cfg,
        &mut warnings,
    )?;
    let axis_point = cyl.point + cyl.direction * (seg.start_mm * 1e-3);
    Ok(PipeModel {
        diameter_mm: 2.0 * cyl.radius * 1e3,
        axis: Axis {
            point: axis_point,
            direction: cyl.direction,
        },
        rmse_mm: cyl.rmse * 1e3,
        sigma_mm: cyl.sigma * 1e3,
        inliers: cyl.inliers,
        pipe_points: cand.len(),
        clearance_mm,
        points: n,
        length_mm: seg.end_mm - seg.start_mm,
        seabed,
        profile: seg.profile,
        segments: seg.segments,
        warnings,
    })
}

/// The items whose mark is set.
fn kept<T: Copy>(items: &[T], marks: &[bool]) -> Vec<T> {
    items
        .iter()
        .zip(marks)
        .filter(|(_, &m)| m)
        .map(|(x, _)| *x)
        .collect()
}

/// Indices of the points below the clearance that lie on the fitted cylinder's top
/// (within `shell_top_clock_deg` of it and within five robust sigmas of its radius, at least
/// `surface_band_mm`).
fn points_on_cylinder_top(
    pts: &[Point3<f64>],
    above: &[bool],
    cyl: &cylinder::Cylinder,
    cfg: &PipeFitConfig,
) -> Vec<usize> {
    use rayon::prelude::*;
    let band = (5.0 * cyl.sigma).max(cfg.surface_band_mm * 1e-3);
    let cos_max = cfg.shell_top_clock_deg.to_radians().cos();
    let d = cyl.direction;
    let mut up = Vector3::z() - d * d.z;
    if up.norm() < 1e-9 {
        return Vec::new();
    }
    up.normalize_mut();
    (0..pts.len())
        .into_par_iter()
        .filter(|&i| {
            if above[i] {
                return false;
            }
            let v = pts[i] - cyl.point;
            let radial = v - d * v.dot(&d);
            let r = radial.norm();
            (r - cyl.radius).abs() <= band && radial.dot(&up) >= cos_max * r
        })
        .collect()
}

fn no_pipe(n: usize, above: usize, clearance_mm: f64, tail: &str) -> Error {
    let what = if above == 0 {
        "none".to_string()
    } else {
        format!("{above}")
    };
    Error::input(
        "point cloud",
        format!(
            "no pipe found in the cloud: {n} points, {what} above the seabed by more than \
             {clearance_mm:.1} mm{tail}"
        ),
    )
}

fn check_config(cfg: &PipeFitConfig) -> Result<()> {
    let positive = [
        ("seabed_cell_mm", cfg.seabed_cell_mm),
        ("seabed_slice_mm", cfg.seabed_slice_mm),
        ("profile_bin_mm", cfg.profile_bin_mm),
        ("tukey_c", cfg.tukey_c),
        ("inlier_sigmas", cfg.inlier_sigmas),
        ("min_scale_mm", cfg.min_scale_mm),
        ("surface_band_mm", cfg.surface_band_mm),
        ("edge_window_mm", cfg.edge_window_mm),
        ("density_span_mm", cfg.density_span_mm),
        ("shell_max_factor", cfg.shell_max_factor),
        ("max_clock_deg", cfg.max_clock_deg),
        ("profile_top_clock_deg", cfg.profile_top_clock_deg),
        ("shell_top_clock_deg", cfg.shell_top_clock_deg),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!(
                "pipe fit: {name} must be a positive number, got {v}"
            )));
        }
    }
    let finite = [
        ("pipe_clearance_mm", cfg.pipe_clearance_mm),
        ("clearance_seabed_sigmas", cfg.clearance_seabed_sigmas),
        ("flange_min_excess_mm", cfg.flange_min_excess_mm),
        ("flange_min_length_mm", cfg.flange_min_length_mm),
        ("edge_margin_mm", cfg.edge_margin_mm),
        ("end_rim_mm", cfg.end_rim_mm),
        ("straddle_max_spacing_mm", cfg.straddle_max_spacing_mm),
        ("round_axis_end_margin_mm", cfg.round_axis_end_margin_mm),
        ("round_axis_min_change_mm", cfg.round_axis_min_change_mm),
        ("shell_min_factor", cfg.shell_min_factor),
        ("min_inlier_fraction", cfg.min_inlier_fraction),
        ("end_min_density_fraction", cfg.end_min_density_fraction),
        ("profile_full_fraction", cfg.profile_full_fraction),
    ];
    for (name, v) in finite {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!(
                "pipe fit: {name} must be a non-negative number, got {v}"
            )));
        }
    }
    for (name, q) in [
        ("seabed_quantile", cfg.seabed_quantile),
        ("seabed_slice_quantile", cfg.seabed_slice_quantile),
    ] {
        if !(0.0..=1.0).contains(&q) {
            return Err(Error::Usage(format!(
                "pipe fit: {name} must be in [0, 1], got {q}"
            )));
        }
    }
    if cfg.coarse_points < 100 {
        return Err(Error::Usage(format!(
            "pipe fit: coarse_points must be at least 100, got {}",
            cfg.coarse_points
        )));
    }
    if cfg.shell_min_factor >= cfg.shell_max_factor {
        return Err(Error::Usage(
            "pipe fit: shell_min_factor must be below shell_max_factor".into(),
        ));
    }
    Ok(())
}

/// Median of a scratch slice (sorted in place; the mean of the two middle values for an even
/// count). Empty → NaN.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Median of a scratch slice (reordered). NaN-free input assumed; empty → NaN.
pub(crate) fn median_mut(v: &mut [f64]) -> f64 {
    quantile_mut(v, 0.5)
}

/// Nearest-rank quantile of a scratch slice (reordered). Empty → NaN.
pub(crate) fn quantile_mut(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    *x
}
