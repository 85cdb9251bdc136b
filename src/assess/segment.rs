//! Axial extent, radius profile and section / flange segmentation.
//!
//! Bins only locate edges coarsely. Each edge is then placed from the points of the surface
//! that ends there: near an edge the points of one surface (a flange's outer surface, or the
//! section at a pipe end) have a density that steps from zero to a plateau ρ. Counting that
//! surface's points N between a reference position `m` inside the plateau and beyond the edge
//! gives the edge at `m − N/ρ`. Symmetric noise only blurs the step, so unlike the outermost
//! point or a bin boundary this is unbiased, and a stray point moves it by just 1/ρ.
//! With sparse stripes (≳ 1 mm) the density ripples with the stripe period; the period is
//! measured and the count is matched against whole-period copies of the plateau instead
//! (see [`refine_edge`]). Face points seen at grazing angle are discounted.
//! The section side of a flange edge is not used: the flange shadows it.
//! That count assumes profiles evenly spaced along the axis. When the cloud carries each
//! point's camera frame, the pipe ends are placed per profile instead ([`profile_edge`]):
//! between the outermost profile on the pipe and the next one, one local spacing further,
//! which holds for a sweeping sheet's uneven spacing; on a steady pass, from where the sheet
//! crossed the rim, as the profiles straddling it read off the surface ([`straddled_end`]).
//! The flange edges keep the count: their
//! tops hold too few points per profile at test resolutions (5–14 at 640 px on Pipeline A).
//! A surface's points are those within a band of 5 robust sigmas of its radius, not wider: at a
//! rim the laser sheet runs off into the shadow beyond, its thickness straddles the rim for a
//! few columns, and the clipped stripe's centre stays on the rim while the sheet's centre plane
//! (the one triangulation uses) has left it. Those centres pile up along the rim, triangulated
//! off the surface by their clipping (0.3–1.3 mm above a flange top on simulated Pipeline A,
//! against σ ≈ 0.08 mm); counted as surface, they would move the edge outward by their number
//! over the plateau density (≈ 0.4 mm there).
use nalgebra::Point3;
use rayon::prelude::*;

use super::cylinder::Cylinder;
use super::{
    median_mut, quantile_mut, PipeFitConfig, ProfileBin, RadiusProfile, Segment, SegmentKind,
};
use crate::error::{Error, Result};

pub(crate) struct Segmentation {
    /// Axial positions relative to the cylinder's axis point (mm).
    pub start_mm: f64,
    pub end_mm: f64,
    /// Relative to the pipe start.
    pub profile: RadiusProfile,
    pub segments: Vec<Segment>,
}

/// Shell points sorted by axial coordinate (mm, mm), with the camera frame (profile) of each
/// when the cloud carries one and whether it lies near the pipe top.
struct Shell {
    t: Vec<f64>,
    r: Vec<f64>,
    /// Empty when the cloud has no frame indices.
    frame: Vec<u32>,
    top: Vec<bool>,
}

impl Shell {
    fn range(&self, t0: f64, t1: f64) -> std::ops::Range<usize> {
        let a = self.t.partition_point(|t| *t < t0);
        let b = self.t.partition_point(|t| *t < t1);
        a..b.max(a)
    }
    /// Points of an end face (a flange's or the pipe's annular end) expected among the
    /// surface points within `band` of `rc` in `[t0, t1)`. A face seen at grazing angle puts
    /// points at the edge's axial position at every radius up to the rim, and the outermost
    /// `band` of them would pass for surface points and push the edge outward. Their radial
    /// density is measured just inside the band, where the surface itself has no points.
    fn face_points(&self, t0: f64, t1: f64, rc: f64, band: f64, depth: f64) -> f64 {
        if depth <= 0.0 {
            return 0.0;
        }
        let rg = self.range(t0, t1);
        let lo = rc - band - depth;
        let hi = rc - band;
        let n = self.r[rg].iter().filter(|r| **r >= lo && **r < hi).count();
        n as f64 * band / depth
    }
    /// Points in `[t0, t1)` whose radius is within `band` of `rc`, or up to `rim` beyond it
    /// outward.
    fn count_band(&self, t0: f64, t1: f64, rc: f64, band: f64, rim: f64) -> usize {
        let rg = self.range(t0, t1);
        self.r[rg]
            .iter()
            .filter(|r| in_band(**r, rc, band, rim))
            .count()
    }
}

pub(crate) fn segment_pipe(
    cand: &[Point3<f64>],
    cand_frames: Option<&[u32]>,
    all: &[Point3<f64>],
    cyl: &Cylinder,
    cfg: &PipeFitConfig,
    warnings: &mut Vec<String>,
) -> Result<Segmentation> {
    let up = nalgebra::Vector3::z() - cyl.direction * cyl.direction.z;
    let up = up.try_normalize(1e-6);
    let frames = cand_frames.filter(|f| f.len() == cand.len());
    let coords: Vec<ShellCoord> = cand
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let w = p - cyl.point;
            let t = w.dot(&cyl.direction);
            let q = w - cyl.direction * t;
            ShellCoord {
                axial_mm: t * 1e3,
                radius_mm: q.norm() * 1e3,
                frame: frames.map_or(0, |f| f[i]),
                cos_clock: up.map_or(1.0, |u| q.dot(&u) / q.norm().max(f64::MIN_POSITIVE)),
            }
        })
        .collect();
    let step = (all.len() / 200_000).max(1);
    let mut scan_axial_mm: Vec<f64> = all
        .iter()
        .step_by(step)
        .map(|p| (p - cyl.point).dot(&cyl.direction) * 1e3)
        .collect();
    segment_coords(
        coords,
        frames.is_some(),
        cyl.radius * 1e3,
        cyl.sigma * 1e3,
        &mut scan_axial_mm,
        cfg,
        warnings,
    )
}

/// A pipe candidate point in pipe-local coordinates: along the axis (or a curved pipe's
/// centreline), distance from it, its camera frame (0 without), and the cosine of its clock
/// angle (1 on top).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ShellCoord {
    pub axial_mm: f64,
    pub radius_mm: f64,
    pub frame: u32,
    pub cos_clock: f64,
}

/// [`segment_pipe`] on points already in pipe-local coordinates (any axis, straight or
/// curved): section radius and robust sigma from the surface fit, and the axial positions of a
/// sample of the whole cloud (the scanned strip's extent; reordered). Axial positions in the
/// result are relative to the coordinates' origin.
/// The flange test's quantile of a profile bin's radii: the bin is flange when even this low
/// share of its points lies beyond the flange excess, i.e. the step is seen all round the seen
/// arc. 0.1 leaves room for the straddled face points of a bin at a flange's edge and a few
/// strays, while a growth covering even 80 % of the seen arc stays a section.
const FLANGE_FULL_ARC_QUANTILE: f64 = 0.1;

pub(crate) fn segment_coords(
    coords: Vec<ShellCoord>,
    has_frames: bool,
    radius: f64,
    sigma: f64,
    scan_axial_mm: &mut [f64],
    cfg: &PipeFitConfig,
    warnings: &mut Vec<String>,
) -> Result<Segmentation> {
    let (rmin, rmax) = (cfg.shell_min_factor * radius, cfg.shell_max_factor * radius);
    // A downward-looking scanner cannot see the pipe's underside: points far round from the
    // top are sand beside or under the pipe, however close to the axis they are.
    let min_cos = cfg.max_clock_deg.to_radians().cos();
    let top_cos = cfg.profile_top_clock_deg.to_radians().cos();
    let mut tr: Vec<(f64, f64, u32, bool)> = coords
        .into_par_iter()
        .filter_map(|c| {
            let r = c.radius_mm;
            (c.cos_clock >= min_cos && r >= rmin && r <= rmax).then_some((
                c.axial_mm,
                r,
                c.frame,
                c.cos_clock >= top_cos,
            ))
        })
        .collect();
    tr.par_sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let shell = Shell {
        t: tr.iter().map(|x| x.0).collect(),
        r: tr.iter().map(|x| x.1).collect(),
        frame: if has_frames {
            tr.iter().map(|x| x.2).collect()
        } else {
            Vec::new()
        },
        top: tr.iter().map(|x| x.3).collect(),
    };
    drop(tr);
    if shell.t.len() < cfg.min_pipe_points.max(10) {
        return Err(Error::input(
            "point cloud",
            format!(
                "no pipe found in the cloud: only {} points near the fitted cylinder \
                 (radius {radius:.1} mm)",
                shell.t.len()
            ),
        ));
    }

    // Bin range: robust quantiles widened generously, so the true ends are inside while a few
    // far strays along the axis cannot stretch the profile.
    let n = shell.t.len();
    let q = |f: f64| shell.t[((n - 1) as f64 * f).round() as usize];
    let (q_lo, q_hi) = (q(0.001), q(0.999));
    let pad = 0.05 * (q_hi - q_lo) + 2.0 * cfg.edge_window_mm + 10.0;
    let bw = cfg.profile_bin_mm;
    let lo = ((q_lo - pad) / bw).floor() * bw;
    let nb = (((q_hi + pad - lo) / bw).ceil() as usize).clamp(1, 4_000_000);
    // Per bin: point count, median radius, and the radius that all but the lowest
    // FLANGE_FULL_ARC_QUANTILE of the points exceed (the flange test below).
    let bins: Vec<(usize, f64, f64)> = (0..nb)
        .into_par_iter()
        .map(|i| {
            let rg = shell.range(lo + i as f64 * bw, lo + (i + 1) as f64 * bw);
            let count = rg.len();
            let mut rs = shell.r[rg].to_vec();
            let low = quantile_mut(&mut rs, FLANGE_FULL_ARC_QUANTILE);
            (count, median_mut(&mut rs), low)
        })
        .collect();
    let bin_lo = |i: usize| lo + i as f64 * bw;

    // Coarse ends: the outermost runs of well-populated bins.
    let mut counts: Vec<f64> = bins
        .iter()
        .filter(|b| b.0 > 0)
        .map(|b| b.0 as f64)
        .collect();
    let med_count = median_mut(&mut counts);
    let thr = (cfg.end_min_density_fraction * med_count).max(1.0);
    let k = cfg.end_min_run_bins.max(1);
    let dense = |i: usize| bins[i].0 as f64 >= thr;
    let run_at = |i: usize| i + k <= nb && (i..i + k).all(dense);
    let Some(first) = (0..nb).find(|&i| run_at(i)) else {
        return Err(Error::input(
            "point cloud",
            "no pipe found in the cloud: the points near the fitted cylinder form no \
             continuous pipe along its axis",
        ));
    };
    let last = (0..nb)
        .rev()
        .find(|&i| i + 1 >= k && run_at(i + 1 - k))
        .unwrap_or(first);
    let (coarse_start, coarse_end) = (bin_lo(first), bin_lo(last + 1));

    // Flange runs: bins where (nearly) the whole seen arc clearly exceeds the section radius.
    // A flange is a full-circumference step; a growth on the section covers only part of the
    // arc (an 80°-wide, 5 mm attachment moved the median of its bins past the threshold), so
    // the test is on a low quantile of the bin's radii, not the median. Up to two sparse bins
    // may interrupt a run (a flange's shadow thins the bins beside it).
    let min_count = (0.1 * med_count).max(3.0);
    let is_flange =
        |i: usize| bins[i].0 as f64 >= min_count && bins[i].2 > radius + cfg.flange_min_excess_mm;
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut i = first;
    while i <= last {
        if !is_flange(i) {
            i += 1;
            continue;
        }
        let s = i;
        let mut e = i;
        let mut j = i + 1;
        while j <= last {
            if is_flange(j) {
                e = j;
                j += 1;
            } else if (j..=(j + 2).min(last)).any(is_flange)
                && (j..=(j + 2).min(last)).all(|x| is_flange(x) || (bins[x].0 as f64) < min_count)
            {
                j += 1;
            } else {
                break;
            }
        }
        if ((e + 1 - s) as f64) * bw >= cfg.flange_min_length_mm {
            runs.push((s, e));
        }
        i = e + 1;
    }

    // Statistical assignment: 5 robust sigmas, with a floor only for near noise-free clouds.
    let band = cfg.surface_band_mm.max(5.0 * sigma);
    let w = cfg.edge_window_mm;
    let m = cfg.edge_margin_mm;

    // The window around a coarse edge must contain the true edge; a coarse edge off by more
    // than the window (sparse, shadowed bins flagged as flange) shows as an estimate pinned
    // to the window's end, so the window is re-centred on the estimate and the edge redone.
    let refine = |rc: f64, coarse: f64, dir: f64, limit: f64, depth: f64, rim: f64| -> f64 {
        let mut c = coarse;
        let mut e = c;
        for _ in 0..4 {
            let period = stripe_period(&shell, c, dir, cfg);
            e = refine_edge(&shell, rc, band, rim, depth, c, dir, limit, period, cfg);
            let inside_ref = dir * (c + dir * m - e);
            let inside_outer = dir * (e - (c - dir * w));
            if (inside_ref > 0.5 && inside_outer > 0.5) || (e - c).abs() < 0.05 {
                break;
            }
            c = e;
        }
        e
    };

    // Flange edges, each from the flange's own outer-surface points.
    struct Fl {
        a: f64,
        b: f64,
        radius: f64,
    }
    let mut flanges: Vec<Fl> = Vec::new();
    for &(s, e) in &runs {
        let (a, b) = (bin_lo(s), bin_lo(e + 1));
        let (ia, ib) = if b - a - 2.0 * m >= 1.0 {
            (a + m, b - m)
        } else {
            (a, b)
        };
        let rg = shell.range(ia, ib);
        let mut rs: Vec<f64> = shell.r[rg]
            .iter()
            .copied()
            .filter(|r| *r > radius + cfg.flange_min_excess_mm)
            .collect();
        let rf = median_mut(&mut rs);
        let depth = (0.5 * (rf - radius) - band).min(5.0);
        flanges.push(Fl {
            a: refine(rf, a, 1.0, b, depth, 0.0),
            b: refine(rf, b, -1.0, a, depth, 0.0),
            radius: rf,
        });
    }
    let starts_with_flange = runs.first().is_some_and(|r| r.0 < first + k);
    let ends_with_flange = runs.last().is_some_and(|r| r.1 + k > last);

    // Pipe ends, from the end sections' points. A flange at an end has both edges already.
    let depth = (0.4 * radius - band).min(5.0);
    let start = if starts_with_flange {
        flanges[0].a
    } else {
        let limit = runs.first().map_or(coarse_end, |r| bin_lo(r.0));
        profile_edge(
            &shell,
            radius,
            band,
            cfg.end_rim_mm,
            coarse_start,
            1.0,
            limit,
            cfg,
        )
        .unwrap_or_else(|| refine(radius, coarse_start, 1.0, limit, depth, cfg.end_rim_mm))
    };
    let end = if ends_with_flange {
        flanges[flanges.len() - 1].b
    } else {
        let limit = runs.last().map_or(coarse_start, |r| bin_lo(r.1 + 1));
        profile_edge(
            &shell,
            radius,
            band,
            cfg.end_rim_mm,
            coarse_end,
            -1.0,
            limit,
            cfg,
        )
        .unwrap_or_else(|| refine(radius, coarse_end, -1.0, limit, depth, cfg.end_rim_mm))
    };

    // Edges in order; a refinement that breaks the order falls back to the coarse edges.
    let mut chain = vec![start];
    for f in &flanges {
        chain.extend([f.a, f.b]);
    }
    chain.push(end);
    if starts_with_flange {
        chain.remove(0);
    }
    if ends_with_flange {
        chain.pop();
    }
    let (start, end) = if chain.windows(2).all(|p| p[1] > p[0]) {
        (start, end)
    } else {
        warnings.push(
            "flange edge refinement was inconsistent: segment edges taken from the profile bins"
                .into(),
        );
        for (f, &(s, e)) in flanges.iter_mut().zip(&runs) {
            f.a = bin_lo(s);
            f.b = bin_lo(e + 1);
        }
        let s = if starts_with_flange {
            flanges[0].a
        } else {
            coarse_start
        };
        let e = if ends_with_flange {
            flanges[flanges.len() - 1].b
        } else {
            coarse_end
        };
        (s, e)
    };

    // (edge, kind of the segment that starts there, its radius)
    let mut edges: Vec<(f64, SegmentKind, f64)> = Vec::new();
    let mut cur = start;
    for (idx, f) in flanges.iter().enumerate() {
        if !(idx == 0 && starts_with_flange) {
            edges.push((cur, SegmentKind::Section, radius));
        }
        edges.push((f.a.max(cur), SegmentKind::Flange, f.radius));
        cur = f.b.max(cur);
    }
    if !ends_with_flange {
        edges.push((cur, SegmentKind::Section, radius));
    }
    let mut segments = Vec::new();
    for (idx, &(a, kind, rf)) in edges.iter().enumerate() {
        let b = edges.get(idx + 1).map_or(end, |e| e.0).max(a);
        let diameter_mm = match kind {
            SegmentKind::Flange => 2.0 * rf,
            SegmentKind::Section => {
                // Median of the bin medians inside the section: defects and the flanges'
                // transitions stay out of it.
                let (ia, ib) = (a + m + w, b - m - w);
                let mut meds: Vec<f64> = (0..nb)
                    .filter(|&i| bin_lo(i) >= ia && bin_lo(i + 1) <= ib)
                    .filter(|&i| bins[i].0 as f64 >= min_count)
                    .map(|i| bins[i].1)
                    .collect();
                let d = median_mut(&mut meds);
                if d.is_finite() {
                    2.0 * d
                } else {
                    2.0 * radius
                }
            }
        };
        segments.push(Segment {
            kind,
            start_mm: a - start,
            end_mm: b - start,
            length_mm: b - a,
            diameter_mm,
        });
    }

    // Does the pipe reach the edge of the scanned strip? Then it may continue beyond it.
    let (scan_lo, scan_hi) = (
        quantile_mut(scan_axial_mm, 0.0005),
        quantile_mut(scan_axial_mm, 0.9995),
    );
    if start - scan_lo < 2.0 * w {
        warnings.push(
            "the pipe start lies at the edge of the scan: the pipe may continue before it".into(),
        );
    }
    if scan_hi - end < 2.0 * w {
        warnings.push(
            "the pipe end lies at the edge of the scan: the pipe may continue beyond it".into(),
        );
    }

    let profile = RadiusProfile {
        bin_mm: bw,
        bins: (first.saturating_sub(2 * k)..(last + 2 * k + 1).min(nb))
            .map(|i| ProfileBin {
                axial_mm: bin_lo(i) + 0.5 * bw - start,
                median_radius_mm: bins[i].1,
                count: bins[i].0,
            })
            .collect(),
    };
    Ok(Segmentation {
        start_mm: start,
        end_mm: end,
        profile,
        segments,
    })
}

/// Places one edge of a surface (radius `rc`) from its points. `dir` is +1 when the surface
/// lies beyond the edge toward +t, −1 toward −t; `limit` is the coarse position of the
/// surface's other end, so the plateau never leaves the surface.
///
/// N surface points lie between the far side of the edge and a reference `m` just inside.
/// Plain estimate: edge = m − dir·N/ρ with ρ the plateau density. With a stripe period Δ the
/// density ripples (each stripe crosses the surface as one curve), and the plain estimate
/// errs by up to Δ/2π depending on where in the ripple the edge falls. The periodic estimate
/// removes that: the density between edge and m repeats one whole number of periods inside
/// the plateau, so the edge is where the same count N is reached there, shifted back.
#[allow(clippy::too_many_arguments)]
/// Is radius `r` a point of the surface of radius `rc`? Within `band` of it, or up to `rim`
/// more outward: at a pipe end in the laser's shadow the sheet straddles the rim, and the rim
/// fragment, a truncated Gaussian, triangulates above the surface.
fn in_band(r: f64, rc: f64, band: f64, rim: f64) -> bool {
    let d = r - rc;
    d > -band && d < band + rim
}

#[allow(clippy::too_many_arguments)]
fn refine_edge(
    shell: &Shell,
    rc: f64,
    band: f64,
    rim: f64,
    depth: f64,
    coarse: f64,
    dir: f64,
    limit: f64,
    period: Option<f64>,
    cfg: &PipeFitConfig,
) -> f64 {
    let (w, margin) = (cfg.edge_window_mm, cfg.edge_margin_mm);
    let m = coarse + dir * margin;
    let outer = coarse - dir * w;
    let avail = (limit - m) * dir - margin;
    if avail < 1.0 {
        return coarse;
    }
    let (lo, hi) = if dir > 0.0 { (outer, m) } else { (m, outer) };
    let n = shell.count_band(lo, hi, rc, band, rim) as f64
        - shell.face_points(coarse - w, coarse + w, rc, band, depth);
    let n = n.max(0.0);

    if let Some(p) = period {
        // Every whole number of periods that fits in the plateau gives one estimate; their
        // mean averages out what is not periodic (noise, slow changes of the stripe shape).
        let k0 = ((w + margin) / p).ceil().max(1.0) as usize;
        let need = n.round() as usize;
        let mut sum = 0.0;
        let mut used = 0usize;
        let mut j = k0;
        while j as f64 * p <= avail && used < 8 {
            let shift = j as f64 * p;
            j += 1;
            // Surface points in the shifted copy of [outer, m), sorted by t.
            let (a, b) = if dir > 0.0 {
                (m, m + shift)
            } else {
                (m - shift, m)
            };
            let rg = shell.range(a, b);
            let ts: Vec<f64> = shell.t[rg.clone()]
                .iter()
                .zip(&shell.r[rg])
                .filter(|(_, r)| in_band(**r, rc, band, rim))
                .map(|(t, _)| *t)
                .collect();
            if need >= 1 && need < ts.len() {
                // dir > 0: the `need` points nearest m + shift end at the shifted edge.
                let pos = if dir > 0.0 {
                    let i = ts.len() - need;
                    0.5 * (ts[i - 1] + ts[i])
                } else {
                    0.5 * (ts[need - 1] + ts[need])
                };
                sum += pos - dir * shift;
                used += 1;
            }
        }
        if used > 0 {
            return sum / used as f64;
        }
    }

    let span = cfg.density_span_mm.min(avail);
    let (p0, p1) = if dir > 0.0 {
        (m, m + span)
    } else {
        (m - span, m)
    };
    let rho = shell.count_band(p0, p1, rc, band, rim) as f64 / span;
    if rho <= 0.0 {
        return coarse;
    }
    m - dir * n / rho
}

/// Stripe period along the axis near an edge, from the autocorrelation of the surface-point
/// density on the plateau side (fine bins). None when no clear period stands out, which is
/// also when the ripple is too weak to matter (noise or dense stripes wash it out).
fn stripe_period(shell: &Shell, coarse: f64, dir: f64, cfg: &PipeFitConfig) -> Option<f64> {
    const FINE: f64 = 0.02;
    const MAX_LAG_MM: f64 = 20.0;
    // Both surfaces (this one and the section beyond a flange) share the stripe period, so
    // use every shell point within a wide window on the plateau side.
    let span = 100.0;
    let (a, b) = if dir > 0.0 {
        (coarse + cfg.edge_margin_mm, coarse + span)
    } else {
        (coarse - span, coarse - cfg.edge_margin_mm)
    };
    let rg = shell.range(a, b);
    if rg.len() < 200 {
        return None;
    }
    let nb = ((b - a) / FINE).ceil() as usize;
    let mut h = vec![0.0f64; nb];
    for t in &shell.t[rg] {
        let i = (((t - a) / FINE) as usize).min(nb - 1);
        h[i] += 1.0;
    }
    let mean = h.iter().sum::<f64>() / nb as f64;
    h.iter_mut().for_each(|x| *x -= mean);
    let var: f64 = h.iter().map(|x| x * x).sum();
    if var <= 0.0 {
        return None;
    }
    let max_lag = ((MAX_LAG_MM / FINE) as usize).min(nb / 4);
    let min_lag = (0.25 / FINE) as usize;
    if max_lag <= min_lag + 2 {
        return None;
    }
    let ac: Vec<f64> = (0..=max_lag + 1)
        .map(|l| {
            h[..nb - l]
                .iter()
                .zip(&h[l..])
                .map(|(x, y)| x * y)
                .sum::<f64>()
                / var
        })
        .collect();
    // Skip the short-lag correlation of the noise blur: search only after it has decayed.
    let l0 = (min_lag..=max_lag).find(|&l| ac[l] < 0.05)?;
    // Harmonic comb: the period maximises the mean correlation at its multiples; many
    // multiples pin it far better than the first peak alone. The smallest period scoring
    // close to the best is the fundamental (its multiples score as well).
    let at = |x: f64| {
        let i = x.floor() as usize;
        let f = x - i as f64;
        if i + 1 > max_lag {
            return f64::NAN;
        }
        ac[i] * (1.0 - f) + ac[i + 1] * f
    };
    let score = |p: f64| {
        let k = ((max_lag as f64 - 1.0) / p).floor() as usize;
        if k == 0 {
            return f64::MIN;
        }
        (1..=k).map(|j| at(j as f64 * p)).sum::<f64>() / k as f64
    };
    let grid: Vec<(f64, f64)> = (0..)
        .map(|i| l0 as f64 + i as f64 * 0.25)
        .take_while(|p| *p <= (max_lag as f64) / 2.0)
        .map(|p| (p, score(p)))
        .collect();
    let top = grid.iter().map(|g| g.1).fold(f64::MIN, f64::max);
    // Significance: white noise leaves |ac| ≈ 1/√bins (≈ 0.015 here) and the comb averages
    // it further; a real stripe ripple scores ≥ 0.07 even at σ 0.3 mm.
    if top.is_nan() || top < 0.04 {
        return None;
    }
    let &(p0, _) = grid.iter().find(|g| g.1 >= 0.9 * top)?;
    // Local refinement around the chosen coarse period.
    let mut bestp = p0;
    let mut bests = score(p0);
    let mut q = p0 - 0.5;
    while q <= p0 + 0.5 {
        let sq = score(q);
        if sq > bests {
            bests = sq;
            bestp = q;
        }
        q += 0.01;
    }
    Some(bestp * FINE)
}

/// Places one edge of a surface (radius `rc`) from its profiles (the cloud's camera frames),
/// whatever their spacing along the axis; None without frame indices or with too few profiles
/// beside the edge (then [`refine_edge`] places it from the point density).
///
/// Each profile crosses the axis at one position: the median of its points near the pipe top
/// (within `PipeFitConfig::profile_top_clock_deg`, where an inclined sheet's position barely
/// depends on the clock angle) that lie on the surface. A profile is whole when it holds at
/// least `profile_full_fraction` of the points of the plateau's profiles. The edge lies between
/// the outermost whole profile, on the surface, and the next sample outward, off it, which
/// would have come one local profile spacing further (the gap to the next whole profile
/// inward): its estimate is the middle of that gap. Partial profiles beyond the outermost
/// whole one (the sheet straddling a lit rim, whose stripe stays on the rim) show the surface
/// reaching at least to them and narrow the gap. Unlike a density count, this does not assume
/// profiles evenly spaced along the axis, which a sweeping sheet breaks (0.2–1.8 mm apart on
/// `pipeline-a-tr`), and it ignores how many points each profile holds. When the profiles come
/// one steady spacing apart per frame on a pass at a known constant speed
/// (`PipeFitConfig::steady_pass`), [`straddled_end`] places the edge instead.
#[allow(clippy::too_many_arguments)]
fn profile_edge(
    shell: &Shell,
    rc: f64,
    band: f64,
    rim: f64,
    coarse: f64,
    dir: f64,
    limit: f64,
    cfg: &PipeFitConfig,
) -> Option<f64> {
    if shell.frame.is_empty() {
        return None;
    }
    let (w, margin) = (cfg.edge_window_mm, cfg.edge_margin_mm);
    // u: distance inward from the coarse edge.
    let inward = cfg.density_span_mm.min(dir * (limit - coarse) - margin);
    if inward < 2.0 * margin {
        return None;
    }
    // Outward twice the window: a coarse edge may be a bin or two off, and a sparse profile
    // pattern puts the outermost sample up to one spacing from the edge.
    let (t0, t1) = if dir > 0.0 {
        (coarse - 2.0 * w, coarse + inward)
    } else {
        (coarse - inward, coarse + 2.0 * w)
    };
    let rg = shell.range(t0, t1);
    // (frame, u, offset from the surface, on the surface) of every top point near the edge.
    let mut pts: Vec<(u32, f64, f64, bool)> = rg
        .filter(|&i| shell.top[i])
        .map(|i| {
            let r = shell.r[i];
            (
                shell.frame[i],
                dir * (shell.t[i] - coarse),
                r - rc,
                in_band(r, rc, band, rim),
            )
        })
        .collect();
    pts.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let tops: Vec<TopProfile> = pts
        .chunk_by(|a, b| a.0 == b.0)
        .map(|g| {
            let on: Vec<f64> = g.iter().filter(|p| p.3).map(|p| p.1).collect();
            let near: Vec<&(u32, f64, f64, bool)> = g
                .iter()
                .filter(|p| p.2 > -END_STRADDLE_DEPTH_MM && p.2 < band + rim)
                .collect();
            let mut offsets: Vec<f64> = near.iter().map(|p| p.2).collect();
            TopProfile {
                frame: g[0].0,
                u: on.get(on.len() / 2).copied(),
                on_surface: on.len(),
                points: near.len(),
                offset: median_mut(&mut offsets),
            }
        })
        .collect();
    // (position u, points on the surface) per profile.
    let mut profiles: Vec<(f64, usize)> = tops
        .iter()
        .filter_map(|p| p.u.map(|u| (u, p.on_surface)))
        .collect();
    let mut plateau: Vec<f64> = profiles
        .iter()
        .filter(|p| p.0 >= margin)
        .map(|p| p.1 as f64)
        .collect();
    if plateau.len() < 3 {
        return None;
    }
    let n_ref = median_mut(&mut plateau);
    let whole_min = (cfg.profile_full_fraction * n_ref).max(cfg.profile_min_points as f64);
    if cfg.steady_pass {
        if let Some(u_edge) = straddled_end(
            &tops,
            whole_min,
            band,
            margin,
            2.0 * w,
            cfg.straddle_max_spacing_mm,
        ) {
            return Some(coarse + dir * u_edge);
        }
    }
    profiles.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut whole = profiles.iter().filter(|p| p.1 as f64 >= whole_min);
    let u_out = whole.next()?.0;
    let gap = whole.next()?.0 - u_out;
    let off_surface = u_out - gap;
    let reached = profiles
        .iter()
        .filter(|p| p.1 >= cfg.profile_min_points && p.0 > off_surface && p.0 < u_out)
        .map(|p| p.0)
        .fold(u_out, f64::min);
    let u_edge = 0.5 * (off_surface + reached);
    Some(coarse + dir * u_edge)
}

/// Below the surface, a straddled profile's points read up to ~1.4 mm off it (2–3.6 mm for the
/// last faint ones) on the simulated pipes; points deeper are on the end face, which a lit end
/// shows at every depth, and do not belong to the sheet's part on the pipe.
const END_STRADDLE_DEPTH_MM: f64 = 5.0;

/// The points of one profile (camera frame) near the pipe top beside an edge; `u` runs inward
/// from the coarse edge.
struct TopProfile {
    frame: u32,
    /// Median position of its points on the surface; None when none is.
    u: Option<f64>,
    on_surface: usize,
    /// Its top points near the surface, on it or off it: from `END_STRADDLE_DEPTH_MM` below
    /// to the rim allowance above.
    points: usize,
    /// Median offset of those from the surface radius; NaN when there are none.
    offset: f64,
}

/// A pipe end placed from where the sheet's centre crossed the rim, for a steady pass; `u`
/// runs inward from the coarse edge. None unless the plateau's profiles lie one steady spacing
/// apart per frame (a sweeping sheet's do not), or when the profiles do not leave the surface
/// within `outward`.
///
/// Near a pipe end the sheet (σ ≈ 0.3 mm across it on the simulated rig, about a profile
/// spacing at 3 mm/s and 10 fps) straddles the rim for two or three profiles. Their stripe is
/// the part of the sheet left on the pipe; its centre is off the sheet's centre plane, which
/// triangulation assumes, so their points read off the surface (0.3–1.4 mm below it at an end
/// in the laser's shadow on the simulated pipes, up to 1.2 mm above it at a lit one) and slide
/// along the sheet by 0.2–0.5 mm. Their positions taken at face value put every shadowed end
/// inward (0.17–0.46 mm on the twelve simulated defect runs, one spacing on average).
///
/// A steady pass puts each frame's sheet one spacing further along, so the profiles beside the
/// edge are placed from their frame index (a line fitted to the plateau's profiles), not from
/// their points. Walking outward, two things happen as the rim cuts into the sheet: half of a
/// profile's points leave the surface band (its median offset from the local surface level
/// reaches the band), and later half of its points are gone (fewer than `whole_min`). Both
/// mark the sheet half across the rim, one seen from the part still on the pipe, the other
/// from the part that has left it; each is placed by interpolating between two frames, and the
/// edge is their midpoint.
fn straddled_end(
    tops: &[TopProfile],
    whole_min: f64,
    band: f64,
    margin: f64,
    outward: f64,
    max_spacing: f64,
) -> Option<f64> {
    let mut plateau: Vec<&TopProfile> = tops
        .iter()
        .filter(|p| p.on_surface as f64 >= whole_min && p.u.is_some_and(|u| u >= margin))
        .collect();
    if plateau.len() < 5 {
        return None;
    }
    let u_of = |p: &TopProfile| p.u.unwrap_or(f64::NAN);
    // Nearest the edge first.
    plateau.sort_unstable_by(|x, y| u_of(x).total_cmp(&u_of(y)));
    // u = a + b · frame over the plateau.
    let n = plateau.len() as f64;
    let f_mean = plateau.iter().map(|p| f64::from(p.frame)).sum::<f64>() / n;
    let u_mean = plateau.iter().map(|p| u_of(p)).sum::<f64>() / n;
    let (sfu, sff) = plateau.iter().fold((0.0, 0.0), |(sfu, sff), p| {
        let df = f64::from(p.frame) - f_mean;
        (sfu + df * (u_of(p) - u_mean), sff + df * df)
    });
    if sff <= 0.0 {
        return None;
    }
    let b = sfu / sff;
    let at = |frame: i64| u_mean + b * (frame as f64 - f_mean);
    let rms = (plateau
        .iter()
        .map(|p| (u_of(p) - at(i64::from(p.frame))).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let spacing = b.abs();
    if !(spacing > 0.0 && spacing <= max_spacing && rms <= 0.25 * spacing) {
        return None;
    }
    // The surface level beside the edge: the plateau's offsets drift by ~0.1 mm over its
    // 10 mm (an axis fitted to the whole pipe is not that of its last centimetre).
    let mut offsets: Vec<f64> = plateau.iter().take(5).map(|p| p.offset).collect();
    let base = median_mut(&mut offsets);
    // Outward is toward smaller u.
    let step: i64 = if b > 0.0 { -1 } else { 1 };
    let start_profile = plateau[0];
    let start = i64::from(start_profile.frame);
    let off_band = |p: &TopProfile| (p.offset - base).abs() / band;
    // (u, offset in bands, points) of the previous frame walked.
    let mut prev = (
        at(start),
        off_band(start_profile),
        start_profile.points as f64,
    );
    let between = |u0: f64, u1: f64, v0: f64, v1: f64, level: f64| {
        let f = if v1 != v0 {
            (level - v0) / (v1 - v0)
        } else {
            0.5
        };
        u0 + (u1 - u0) * f.clamp(0.0, 1.0)
    };
    let (mut inner, mut outer) = (None, None);
    let mut frame = start;
    loop {
        frame += step;
        let u = at(frame);
        if u < -outward {
            return None;
        }
        let profile = u32::try_from(frame)
            .ok()
            .and_then(|f| tops.binary_search_by_key(&f, |p| p.frame).ok())
            .map(|i| &tops[i]);
        // A frame with no point near the surface is off it (its offset has no median).
        let (off, points) = profile
            .filter(|p| p.points > 0)
            .map_or((f64::INFINITY, 0.0), |p| (off_band(p), p.points as f64));
        if inner.is_none() && off >= 1.0 {
            inner = Some(if off.is_finite() {
                between(prev.0, u, prev.1, off, 1.0)
            } else {
                0.5 * (prev.0 + u)
            });
        }
        if outer.is_none() && points < whole_min {
            outer = Some(between(prev.0, u, prev.2, points, whole_min));
        }
        if let (Some(i), Some(o)) = (inner, outer) {
            return Some(0.5 * (i + o));
        }
        prev = (u, off, points);
    }
}
