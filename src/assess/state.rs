//! The pipe's relation to the seabed, per segment: buried, normal, exposed or suspended (a free
//! span), with the embedment, the gap and the span length that free-span assessments use.
//!
//! A downward-looking scanner never sees under the pipe, so the seabed under the axis is read
//! from the sand on either side of it, in the pipe's own frame: the sand's height relative to
//! the axis, interpolated to the axis line from the two sides (or taken from the one side the
//! laser reached). Embedment e = that seabed level − the pipe bottom (axis − nominal radius);
//! negative e is a gap under the pipe. The classes (thresholds in [`StateConfig`]):
//!
//! | state | embedment e |
//! |---|---|
//! | suspended | e < −`suspended_gap_mm` |
//! | exposed | −`suspended_gap_mm` ≤ e < `normal_embedment_od` · OD |
//! | normal | `normal_embedment_od` · OD ≤ e < `buried_embedment_od` · OD |
//! | buried | e ≥ `buried_embedment_od` · OD |
use nalgebra::Point3;
use rayon::prelude::*;
use serde::Serialize;

use super::{median, PipeFrame, Segment, SegmentKind};
use crate::error::{Error, Result};

/// Every tunable of [`assess_states`], with its default.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateConfig {
    /// A gap larger than this under the pipe makes it suspended. Default 3 mm: above the sand
    /// relief and the level's uncertainty over a segment, below any gap that matters for a
    /// free span (spans are assessed from gaps of centimetres).
    pub suspended_gap_mm: f64,
    /// Embedment (as a fraction of the OD) from which the pipe counts as laid normally, partly
    /// in the seabed; below it the pipe stands proud: exposed. Default 0.15.
    pub normal_embedment_od: f64,
    /// Embedment (fraction of the OD) from which the pipe counts as buried. Default 0.5: at
    /// least half the pipe below the seabed.
    pub buried_embedment_od: f64,
    /// Sand is read from this far outside the pipe's nominal radius, laterally. Default 8 mm:
    /// clear of the pipe's flank points and of attachments a few mm high.
    pub sand_clearance_mm: f64,
    /// Width of the sand band on each side, in ODs. Default 0.33 (20 mm on OD 60): the sand
    /// nearest the pipe says most about the sand under it. Over the simulator's sand beside
    /// pipeline-b-defects (seeds 1–8, 24 sections) the embedment erred by 0.36 mm rms and
    /// 0.82 mm at most; 1.5 OD bands joined by their medians, as before, erred by 0.62 and
    /// 1.20 mm (docs/ASSESS.md, "The level under the axis").
    pub sand_band_od: f64,
    /// Axial bin of the seabed profile and of the span search. Default 4 mm.
    pub bin_mm: f64,
    /// Central part of each segment whose sand gives its embedment. Default 0.6: the ends of a
    /// segment are where the neighbouring segment's state blends in.
    pub central_fraction: f64,
    /// Fewer sand points on a side than this and the side is not used. Default 20.
    pub min_sand_points: usize,
}

impl Default for StateConfig {
    fn default() -> Self {
        StateConfig {
            suspended_gap_mm: 3.0,
            normal_embedment_od: 0.15,
            buried_embedment_od: 0.5,
            sand_clearance_mm: 8.0,
            sand_band_od: 0.33,
            bin_mm: 4.0,
            central_fraction: 0.6,
            min_sand_points: 20,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SeabedState {
    Normal,
    Buried,
    Exposed,
    Suspended,
}

impl SeabedState {
    pub fn as_str(&self) -> &'static str {
        match self {
            SeabedState::Normal => "normal",
            SeabedState::Buried => "buried",
            SeabedState::Exposed => "exposed",
            SeabedState::Suspended => "suspended",
        }
    }

    /// The class of an embedment for a pipe of this outer diameter.
    pub fn classify(embedment_mm: f64, od_mm: f64, cfg: &StateConfig) -> SeabedState {
        if embedment_mm < -cfg.suspended_gap_mm {
            SeabedState::Suspended
        } else if embedment_mm < cfg.normal_embedment_od * od_mm {
            SeabedState::Exposed
        } else if embedment_mm < cfg.buried_embedment_od * od_mm {
            SeabedState::Normal
        } else {
            SeabedState::Buried
        }
    }
}

/// One segment's relation to the seabed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentState {
    /// `None` when no sand was seen beside the segment's central part.
    pub state: Option<SeabedState>,
    /// Seabed level under the axis − pipe bottom, mm (negative: a gap).
    pub embedment_mm: Option<f64>,
    /// Standard uncertainty of the embedment, mm: how far the unseen sand under the pipe may
    /// stray from what the sand beside it says (from the sand's own variogram along the pipe),
    /// combined with the standard error from the spread along the segment.
    pub embedment_sigma_mm: Option<f64>,
    /// Suspended: the gap under the segment, mm.
    pub gap_mm: Option<f64>,
    /// Suspended: length of the free span the segment lies in, mm.
    pub span_length_mm: Option<f64>,
    /// Sides (0–2) whose sand gave the level.
    pub sand_sides: usize,
}

/// A free span: a contiguous run where the pipe clears the seabed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FreeSpan {
    pub start_mm: f64,
    pub end_mm: f64,
    pub length_mm: f64,
    /// Largest gap along the span (bin means), mm.
    pub max_gap_mm: f64,
}

/// The seabed under the axis along the pipe.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeabedBin {
    pub axial_mm: f64,
    /// Seabed level under the axis relative to the axis (negative: below it), mm; NaN = no sand.
    pub level_mm: f64,
    /// Embedment at this bin (level + nominal radius there), mm; NaN = no sand.
    pub embedment_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateAssessment {
    /// One per input segment, in order.
    pub segments: Vec<SegmentState>,
    pub spans: Vec<FreeSpan>,
    pub profile: Vec<SeabedBin>,
    pub warnings: Vec<String>,
}

/// A sand point in the pipe's frame.
#[derive(Debug, Clone, Copy)]
struct Sand {
    axial_mm: f64,
    /// Signed lateral offset from the axis (positive on the right), mm.
    lateral_mm: f64,
    /// Height relative to the axis, mm.
    level_mm: f64,
}

/// Classifies each segment's relation to the seabed from the cloud around the pipe.
///
/// Errors: [`Error::Usage`] for an invalid `cfg` or no segments. A segment without sand beside
/// it gets no state and a warning, never a guess.
pub fn assess_states(
    points: &[Point3<f64>],
    frame: &dyn PipeFrame,
    segments: &[Segment],
    od_mm: f64,
    cfg: &StateConfig,
) -> Result<StateAssessment> {
    check(cfg)?;
    if segments.is_empty() {
        return Err(Error::Usage(
            "assess_states: the pipe has no segments".into(),
        ));
    }
    let band_mm = cfg.sand_band_od * od_mm;
    let sand: Vec<Sand> = points
        .par_iter()
        .filter_map(|p| {
            let (s, clock, r) = frame.to_pipe(p)?;
            let c = clock.to_radians();
            let (lateral, level) = (r * c.sin(), r * c.cos());
            let nominal = frame.nominal_radius_mm(s);
            let off = lateral.abs() - nominal - cfg.sand_clearance_mm;
            (off >= 0.0 && off <= band_mm && level < nominal).then_some(Sand {
                axial_mm: s,
                lateral_mm: lateral,
                level_mm: level,
            })
        })
        .collect();
    let mut warnings = Vec::new();
    let length = frame.length_mm();
    let bins = axial_bins(&sand, length, cfg.bin_mm);
    let variogram = SandVariogram::along(&bins, segments, cfg);

    let mut out_segments = Vec::with_capacity(segments.len());
    for (i, g) in segments.iter().enumerate() {
        let half = 0.5 * cfg.central_fraction * (g.end_mm - g.start_mm);
        let mid = 0.5 * (g.start_mm + g.end_mm);
        let picked: Vec<Sand> = sand
            .iter()
            .filter(|q| (q.axial_mm - mid).abs() <= half)
            .copied()
            .collect();
        let nominal = frame.nominal_radius_mm(mid);
        let seg_od = if g.kind == SegmentKind::Section {
            od_mm
        } else {
            2.0 * nominal
        };
        match level_under_axis(&picked, cfg.min_sand_points) {
            Some(under) => {
                let e = under.level_mm + nominal;
                let state = SeabedState::classify(e, seg_od, cfg);
                // The sand under the pipe is never seen, and how far it may stray from what
                // the sand beside it says dominates; the bins' standard error along the
                // segment is a few hundredths of a millimetre.
                let half_gap = nominal + cfg.sand_clearance_mm + 0.5 * band_mm;
                let unseen = variogram
                    .as_ref()
                    .map_or(under.scatter_mm, |v| v.unseen_sigma(2.0 * half, half_gap));
                let along = spread_along(&picked, mid - half, mid + half, cfg, nominal);
                let sigma = along.unwrap_or(0.0).hypot(unseen);
                out_segments.push(SegmentState {
                    state: Some(state),
                    embedment_mm: Some(e),
                    embedment_sigma_mm: sigma.is_finite().then_some(sigma),
                    gap_mm: (state == SeabedState::Suspended).then_some(-e),
                    span_length_mm: None,
                    sand_sides: under.sides,
                });
            }
            None => {
                warnings.push(format!(
                    "{} {} ({:.0}–{:.0} mm): no seabed seen beside it, its state is unknown",
                    kind_name(g.kind),
                    i + 1,
                    g.start_mm,
                    g.end_mm
                ));
                out_segments.push(SegmentState {
                    state: None,
                    embedment_mm: None,
                    embedment_sigma_mm: None,
                    gap_mm: None,
                    span_length_mm: None,
                    sand_sides: 0,
                });
            }
        }
    }

    let profile = seabed_profile(bins, frame, cfg);
    let mut spans = free_spans(&profile, length, cfg);
    // A flange resting on the sand is a support: the span ends at its edge. The span's ends
    // come from bins (4 mm) interpolated across the flange's step in radius, which put them
    // 3–4 mm into a 10 mm flange on simulated Pipeline A (spans +6 mm on 160 mm sections).
    let supports: Vec<(f64, f64)> = segments
        .iter()
        .zip(&out_segments)
        .filter(|(g, st)| {
            g.kind == SegmentKind::Flange && st.state.is_some_and(|s| s != SeabedState::Suspended)
        })
        .map(|(g, _)| (g.start_mm, g.end_mm))
        .collect();
    for sp in &mut spans {
        for &(a, b) in &supports {
            if sp.start_mm > a && sp.start_mm < b {
                sp.start_mm = b;
            }
            if sp.end_mm > a && sp.end_mm < b {
                sp.end_mm = a;
            }
        }
        sp.length_mm = (sp.end_mm - sp.start_mm).max(0.0);
    }
    for (g, st) in segments.iter().zip(out_segments.iter_mut()) {
        if st.state != Some(SeabedState::Suspended) {
            continue;
        }
        let mid = 0.5 * (g.start_mm + g.end_mm);
        st.span_length_mm = spans
            .iter()
            .find(|sp| mid >= sp.start_mm && mid <= sp.end_mm)
            .map(|sp| sp.length_mm);
        if st.span_length_mm.is_none() {
            // The segment's mean clears the seabed but no run of bins does (sand seen too
            // sparsely along it): the span is the segment itself, the least it can be.
            st.span_length_mm = Some(g.end_mm - g.start_mm);
        }
    }
    Ok(StateAssessment {
        segments: out_segments,
        spans,
        profile,
        warnings,
    })
}

fn kind_name(k: SegmentKind) -> &'static str {
    match k {
        SegmentKind::Section => "section",
        SegmentKind::Flange => "flange",
    }
}

fn check(cfg: &StateConfig) -> Result<()> {
    let ok = cfg.suspended_gap_mm >= 0.0
        && cfg.normal_embedment_od < cfg.buried_embedment_od
        && cfg.sand_clearance_mm >= 0.0
        && cfg.sand_band_od > 0.0
        && cfg.bin_mm > 0.0
        && cfg.central_fraction > 0.0
        && cfg.central_fraction <= 1.0;
    if ok {
        Ok(())
    } else {
        Err(Error::Usage(format!(
            "seabed state configuration out of range: {cfg:?}"
        )))
    }
}

/// The seabed under the axis, read from the sand beside the pipe.
#[derive(Debug, Clone, Copy)]
struct LevelUnderAxis {
    /// Relative to the axis, mm.
    level_mm: f64,
    /// Robust sigma of the sand about what was fitted to it (the quadratic across the pipe, or
    /// one side's median), mm: the sand under the pipe, never seen, is taken to stray from the
    /// fit as far as the sand beside it does.
    scatter_mm: f64,
    sides: usize,
}

/// The seabed level under the axis from the sand on both sides: a robust quadratic across the
/// pipe, level = c₀ + c₁·y + c₂·y² in the signed lateral offset y, read at the axis (c₀). The
/// quadratic follows a seabed that slopes or curves under the pipe from how the sand beside it
/// slopes on each side, where a straight line between the sides' medians cuts across a hollow
/// or a hump (docs/ASSESS.md). One side alone is taken as level (its median).
fn level_under_axis(sand: &[Sand], min_points: usize) -> Option<LevelUnderAxis> {
    let side = |right: bool| -> Option<(f64, f64, f64)> {
        let mut lat: Vec<f64> = Vec::new();
        let mut lev: Vec<f64> = Vec::new();
        for q in sand.iter().filter(|q| (q.lateral_mm > 0.0) == right) {
            lat.push(q.lateral_mm.abs());
            lev.push(q.level_mm);
        }
        if lev.len() < min_points.max(1) {
            return None;
        }
        let level = median(&mut lev);
        let mut dev: Vec<f64> = lev.iter().map(|l| (l - level).abs()).collect();
        Some((median(&mut lat), level, 1.4826 * median(&mut dev)))
    };
    match (side(false), side(true)) {
        (Some((dl, vl, sl)), Some((dr, vr, sr))) => {
            // The line between the sides' medians starts the robust fit, so points on an
            // attachment or the pipe's flank cannot pull the first estimate.
            let slope = (vr - vl) / (dl + dr);
            let joined = (vl * dr + vr * dl) / (dl + dr);
            let scale = 0.5 * (dl + dr);
            let (level_mm, scatter_mm) =
                robust_quadratic_at_axis(sand, [joined, slope * scale, 0.0], scale)
                    .unwrap_or((joined, sl.max(sr)));
            Some(LevelUnderAxis {
                level_mm,
                scatter_mm,
                sides: 2,
            })
        }
        (Some((_, level_mm, scatter_mm)), None) | (None, Some((_, level_mm, scatter_mm))) => {
            Some(LevelUnderAxis {
                level_mm,
                scatter_mm,
                sides: 1,
            })
        }
        (None, None) => None,
    }
}

/// c₀ of level = c₀ + c₁·u + c₂·u² (u = lateral / `scale`) by iteratively reweighted least
/// squares with Tukey's biweight at 4.685 robust sigmas (floored at 0.05 mm, below the
/// sand's relief), from `start`, and the robust sigma of the sand about the final fit. `None`
/// when the normal equations are singular.
fn robust_quadratic_at_axis(sand: &[Sand], start: [f64; 3], scale: f64) -> Option<(f64, f64)> {
    const TUKEY_C: f64 = 4.685;
    const SIGMA_FLOOR_MM: f64 = 0.05;
    let residuals = |c: &[f64; 3]| -> Vec<f64> {
        sand.iter()
            .map(|q| {
                let u = q.lateral_mm / scale;
                q.level_mm - (c[0] + c[1] * u + c[2] * u * u)
            })
            .collect()
    };
    let robust_sigma = |r: &[f64]| {
        let mut abs: Vec<f64> = r.iter().map(|r| r.abs()).collect();
        1.4826 * median(&mut abs)
    };
    let mut c = start;
    for _ in 0..8 {
        let r = residuals(&c);
        let cut = TUKEY_C * robust_sigma(&r).max(SIGMA_FLOOR_MM);
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        for (q, r) in sand.iter().zip(&r) {
            let t = r / cut;
            if t.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - t * t).powi(2);
            let u = q.lateral_mm / scale;
            let a = nalgebra::Vector3::new(1.0, u, u * u);
            ata += w * a * a.transpose();
            atb += w * q.level_mm * a;
        }
        let next = ata.lu().solve(&atb)?;
        let step = (next[0] - c[0]).abs();
        c = [next[0], next[1], next[2]];
        if !c.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step < 1e-4 {
            break;
        }
    }
    Some((c[0], robust_sigma(&residuals(&c))))
}

/// The sand in `bin_mm` bins along the pipe, from its start to `length_mm`.
fn axial_bins(sand: &[Sand], length_mm: f64, bin_mm: f64) -> Vec<Vec<Sand>> {
    let nb = (length_mm / bin_mm).ceil().max(1.0) as usize;
    let mut per_bin: Vec<Vec<Sand>> = vec![Vec::new(); nb];
    for q in sand {
        let b = (q.axial_mm / bin_mm).floor();
        if b >= 0.0 && (b as usize) < nb {
            per_bin[b as usize].push(*q);
        }
    }
    per_bin
}

/// The variogram γ of the sand's level along the pipe, at lags of whole bins: each side's
/// profile (its bins' medians, NaN where a bin holds fewer than `min_sand_points`), both
/// sides and every segment pooled, each pair within one segment, since a step in the seabed
/// between a buried stretch and a free span is a change of state, not roughness.
struct SandVariogram {
    /// γ at lags 0, 1, … bins, mm²; the table ends before the first lag with fewer than 5
    /// pairs.
    gamma: Vec<f64>,
    bin_mm: f64,
}

impl SandVariogram {
    /// `None` with fewer than 5 pairs at the first lag.
    fn along(bins: &[Vec<Sand>], segments: &[Segment], cfg: &StateConfig) -> Option<Self> {
        let side_profile = |right: bool| -> Vec<f64> {
            bins.iter()
                .map(|qs| {
                    let mut v: Vec<f64> = qs
                        .iter()
                        .filter(|q| (q.lateral_mm > 0.0) == right)
                        .map(|q| q.level_mm)
                        .collect();
                    if v.len() >= cfg.min_sand_points.max(1) {
                        median(&mut v)
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        };
        let profiles = [side_profile(false), side_profile(true)];
        let segment_of: Vec<Option<usize>> = (0..bins.len())
            .map(|b| {
                let axial = (b as f64 + 0.5) * cfg.bin_mm;
                segments
                    .iter()
                    .position(|g| axial >= g.start_mm && axial < g.end_mm)
            })
            .collect();
        let mut gamma = vec![0.0];
        for k in 1..bins.len() {
            let (mut sum, mut n) = (0.0, 0usize);
            for p in &profiles {
                for i in 0..p.len().saturating_sub(k) {
                    let d = p[i + k] - p[i];
                    let one_segment = segment_of[i].is_some() && segment_of[i] == segment_of[i + k];
                    if one_segment && d.is_finite() {
                        sum += d * d;
                        n += 1;
                    }
                }
            }
            if n < 5 {
                break;
            }
            gamma.push(0.5 * sum / n as f64);
        }
        (gamma.len() >= 2).then_some(SandVariogram {
            gamma,
            bin_mm: cfg.bin_mm,
        })
    }

    /// γ at lag `r` mm, linear between the table's lags and its last value beyond them.
    fn at(&self, r: f64) -> f64 {
        let x = r / self.bin_mm;
        let k = x.floor() as usize;
        match (self.gamma.get(k), self.gamma.get(k + 1)) {
            (Some(a), Some(b)) => a + (b - a) * (x - k as f64),
            _ => *self.gamma.last().unwrap_or(&0.0),
        }
    }

    /// Standard uncertainty of the seabed level under the axis, averaged over `window_mm`
    /// along it and read from sand `half_gap_mm` to either side: the error of the middle
    /// line's mean predicted as the mean of the two side lines', for a field with variogram γ,
    /// 2 γ̄(h) − ½ γ̄(2h) − 1.5 γ̄(0), γ̄(d) being γ's mean between two parallel lines
    /// `window_mm` long and d apart; γ, measured along the pipe, is taken as the same across
    /// it.
    fn unseen_sigma(&self, window_mm: f64, half_gap_mm: f64) -> f64 {
        // Mean over s, t in [0, L] of γ(√((s − t)² + d²)): the lag u = |s − t| has density
        // 2 (L − u) / L².
        let between = |d: f64| {
            if window_mm <= self.bin_mm {
                return self.at(d);
            }
            const STEPS: usize = 64;
            let du = window_mm / STEPS as f64;
            (0..STEPS)
                .map(|j| {
                    let u = (j as f64 + 0.5) * du;
                    self.at(u.hypot(d)) * 2.0 * (window_mm - u) / (window_mm * window_mm) * du
                })
                .sum::<f64>()
        };
        let var =
            2.0 * between(half_gap_mm) - 0.5 * between(2.0 * half_gap_mm) - 1.5 * between(0.0);
        var.max(0.0).sqrt()
    }
}

/// Standard error of a segment's embedment from the scatter of its bins' levels.
fn spread_along(sand: &[Sand], a0: f64, a1: f64, cfg: &StateConfig, nominal: f64) -> Option<f64> {
    let nb = ((a1 - a0) / cfg.bin_mm).floor().max(1.0) as usize;
    let mut levels = Vec::new();
    for b in 0..nb {
        let lo = a0 + b as f64 * (a1 - a0) / nb as f64;
        let hi = lo + (a1 - a0) / nb as f64;
        let inside: Vec<Sand> = sand
            .iter()
            .filter(|q| q.axial_mm >= lo && q.axial_mm < hi)
            .copied()
            .collect();
        if let Some(l) = level_under_axis(&inside, cfg.min_sand_points) {
            levels.push(l.level_mm + nominal);
        }
    }
    if levels.len() < 2 {
        return None;
    }
    let n = levels.len() as f64;
    let mean = levels.iter().sum::<f64>() / n;
    let var = levels.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some((var / n).sqrt())
}

fn seabed_profile(
    bins: Vec<Vec<Sand>>,
    frame: &dyn PipeFrame,
    cfg: &StateConfig,
) -> Vec<SeabedBin> {
    bins.into_iter()
        .enumerate()
        .map(|(b, qs)| {
            let axial = (b as f64 + 0.5) * cfg.bin_mm;
            let level = level_under_axis(&qs, cfg.min_sand_points)
                .map(|l| l.level_mm)
                .unwrap_or(f64::NAN);
            SeabedBin {
                axial_mm: axial,
                level_mm: level,
                embedment_mm: level + frame.nominal_radius_mm(axial),
            }
        })
        .collect()
}

/// Runs of bins where the pipe clears the seabed by more than the gap threshold. Each end is
/// placed where the embedment crosses the threshold, linearly between the bin centres on
/// either side of it; a run reaching the pipe's start or end, or a bin without sand, ends at
/// the bin edge (the pipe's end).
fn free_spans(profile: &[SeabedBin], length_mm: f64, cfg: &StateConfig) -> Vec<FreeSpan> {
    let g = -cfg.suspended_gap_mm;
    let crossing = |inside: &SeabedBin, outside: Option<&SeabedBin>, edge_mm: f64| -> f64 {
        match outside {
            Some(o) if o.embedment_mm.is_finite() && inside.embedment_mm.is_finite() => {
                let f = (g - inside.embedment_mm) / (o.embedment_mm - inside.embedment_mm);
                inside.axial_mm + f.clamp(0.0, 1.0) * (o.axial_mm - inside.axial_mm)
            }
            _ => edge_mm,
        }
    };
    let mut spans = Vec::new();
    let mut i = 0;
    while i < profile.len() {
        let clears = |e: f64| e < g;
        let touches = |e: f64| e >= g;
        if !clears(profile[i].embedment_mm) {
            i += 1;
            continue;
        }
        let start = i;
        let mut max_gap: f64 = 0.0;
        // Bins without sand inside a run do not break it: the pipe does not touch down where
        // nothing says so.
        while i < profile.len() && !touches(profile[i].embedment_mm) {
            if profile[i].embedment_mm.is_finite() {
                max_gap = max_gap.max(-profile[i].embedment_mm);
            }
            i += 1;
        }
        let last = i - 1;
        let a0 = crossing(
            &profile[start],
            start.checked_sub(1).map(|k| &profile[k]),
            start as f64 * cfg.bin_mm,
        );
        let a1 = crossing(&profile[last], profile.get(i), length_mm).min(length_mm);
        spans.push(FreeSpan {
            start_mm: a0,
            end_mm: a1,
            length_mm: a1 - a0,
            max_gap_mm: max_gap,
        });
    }
    spans
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_classes_follow_the_documented_thresholds() {
        let cfg = StateConfig::default();
        let od = 50.0;
        assert_eq!(
            SeabedState::classify(-3.5, od, &cfg),
            SeabedState::Suspended
        );
        assert_eq!(SeabedState::classify(-2.5, od, &cfg), SeabedState::Exposed);
        assert_eq!(SeabedState::classify(7.4, od, &cfg), SeabedState::Exposed);
        assert_eq!(SeabedState::classify(7.6, od, &cfg), SeabedState::Normal);
        assert_eq!(SeabedState::classify(24.9, od, &cfg), SeabedState::Normal);
        assert_eq!(SeabedState::classify(25.0, od, &cfg), SeabedState::Buried);
    }

    #[test]
    fn the_level_under_the_axis_joins_the_two_sides_by_a_line() {
        // Sand sloping across the pipe: level = 0.1 · lateral − 30 mm, read at ±40…±60 mm
        // on the left and +50…+70 mm on the right: −30 mm at the axis.
        let mut sand = Vec::new();
        for k in 0..50 {
            let l = 40.0 + 20.0 * k as f64 / 49.0;
            sand.push(Sand {
                axial_mm: 0.0,
                lateral_mm: -l,
                level_mm: -0.1 * l - 30.0,
            });
            let r = 50.0 + 20.0 * k as f64 / 49.0;
            sand.push(Sand {
                axial_mm: 0.0,
                lateral_mm: r,
                level_mm: 0.1 * r - 30.0,
            });
        }
        let under = level_under_axis(&sand, 20).unwrap();
        assert_eq!(under.sides, 2);
        assert!((under.level_mm + 30.0).abs() < 1e-9, "{under:?}");
    }
}
