//! Defects on the unrolled pipe surface: detection on the cell grid, measurement from the
//! points.
//!
//! Detection: cells whose median deviation from the nominal surface exceeds a noise-adaptive
//! threshold (k σ of a cell median, with a floor) are grouped into connected regions, inward
//! and outward separately; a region is kept when one of its cells clears a stronger seed
//! threshold and it covers a minimum area. Openings are cells without data enclosed by the
//! seen surface (the underside, the pipe ends, flanges and the flanks beyond the scanner's view
//! are not enclosed).
//!
//! Measurement (all from the points, so it is not limited by the cell size):
//! - the peak displacement is the vertex of a quadratic surface fitted to the points around the
//!   peak (cells above 80 % of the peak cell), not one noisy point;
//! - length and width are the distance between the two crossings of half the peak along the
//!   axis (through the centre) and around the pipe (arc on the nominal surface). Each crossing
//!   is a straight-line fit of deviation against position over the points of a narrow strip
//!   near it, solved for half the peak; the points are chosen by position, not by their
//!   (noisy) deviation, so the fit is unbiased;
//! - an opening's edges are placed by counting points: with ρ points per mm in a strip beside
//!   the hole, and N points between a reference position on the surface and the hole centre,
//!   the edge is N/ρ from the reference. Symmetric noise blurs the edge but does not move it.
//!   When the frames are known (each point's camera centre), the edges round the pipe are
//!   counted along each profile and averaged, and along the axis a profile lost where the
//!   sheet straddled the edge is counted as surface;
//! - a dent or growth must stand out in the points of at least two frames.
use std::collections::{HashMap, HashSet, VecDeque};

use nalgebra::{Matrix3, Point3, SMatrix, SVector, Vector3};
use serde::Serialize;

use super::frame::{wrap180, PipeFrame};
use super::median_mut;
use super::unroll::{pipe_points, PipePoint, UnrolledSurface};
use crate::error::{Error, Result};

/// Every tunable of [`find_defects`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DefectConfig {
    /// A cell deviates when |median deviation| exceeds this many sigmas of a cell median
    /// (σ_cell = 1.2533 · noise / √count) … Default 4 (≈ 6·10⁻⁵ of noise cells per sign).
    pub threshold_sigmas: f64,
    /// … and at least this much. Default 0.25 mm: above the residual misfit of a fitted
    /// cylinder to a real pipe (sag, ovality) yet below the smallest reported dents.
    pub threshold_floor_mm: f64,
    /// A region is a defect only when one of its cells exceeds this many cell sigmas …
    /// Default 6.
    pub seed_sigmas: f64,
    /// … and this displacement. Default 0.5 mm.
    pub seed_floor_mm: f64,
    /// Smaller regions are noise. Default 2 mm² (8 cells of 0.5 mm).
    pub min_area_mm2: f64,
    /// The seen arc: the clock rows around the best-covered one whose share of columns with
    /// data is at least this fraction of the best row's. Default 0.5.
    pub band_min_coverage: f64,
    /// Below this many points per mm² of seen section surface the cloud is refused as too
    /// sparse to measure. Default 4 /mm² (0.5 mm spacing): the half-maximum crossings then
    /// rest on ≥ 10 points each for a 10 mm defect, and the 0.3 mm length target is within
    /// reach; at sparser spacing the edges are quantised to the spacing itself.
    pub min_density_per_mm2: f64,
    /// An enclosed gap in the data is an opening (leakage) when it covers this area …
    /// Default 2 mm²: a dropped camera column or a missing profile leaves gaps one cell wide.
    pub min_hole_area_mm2: f64,
    /// … and spans at least this much in both directions. Default 1 mm.
    pub min_hole_extent_mm: f64,
    /// An inward region deeper than this share of the nominal radius is an opening seen as
    /// points far inside the wall (the bore of the hole, or what lies behind it), not a dent.
    /// Default 0.25 (dent limits in pipeline codes are ≈ 6 % of OD, i.e. 0.12 R).
    pub leak_depth_fraction: f64,
    /// Cells of a region above this fraction of its peak cell carry the quadratic peak fit.
    /// Default 0.8: the top of a smooth bump is close to quadratic there (the vertex of a
    /// (1 − q²)² profile comes out 0.2 % low).
    pub peak_fit_fraction: f64,
    /// The peak is refitted (quadratic, value at the centre) on the points within this
    /// fraction of the half-maximum half-extents around the centre. Default 0.4: a
    /// (1 − q²)² cap comes out 0.04 % low, a flat top is flat there, and a 6 × 6 mm
    /// footprint still holds ~150 points at 0.1 × 0.2 mm spacing.
    pub peak_core_fraction: f64,
    /// Half-width of the strip through the centre whose points give the half-maximum
    /// crossings. Default 0.4 mm: wide enough for 2–3 points per profile across the track,
    /// narrow enough that the contour's curvature across it moves an edge < 0.05 mm on a
    /// 10 mm defect.
    pub strip_half_mm: f64,
    /// Points whose deviation is within this fraction of the peak from the half maximum
    /// locate a crossing coarsely; the line fit then uses the points within that position
    /// range. Default 0.2.
    pub edge_band_fraction: f64,
    /// Half-width along the axis of the strip through an opening's centre whose points place
    /// its edges round the pipe (at least half a cell), when the frames are known (each
    /// profile is then counted on its own; without them the strip is `strip_half_mm`). Default
    /// 1 mm: 6–7 profiles at the simulated runs' 0.3 mm, averaged (one profile's count scatters
    /// by ±0.15 mm with where its points fall), while an elliptic opening 15 mm long narrows
    /// by only 0.04 mm on average over the strip.
    pub opening_across_half_mm: f64,
    /// A point off the surface by at most this beside an opening's axial edge is taken for
    /// one lit by a sheet straddling the edge, not for the bore or what is seen through the
    /// hole. Default 2.5 mm: straddled profiles read 0.3–1.5 mm off on the simulated runs,
    /// what is seen through the hole 3.5 mm or more (L1 on leakage-a).
    pub opening_straddle_max_mm: f64,
    /// A dent or growth must stand beyond the threshold in the points of at least this many
    /// frames (told apart by their camera centres; not checked without them). Default 2: one
    /// frame read 0.3–0.5 mm deep over a 12 mm arc on seabed-states-a, a 0.22 mm long "dent"
    /// no second profile saw, while the smallest defect worth a report spans tens of profiles.
    pub min_frames: usize,
    /// Margin around a region's cells within which its points are gathered. Default 3 mm.
    pub window_margin_mm: f64,
    /// The margin is at least this many times the region's peak displacement. A growth seen
    /// obliquely hides the surface beyond its far foot for its height × tan of the sight's
    /// angle to the surface normal (≈ 1.1 heights at 35° round the pipe, 2.4 at 65°); the
    /// first point seen beyond must be in the window for the hidden edge to be placed and
    /// not reported cut off. Default 2.5.
    pub window_margin_peaks: f64,
    /// No-data gaps up to twice this wide between cells beyond the threshold are bridged, so
    /// the cells on both sides are one region. A dent's or growth's steep rim hides from the
    /// camera or lies in the laser's shadow, leaving gaps ~1 mm wide along it (1–2 mm on
    /// simulated pipeline A's flat-bottomed defects with their 1.2 mm rims), and a tall growth
    /// hides patches of its own top; without the bridge a defect falls apart into its
    /// fragments. Default 1.5 mm (gaps up to 3 mm), below the spacing of distinct defects.
    pub bridge_gap_mm: f64,
    /// Where the laser sheet straddled a dent's rim (the surrounding side's last point lies on
    /// the wall below the surface), the points within this many profile spacings of a hidden
    /// axial crossing's gap, on both sides, do not bracket it. The sheet is about one spacing
    /// thick (σ ≈ 0.3 mm at 0.3 mm spacing in the simulated runs); a point lit only by its
    /// tail reads up to 1 mm off in depth (lips proud, floors deep), so the crossing is
    /// re-placed from the next points in. Default 1 (the spacing measured from the strip's
    /// points, 0.22–0.28 mm on the simulated runs): A1 length −0.389 → −0.164 mm, B4
    /// −0.700 → −0.525; 0.6–2 spacings all improved A1 and B4 and made no dimension worse
    /// than 0.3 mm. 0 turns it off.
    pub straddle_trim_spacings: f64,
    /// A point on a growth's top counts as on its wall only when it lies this many of the
    /// top's own σ (the core refit's scatter) under the plateau. From such a point a crossing
    /// hidden beyond is extrapolated with the expected wall; from a point still on the top it is
    /// placed from the line of sight over the gap. Near the top the extrapolation is longest
    /// (half a wall) and rests wholly on the prior wall width. Default 5: at 3, a point on
    /// T1's rounded edge, 4.737 mm on a 4.940 mm top (attachment-a, seed 1), fell 0.008 mm
    /// under the line, and its crossing went 0.5 mm inside. The rendered runs of seeds 1–3 read
    /// 74 of 84 lengths and widths within 0.3 mm at 3, 75 at 4, 76 at 5, 6 and 8.
    pub wall_point_sigmas: f64,
    /// A dent's or growth's axial crossing hidden in a gap on the centre strip is also read
    /// from the footprint's outline: the half-maximum crossings seen on strips parallel to the
    /// centre one, out to this fraction of the half-width round the pipe, fitted with an
    /// ellipse (plus a term linear in the offset, which a tilt of the surface round the
    /// defect puts into the crossings). A wall facing away from the laser is dark over the
    /// centre and seen only where the rim turns (B4 on pipeline-b-defects: from 0.55 of its
    /// half-width outward). The two estimates are weighted by their variances: the gap's
    /// uniform one (gap² / 12), and the outline's (`outline_crossing_sigma_mm`). On the 29
    /// hidden dent crossings of the rendered runs (seeds 1–3 at 640×480, seed 1 at 1280×960)
    /// the crossing's rms error goes 0.263 → 0.123 and 0.165 → 0.131 mm. Default 0.85:
    /// further out the crossing moves 1.6 mm per mm of half-width error and more. 0 turns the
    /// outline off.
    pub outline_max_offset: f64,
    /// The outline's crossing is taken as known no better than one seen crossing: the fit's
    /// sigma, the crossings' scatter about it, and at least this. The crossings of one side
    /// err together (a side reads 0.2–0.4 mm out or in over several strips where the sheet
    /// straddled a lit wall), which neither the fit nor the scatter sees. Default 0.2 mm: the
    /// seen crossings' rms error against the truth's ellipse on those runs, 0.216 mm at
    /// 640×480 and 0.169 mm at 1280×960.
    pub outline_crossing_sigma_mm: f64,
}

impl Default for DefectConfig {
    fn default() -> Self {
        Self {
            threshold_sigmas: 4.0,
            threshold_floor_mm: 0.25,
            seed_sigmas: 6.0,
            seed_floor_mm: 0.5,
            min_area_mm2: 2.0,
            band_min_coverage: 0.5,
            min_density_per_mm2: 4.0,
            min_hole_area_mm2: 2.0,
            min_hole_extent_mm: 1.0,
            leak_depth_fraction: 0.25,
            peak_fit_fraction: 0.8,
            peak_core_fraction: 0.4,
            strip_half_mm: 0.4,
            opening_across_half_mm: 1.0,
            opening_straddle_max_mm: 2.5,
            min_frames: 2,
            edge_band_fraction: 0.2,
            window_margin_mm: 3.0,
            window_margin_peaks: 2.5,
            bridge_gap_mm: 1.5,
            straddle_trim_spacings: 1.0,
            wall_point_sigmas: 5.0,
            outline_max_offset: 0.85,
            outline_crossing_sigma_mm: 0.2,
        }
    }
}

/// Serialised as `"depression"` / `"attachment"` / `"leakage"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DefectKind {
    /// Inward displacement of the surface (a dent).
    Depression,
    /// Outward growth on the surface.
    Attachment,
    /// An opening: surface missing inside the seen area, or points far inside the wall.
    Leakage,
}

/// One-sigma uncertainties, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DefectUncertainty {
    pub axial: f64,
    pub length: f64,
    pub width: f64,
    /// Of the depth or height (0 for an opening, which has neither).
    pub depth_or_height: f64,
}

/// A measured defect: the report.json `defects[]` entry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Defect {
    /// `D1`, `D2`, … in axial order.
    pub id: String,
    pub kind: DefectKind,
    /// Centre (midpoint of the half-maximum extents; of the opening), from the pipe start.
    pub axial_mm: f64,
    /// Centre clock angle in [0, 360).
    pub clock_deg: f64,
    /// Axial extent at half the peak displacement (openings: at the outer surface).
    pub length_mm: f64,
    /// Arc length on the nominal surface at half the peak displacement (openings: at the
    /// outer surface).
    pub width_mm: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub height_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth_pct_od: Option<f64>,
    pub uncertainty_mm: DefectUncertainty,
    /// The detected region touches the edge of the seen surface (the flank the scanner does not
    /// see beyond, a flange, a pipe end): what is reported is what was seen, and a half-maximum
    /// crossing beyond the edge is replaced by the outermost seen point above half maximum.
    pub cut_off: bool,
    /// Points of the cloud the measurement used.
    pub points: usize,
    /// Axial extent of the detected region (cells beyond the threshold), mm.
    pub outline_axial_mm: [f64; 2],
    /// Clock extent of the detected region, deg in [0, 360), from the first to the second
    /// going clockwise (the first is the larger when the region spans 0°).
    pub outline_clock_deg: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DefectFindings {
    pub defects: Vec<Defect>,
    pub warnings: Vec<String>,
    /// Set (and `defects` empty) when the cloud cannot be measured, with the reason.
    pub refused: Option<String>,
}

/// Finds and measures the defects of a pipe's unrolled surface. `points` (world frame, metres)
/// and `frame` must be those `surface` was built from. `sight`, when given, holds for each point
/// the position it was seen from (the camera centre, world frame, metres): a crossing the
/// defect's own shadow hides is then placed from the line of sight that grazed past it, not at
/// the hidden gap's middle. `intensity`, when given, holds each point's stripe brightness
/// (the stripe's peak, DN): an opening's edge round the pipe is then placed within the
/// camera's column spacing from how brightly the column at the edge was lit.
///
/// Errors: [`Error::Usage`] for an invalid `cfg`, a `surface` whose arrays disagree, or a
/// `sight` or `intensity` of another length than `points`. A cloud
/// too sparse to measure is not an error: `refused` says why.
pub fn find_defects(
    points: &[Point3<f64>],
    sight: Option<&[Point3<f64>]>,
    intensity: Option<&[f32]>,
    frame: &dyn PipeFrame,
    surface: &UnrolledSurface,
    cfg: &DefectConfig,
) -> Result<DefectFindings> {
    if sight.is_some_and(|v| v.len() != points.len()) {
        return Err(Error::Usage(
            "find_defects: one sight origin per point is needed".into(),
        ));
    }
    if intensity.is_some_and(|v| v.len() != points.len()) {
        return Err(Error::Usage(
            "find_defects: one intensity per point is needed".into(),
        ));
    }
    check_config(cfg)?;
    let (rows, cols) = (surface.rows(), surface.cols());
    let n_cells = rows * cols;
    if rows == 0
        || cols == 0
        || surface.deviation_mm.len() != n_cells
        || surface.count.len() != n_cells
        || surface.excluded.len() != cols
        || surface.shadowed.len() != cols
        || surface.nominal_radius_mm.len() != cols
    {
        return Err(Error::Usage(
            "find_defects: the unrolled surface's arrays disagree in size".into(),
        ));
    }
    let refuse = |why: String| {
        Ok(DefectFindings {
            defects: Vec::new(),
            warnings: Vec::new(),
            refused: Some(why),
        })
    };
    // Shadows beside the steps are out of the search too (see `UnrolledSurface::shadowed`).
    let excluded: Vec<bool> = surface
        .excluded
        .iter()
        .zip(&surface.shadowed)
        .map(|(e, s)| *e || *s)
        .collect();
    let usable: Vec<usize> = (0..cols).filter(|&c| !excluded[c]).collect();
    if usable.is_empty() {
        return refuse("no section surface clear of the flanges and pipe ends to search".into());
    }
    let coverage: Vec<f64> = (0..rows)
        .map(|r| {
            let n = usable
                .iter()
                .filter(|&&c| surface.count[surface.idx(r, c)] > 0)
                .count();
            n as f64 / usable.len() as f64
        })
        .collect();
    // A regular fan of rays across the track aliases against the rows: rows with every column
    // seen alternate with rows seen in few, and a band grown from one of them stopped at once
    // (a cast 5 mm growth on OD 60 at 0.46 mm across-track spacing went unreported). So a row
    // is judged with its two neighbours' mean when choosing where to start, and the band
    // steps over a single low row between two seen ones.
    let around =
        |r: usize| (coverage[(r + rows - 1) % rows] + coverage[r] + coverage[(r + 1) % rows]) / 3.0;
    let best = (0..rows)
        .max_by(|&a, &b| around(a).total_cmp(&around(b)))
        .unwrap_or(0);
    if coverage[best] <= 0.0 {
        return refuse("no point on the pipe's sections".into());
    }
    let in_band = seen_band(&coverage, best, cfg.band_min_coverage * around(best));

    let arc_step = surface.clock_step_deg.to_radians() * surface.section_radius_mm;
    let cell_area = surface.axial_step_mm * arc_step;
    let seen = |i: usize| {
        let (r, c) = (i / cols, i % cols);
        in_band[r] && !excluded[c] && surface.count[i] > 0
    };
    // Over the whole seen area, empty cells included: on a sparse cloud every occupied cell
    // holds one point, whatever the spacing.
    let band_cells = in_band.iter().filter(|b| **b).count() * usable.len();
    let seen_points: usize = (0..n_cells)
        .filter(|&i| seen(i))
        .map(|i| surface.count[i] as usize)
        .sum();
    let density = seen_points as f64 / (band_cells.max(1) as f64 * cell_area);
    if density < cfg.min_density_per_mm2 {
        return refuse(format!(
            "cloud too sparse to measure defects: {density:.2} points per mm² on the seen pipe \
             surface, below the {:.2} /mm² limit (about {:.2} mm point spacing) at which \
             defect edges can be placed to a few tenths of a millimetre",
            cfg.min_density_per_mm2,
            1.0 / cfg.min_density_per_mm2.sqrt()
        ));
    }
    let noise = surface.noise_mm;
    if !(noise.is_finite() && noise >= 0.0) {
        return refuse("too few points per cell to estimate the surface noise".into());
    }

    let grid = Grid {
        rows,
        cols,
        in_band: &in_band,
        excluded: &excluded,
    };
    // Cells without data inside the seen area: open. Those connected to the outside of the
    // seen area (out-of-band rows, excluded columns, the grid's ends) are exterior.
    let open: Vec<bool> = (0..n_cells)
        .map(|i| grid.searchable(i) && surface.count[i] == 0)
        .collect();
    let exterior = grid.exterior(&open);

    let mut warnings = Vec::new();
    let mut pts = pipe_points(points, frame, surface.max_deviation_fraction);
    pts.sort_unstable_by(|a, b| a.s.total_cmp(&b.s));
    let ctx = Ctx {
        surface,
        grid: &grid,
        pts: &pts,
        cfg,
        noise,
        world: points,
        sight,
        intensity,
        frame,
    };

    // Regions: cells beyond the threshold of either sign, joined through the no-data gaps a
    // defect's own rim leaves (see `bridge_gap_mm`). A dent's rim is often seen lifted (the
    // sheet straddles the edge) and a growth's foot shadowed, so one defect shows cells of
    // both signs; its kind is the sign that carries most of its displaced volume.
    let sigma_cell = |i: usize| 1.2533 * noise / (surface.count[i].max(1) as f64).sqrt();
    let thr = |i: usize| (cfg.threshold_sigmas * sigma_cell(i)).max(cfg.threshold_floor_mm);
    let seed = |i: usize| (cfg.seed_sigmas * sigma_cell(i)).max(cfg.seed_floor_mm);
    let flagged: Vec<bool> = (0..n_cells)
        .map(|i| seen(i) && surface.deviation_mm[i].abs() > thr(i))
        .collect();
    let bridge_steps = (cfg.bridge_gap_mm / surface.axial_step_mm.min(arc_step)).round() as usize;
    let bridged = grid.bridge(&flagged, &open, bridge_steps);
    let blobs: Vec<Vec<usize>> = grid.components(|i| flagged[i] || bridged[i], true);
    let mut blob_of = vec![usize::MAX; n_cells];
    for (b, cells) in blobs.iter().enumerate() {
        for &i in cells {
            blob_of[i] = b;
        }
    }
    // Cells a dent's or growth's surface was seen on (not an opening's bore: points far inside
    // the wall).
    let leak_depth = |i: usize| cfg.leak_depth_fraction * surface.nominal_radius_mm[i % cols];
    let surface_area: Vec<f64> = blobs
        .iter()
        .map(|cells| {
            cells
                .iter()
                .filter(|&&i| flagged[i] && surface.deviation_mm[i].abs() < leak_depth(i))
                .count() as f64
                * cell_area
        })
        .collect();

    // Openings: enclosed gaps in the data. A gap is a defect's shadow, not an opening, when
    // the region it lies in shows more displaced surface than the gap's area: an opening
    // shows no surface over its area (its bore is a thin ring), while a dent or growth is
    // seen over most of its area with only its steep rim hidden.
    let enclosed: Vec<bool> = (0..n_cells).map(|i| open[i] && !exterior[i]).collect();
    let mut holes: Vec<Vec<usize>> = grid
        .components(|i| enclosed[i], false)
        .into_iter()
        .filter(|h| ctx.hole_is_opening(h))
        .filter(|h| {
            let area = h.len() as f64 * cell_area;
            let shown = h
                .iter()
                .filter(|&&i| blob_of[i] != usize::MAX)
                .map(|&i| surface_area[blob_of[i]])
                .fold(0.0, f64::max);
            shown < area
        })
        .collect();
    holes.sort_by_key(|h| h[0]);
    // The cells say a gap is large enough; the points say how large the hole is. A gap in
    // thin data (the flank near the seen arc's limit, where profiles land a cell apart) spans
    // cells but, counted from the points around it, is smaller than an opening can be
    // (attachment-a: a 0.47 × 0.32 mm "opening" at 51°).
    let mut defects: Vec<Defect> = Vec::new();
    let mut openings: Vec<&Vec<usize>> = Vec::new();
    for h in &holes {
        if let Some(d) = ctx.measure_opening(h) {
            if d.length_mm >= cfg.min_hole_extent_mm && d.width_mm >= cfg.min_hole_extent_mm {
                defects.push(d);
                openings.push(h);
            }
        }
    }
    let near_hole: HashSet<usize> = openings
        .iter()
        .flat_map(|h| grid.dilate(h, 2 + bridge_steps))
        .collect::<HashSet<usize>>();

    // Bumps and dents.
    for blob in &blobs {
        let cells: Vec<usize> = blob.iter().copied().filter(|&i| flagged[i]).collect();
        let area = cells.len() as f64 * cell_area;
        if area < cfg.min_area_mm2 {
            continue;
        }
        if !cells
            .iter()
            .any(|&i| surface.deviation_mm[i].abs() > seed(i))
        {
            continue;
        }
        let volume: f64 = cells.iter().map(|&i| surface.deviation_mm[i]).sum();
        let sign = if volume >= 0.0 { 1.0 } else { -1.0 };
        if sign < 0.0 && cells.iter().any(|i| near_hole.contains(i)) {
            // The bore of an opening, already reported as the opening.
            continue;
        }
        let beside_hole = cells.iter().filter(|i| near_hole.contains(i)).count();
        if sign > 0.0 && 2 * beside_hole >= cells.len() {
            // What is seen at an opening's edge: its cut face and the bore beyond, which the
            // scanner places above the surface where the sheet falls into the hole (leakage-a:
            // a 22 mm "growth" 3 mm wide along the opening's back edge). A growth standing
            // beside an opening lies mostly outside its rim's neighbourhood.
            continue;
        }
        let dominant: Vec<usize> = cells
            .iter()
            .copied()
            .filter(|&i| sign * surface.deviation_mm[i] > 0.0)
            .collect();
        if !dominant
            .iter()
            .any(|&i| sign * surface.deviation_mm[i] > seed(i))
        {
            continue;
        }
        if !ctx.seen_by_frames(&dominant, sign, &thr, cfg.min_frames) {
            continue;
        }
        if let Some(d) = ctx.measure_bump(&cells, sign) {
            defects.push(d);
        }
    }
    defects.sort_by(|a, b| a.axial_mm.total_cmp(&b.axial_mm));
    for (k, d) in defects.iter_mut().enumerate() {
        d.id = format!("D{}", k + 1);
        if d.cut_off {
            warnings.push(format!(
                "defect {} ({:?} at {:.1} mm, {:.0}°) reaches the edge of the seen surface: \
                 its dimensions are those of the part seen",
                d.id, d.kind, d.axial_mm, d.clock_deg
            ));
        }
    }
    Ok(DefectFindings {
        defects,
        warnings,
        refused: None,
    })
}

/// The contiguous run of rows around `best` (wrapping round the clock) whose coverage is at
/// least `min`, stepping over a single row below it between two that reach it.
fn seen_band(coverage: &[f64], best: usize, min: f64) -> Vec<bool> {
    let rows = coverage.len();
    let mut band = vec![false; rows];
    band[best] = true;
    for dir in [1isize, -1] {
        let step = |r: usize| (r as isize + dir).rem_euclid(rows as isize) as usize;
        let mut r = best;
        for _ in 1..rows {
            r = step(r);
            if band[r] {
                break;
            }
            if coverage[r] < min {
                let next = step(r);
                if band[next] || coverage[next] < min {
                    break;
                }
            }
            band[r] = true;
        }
    }
    band
}

struct Grid<'a> {
    rows: usize,
    cols: usize,
    in_band: &'a [bool],
    excluded: &'a [bool],
}

impl Grid<'_> {
    fn searchable(&self, i: usize) -> bool {
        self.in_band[i / self.cols] && !self.excluded[i % self.cols]
    }
    /// Neighbours of a cell (clock wraps, the axis does not); `None` marks a neighbour beyond
    /// the grid's axial ends.
    fn neighbours(&self, i: usize, diagonal: bool) -> Vec<Option<usize>> {
        let (r, c) = ((i / self.cols) as isize, (i % self.cols) as isize);
        let mut out = Vec::with_capacity(8);
        for dr in -1isize..=1 {
            for dc in -1isize..=1 {
                if (dr == 0 && dc == 0) || (!diagonal && dr != 0 && dc != 0) {
                    continue;
                }
                let cc = c + dc;
                if cc < 0 || cc >= self.cols as isize {
                    out.push(None);
                    continue;
                }
                let rr = (r + dr).rem_euclid(self.rows as isize);
                out.push(Some(rr as usize * self.cols + cc as usize));
            }
        }
        out
    }
    /// Whether a cell borders the true border of the seen surface: the seen arc's clock
    /// limits, a flange or pipe-end margin, the grid's ends. A gap in the data inside the seen
    /// arc (a rim's shadow, a dropped column) is not a border: the surface beyond it was seen.
    fn on_edge(&self, i: usize) -> bool {
        self.neighbours(i, true).iter().any(|n| match n {
            None => true,
            Some(j) => !self.searchable(*j),
        })
    }
    /// No-data cells reached from a `flagged` cell within `steps` moves through no-data cells
    /// (`open`) only: a morphological closing restricted to the gaps, which joins cells on both
    /// sides of a gap up to 2 · steps wide but does not let regions spread over seen surface.
    fn bridge(&self, flagged: &[bool], open: &[bool], steps: usize) -> Vec<bool> {
        let mut reached = vec![false; flagged.len()];
        let mut front: Vec<usize> = (0..flagged.len()).filter(|&i| flagged[i]).collect();
        for _ in 0..steps {
            let mut next = Vec::new();
            for &i in &front {
                for j in self.neighbours(i, true).into_iter().flatten() {
                    if open[j] && !reached[j] {
                        reached[j] = true;
                        next.push(j);
                    }
                }
            }
            front = next;
        }
        reached
    }
    /// Open cells connected to anything outside the searchable area.
    fn exterior(&self, open: &[bool]) -> Vec<bool> {
        let mut ext = vec![false; open.len()];
        let mut queue = VecDeque::new();
        for i in 0..open.len() {
            if open[i]
                && self.neighbours(i, false).iter().any(|n| match n {
                    None => true,
                    Some(j) => !self.searchable(*j),
                })
            {
                ext[i] = true;
                queue.push_back(i);
            }
        }
        while let Some(i) = queue.pop_front() {
            for j in self.neighbours(i, false).into_iter().flatten() {
                if open[j] && !ext[j] {
                    ext[j] = true;
                    queue.push_back(j);
                }
            }
        }
        ext
    }
    /// Connected components of the cells where `member` holds.
    fn components(&self, member: impl Fn(usize) -> bool, diagonal: bool) -> Vec<Vec<usize>> {
        let n = self.rows * self.cols;
        let mut seen = vec![false; n];
        let mut out = Vec::new();
        for start in 0..n {
            if seen[start] || !member(start) {
                continue;
            }
            seen[start] = true;
            let mut comp = vec![start];
            let mut k = 0;
            while k < comp.len() {
                let i = comp[k];
                k += 1;
                for j in self.neighbours(i, diagonal).into_iter().flatten() {
                    if !seen[j] && member(j) {
                        seen[j] = true;
                        comp.push(j);
                    }
                }
            }
            out.push(comp);
        }
        out
    }
    fn dilate(&self, cells: &[usize], steps: usize) -> HashSet<usize> {
        let mut set: HashSet<usize> = cells.iter().copied().collect();
        let mut front: Vec<usize> = cells.to_vec();
        for _ in 0..steps {
            let mut next = Vec::new();
            for &i in &front {
                for j in self.neighbours(i, true).into_iter().flatten() {
                    if set.insert(j) {
                        next.push(j);
                    }
                }
            }
            front = next;
        }
        set
    }
}

struct Ctx<'a> {
    surface: &'a UnrolledSurface,
    grid: &'a Grid<'a>,
    /// Sorted by axial position.
    pts: &'a [PipePoint],
    cfg: &'a DefectConfig,
    noise: f64,
    world: &'a [Point3<f64>],
    /// Where each point was seen from (the camera's centre), world frame, m.
    sight: Option<&'a [Point3<f64>]>,
    /// Each point's stripe brightness, DN.
    intensity: Option<&'a [f32]>,
    frame: &'a dyn PipeFrame,
}

/// A point near a region: axial offset and arc offset from the region's reference (mm), and
/// its deviation signed so the defect is positive.
#[derive(Debug, Clone, Copy)]
struct Local {
    x: f64,
    y: f64,
    v: f64,
    cell: usize,
    index: usize,
}

/// The room the data leave for a defect's wall at one crossing.
#[derive(Debug, Clone, Copy)]
struct WallRoom {
    width: f64,
    /// Points on the wall were seen: the room is the wall's steep part between the plateau's
    /// last point and the surface's first. A hidden crossing's gap only bounds the wall,
    /// unless the wall's foot was seen at its far end ([`HiddenGap::foot_seen`]).
    seen: bool,
}

impl WallRoom {
    /// The room a hidden crossing's gap leaves: the wall itself when its foot was seen beyond
    /// the gap, otherwise the wall and whatever shadow lies past it.
    fn of_gap(g: &HiddenGap) -> WallRoom {
        WallRoom {
            width: (g.low - g.high).abs(),
            seen: g.foot_seen,
        }
    }

    /// The wall's width the room implies: a seen wall's room, or half a gap (the middle of a
    /// wall anywhere from 0 to the whole gap wide; a gap is the wall and its shadow or lost
    /// profiles beside it).
    fn expected_wall(&self) -> f64 {
        if self.seen {
            self.width
        } else {
            0.5 * self.width
        }
    }
}

/// What the data say about the width of a defect's walls (taken alike): at most `bound` (the
/// narrowest room), `expected` the narrowest [`WallRoom::expected_wall`].
#[derive(Debug, Clone, Copy)]
struct Wall {
    bound: f64,
    expected: f64,
}

/// Where a half-maximum crossing lies along one direction from the centre.
#[derive(Debug, Clone, Copy)]
struct Edge {
    pos: f64,
    sigma: f64,
    /// False when the data end before the crossing (cut off) or it could not be fitted.
    found: bool,
    /// A crossing no point showed, placed in a gap: the higher side's last point and the
    /// lower side's first one.
    hidden: Option<HiddenGap>,
    /// A crossing interpolated across a gap from a growth's top point that reads below the
    /// plateau (taken for a point on the wall): the gap and that point's value.
    wall_seen: Option<(HiddenGap, f64)>,
}

#[derive(Debug, Clone, Copy)]
struct HiddenGap {
    /// The last point seen on the higher side (a growth's top, the surface beside a dent).
    high: f64,
    /// The first point seen on the lower side (the surface beyond a growth, a dent's floor):
    /// the side a wall shadows, whose line of sight is followed.
    low: f64,
    /// A growth's lower-side point still stands clear of the surface: it lies on the wall's
    /// foot, so the gap is the wall itself with no shadow beyond it.
    foot_seen: bool,
}

impl Ctx<'_> {
    fn cell_of(&self, s: f64, clock: f64) -> Option<usize> {
        let c = self.surface.col_of(s)?;
        Some(self.surface.idx(self.surface.row_of(clock), c))
    }

    /// The region's reference (centre cell), its radius and its bounding box in local mm.
    fn frame_of(&self, cells: &[usize], reference: usize) -> (f64, f64, f64, [f64; 4]) {
        let s = self.surface;
        let cols = s.cols();
        let (s0, c0) = (s.axial_mm[reference % cols], s.clock_deg[reference / cols]);
        let radius = s.nominal_radius_mm[reference % cols];
        let half_arc = 0.5 * s.clock_step_deg.to_radians() * radius;
        let mut bb = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for &i in cells {
            let x = s.axial_mm[i % cols] - s0;
            let y = wrap180(s.clock_deg[i / cols] - c0).to_radians() * radius;
            bb[0] = bb[0].min(x - 0.5 * s.axial_step_mm);
            bb[1] = bb[1].max(x + 0.5 * s.axial_step_mm);
            bb[2] = bb[2].min(y - half_arc);
            bb[3] = bb[3].max(y + half_arc);
        }
        (s0, c0, radius, bb)
    }

    /// Points within `margin` of a local box, in local coordinates.
    fn gather(
        &self,
        s0: f64,
        c0: f64,
        radius: f64,
        bb: [f64; 4],
        margin: f64,
        sign: f64,
    ) -> Vec<Local> {
        let lo = self.pts.partition_point(|p| p.s < s0 + bb[0] - margin);
        let hi = self.pts.partition_point(|p| p.s <= s0 + bb[1] + margin);
        self.pts[lo..hi.max(lo)]
            .iter()
            .filter_map(|p| {
                let y = wrap180(p.clock - c0).to_radians() * radius;
                if y < bb[2] - margin || y > bb[3] + margin {
                    return None;
                }
                Some(Local {
                    x: p.s - s0,
                    y,
                    v: sign * p.dev,
                    cell: self.cell_of(p.s, p.clock)?,
                    index: p.index,
                })
            })
            .collect()
    }

    /// Where the line of sight from point `index` to the camera that saw it first stands
    /// `level` (mm) off the nominal surface, rising from below, in local coordinates (axial mm
    /// from `s0`, arc mm about `c0` at `radius`). `None` without sight origins or when the line
    /// never gets that high.
    fn sight_reaches(
        &self,
        index: usize,
        level: f64,
        (s0, c0, radius): (f64, f64, f64),
    ) -> Option<(f64, f64)> {
        let sight = self.sight?;
        let (p, c) = (self.world[index], sight[index]);
        let at = |t: f64| p + (c - p) * t;
        let above = |t: f64| {
            self.frame
                .to_pipe(&at(t))
                .map(|(s, clock, r)| r - self.frame.surface_radius_mm(s, clock) >= level)
        };
        if above(0.0)? {
            return None;
        }
        // Bracket the crossing from just above the point, doubling the step.
        let dist_mm = (c - p).norm() * 1e3;
        let mut hi = (1.0 / dist_mm).min(1.0);
        while !above(hi)? {
            hi *= 2.0;
            if hi > 1.0 {
                return None;
            }
        }
        let mut lo = 0.0;
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if above(mid)? {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let (s, clock, _) = self.frame.to_pipe(&at(hi))?;
        Some((s - s0, wrap180(clock - c0).to_radians() * radius))
    }

    /// How wide a wall the data leave room for at crossing `e` on the `dir` side of a strip:
    /// a hidden one's gap; at a seen one, from the last point still on the plateau to the
    /// first on the surface beyond (the same two bounds, with the wall's own points between
    /// them). `None` when the crossing was not found.
    fn wall_room(
        &self,
        e: &Edge,
        dir: f64,
        strip: &[Local],
        axial: bool,
        (peak, plateau_noise): (f64, f64),
    ) -> Option<WallRoom> {
        let coord = |p: &Local| if axial { p.x } else { p.y };
        let clear = 3.0 * self.noise;
        if let Some(g) = e.hidden {
            return Some(WallRoom::of_gap(&g));
        }
        if !e.found {
            return None;
        }
        let plateau = strip
            .iter()
            .filter(|p| {
                dir * (coord(p) - e.pos) < 0.0
                    && p.v >= peak - self.cfg.wall_point_sigmas * plateau_noise
            })
            .map(|p| dir * coord(p))
            .fold(f64::NEG_INFINITY, f64::max);
        let surface = strip
            .iter()
            .filter(|p| dir * (coord(p) - e.pos) > 0.0 && p.v <= clear)
            .map(|p| dir * coord(p))
            .fold(f64::INFINITY, f64::min);
        let width = surface - plateau;
        width.is_finite().then_some(WallRoom { width, seen: true })
    }

    /// Re-places the two crossings of one direction that no point showed (`hidden_crossing`'s
    /// gap middles) from what hid them. `wall` (None when a crossing of the pair was not found)
    /// is what the defect's four crossings say of its walls, taken alike: bounded by the
    /// narrowest room the data leave, and expected as wide as the narrowest seen wall or half
    /// the narrowest hidden gap ([`WallRoom::expected_wall`]). Where the line of sight from a
    /// gap's first point on the lower side (the surface beyond a growth, a dent's floor) passes
    /// over the gap, whatever hid the gap stood below that line: the wall's upper corner lies
    /// between the higher side's last point and where the line reaches the higher side's
    /// level, and its foot at or before that first point; the crossing is half the expected
    /// wall beyond the corner. With a single gap in the pair the line still bounds the
    /// crossing: at most where the line has risen to half maximum, and the middle of [last
    /// point, that bound] is taken. Gaps the line does not pass over keep their middles. A
    /// growth's crossing interpolated from a top point under the plateau across a gap wider
    /// than twice the wall's bound is mostly shadow, not wall: from that point, half maximum
    /// lies its share of the expected wall above half maximum further on (A4 on the top of OD
    /// 50, both clock walls hidden under a 5 mm overhang: a 5.7 mm gap interpolated put the
    /// width 3.75 mm out).
    fn place_hidden_pair(
        &self,
        pair: [Edge; 2],
        strip: &[Local],
        axial: bool,
        (half, peak, sign, level_noise): (f64, f64, f64, f64),
        frame: (f64, f64, f64),
        wall: Option<Wall>,
    ) -> [Edge; 2] {
        let coord = |p: &Local| if axial { p.x } else { p.y };
        // The line of sight from the gap's lower-side point, where it stands at `level` off the
        // nominal surface: its distance from the higher side's last point toward the gap.
        let sight_at = |g: &HiddenGap, level: f64| -> Option<f64> {
            let low = strip.iter().find(|p| coord(p) == g.low)?;
            let (x, y) = self.sight_reaches(low.index, level, frame)?;
            let toward = (g.low - g.high).signum();
            Some(((if axial { x } else { y }) - g.high) * toward)
        };
        pair.map(|edge| {
            if let (Some((g, v_in)), Some(w)) = (edge.wall_seen, wall) {
                // From a point on a wall of the expected width, half maximum lies the rest of
                // the wall's share above it further on.
                let toward = (g.low - g.high).signum();
                let reach = ((v_in - half) / peak).clamp(0.0, 1.0) * w.expected;
                let gap = (g.low - g.high).abs();
                if gap > 2.0 * w.bound && reach < (edge.pos - g.high) * toward {
                    return Edge {
                        pos: g.high + toward * reach,
                        sigma: reach / 12f64.sqrt(),
                        ..edge
                    };
                }
            }
            let Some(g) = edge.hidden else {
                return edge;
            };
            let gap = (g.low - g.high).abs();
            let toward = (g.low - g.high).signum();
            let placed = |tau: f64, spread: f64| Edge {
                pos: g.high + toward * tau,
                sigma: spread / 12f64.sqrt(),
                ..edge
            };
            let top_level = if sign > 0.0 { peak } else { 0.0 };
            match wall {
                Some(w) if w.bound < gap => match sight_at(&g, top_level) {
                    // A line reaching the level a little before the last point passed within
                    // that point's noise of it: the point itself was the corner that hid
                    // the gap (3 sigma of height, at the line's slope over the gap).
                    Some(t)
                        if t > -3.0 * level_noise * (gap - t) / peak && t < gap - w.expected =>
                    {
                        placed(t.max(0.0) + 0.5 * w.expected, w.expected)
                    }
                    _ => placed(0.5 * gap, gap - w.bound),
                },
                Some(_) => edge,
                None => match sight_at(&g, sign * half) {
                    Some(t) if t > 0.0 && t < gap => placed(0.5 * t, t),
                    _ => edge,
                },
            }
        })
    }

    /// The profiles (frames) crossing the strip `|y − yc| ≤ half` along an opening, from all
    /// the points gathered round it: where each one's sheet meets the surface (local axial mm)
    /// and how many of its points in the strip lie on the surface and off it. The points of a
    /// frame share its camera centre; the sheet meets the surface at a fixed offset from the
    /// camera along the track (a rigid rig), taken as the strip's surface points' median, so
    /// a profile is placed even where it showed nothing in the strip or only points off the
    /// surface, which a tilted sheet shifts along the axis. `None` without sight origins or
    /// with too few surface points in the strip.
    fn strip_profiles(
        &self,
        gathered: &[Local],
        (s0, yc, half): (f64, f64, f64),
        on_surface: f64,
    ) -> Option<Vec<Profile>> {
        let sight = self.sight?;
        let mut id_of: HashMap<[u64; 3], usize> = HashMap::new();
        let mut profiles: Vec<Profile> = Vec::new();
        let mut offsets = Vec::new();
        for p in gathered {
            let key = self.profile_key(p.index)?;
            let id = match id_of.get(&key) {
                Some(&id) => id,
                None => {
                    let (camera_s, _, _) = self.frame.to_pipe(&sight[p.index])?;
                    profiles.push(Profile {
                        at: camera_s - s0,
                        surface: 0,
                        off: 0,
                        near: 0,
                    });
                    id_of.insert(key, profiles.len() - 1);
                    profiles.len() - 1
                }
            };
            if (p.y - yc).abs() > half {
                continue;
            }
            let profile = &mut profiles[id];
            if p.v.abs() <= on_surface {
                profile.surface += 1;
                offsets.push(p.x - profile.at);
            } else {
                profile.off += 1;
                if p.v.abs() <= self.cfg.opening_straddle_max_mm {
                    profile.near += 1;
                }
            }
        }
        if offsets.len() < 10 {
            return None;
        }
        let offset = median_mut(&mut offsets);
        for p in &mut profiles {
            p.at += offset;
        }
        Some(profiles)
    }

    /// Whether at least `enough` frames (told apart by camera centre) have points beyond the
    /// threshold `thr` of their cell, on the `sign` side, in `cells`. True without sight
    /// origins: the frames are not known. Only the points within the cells' axial span are
    /// looked at (they are sorted by axial position).
    fn seen_by_frames(
        &self,
        cells: &[usize],
        sign: f64,
        thr: &dyn Fn(usize) -> f64,
        enough: usize,
    ) -> bool {
        if self.sight.is_none() || enough == 0 {
            return true;
        }
        let s = self.surface;
        let cols = s.cols();
        let (lo, hi) = cells
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
                let x = s.axial_mm[i % cols];
                (lo.min(x), hi.max(x))
            });
        let half = 0.5 * s.axial_step_mm;
        let first = self.pts.partition_point(|p| p.s < lo - half);
        let last = self.pts.partition_point(|p| p.s <= hi + half);
        let cells: HashSet<usize> = cells.iter().copied().collect();
        let mut frames: HashSet<[u64; 3]> = HashSet::new();
        for p in &self.pts[first..last.max(first)] {
            let Some(i) = self.cell_of(p.s, p.clock) else {
                continue;
            };
            if cells.contains(&i) && sign * p.dev > thr(i) {
                if let Some(key) = self.profile_key(p.index) {
                    frames.insert(key);
                    if frames.len() >= enough {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// The frame a point came from, by its camera centre (shared by the frame's points).
    fn profile_key(&self, index: usize) -> Option<[u64; 3]> {
        let c = self.sight?[index];
        Some([c.x.to_bits(), c.y.to_bits(), c.z.to_bits()])
    }

    /// An opening's edge around the pipe on the `dir` side, from its surface points `local`
    /// within `half` of `xc` along the axis (`across`: their arc positions), taken along each
    /// profile on its own when the frames are known ([`profile_arc_edge`]), and the median over
    /// the profiles. A strip across the track holds a varying number of profiles along its
    /// length (a yawed track, a tilted sheet that moves a profile along the axis with the
    /// height of the surface it falls on: pipeline-b-defects' B1 has different frames in the
    /// strip on its two sides), so one density for the strip miscounts, and a profile the
    /// strip holds only part of misplaces its own edge (B1 on seed 3: one profile of seven 1.5
    /// mm off); along one profile the points are evenly spaced. A still camera (rotation mode)
    /// gives every point one centre, and the strip is pooled and counted.
    fn across_edge(
        &self,
        local: &[Local],
        across: &[f64],
        (xc, yc, half): (f64, f64, f64),
        coarse: f64,
        dir: f64,
    ) -> Option<(f64, f64)> {
        if self.sight.is_none() {
            return count_edge(across, yc, coarse, dir, self.noise);
        }
        let mut by_profile: HashMap<[u64; 3], Vec<(f64, f64)>> = HashMap::new();
        for p in local.iter().filter(|p| (p.x - xc).abs() <= half) {
            let brightness = self.intensity.map_or(f64::NAN, |v| f64::from(v[p.index]));
            by_profile
                .entry(self.profile_key(p.index)?)
                .or_default()
                .push((p.y, brightness));
        }
        let edges: Vec<(f64, f64)> = by_profile
            .values_mut()
            .filter_map(|ys| profile_arc_edge(ys, yc, dir))
            .collect();
        if edges.is_empty() {
            return count_edge(across, yc, coarse, dir, self.noise);
        }
        let n = edges.len() as f64;
        let mut at: Vec<f64> = edges.iter().map(|e| e.0).collect();
        let edge = median_mut(&mut at);
        let mut own: Vec<f64> = edges.iter().map(|e| e.1).collect();
        let own = median_mut(&mut own);
        // The profiles scatter by where their points fall (robustly: a profile the strip holds
        // only part of is far off); a rig moving straight puts every profile's points at the
        // same places round the pipe, and then they share one quantisation, which no number
        // of profiles averages away.
        let mut off: Vec<f64> = edges.iter().map(|e| (e.0 - edge).abs()).collect();
        let spread = 1.4826 * median_mut(&mut off);
        Some((edge, (spread * spread / n + own * own).sqrt()))
    }

    fn touches_edge(&self, cells: &[usize]) -> bool {
        cells.iter().any(|&i| self.grid.on_edge(i))
    }

    fn outline(&self, s0: f64, c0: f64, radius: f64, bb: [f64; 4]) -> ([f64; 2], [f64; 2]) {
        let deg = |y: f64| (c0 + (y / radius).to_degrees()).rem_euclid(360.0);
        ([s0 + bb[0], s0 + bb[1]], [deg(bb[2]), deg(bb[3])])
    }

    /// The region's highest cell whose neighbourhood agrees: the median over its 5 × 5
    /// neighbourhood (the region's cells with data, at least half of them present) is the
    /// largest. A patch of strays above a steep edge (attachment-a: 6.5 mm over 1–2 mm beside a
    /// 4 mm growth's back edge) would otherwise take the peak fit and centre the extents'
    /// strips on itself; 5 × 5 cells (2.5 mm) outvote such a patch, and still sit within
    /// 5 % of the peak of the smallest reported dent (6 mm at half maximum). The cell returned
    /// is the highest within 1 cell of that one; the highest overall when no cell has enough
    /// neighbours.
    fn peak_cell(&self, cells: &[usize], sign: f64) -> Option<usize> {
        let s = self.surface;
        let (rows, cols) = (s.rows() as isize, s.cols() as isize);
        let reach = peak_reach(cells, s.cols());
        let member: HashSet<usize> = cells.iter().copied().collect();
        let value = |i: usize| sign * s.deviation_mm[i];
        let around = |i: usize, reach: isize| -> Vec<usize> {
            let (r, c) = ((i as isize) / cols, (i as isize) % cols);
            let mut out = Vec::new();
            for dr in -reach..=reach {
                for dc in -reach..=reach {
                    let cc = c + dc;
                    if cc < 0 || cc >= cols {
                        continue;
                    }
                    let j = ((r + dr).rem_euclid(rows) * cols + cc) as usize;
                    if member.contains(&j) && value(j).is_finite() {
                        out.push(j);
                    }
                }
            }
            out
        };
        let needed = ((2 * reach + 1) * (2 * reach + 1) / 2 + 1) as usize;
        let mut best: Option<(f64, usize)> = None;
        for &i in cells {
            let mut v: Vec<f64> = around(i, reach).into_iter().map(value).collect();
            if v.len() < needed {
                continue;
            }
            let m = median_mut(&mut v);
            if best.is_none_or(|(b, _)| m > b) {
                best = Some((m, i));
            }
        }
        let highest = |from: Vec<usize>| {
            from.into_iter()
                .filter(|&i| value(i).is_finite())
                .max_by(|&a, &b| value(a).total_cmp(&value(b)))
        };
        match best {
            Some((_, i)) => highest(around(i, 1)),
            None => highest(cells.to_vec()),
        }
    }

    /// A depression or attachment region (`sign` +1 outward, −1 inward).
    fn measure_bump(&self, cells: &[usize], sign: f64) -> Option<Defect> {
        let s = self.surface;
        let cfg = self.cfg;
        let peak_cell = self.peak_cell(cells, sign)?;
        let p0 = sign * s.deviation_mm[peak_cell];
        let (s0, c0, radius, bb) = self.frame_of(cells, peak_cell);
        let margin = cfg.window_margin_mm.max(cfg.window_margin_peaks * p0);
        let local = self.gather(s0, c0, radius, bb, margin, sign);
        if local.is_empty() {
            return None;
        }

        // Peak: quadratic surface over the points of the top cells.
        let top: HashSet<usize> = cells
            .iter()
            .copied()
            .filter(|&i| sign * s.deviation_mm[i] >= cfg.peak_fit_fraction * p0)
            .collect();
        let top_pts: Vec<(f64, f64, f64)> = local
            .iter()
            .filter(|p| top.contains(&p.cell))
            .map(|p| (p.x, p.y, p.v))
            .collect();
        let (peak, mut xc, mut yc, peak_sigma) = match peak_fit(&top_pts) {
            Some(f) if f.value > 0.5 * p0 && f.value < 1.5 * p0 => (f.value, f.x, f.y, f.sigma),
            _ => {
                let mut v: Vec<f64> = top_pts.iter().map(|p| p.2).collect();
                let n = v.len().max(1) as f64;
                let m = median_mut(&mut v);
                let m = if m.is_finite() { m } else { p0 };
                (m, 0.0, 0.0, 1.2533 * self.noise / n.sqrt())
            }
        };
        if peak.is_nan() || peak <= 0.0 {
            return None;
        }
        let mut edges = [(); 4].map(|_| Edge {
            pos: 0.0,
            sigma: 0.0,
            found: false,
            hidden: None,
            wall_seen: None,
        });
        // Passes 1–2 place the extents (the second on strips centred by the first); then the
        // peak is refitted on the central part of the half-maximum footprint, where a smooth
        // cap is close to quadratic and a flat top is flat (the first fit, over everything
        // above 80 % of the peak cell, overshoots a flat top with a steep rim by ~3 %), and
        // pass 3 redoes the extents at the refitted half maximum.
        let (mut peak, mut peak_sigma) = (peak, peak_sigma);
        // A growth's top scatters more than the pipe round it (0.10 mm per point against
        // 0.03 mm on B3 and A4: range, incidence); what is "under the plateau" is judged by the
        // top's own scatter once the core refit has measured it.
        let mut plateau_noise = self.noise;
        for pass in 0..3 {
            if pass == 2 {
                let (ax, ay) = (
                    cfg.peak_core_fraction * 0.5 * (edges[1].pos - edges[0].pos),
                    cfg.peak_core_fraction * 0.5 * (edges[3].pos - edges[2].pos),
                );
                let core: Vec<(f64, f64, f64)> = local
                    .iter()
                    .filter(|p| {
                        ax > 0.0
                            && ay > 0.0
                            && ((p.x - xc) / ax).powi(2) + ((p.y - yc) / ay).powi(2) <= 1.0
                    })
                    .map(|p| (p.x, p.y, p.v))
                    .collect();
                let refit = QuadFit::of(&core).and_then(|f| Some((f.at(xc, yc)?, f)));
                if let Some(((v, sd), fit)) = refit {
                    if v > 0.7 * peak && v < 1.3 * peak {
                        peak = v;
                        peak_sigma = sd;
                        plateau_noise = plateau_noise.max(fit.scatter(&core));
                    }
                }
            }
            let half = 0.5 * peak;
            let along_pts: Vec<Local> = local
                .iter()
                .filter(|p| (p.y - yc).abs() <= cfg.strip_half_mm)
                .copied()
                .collect();
            let across_pts: Vec<Local> = local
                .iter()
                .filter(|p| (p.x - xc).abs() <= cfg.strip_half_mm)
                .copied()
                .collect();
            let along: Vec<(f64, f64)> = along_pts.iter().map(|p| (p.x, p.v)).collect();
            let across: Vec<(f64, f64)> = across_pts.iter().map(|p| (p.y, p.v)).collect();
            // Only along the axis does a crossing run across the profiles, where the sheet's
            // thickness straddles a rim; around the pipe each profile is continuous.
            let axial_rim = self.axial_rim(&along, sign, plateau_noise);
            let arc_rim = Rim {
                straddle_trim_mm: 0.0,
                ..axial_rim
            };
            edges = [
                half_max_edge(&along, xc, -1.0, half, peak, &axial_rim, cfg),
                half_max_edge(&along, xc, 1.0, half, peak, &axial_rim, cfg),
                half_max_edge(&across, yc, -1.0, half, peak, &arc_rim, cfg),
                half_max_edge(&across, yc, 1.0, half, peak, &arc_rim, cfg),
            ];
            let local_frame = (s0, c0, radius);
            // The higher side's noise: a growth's top, or the surface round a dent.
            let level_noise = if sign > 0.0 {
                plateau_noise
            } else {
                self.noise
            };
            let levels = (half, peak, sign, level_noise);
            let [e0, e1, e2, e3] = edges;
            // A defect's walls are taken alike: none wider than the narrowest room any of its
            // crossings leaves, and as wide as the narrowest seen one or half the narrowest
            // hidden gap. A pair with a crossing not found keeps its own gaps' middles. The
            // axial pair is bounded by its own rooms only: along the axis the sheet's thickness
            // straddles a rim, so a point read on an axial wall lies further from its crossing
            // than on the sharp wall a profile shows round the pipe. Bounded by a 0.63 mm room
            // at T2's foot round the pipe (attachment-a, seed 2, once that flank's dim stripe
            // was found), T2's +axial crossing was re-placed 0.97 mm inside.
            let rooms = [
                self.wall_room(&e0, -1.0, &along_pts, true, (peak, plateau_noise)),
                self.wall_room(&e1, 1.0, &along_pts, true, (peak, plateau_noise)),
                self.wall_room(&e2, -1.0, &across_pts, false, (peak, plateau_noise)),
                self.wall_room(&e3, 1.0, &across_pts, false, (peak, plateau_noise)),
            ];
            let wall = |of: &[Option<WallRoom>]| {
                let found = of.iter().flatten();
                let bound = found.clone().map(|r| r.width).reduce(f64::min)?;
                let expected = found.map(WallRoom::expected_wall).reduce(f64::min)?;
                Some(Wall { bound, expected })
            };
            let pair_wall =
                |a: usize, of: &[Option<WallRoom>]| rooms[a].and(rooms[a + 1]).and(wall(of));
            let [e0, e1] = self.place_hidden_pair(
                [e0, e1],
                &along_pts,
                true,
                levels,
                local_frame,
                pair_wall(0, &rooms[..2]),
            );
            let [e2, e3] = self.place_hidden_pair(
                [e2, e3],
                &across_pts,
                false,
                levels,
                local_frame,
                pair_wall(2, &rooms),
            );
            edges = [e0, e1, e2, e3];
            xc = 0.5 * (edges[0].pos + edges[1].pos);
            yc = 0.5 * (edges[2].pos + edges[3].pos);
        }
        let seen_outline =
            self.outline_crossings(&local, &edges, (xc, yc), peak, sign, plateau_noise);
        if let Some(outline) = Outline::fit(&seen_outline) {
            for (edge, dir) in edges[..2].iter_mut().zip([-1.0, 1.0]) {
                let Some(g) = edge.hidden else {
                    continue;
                };
                if !seen_outline.iter().any(|c| c.dir == dir) {
                    continue;
                }
                let (at, outline_sigma) =
                    outline.centre_crossing(dir, cfg.outline_crossing_sigma_mm);
                let gap_var = (g.low - g.high).powi(2) / 12.0;
                let outline_var = outline_sigma.powi(2);
                let share = gap_var / (gap_var + outline_var);
                edge.pos = ((1.0 - share) * edge.pos + share * at)
                    .clamp(g.high.min(g.low), g.high.max(g.low));
                edge.sigma = (gap_var * outline_var / (gap_var + outline_var)).sqrt();
            }
            xc = 0.5 * (edges[0].pos + edges[1].pos);
        }
        let all_found = edges.iter().all(|e| e.found);
        let cut_off = self.touches_edge(cells) || !all_found;
        let length = edges[1].pos - edges[0].pos;
        let width = edges[3].pos - edges[2].pos;
        if !(length > 0.0 && width > 0.0) {
            return None;
        }
        let sl = edges[0].sigma.hypot(edges[1].sigma);
        let sw = edges[2].sigma.hypot(edges[3].sigma);
        let (outline_axial_mm, outline_clock_deg) = self.outline(s0, c0, radius, bb);
        let od = 2.0 * radius;
        let deep = sign < 0.0 && peak >= cfg.leak_depth_fraction * radius;
        let kind = if deep {
            DefectKind::Leakage
        } else if sign > 0.0 {
            DefectKind::Attachment
        } else {
            DefectKind::Depression
        };
        Some(Defect {
            id: String::new(),
            kind,
            axial_mm: s0 + xc,
            clock_deg: (c0 + (yc / radius).to_degrees()).rem_euclid(360.0),
            length_mm: length,
            width_mm: width,
            depth_mm: (kind == DefectKind::Depression).then_some(peak),
            height_mm: (kind == DefectKind::Attachment).then_some(peak),
            depth_pct_od: (kind == DefectKind::Depression).then_some(100.0 * peak / od),
            uncertainty_mm: DefectUncertainty {
                axial: 0.5 * sl,
                length: sl,
                width: sw,
                depth_or_height: if deep { 0.0 } else { peak_sigma },
            },
            cut_off,
            points: local.len(),
            outline_axial_mm,
            outline_clock_deg,
        })
    }

    /// How a strip of (axial position, value) samples along the axis brackets its crossings:
    /// along the axis the sheet's thickness straddles a rim, so the trim counts in the strip's
    /// own profile spacings.
    fn axial_rim(&self, along: &[(f64, f64)], sign: f64, plateau_noise: f64) -> Rim {
        Rim {
            raised: sign > 0.0,
            noise: self.noise,
            plateau_noise,
            straddle_trim_mm: self.cfg.straddle_trim_spacings * profile_spacing(along),
            wall_point_sigmas: self.cfg.wall_point_sigmas,
        }
    }

    /// The axial half-maximum crossings seen (not hidden in a gap) on strips parallel to the
    /// centre strip through (`xc`, `yc`), spaced a strip apart out to
    /// `DefectConfig::outline_max_offset` of the half-width the clock crossings of `edges` give.
    /// Empty unless one of the centre strip's axial crossings is hidden.
    fn outline_crossings(
        &self,
        local: &[Local],
        edges: &[Edge; 4],
        (xc, yc): (f64, f64),
        peak: f64,
        sign: f64,
        plateau_noise: f64,
    ) -> Vec<OutlineCrossing> {
        let cfg = self.cfg;
        let half_width = 0.5 * (edges[3].pos - edges[2].pos);
        if cfg.outline_max_offset <= 0.0
            || half_width.is_nan()
            || half_width <= 0.0
            || edges[..2].iter().all(|e| e.hidden.is_none())
        {
            return Vec::new();
        }
        let step = 2.0 * cfg.strip_half_mm;
        let reach = (cfg.outline_max_offset * half_width / step).floor() as i64;
        let mut seen = Vec::new();
        for j in -reach..=reach {
            let y = yc + j as f64 * step;
            let along: Vec<(f64, f64)> = local
                .iter()
                .filter(|p| (p.y - y).abs() <= cfg.strip_half_mm)
                .map(|p| (p.x, p.v))
                .collect();
            let rim = self.axial_rim(&along, sign, plateau_noise);
            for dir in [-1.0, 1.0] {
                let e = half_max_edge(&along, xc, dir, 0.5 * peak, peak, &rim, cfg);
                if e.found && e.hidden.is_none() && e.wall_seen.is_none() {
                    seen.push(OutlineCrossing {
                        offset: (y - yc) / half_width,
                        dir,
                        x: e.pos,
                    });
                }
            }
        }
        seen
    }

    fn hole_is_opening(&self, cells: &[usize]) -> bool {
        let s = self.surface;
        let (_, _, _, bb) = self.frame_of(cells, cells[0]);
        let arc_step = s.clock_step_deg.to_radians() * s.section_radius_mm;
        let area = cells.len() as f64 * s.axial_step_mm * arc_step;
        area >= self.cfg.min_hole_area_mm2
            && bb[1] - bb[0] >= self.cfg.min_hole_extent_mm
            && bb[3] - bb[2] >= self.cfg.min_hole_extent_mm
            && has_solid_core(cells, s.rows(), s.cols())
    }

    /// An enclosed gap in the data: the opening's extent at the outer surface.
    fn measure_opening(&self, cells: &[usize]) -> Option<Defect> {
        let s = self.surface;
        let cfg = self.cfg;
        let cols = s.cols();
        // Reference: the cell nearest the gap's centroid (cells are whole, so its centre row
        // and column are good to half a cell; the edges below are placed from the points).
        let (_, _, _, bb0) = self.frame_of(cells, cells[0]);
        let reference = {
            let (s0, c0, radius) = (
                s.axial_mm[cells[0] % cols],
                s.clock_deg[cells[0] / cols],
                s.nominal_radius_mm[cells[0] % cols],
            );
            let xm = s0 + 0.5 * (bb0[0] + bb0[1]);
            let cm = c0 + (0.5 * (bb0[2] + bb0[3]) / radius).to_degrees();
            self.cell_of(xm, cm).unwrap_or(cells[0])
        };
        let (s0, c0, radius, bb) = self.frame_of(cells, reference);
        let margin = cfg.window_margin_mm + 3.0;
        // Surface points only: the bore of the hole and anything seen through it would count
        // as surface and pull the edges inward.
        let on_surface = (5.0 * self.noise).max(cfg.threshold_floor_mm);
        let gathered = self.gather(s0, c0, radius, bb, margin, -1.0);
        let local: Vec<Local> = gathered
            .iter()
            .filter(|p| p.v.abs() <= on_surface)
            .copied()
            .collect();
        let strip = cfg
            .strip_half_mm
            .max(0.5 * s.clock_step_deg.to_radians() * radius);
        let (mut xc, mut yc) = (0.5 * (bb[0] + bb[1]), 0.5 * (bb[2] + bb[3]));
        let mut edges = [(0.0, 0.0); 4];
        for _ in 0..2 {
            let along: Vec<f64> = local
                .iter()
                .filter(|p| (p.y - yc).abs() <= strip)
                .map(|p| p.x)
                .collect();
            // Pooled, a wider strip holds more profiles' worth of varying membership; only
            // counted per profile is it worth widening.
            let across_half = if self.sight.is_some() {
                cfg.opening_across_half_mm.max(s.axial_step_mm)
            } else {
                strip.max(s.axial_step_mm)
            };
            let across: Vec<f64> = local
                .iter()
                .filter(|p| (p.x - xc).abs() <= across_half)
                .map(|p| p.y)
                .collect();
            // A lost profile's share is given back to the surface.
            let profiles = self.strip_profiles(&gathered, (s0, yc, strip), on_surface);
            let axial_edge = |coarse: f64, dir: f64| {
                let counted = count_edge(&along, xc, coarse, dir, self.noise);
                match profiles.as_deref() {
                    Some(p) => straddle_zone_edge(p, xc, dir).or(counted),
                    None => counted,
                }
            };
            edges = [
                axial_edge(bb[0], -1.0)?,
                axial_edge(bb[1], 1.0)?,
                self.across_edge(&local, &across, (xc, yc, across_half), bb[2], -1.0)?,
                self.across_edge(&local, &across, (xc, yc, across_half), bb[3], 1.0)?,
            ];
            xc = 0.5 * (edges[0].0 + edges[1].0);
            yc = 0.5 * (edges[2].0 + edges[3].0);
        }
        let length = edges[1].0 - edges[0].0;
        let width = edges[3].0 - edges[2].0;
        if !(length > 0.0 && width > 0.0) {
            return None;
        }
        let sl = edges[0].1.hypot(edges[1].1);
        let sw = edges[2].1.hypot(edges[3].1);
        let (outline_axial_mm, outline_clock_deg) = self.outline(s0, c0, radius, bb);
        Some(Defect {
            id: String::new(),
            kind: DefectKind::Leakage,
            axial_mm: s0 + xc,
            clock_deg: (c0 + (yc / radius).to_degrees()).rem_euclid(360.0),
            length_mm: length,
            width_mm: width,
            depth_mm: None,
            height_mm: None,
            depth_pct_od: None,
            uncertainty_mm: DefectUncertainty {
                axial: 0.5 * sl,
                length: sl,
                width: sw,
                depth_or_height: 0.0,
            },
            cut_off: false,
            points: local.len(),
            outline_axial_mm,
            outline_clock_deg,
        })
    }
}

/// An axial half-maximum crossing seen on a strip parallel to the centre one.
#[derive(Debug, Clone, Copy)]
struct OutlineCrossing {
    /// The strip's offset round the pipe from the centre strip, in half-widths.
    offset: f64,
    /// The side: −1 toward lower axial positions, +1 toward higher.
    dir: f64,
    /// Local axial position, mm.
    x: f64,
}

/// A defect's half-maximum outline along the axis,
/// x = centre + dir · (half_length · √(1 − u²) + tilt · u),
/// u the offset round the pipe in half-widths: an elliptic footprint (the shape
/// of a smooth dent or growth, and of the simulator's), and a tilt of the surface round the
/// defect, which makes the defect read deeper on one side of its centre strip and so moves
/// every crossing there outward and every one on the other side inward. The tilt vanishes on
/// the centre strip, so it absorbs that trend without moving the centre's crossings.
#[derive(Debug, Clone, Copy)]
struct Outline {
    coef: Vector3<f64>,
    /// Covariance of `coef` (residual variance, floored at (0.05 mm)², times (AᵀA)⁻¹).
    cov: Matrix3<f64>,
    /// One crossing's scatter about the fit (the residual variance's root).
    scatter: f64,
}

impl Outline {
    /// Least squares over the crossings; `None` with fewer than five or a singular system.
    fn fit(seen: &[OutlineCrossing]) -> Option<Outline> {
        if seen.len() < 5 {
            return None;
        }
        let row = |c: &OutlineCrossing| {
            let u = c.offset;
            Vector3::new(1.0, c.dir * (1.0 - u * u).max(0.0).sqrt(), c.dir * u)
        };
        let mut normal = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        for c in seen {
            let g = row(c);
            normal += g * g.transpose();
            rhs += c.x * g;
        }
        let inv = normal.try_inverse()?;
        let coef = inv * rhs;
        let residual = seen
            .iter()
            .map(|c| (c.x - row(c).dot(&coef)).powi(2))
            .sum::<f64>()
            / (seen.len() - 3) as f64;
        let residual = residual.max(0.05 * 0.05);
        Some(Outline {
            coef,
            cov: residual * inv,
            scatter: residual.sqrt(),
        })
    }

    /// The outline's crossing on the centre strip on the `dir` side, with its sigma: the fit's,
    /// but no less than one crossing's scatter nor `floor`, as the crossings of one side err
    /// together.
    fn centre_crossing(&self, dir: f64, floor: f64) -> (f64, f64) {
        let g = Vector3::new(1.0, dir, 0.0);
        let fitted = (g.transpose() * self.cov * g)[(0, 0)].sqrt();
        (g.dot(&self.coef), fitted.max(self.scatter).max(floor))
    }
}

struct PeakFit {
    value: f64,
    x: f64,
    y: f64,
    sigma: f64,
}

/// How many cells either way the peak cell's neighbourhood reaches: an eighth of the region's
/// narrower extent, at least 2 (5 × 5). A patch of strays above a growth's top covered 20 of
/// the 25 cells of a fixed 5 × 5 neighbourhood and took the peak (T2 of attachment-a, cast:
/// +62 % on four noise seeds of eight); the peak is the region's, sought at its own scale.
/// Extents are counted as the rows and columns the region occupies, so that one straddling
/// clock 0 (where the rows wrap) is not taken as reaching round the whole pipe.
fn peak_reach(cells: &[usize], cols: usize) -> isize {
    let rows: HashSet<usize> = cells.iter().map(|&i| i / cols).collect();
    let columns: HashSet<usize> = cells.iter().map(|&i| i % cols).collect();
    (rows.len().min(columns.len()) as isize / 8).max(2)
}

fn quad_basis(x: f64, y: f64) -> SVector<f64, 6> {
    SVector::<f64, 6>::from([1.0, x, y, x * x, x * y, y * y])
}

/// A least-squares quadratic surface v = c₀ + c₁x + c₂y + c₃x² + c₄xy + c₅y².
struct QuadFit {
    coef: SVector<f64, 6>,
    /// Inverse of the normal matrix.
    inv: SMatrix<f64, 6, 6>,
    residual_var: f64,
}

impl QuadFit {
    /// `None` below 12 points or when singular.
    fn of(pts: &[(f64, f64, f64)]) -> Option<QuadFit> {
        if pts.len() < 12 {
            return None;
        }
        let mut n = SMatrix::<f64, 6, 6>::zeros();
        let mut b = SVector::<f64, 6>::zeros();
        for &(x, y, v) in pts {
            let f = quad_basis(x, y);
            n += f * f.transpose();
            b += f * v;
        }
        let inv = n.try_inverse()?;
        let coef = inv * b;
        let ss: f64 = pts
            .iter()
            .map(|&(px, py, v)| (v - coef.dot(&quad_basis(px, py))).powi(2))
            .sum();
        Some(QuadFit {
            coef,
            inv,
            residual_var: ss / (pts.len() - 6) as f64,
        })
    }

    /// Value and its one sigma at (x, y).
    fn at(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let f = quad_basis(x, y);
        let value = self.coef.dot(&f);
        let sigma = (self.residual_var * (f.transpose() * self.inv * f)[(0, 0)])
            .max(0.0)
            .sqrt();
        value.is_finite().then_some((value, sigma))
    }

    /// The points' robust scatter about the surface (1.4826 · MAD of the residuals).
    fn scatter(&self, pts: &[(f64, f64, f64)]) -> f64 {
        let mut residuals: Vec<f64> = pts
            .iter()
            .map(|&(x, y, v)| (v - self.coef.dot(&quad_basis(x, y))).abs())
            .collect();
        1.4826 * median_mut(&mut residuals)
    }
}

/// Vertex of the quadratic surface fitted to the points, with the one-sigma uncertainty of
/// its value. `None` when there are too few points, the surface is not a cap (no maximum), or
/// the vertex lies outside the points.
fn peak_fit(pts: &[(f64, f64, f64)]) -> Option<PeakFit> {
    let fit = QuadFit::of(pts)?;
    let c = &fit.coef;
    let (hxx, hxy, hyy) = (2.0 * c[3], c[4], 2.0 * c[5]);
    let det = hxx * hyy - hxy * hxy;
    if !(hxx < 0.0 && det > 0.0) {
        return None;
    }
    // Gradient zero: H · (x, y) = −(c₁, c₂).
    let x = (-c[1] * hyy + c[2] * hxy) / det;
    let y = (-c[2] * hxx + c[1] * hxy) / det;
    let (xmin, xmax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.0), a.1.max(p.0))
    });
    let (ymin, ymax) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.1), a.1.max(p.1))
    });
    if x < xmin || x > xmax || y < ymin || y > ymax {
        return None;
    }
    let (value, sigma) = fit.at(x, y)?;
    Some(PeakFit { value, x, y, sigma })
}

/// The crossing of `half` on the `dir` side of `centre` of samples (position, value) whose
/// value falls from the peak. A coarse position from the samples near half maximum, then a
/// line fit of value against position over the samples within that position range.
fn half_max_edge(
    samples: &[(f64, f64)],
    centre: f64,
    dir: f64,
    half: f64,
    peak: f64,
    rim: &Rim,
    cfg: &DefectConfig,
) -> Edge {
    let side: Vec<(f64, f64)> = samples
        .iter()
        .copied()
        .filter(|(c, _)| dir * (c - centre) > 0.0)
        .collect();
    let band = cfg.edge_band_fraction * peak;
    let mut rough: Vec<f64> = side
        .iter()
        .filter(|(_, v)| (v - half).abs() <= band)
        .map(|(c, _)| *c)
        .collect();
    // What is seen: the outermost sample above half maximum.
    let outermost = side
        .iter()
        .filter(|(_, v)| *v >= half)
        .map(|(c, _)| *c)
        .fold(centre, |a, c| if dir * (c - a) > 0.0 { c } else { a });
    let not_found = Edge {
        pos: outermost,
        sigma: 0.0,
        found: false,
        hidden: None,
        wall_seen: None,
    };
    if rough.len() < 3 {
        return hidden_crossing(&side, dir, half, peak, outermost, rim).unwrap_or(not_found);
    }
    rough.sort_unstable_by(f64::total_cmp);
    let q = |f: f64| rough[((rough.len() - 1) as f64 * f).round() as usize];
    let mut e = q(0.5);
    let w = (0.5 * (q(0.9) - q(0.1))).clamp(0.3, 3.0);
    let mut sigma = f64::NAN;
    let mut fitted = false;
    for _ in 0..3 {
        let sel: Vec<(f64, f64)> = side
            .iter()
            .copied()
            .filter(|(c, _)| (c - e).abs() <= w)
            .collect();
        let Some((alpha, beta, res_var, sxx, n)) = line_fit(&sel, e) else {
            break;
        };
        // The value must fall away from the centre.
        if (dir * beta).is_nan() || dir * beta >= 0.0 {
            break;
        }
        let dx = (half - alpha) / beta;
        if !dx.is_finite() {
            break;
        }
        e += dx.clamp(-w, w);
        sigma = (res_var / (beta * beta) * (1.0 / n + dx * dx / sxx)).sqrt();
        fitted = true;
        if dx.abs() < 1e-3 {
            break;
        }
    }
    if !fitted {
        return hidden_crossing(&side, dir, half, peak, outermost, rim).unwrap_or(not_found);
    }
    // Data must continue beyond the crossing for it to be the defect's edge and not where the
    // seen surface ends.
    let beyond = side
        .iter()
        .any(|(c, v)| dir * (c - e) > w.min(1.0) && *v < half);
    Edge {
        pos: e,
        sigma,
        found: beyond,
        hidden: None,
        wall_seen: None,
    }
}

/// Which side of a defect's rim stands higher, and the per-point noise: what tells a point on
/// a hidden rim's wall from one on its plateaus.
struct Rim {
    /// The defect side is the higher one (an attachment); for a depression the surrounding
    /// surface is.
    raised: bool,
    /// Per-point noise of the surface round the defect.
    noise: f64,
    /// Per-point noise of a growth's top (at least `noise`).
    plateau_noise: f64,
    /// Points this close to a straddled gap's ends do not bracket it (0: keep them all).
    straddle_trim_mm: f64,
    /// A growth's top point this many `plateau_noise` under the peak lies on its wall.
    wall_point_sigmas: f64,
}

/// The spacing of the profiles along a strip of (axial position, value) samples: each profile
/// leaves a cluster of points across the strip, so the consecutive position differences are
/// small within a cluster and about one spacing between them. The mean difference (span over
/// count) falls between the two; the median of the differences above it is the spacing less a
/// cluster's own spread along the axis (0.22–0.28 mm for the simulated runs' 0.3 mm), not
/// moved by the few gaps. 0 when there are too few points.
fn profile_spacing(samples: &[(f64, f64)]) -> f64 {
    let mut c: Vec<f64> = samples.iter().map(|p| p.0).collect();
    if c.len() < 3 {
        return 0.0;
    }
    c.sort_unstable_by(f64::total_cmp);
    let mean = (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64;
    let mut between: Vec<f64> = c
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&d| d > mean)
        .collect();
    if between.is_empty() {
        return 0.0;
    }
    let m = median_mut(&mut between);
    if m.is_finite() {
        m
    } else {
        0.0
    }
}

/// A crossing of half maximum that no point shows: a steep rim hidden from the camera or in
/// the laser's shadow leaves a gap between the last point above half maximum (`outermost`)
/// and the first below it beyond. The crossing lies somewhere in the gap; with nothing seen
/// there its middle is taken, with the uniform distribution's sigma (exact when the gap is
/// the rim itself and the rim is symmetric, like the cosine rim; short by half the hidden
/// floor or foot when the rim's shadow reaches beyond the rim; the gap is returned with the
/// edge so that `Ctx::place_hidden_pair` can re-place it from the lines of sight). When the higher side's
/// bracketing point lies on the wall itself (its value clearly between the plateau and half
/// maximum: the sheet straddled the edge), the wall was seen there and the crossing is
/// interpolated; along the axis the points within `Rim::straddle_trim_mm` of the gap's ends
/// are dropped first (lit by the sheet's tail, they read far off in depth) and the crossing is
/// re-placed from the next points in: interpolated when the higher one still lies on the wall,
/// the middle of the wider gap otherwise. `None` when no point below half maximum lies beyond
/// (the seen surface ends there).
fn hidden_crossing(
    side: &[(f64, f64)],
    dir: f64,
    half: f64,
    peak: f64,
    outermost: f64,
    rim: &Rim,
) -> Option<Edge> {
    let inner = side
        .iter()
        .filter(|(c, v)| *c == outermost && *v >= half)
        .map(|(_, v)| *v)
        .next()?;
    let (next, next_v) = side
        .iter()
        .filter(|(c, v)| dir * (c - outermost) > 0.0 && *v < half)
        .min_by(|a, b| (dir * (a.0 - outermost)).total_cmp(&(dir * (b.0 - outermost))))
        .copied()?;
    let clear = 3.0 * rim.noise;
    let on_wall = |inner: f64, next_v: f64| {
        inner > next_v
            && if rim.raised {
                inner < peak - rim.wall_point_sigmas * rim.plateau_noise
            } else {
                next_v > clear
            }
    };
    // Dents only: on the growths (A4, B3, T2, T3) the trim moved already good edges
    // 0.1–0.17 mm inward, their wall point being a real one on the convex rim.
    let straddled = rim.straddle_trim_mm > 0.0 && !rim.raised && on_wall(inner, next_v);
    let (outermost, inner, next, next_v) = if straddled {
        let trim = rim.straddle_trim_mm;
        let above = side
            .iter()
            .filter(|(c, v)| *v >= half && dir * (outermost - c) >= trim)
            .max_by(|a, b| (dir * a.0).total_cmp(&(dir * b.0)));
        let below = side
            .iter()
            .filter(|(c, v)| *v < half && dir * (c - next) >= trim)
            .min_by(|a, b| (dir * a.0).total_cmp(&(dir * b.0)));
        match (above, below) {
            (Some(a), Some(b)) => (a.0, a.1, b.0, b.1),
            _ => (outermost, inner, next, next_v),
        }
    } else {
        (outermost, inner, next, next_v)
    };
    let gap = (next - outermost).abs();
    let (pos, hidden, wall_seen) = if on_wall(inner, next_v) {
        (
            outermost + (inner - half) / (inner - next_v) * (next - outermost),
            None,
            rim.raised.then_some((
                HiddenGap {
                    high: outermost,
                    low: next,
                    foot_seen: false,
                },
                inner,
            )),
        )
    } else {
        let (high, low) = if rim.raised {
            (outermost, next)
        } else {
            (next, outermost)
        };
        (
            0.5 * (outermost + next),
            Some(HiddenGap {
                high,
                low,
                foot_seen: rim.raised && next_v > clear,
            }),
            None,
        )
    };
    Some(Edge {
        pos,
        sigma: gap / 12f64.sqrt(),
        found: true,
        hidden,
        wall_seen,
    })
}

/// Least squares v = α + β (c − c₀): (α, β, residual variance, Σ(c − c̄)², n).
fn line_fit(pts: &[(f64, f64)], c0: f64) -> Option<(f64, f64, f64, f64, f64)> {
    let n = pts.len();
    if n < 5 {
        return None;
    }
    let nf = n as f64;
    let mx = pts.iter().map(|p| p.0 - c0).sum::<f64>() / nf;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / nf;
    let sxx: f64 = pts.iter().map(|p| (p.0 - c0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - c0 - mx) * (p.1 - my)).sum();
    if sxx.is_nan() || sxx <= 1e-12 {
        return None;
    }
    let beta = sxy / sxx;
    let alpha = my - beta * mx;
    let res: f64 = pts
        .iter()
        .map(|p| (p.1 - alpha - beta * (p.0 - c0)).powi(2))
        .sum();
    Some((alpha, beta, res / (nf - 2.0), sxx, nf))
}

/// A profile (frame) crossing an opening's axial strip: where its sheet meets the surface
/// (local axial mm) and its points in the strip on the surface and off it.
#[derive(Debug, Clone, Copy)]
struct Profile {
    at: f64,
    surface: usize,
    off: usize,
    /// Of `off`, the points within `DefectConfig::opening_straddle_max_mm` of the surface.
    near: usize,
}

/// An opening's axial edge on the `dir` side of `centre` from the profiles crossing its strip.
/// The laser sheet is about a profile spacing thick along the axis, so the profiles near the
/// edge straddle it: part of the sheet lights the surface and part falls into the hole, and
/// the stripe's centre in the image, pulled by the light it lost, reads off the surface (on
/// the rendered leakage-a, L1's two profiles nearest each axial edge read 0.3 and 0.9–1.4 mm
/// off, whichever side of the edge their centre lay, 0.2–0.3 mm before it to 0.1 after; or
/// the straddling profile is lost altogether, two peaks in a column being taken for a
/// reflection). Counting surface points takes those profiles for hole and puts the edge a
/// spacing or two outward, by how the edge falls between profiles (L1's length +0.16 to
/// +0.73 mm over three noise seeds). The straddled profiles lie on both sides of the edge: it
/// is taken midway between the hole's outermost profile (coming out from the centre, the last
/// one with fewer than half a surface profile's points on or within `opening_straddle_max_mm`
/// of the surface: empty, the bore and what lies behind it seen through the hole, or a scrap
/// of the sheet on the cut face) and the first profile beyond it whose points all lie on the
/// surface. Returns (edge, one sigma: the zone as a uniform spread); `None`
/// without such a pair within the strip.
fn straddle_zone_edge(profiles: &[Profile], centre: f64, dir: f64) -> Option<(f64, f64)> {
    let mut side: Vec<&Profile> = profiles
        .iter()
        .filter(|p| dir * (p.at - centre) > 0.0)
        .collect();
    side.sort_unstable_by(|a, b| (dir * a.at).total_cmp(&(dir * b.at)));
    let on_surface = |p: &Profile| p.surface > 0 && p.off == 0;
    // A profile on the surface holds this many points across the strip; one with fewer than
    // half of them on or near the surface fell mostly into the hole (a scrap of its sheet on
    // the cut face or the rim).
    let mut full: Vec<f64> = side
        .iter()
        .filter(|p| on_surface(p))
        .map(|p| p.surface as f64)
        .collect();
    let full = median_mut(&mut full);
    if !full.is_finite() {
        return None;
    }
    let in_hole = |p: &Profile| ((p.surface + p.near) as f64) < 0.5 * full;
    let zone_start = side.iter().position(|p| !in_hole(p))?;
    let hole_end = side.get(zone_start.checked_sub(1)?)?;
    let surface = side[zone_start..].iter().find(|p| on_surface(p))?;
    let edge = 0.5 * (hole_end.at + surface.at);
    Some((edge, (surface.at - hole_end.at).abs() / 12f64.sqrt()))
}

/// An opening's edge round the pipe on the `dir` side of `centre`, along one profile whose
/// surface points are (arc position, stripe brightness or NaN) (reordered). The profile's
/// points are evenly spaced along the stripe (one per camera column), so the edge lies within
/// a spacing of the innermost surface point. The column at the edge is lit over the part of
/// its footprint on the surface, and the optics blur the step over a column or two: from the
/// hole's dark column to the surface's plateau (the median brightness of the points past the
/// first two) the brightness rises, and the edge is where it crosses half the plateau, taken
/// linear between the hole's column (dark: no point) and the first, or between the first and
/// the second when the first is lit below half (B1 on the rendered pipeline-b-defects: 0.44
/// to 0.61 of the plateau at the first column, 0.84 to 0.89 at the second). Without
/// brightness, or with a first column lit to the plateau, that is the middle between the
/// hole's column and the first. One sigma: the spacing as a uniform spread. An innermost
/// point not followed by the profile's spacing is a stray and is passed over. `None` with
/// fewer than `MIN_RUN` points on that side.
fn profile_arc_edge(pts: &mut [(f64, f64)], centre: f64, dir: f64) -> Option<(f64, f64)> {
    const MIN_RUN: usize = 6;
    const STRAYS: usize = 2;
    pts.sort_unstable_by(|a, b| (dir * a.0).total_cmp(&(dir * b.0)));
    let first_out = pts.partition_point(|p| dir * (p.0 - centre) <= 0.0);
    let side = &pts[first_out..];
    for skip in 0..=STRAYS {
        let run = side.get(skip..)?;
        if run.len() < MIN_RUN {
            return None;
        }
        let mut gaps: Vec<f64> = run[..MIN_RUN]
            .windows(2)
            .map(|w| dir * (w[1].0 - w[0].0))
            .collect();
        let spacing = median_mut(&mut gaps);
        if spacing.is_nan() || spacing <= 0.0 {
            return None;
        }
        if dir * (run[1].0 - run[0].0) > 1.5 * spacing {
            continue;
        }
        let mut plateau: Vec<f64> = run[2..].iter().take(MIN_RUN).map(|p| p.1).collect();
        let plateau = median_mut(&mut plateau);
        let lit = |p: &(f64, f64)| {
            let f = p.1 / plateau;
            if f.is_finite() && f > 0.0 {
                f.min(1.0)
            } else {
                1.0
            }
        };
        let (f1, f2) = (lit(&run[0]), lit(&run[1]));
        // Distance outward from the first point to half the plateau.
        let beyond_first = if f1 >= 0.5 {
            -(1.0 - 0.5 / f1) * spacing
        } else if f2 > f1 {
            ((0.5 - f1) / (f2 - f1)).min(1.0) * spacing
        } else {
            0.0
        };
        return Some((run[0].0 + dir * beyond_first, spacing / 12f64.sqrt()));
    }
    None
}

/// An opening's edge on the `dir` side of its centre by counting: `coarse` is the gap's
/// cell-level edge; the reference sits on the surface beyond it, the plateau density is taken
/// beyond that, and the edge is the reference moved toward the centre by the count of points
/// between the reference and the centre over the density. Returns (edge, one sigma).
fn count_edge(
    coords: &[f64],
    centre: f64,
    coarse: f64,
    dir: f64,
    noise: f64,
) -> Option<(f64, f64)> {
    // Beyond the noise blur and the cell quantisation of the coarse edge.
    let gap = 1.5 + 3.0 * noise;
    let span = 3.0;
    let reference = coarse + dir * gap;
    let far = reference + dir * span;
    let (a, b) = (reference.min(far), reference.max(far));
    let plateau = coords.iter().filter(|&&c| c >= a && c < b).count();
    if plateau < 5 {
        return None;
    }
    let rho = plateau as f64 / span;
    let (c0, c1) = (reference.min(centre), reference.max(centre));
    let inside = coords.iter().filter(|&&c| c >= c0 && c < c1).count();
    let edge = reference - dir * inside as f64 / rho;
    // A stray moves the edge by 1/ρ; the blurred boundary's count scatters like the number of
    // points within a noise width of it.
    let sigma = (1.0 + rho * noise).sqrt() / rho;
    Some((edge, sigma))
}

fn check_config(cfg: &DefectConfig) -> Result<()> {
    let positive = [
        ("threshold_sigmas", cfg.threshold_sigmas),
        ("seed_sigmas", cfg.seed_sigmas),
        ("strip_half_mm", cfg.strip_half_mm),
        ("opening_across_half_mm", cfg.opening_across_half_mm),
        ("opening_straddle_max_mm", cfg.opening_straddle_max_mm),
        ("edge_band_fraction", cfg.edge_band_fraction),
        ("peak_fit_fraction", cfg.peak_fit_fraction),
        ("peak_core_fraction", cfg.peak_core_fraction),
        ("leak_depth_fraction", cfg.leak_depth_fraction),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!(
                "defects: {name} must be a positive number, got {v}"
            )));
        }
    }
    let non_negative = [
        ("threshold_floor_mm", cfg.threshold_floor_mm),
        ("seed_floor_mm", cfg.seed_floor_mm),
        ("min_area_mm2", cfg.min_area_mm2),
        ("band_min_coverage", cfg.band_min_coverage),
        ("min_density_per_mm2", cfg.min_density_per_mm2),
        ("min_hole_area_mm2", cfg.min_hole_area_mm2),
        ("min_hole_extent_mm", cfg.min_hole_extent_mm),
        ("window_margin_mm", cfg.window_margin_mm),
        ("window_margin_peaks", cfg.window_margin_peaks),
        ("bridge_gap_mm", cfg.bridge_gap_mm),
        ("straddle_trim_spacings", cfg.straddle_trim_spacings),
        ("wall_point_sigmas", cfg.wall_point_sigmas),
        ("outline_max_offset", cfg.outline_max_offset),
        ("outline_crossing_sigma_mm", cfg.outline_crossing_sigma_mm),
    ];
    for (name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!(
                "defects: {name} must be a non-negative number, got {v}"
            )));
        }
    }
    if cfg.outline_max_offset >= 1.0 {
        return Err(Error::Usage(format!(
            "defects: outline_max_offset must be below 1 (the half-width), got {}",
            cfg.outline_max_offset
        )));
    }
    if cfg.peak_fit_fraction >= 1.0 || cfg.edge_band_fraction >= 0.5 {
        return Err(Error::Usage(
            "defects: peak_fit_fraction must be below 1 and edge_band_fraction below 0.5".into(),
        ));
    }
    Ok(())
}

/// Does the gap hold a cell whose eight neighbours are all in it? Where the points are sparse
/// (far round the pipe, 1–3 points a cell) the profiles' sampling pattern leaves empty cells
/// that chain into gaps a cell or two wide and several long; an opening is empty in a solid
/// block. Without this, such a chain of 11 cells (2.75 mm², 1.5 × 3.5 mm across) at 48° on
/// attachment-a (seed 3) was reported as a leakage.
fn has_solid_core(cells: &[usize], rows: usize, cols: usize) -> bool {
    let mut sorted = cells.to_vec();
    sorted.sort_unstable();
    let holds = |r: usize, c: usize| sorted.binary_search(&(r * cols + c)).is_ok();
    cells.iter().any(|&i| {
        let (r, c) = (i / cols, i % cols);
        if c == 0 || c + 1 >= cols {
            return false;
        }
        [rows - 1, 0, 1].iter().all(|&dr| {
            let rr = (r + dr) % rows;
            (c - 1..=c + 1).all(|cc| holds(rr, cc))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::{
        has_solid_core, hidden_crossing, profile_spacing, DefectConfig, Outline, OutlineCrossing,
        Rim, WallRoom,
    };

    /// Cells of a 20-row × 30-column grid, by (row, column).
    fn cells(rc: &[(usize, usize)]) -> Vec<usize> {
        rc.iter().map(|&(r, c)| r * 30 + c).collect()
    }

    #[test]
    fn only_a_gap_with_a_solid_core_can_be_an_opening() {
        // A chain two cells wide and eight long, as the sampling leaves far round the pipe.
        let chain: Vec<(usize, usize)> = (0..8).flat_map(|k| [(5 + k, 10), (5 + k, 11)]).collect();
        assert!(!has_solid_core(&cells(&chain), 20, 30));
        // A 3 × 3 block, also across the clock's wrap (rows 19, 0, 1).
        let block: Vec<(usize, usize)> = (0..3)
            .flat_map(|r| (0..3).map(move |c| (r + 5, c + 10)))
            .collect();
        assert!(has_solid_core(&cells(&block), 20, 30));
        let wrapped: Vec<(usize, usize)> = [19, 0, 1]
            .iter()
            .flat_map(|&r| (0..3).map(move |c| (r, c + 10)))
            .collect();
        assert!(has_solid_core(&cells(&wrapped), 20, 30));
    }

    /// A growth's rim seen round the pipe (no straddle trim), with the default wall test.
    fn growth_rim(noise: f64, plateau_noise: f64) -> Rim {
        Rim {
            raised: true,
            noise,
            plateau_noise,
            straddle_trim_mm: 0.0,
            wall_point_sigmas: DefectConfig::default().wall_point_sigmas,
        }
    }

    #[test]
    fn a_point_on_a_growths_rounded_edge_is_still_its_top() {
        // T1 on attachment-a (seed 1): a 4.94 mm top scattering 0.065 mm per point. Its last
        // point before a 3 mm hidden gap read 4.737 mm, 3.1 σ under the top; taken for a wall
        // point, the crossing was extrapolated from it with the prior wall, 0.5 mm inside.
        let (peak, half) = (4.94, 2.47);
        let rim = growth_rim(0.03, 0.065);
        let side = |last: f64| {
            [
                (-18.0, 4.95),
                (-19.0, 4.93),
                (-20.06, last),
                (-23.08, -0.11),
            ]
        };
        let edge = hidden_crossing(&side(4.737), -1.0, half, peak, -20.06, &rim).expect("edge");
        assert!(
            edge.hidden.is_some() && edge.wall_seen.is_none(),
            "{edge:?}"
        );
        // 6 σ under the top, the point is on the wall and the crossing is interpolated.
        let edge = hidden_crossing(&side(4.55), -1.0, half, peak, -20.06, &rim).expect("edge");
        assert!(
            edge.wall_seen.is_some() && edge.hidden.is_none(),
            "{edge:?}"
        );
    }

    #[test]
    fn a_gap_ending_on_a_growths_foot_measures_its_wall() {
        // B3 on pipeline-b-defects (seed 2, 1280×960), +axial: the top's last point at
        // 24.11 mm, then nothing until 25.29 mm, where the profile still stood 1.1 mm up the
        // 1.28 mm wide rim (5 mm high) ending at 25.38 mm. No shadow lies beyond that gap: it
        // is the wall, not a bound on it twice the wall's width.
        let (peak, half) = (5.01, 2.51);
        let rim = growth_rim(0.032, 0.127);
        let side = |low: f64| [(23.6, 4.97), (24.11, 4.40), (25.29, low), (25.9, -0.01)];
        let expected = |low: f64| {
            let edge = hidden_crossing(&side(low), 1.0, half, peak, 24.11, &rim).expect("edge");
            WallRoom::of_gap(&edge.hidden.expect("a hidden crossing")).expected_wall()
        };
        assert!((expected(1.1) - 1.18).abs() < 1e-9, "{}", expected(1.1));
        // On the surface (within 3 σ of it) the first point may lie anywhere past the foot.
        assert!((expected(0.05) - 0.59).abs() < 1e-9, "{}", expected(0.05));
    }

    #[test]
    fn the_profile_spacing_is_read_from_clustered_strip_points() {
        // Profiles 0.3 mm apart, three points each spread 0.04 mm along the axis (a tilted
        // profile across the strip), a 1.5 mm gap where a rim was hidden.
        let mut samples = Vec::new();
        for k in 0..40 {
            let s = 0.3 * k as f64;
            if (5.0..6.5).contains(&s) {
                continue;
            }
            for j in 0..3 {
                samples.push((s + 0.02 * j as f64, 1.0));
            }
        }
        // Between clusters: the last point of one to the first of the next, 0.3 − 0.04.
        let spacing = profile_spacing(&samples);
        assert!((spacing - 0.26).abs() < 0.011, "spacing {spacing}");
        assert_eq!(profile_spacing(&samples[..2]), 0.0);
    }

    #[test]
    fn the_outline_gives_the_centre_crossing_from_the_crossings_beside_it() {
        // A 15 × 12 mm footprint centred at x = 0.4, tilted: every crossing at offset u moves
        // 0.2·u outward. The +axial side is seen only from u = 0.5 outward on one side (B4's
        // dark wall); its centre crossing (0.4 + 7.5 = 7.9) is still read exactly.
        let (centre, half_length, tilt) = (0.4, 7.5, 0.2);
        let mut seen = Vec::new();
        for j in -6..=6 {
            let u = j as f64 * 0.14;
            for dir in [-1.0, 1.0] {
                if dir > 0.0 && u < 0.5 {
                    continue;
                }
                let x = centre + dir * (half_length * (1.0 - u * u).sqrt() + tilt * u);
                seen.push(OutlineCrossing { offset: u, dir, x });
            }
        }
        let outline = Outline::fit(&seen).expect("fit");
        let (at, sigma) = outline.centre_crossing(1.0, 0.0);
        assert!((at - 7.9).abs() < 1e-9, "{at}");
        // Exact crossings: the sigma is the residual floor's, not zero.
        assert!(sigma >= 0.05, "{sigma}");
        let (at, _) = outline.centre_crossing(-1.0, 0.0);
        assert!((at + 7.1).abs() < 1e-9, "{at}");
        assert!(Outline::fit(&seen[..4]).is_none());
    }
}
