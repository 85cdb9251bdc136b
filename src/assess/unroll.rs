//! The pipe surface unrolled onto a grid of (axial mm, clock deg) cells, each holding the
//! median radial deviation of its points from the nominal surface (positive outward).
//!
//! The grid is what the defect search thresholds and labels; the measurements themselves go
//! back to the points (see [`super::defect`]), so the cell size only sets what can be detected,
//! not how precisely it is measured. Flanges and the surroundings of every change of nominal
//! radius (the end faces and their shadows) are marked excluded: their deviations are not
//! defects.
use rayon::prelude::*;
use serde::Serialize;

use super::frame::PipeFrame;
use super::median_mut;
use crate::error::{Error, Result};
use nalgebra::Point3;

/// Every tunable of [`unroll`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnrollConfig {
    /// Cell length along the axis. Default 0.5 mm: a few profiles per cell at 0.1–0.3 mm
    /// spacing, and well below the smallest defect of interest (≈ 10 mm footprints).
    pub axial_cell_mm: f64,
    /// The axial cell grows (× 1.5 per step) up to this size while more than
    /// `max_empty_column_fraction` of the columns of the best-seen clock row are empty (profiles
    /// spaced wider than the cell). Default 3 mm (profiles up to ~2 mm apart).
    pub max_axial_cell_mm: f64,
    /// Default 0.05: a few dropped profiles do not coarsen the grid.
    pub max_empty_column_fraction: f64,
    /// Cell size around the pipe as arc length on the nominal surface of the pipe's
    /// sections (the clock step is this arc over the section radius). Default 0.5 mm.
    pub arc_cell_mm: f64,
    /// Points further from the nominal surface than this share of the nominal radius are not
    /// pipe surface (seabed, strays, the inside of the pipe seen through an opening).
    /// Default 0.5.
    pub max_deviation_fraction: f64,
    /// A column counts as flange when its nominal radius exceeds the sections' radius (the
    /// length-weighted median nominal radius) by more than this. Default 1 mm.
    pub flange_excess_mm: f64,
    /// Columns within this axial distance of a change of nominal radius (a flange face, the
    /// pipe ends) are excluded: the face itself, its shadow and the edge uncertainty of the
    /// model lie there. Default 3 mm. Where a step casts a shadow (columns with almost no
    /// data beside it), the shadow and this margin beyond its edge are excluded too.
    pub step_margin_mm: f64,
    /// Cells with at least this many points enter the noise estimate. Default 3.
    pub noise_min_points: u32,
}

impl Default for UnrollConfig {
    fn default() -> Self {
        Self {
            axial_cell_mm: 0.5,
            max_axial_cell_mm: 3.0,
            max_empty_column_fraction: 0.05,
            arc_cell_mm: 0.5,
            max_deviation_fraction: 0.5,
            flange_excess_mm: 1.0,
            step_margin_mm: 3.0,
            noise_min_points: 3,
        }
    }
}

/// The unrolled surface. Cell (row, col) is `deviation_mm[row * axial_mm.len() + col]`: one
/// row per clock angle, one column per axial position.
#[derive(Debug, Clone, Serialize)]
pub struct UnrolledSurface {
    /// Column centres, mm from the pipe start.
    pub axial_mm: Vec<f64>,
    /// Row centres, deg in [0, 360).
    pub clock_deg: Vec<f64>,
    /// Median radial deviation of the cell's points from the nominal radius, mm; positive
    /// outward; NaN (serialised as null) where the cell holds no point.
    pub deviation_mm: Vec<f64>,
    pub count: Vec<u32>,
    /// Robust per-point noise: 1.4826 · MAD of the points about their cell median (corrected
    /// for the median's own scatter), over cells with enough points, mm.
    pub noise_mm: f64,
    pub axial_step_mm: f64,
    pub clock_step_deg: f64,
    /// Nominal radius of each column (at its centre), mm.
    pub nominal_radius_mm: Vec<f64>,
    /// Radius of the sections (the length-weighted median nominal radius), mm.
    pub section_radius_mm: f64,
    /// Per column: on a flange.
    pub flange: Vec<bool>,
    /// Per column: left out of the defect search and the section fits (flange, or near a
    /// change of radius).
    pub excluded: Vec<bool>,
    /// Per column: in the shadow a step casts beside it, or within the step margin of that
    /// shadow's edge (see [`UnrollConfig::step_margin_mm`]); left out of the defect search
    /// only. The section fits keep these columns: the ovality fit of an oval section between
    /// two flanges (ovality-a, seed 2) lost 5 mm at its end and left 0.3–0.4 mm of misfit on
    /// its flanks, which the defect search reported as six growths.
    pub shadowed: Vec<bool>,
    /// Points that landed in a cell.
    pub points: usize,
    /// The [`UnrollConfig::max_deviation_fraction`] the surface was built with (the defect
    /// search maps the points again with the same limit).
    pub max_deviation_fraction: f64,
}

impl UnrolledSurface {
    pub fn cols(&self) -> usize {
        self.axial_mm.len()
    }
    pub fn rows(&self) -> usize {
        self.clock_deg.len()
    }
    pub(crate) fn idx(&self, row: usize, col: usize) -> usize {
        row * self.cols() + col
    }
    /// Column of an axial position, if on the grid.
    pub fn col_of(&self, axial_mm: f64) -> Option<usize> {
        let c = (axial_mm / self.axial_step_mm).floor();
        (c >= 0.0 && (c as usize) < self.cols()).then_some(c as usize)
    }
    /// Row of a clock angle (any real angle; wrapped).
    pub fn row_of(&self, clock_deg: f64) -> usize {
        let r = (clock_deg.rem_euclid(360.0) / self.clock_step_deg).floor() as usize;
        r.min(self.rows() - 1)
    }
}

/// A point in pipe coordinates: axial mm, clock deg, deviation from the nominal radius mm.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PipePoint {
    /// Index of the point in the cloud it came from.
    pub index: usize,
    pub s: f64,
    pub clock: f64,
    pub dev: f64,
}

/// Maps the points onto the pipe, keeping those on the grid's axial range and near the nominal
/// surface.
pub(crate) fn pipe_points(
    points: &[Point3<f64>],
    frame: &dyn PipeFrame,
    max_deviation_fraction: f64,
) -> Vec<PipePoint> {
    let length = frame.length_mm();
    points
        .par_iter()
        .enumerate()
        .filter_map(|(index, p)| {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return None;
            }
            let (s, clock, r) = frame.to_pipe(p)?;
            if !(s >= 0.0 && s < length) {
                return None;
            }
            let dev = r - frame.surface_radius_mm(s, clock);
            let nominal = frame.nominal_radius_mm(s);
            (dev.abs() <= max_deviation_fraction * nominal).then_some(PipePoint {
                index,
                s,
                clock,
                dev,
            })
        })
        .collect()
}

/// Resamples a world-frame cloud (metres) onto the unrolled grid over `[0, frame.length_mm())`.
///
/// Errors: [`Error::Usage`] for an invalid `cfg`; [`Error::Input`] when the frame has no
/// length or no point lies on the pipe surface.
pub fn unroll(
    points: &[Point3<f64>],
    frame: &dyn PipeFrame,
    cfg: &UnrollConfig,
) -> Result<UnrolledSurface> {
    check_config(cfg)?;
    let pts = pipe_points(points, frame, cfg.max_deviation_fraction);
    if pts.is_empty() {
        return Err(Error::input(
            "point cloud",
            "unroll: no point lies near the pipe surface",
        ));
    }
    // Profiles spaced wider than a cell leave whole columns empty and would cut every defect
    // into strips; the cell then grows until the best-seen row is (nearly) gap-free.
    let mut axial_cell = cfg.axial_cell_mm;
    loop {
        let surface = build(&pts, frame, axial_cell, cfg)?;
        let grown = axial_cell * 1.5;
        if grown > cfg.max_axial_cell_mm
            || empty_column_fraction(&surface) <= cfg.max_empty_column_fraction
        {
            return Ok(surface);
        }
        axial_cell = grown;
    }
}

/// Share of the searchable columns without data in the best-covered row.
fn empty_column_fraction(s: &UnrolledSurface) -> f64 {
    let usable: Vec<usize> = (0..s.cols()).filter(|&c| !s.excluded[c]).collect();
    if usable.is_empty() {
        return 0.0;
    }
    let empty_in = |r: usize| {
        usable
            .iter()
            .filter(|&&c| s.count[s.idx(r, c)] == 0)
            .count()
    };
    let best = (0..s.rows()).map(empty_in).min().unwrap_or(0);
    best as f64 / usable.len() as f64
}

fn build(
    pts: &[PipePoint],
    frame: &dyn PipeFrame,
    axial_cell_mm: f64,
    cfg: &UnrollConfig,
) -> Result<UnrolledSurface> {
    let length = frame.length_mm();
    if !(length.is_finite() && length > 0.0) {
        return Err(Error::input(
            "pipe model",
            format!("unroll: the pipe has no length ({length} mm)"),
        ));
    }
    let cols = ((length / axial_cell_mm).ceil() as usize).clamp(1, 2_000_000);
    let axial_step = length / cols as f64;
    let axial_mm: Vec<f64> = (0..cols).map(|c| (c as f64 + 0.5) * axial_step).collect();
    let nominal_radius_mm: Vec<f64> = axial_mm
        .iter()
        .map(|&s| frame.nominal_radius_mm(s))
        .collect();
    let section_radius_mm = {
        let mut v = nominal_radius_mm.clone();
        median_mut(&mut v)
    };
    if !(section_radius_mm.is_finite() && section_radius_mm > 0.0) {
        return Err(Error::input(
            "pipe model",
            format!("unroll: the pipe's nominal radius is {section_radius_mm} mm"),
        ));
    }
    let rows = ((360.0 / (cfg.arc_cell_mm / section_radius_mm).to_degrees()).round() as usize)
        .clamp(8, 100_000);
    let clock_step = 360.0 / rows as f64;
    let clock_deg: Vec<f64> = (0..rows).map(|r| (r as f64 + 0.5) * clock_step).collect();

    let flange: Vec<bool> = nominal_radius_mm
        .iter()
        .map(|&r| r > section_radius_mm + cfg.flange_excess_mm)
        .collect();
    // A column is near a step when the nominal radius within the margin differs from its own,
    // or the margin reaches past a pipe end.
    let reach = (cfg.step_margin_mm / axial_step).ceil() as isize;
    let excluded: Vec<bool> = (0..cols)
        .map(|c| {
            if flange[c] {
                return true;
            }
            let lo = c as isize - reach;
            let hi = c as isize + reach;
            if lo < 0 || hi >= cols as isize {
                return true;
            }
            let r0 = nominal_radius_mm[c];
            (lo..=hi).any(|k| (nominal_radius_mm[k as usize] - r0).abs() > 1e-6)
        })
        .collect();

    let mut keyed: Vec<(usize, f64)> = pts
        .par_iter()
        .map(|p| {
            let c = ((p.s / axial_step) as usize).min(cols - 1);
            let r = ((p.clock.rem_euclid(360.0) / clock_step) as usize).min(rows - 1);
            (r * cols + c, p.dev)
        })
        .collect();
    keyed.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));

    let shadowed = shadows(&excluded, &seen_rows(&keyed, cols), reach as usize);

    let n_cells = rows * cols;
    let mut deviation_mm = vec![f64::NAN; n_cells];
    let mut count = vec![0u32; n_cells];
    let mut abs_res: Vec<f64> = Vec::new();
    let mut res_cells = 0usize;
    let mut res_points = 0usize;
    let mut i = 0;
    while i < keyed.len() {
        let cell = keyed[i].0;
        let mut j = i;
        while j < keyed.len() && keyed[j].0 == cell {
            j += 1;
        }
        // Sorted by deviation within the cell already.
        let devs: Vec<f64> = keyed[i..j].iter().map(|k| k.1).collect();
        let n = devs.len();
        let med = if n % 2 == 1 {
            devs[n / 2]
        } else {
            0.5 * (devs[n / 2 - 1] + devs[n / 2])
        };
        deviation_mm[cell] = med;
        count[cell] = n as u32;
        if n as u32 >= cfg.noise_min_points && !excluded[cell % cols] {
            abs_res.extend(devs.iter().map(|d| (d - med).abs()));
            res_cells += 1;
            res_points += n;
        }
        i = j;
    }
    // Residuals about the cell's own median underestimate the scatter by about (n − 1)/n in
    // variance; the mean cell size restores it.
    let noise_mm = if abs_res.is_empty() {
        f64::NAN
    } else {
        let n_mean = res_points as f64 / res_cells as f64;
        1.4826 * median_mut(&mut abs_res) * (n_mean / (n_mean - 1.0).max(1.0)).sqrt()
    };
    Ok(UnrolledSurface {
        axial_mm,
        clock_deg,
        deviation_mm,
        count,
        noise_mm,
        axial_step_mm: axial_step,
        clock_step_deg: clock_step,
        nominal_radius_mm,
        section_radius_mm,
        flange,
        excluded,
        shadowed,
        points: keyed.len(),
        max_deviation_fraction: cfg.max_deviation_fraction,
    })
}

/// Rows with data in each column, from the points' cells sorted by cell.
fn seen_rows(keyed: &[(usize, f64)], cols: usize) -> Vec<usize> {
    let mut seen = vec![0usize; cols];
    for (i, k) in keyed.iter().enumerate() {
        if i == 0 || keyed[i - 1].0 != k.0 {
            seen[k.0 % cols] += 1;
        }
    }
    seen
}

/// A column holding data in fewer than this share of the rows of a typical searched column
/// is in a shadow.
const SHADOW_SEEN_SHARE: f64 = 0.1;

/// The columns beside each excluded run (a step and its margin) that lie in its shadow, or
/// within the margin beyond the shadow's edge; the excluded ones are not repeated. A flange
/// casts a shadow on the section beside it as long as its height times the tangent of the
/// sheet's incline (≈ 4.7 mm for a 15 mm flange on simulated Pipeline A, more than the margin);
/// at the shadow's edge the sheet straddles the flange's rim, and the profiles there read up to
/// 0.3 mm low over a whole column, which passed for a dent at the shadow's edge on a
/// defect-free pipe.
fn shadows(excluded: &[bool], seen: &[usize], reach: usize) -> Vec<bool> {
    let cols = excluded.len();
    let mut shadowed = vec![false; cols];
    let mut typical: Vec<f64> = (0..cols)
        .filter(|&c| !excluded[c])
        .map(|c| seen[c] as f64)
        .collect();
    if typical.is_empty() {
        return shadowed;
    }
    let dark = SHADOW_SEEN_SHARE * median_mut(&mut typical);
    let inside = |k: isize| (0..cols as isize).contains(&k);
    let mut extend = |from: usize, step: isize| {
        let first = from as isize + step;
        let mut k = first;
        while inside(k) && !excluded[k as usize] && (seen[k as usize] as f64) < dark {
            k += step;
        }
        if k == first {
            return;
        }
        // The shadow, then the margin beyond its edge.
        let mut c = first;
        while inside(c) && c != k + step * (reach as isize + 1) {
            if !excluded[c as usize] {
                shadowed[c as usize] = true;
            }
            c += step;
        }
    };
    for c in 0..cols {
        if !excluded[c] {
            continue;
        }
        if c + 1 < cols && !excluded[c + 1] {
            extend(c, 1);
        }
        if c > 0 && !excluded[c - 1] {
            extend(c, -1);
        }
    }
    shadowed
}

fn check_config(cfg: &UnrollConfig) -> Result<()> {
    for (name, v) in [
        ("axial_cell_mm", cfg.axial_cell_mm),
        ("arc_cell_mm", cfg.arc_cell_mm),
        ("max_deviation_fraction", cfg.max_deviation_fraction),
        ("max_axial_cell_mm", cfg.max_axial_cell_mm),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!(
                "unroll: {name} must be a positive number, got {v}"
            )));
        }
    }
    for (name, v) in [
        ("flange_excess_mm", cfg.flange_excess_mm),
        ("step_margin_mm", cfg.step_margin_mm),
        ("max_empty_column_fraction", cfg.max_empty_column_fraction),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!(
                "unroll: {name} must be a non-negative number, got {v}"
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::shadows;

    /// A flange (its step margin already excluded, columns 10–19) with a shadow of four dark
    /// columns on its left and none on its right: the shadow and `reach` columns beyond it on
    /// the left are marked shadowed, and nothing on the lit right.
    #[test]
    fn a_flanges_shadow_and_its_edge_are_shadowed_and_its_lit_side_is_not() {
        let cols = 40;
        let excluded: Vec<bool> = (0..cols).map(|c| (10..20).contains(&c)).collect();
        let seen: Vec<usize> = (0..cols)
            .map(|c| match c {
                6..=9 => 2,
                5 => 40,
                _ => 95,
            })
            .collect();
        let shadowed = shadows(&excluded, &seen, 3);
        let got: Vec<usize> = (0..cols).filter(|&c| excluded[c] || shadowed[c]).collect();
        let want: Vec<usize> = (2..20).collect();
        assert_eq!(got, want);
    }
}
