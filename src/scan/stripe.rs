//! Sub-pixel laser stripe centre per image column.
//!
//! The stripe runs across the image, so each column holds at most one stripe crossing. A column
//! is rejected when it shows no stripe (peak too low above the local background), when the
//! peak is saturated (its centre is then unknowable to sub-pixel), when the brightest pixel is
//! the lit edge of a bright area rather than a peak, or when a second, comparable
//! peak exists (a reflection or a glint: picking either could be wrong by many millimetres).
use crate::log::GrayFrame;
use serde::Serialize;

/// Every default of stripe extraction, in one place.
#[derive(Debug, Clone, PartialEq)]
pub struct StripeConfig {
    /// Minimum peak height above the local background, in 8-bit DN. Read noise is ~1.5 DN and
    /// ambient texture varies by tens of DN, so 25 DN keeps texture from passing as stripe.
    pub min_peak_dn: f32,
    /// Half-width in rows of the centroid window. The stripe's Gaussian σ is 1–2 px after
    /// scattering blur; ±4 rows hold > 99.5 % of its energy at σ = 1.5.
    pub half_window: usize,
    /// Rows between the peak and where the background is sampled, each side.
    pub background_gap: usize,
    /// More than this many saturated pixels in the window rejects the column.
    pub max_saturated: usize,
    /// A second peak at least this fraction of the first (outside the window) is a reflection.
    pub reflection_ratio: f32,
    /// Columns within this many pixels of the left/right border are skipped (blur and
    /// vignetting make them unreliable).
    pub border: usize,
    /// Neighbouring centres further apart than this (rows) start a new run. A stripe on a
    /// cylinder side seen from above rises < 2 px per column until ~80° round the pipe.
    pub max_step_px: f64,
    /// Runs of fewer columns are dropped: the stripe is a continuous curve, while a glint or a
    /// texture peak in a column the laser does not reach stands alone.
    pub min_run_columns: usize,
    /// Samples below this fraction of the peak height are left out of the centre fit: the
    /// tails carry mostly noise and texture, not position (on simulated Pipeline A, 0.35
    /// halved the seabed depth scatter against using the whole window).
    pub centroid_floor: f32,
    /// The brightest pixel must fall by this fraction of its height `half_window` rows to
    /// either side. The lit edge of a bright area (a flange's face above its dark side) is
    /// its column's brightest pixel and stands above the lower side, but it is no peak: on
    /// pipeline-b-defects (seed 2) such edges put 976 points 114 mm above the pipe, and a
    /// stripe is within 3 % of its background 4 rows out at σ = 1.5 px.
    pub min_falloff: f32,
}

impl Default for StripeConfig {
    fn default() -> Self {
        StripeConfig {
            min_peak_dn: 25.0,
            half_window: 4,
            background_gap: 7,
            max_saturated: 1,
            reflection_ratio: 0.6,
            border: 2,
            max_step_px: 3.0,
            min_run_columns: 5,
            centroid_floor: 0.35,
            min_falloff: 0.25,
        }
    }
}

/// One stripe centre: column `u` (integer pixel centre) and sub-pixel row `v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripePoint {
    pub u: f64,
    pub v: f64,
    /// Peak height above background, DN.
    pub peak: f32,
}

/// Why columns were rejected, summed over frames for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RejectCounts {
    pub no_stripe: u64,
    pub saturated: u64,
    pub reflection: u64,
    /// Centres dropped because they did not belong to a run of `min_run_columns`.
    pub isolated: u64,
}

impl RejectCounts {
    pub fn add(&mut self, other: &RejectCounts) {
        self.no_stripe += other.no_stripe;
        self.saturated += other.saturated;
        self.reflection += other.reflection;
        self.isolated += other.isolated;
    }
}

/// Extracts the stripe of one frame. Works row-major (one pass keeps each column's brightest
/// row) so the whole frame streams through the cache once.
pub fn extract_stripe(frame: &GrayFrame, cfg: &StripeConfig) -> (Vec<StripePoint>, RejectCounts) {
    let w = frame.width as usize;
    let h = frame.height as usize;
    let px = &frame.pixels;
    let mut rejects = RejectCounts::default();
    if w == 0 || h == 0 || px.len() < w * h {
        return (Vec::new(), rejects);
    }
    let mut best = vec![f32::MIN; w];
    let mut best_row = vec![0u32; w];
    for (r, row) in px.chunks_exact(w).take(h).enumerate() {
        // Branch-free selects so the loop vectorises.
        let r = r as u32;
        for ((b, br), &v) in best.iter_mut().zip(best_row.iter_mut()).zip(row) {
            let gt = v > *b;
            *b = if gt { v } else { *b };
            *br = if gt { r } else { *br };
        }
    }
    let hw = cfg.half_window;
    let gap = cfg.background_gap.max(hw + 1);
    // Second pass, also row-major: the highest peak of each column away from its stripe, each
    // candidate measured above its own local background: the HIGHER of the values `gap` rows to
    // either side, so only a value that stands above both sides counts. A stripe's own shoulder
    // `gap` rows out is below e^-6 of its peak, so a peak found here that is comparable to the
    // stripe is a second light source (a reflection). Measured against the stripe's background
    // instead, or against the lower side, a plain step in ambient light would pass for one:
    // where the stripe runs along a dark, shadowed surface next to brighter sand (the pipe's
    // end, a flange rim), or near the dark line of a block's edge (its side face seen edge-on,
    // 50 DN under the tops on either side), the bright side alone would reject the column. On
    // the block that lost the last 3–25 columns of a top at its side edges.
    let mut second = vec![f32::MIN; w];
    let mut second_row = vec![0u32; w];
    // Within `gap` rows of the top or bottom there is one side only, and a step in ambient
    // light there passes for a peak: on pipeline-b-defects at 1280×960 the bright flange rim in
    // the last rows under its dark face stood 41 DN "above" the face and threw away the dim
    // stripe on the pipe's flank in the same columns (177 columns a frame; a false opening).
    for (r, row) in px.chunks_exact(w).take(h).enumerate().skip(gap) {
        if r + gap >= h {
            break;
        }
        let above = &px[(r - gap) * w..(r - gap + 1) * w];
        let below = &px[(r + gap) * w..(r + gap + 1) * w];
        let r = r as u32;
        let columns = second.iter_mut().zip(second_row.iter_mut()).zip(&best_row);
        for ((((s, sr), &br), &v), (&a, &b)) in columns.zip(row).zip(above.iter().zip(below)) {
            // Branch-free, as in the first pass.
            let prominence = v - a.max(b);
            let higher = prominence > *s && r.abs_diff(br) as usize > gap;
            *s = if higher { prominence } else { *s };
            *sr = if higher { r } else { *sr };
        }
    }
    let at = |r: usize, c: usize| px[r * w + c];
    let sat = frame.saturation - 0.5;
    // Whether row r0 of column c holds a stripe's peak: its height above the local background
    // and that background, the lower of the two sides `gap` rows out, so a stripe edge on one
    // side or a bright texture patch does not lift it.
    let stripe_peak = |r0: usize, c: usize| -> Result<(f32, f32), Reject> {
        let side = |r: Option<usize>| r.filter(|&r| r < h).map(|r| at(r, c));
        let bg = match (side(r0.checked_sub(gap)), side(Some(r0 + gap))) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 0.0,
        };
        let top = at(r0, c);
        let height = top - bg;
        if height < cfg.min_peak_dn {
            return Err(Reject::NoStripe);
        }
        let (lo, hi) = (r0.saturating_sub(hw), (r0 + hw).min(h - 1));
        if (lo..=hi).filter(|&r| at(r, c) >= sat).count() > cfg.max_saturated {
            return Err(Reject::Saturated);
        }
        let falls_off =
            |r: Option<usize>| side(r).is_none_or(|v| top - v >= cfg.min_falloff * height);
        if falls_off(r0.checked_sub(hw)) && falls_off(Some(r0 + hw)) {
            Ok((height, bg))
        } else {
            Err(Reject::NoStripe)
        }
    };
    let mut out = Vec::with_capacity(w);
    for c in cfg.border..w.saturating_sub(cfg.border) {
        let peak = match stripe_peak(best_row[c] as usize, c) {
            Ok((height, _)) if second[c] >= cfg.reflection_ratio * height => {
                Err(Reject::Reflection)
            }
            Ok((height, bg)) => Ok((best_row[c] as usize, height, bg)),
            // The brightest pixel is no stripe (the lit face of a flange higher in the image,
            // 10 DN brighter than a dim stripe on the pipe's flank): the most prominent peak
            // away from it is judged in its place. Where the brightest pixel is a peak, a
            // second one this prominent makes the column ambiguous instead.
            Err(Reject::NoStripe) if second[c] >= cfg.min_peak_dn => {
                let r = second_row[c] as usize;
                stripe_peak(r, c).map(|(height, bg)| (r, height, bg))
            }
            Err(why) => Err(why),
        };
        let (r0, height, bg) = match peak {
            Ok(p) => p,
            Err(why) => {
                match why {
                    Reject::NoStripe => rejects.no_stripe += 1,
                    Reject::Saturated => rejects.saturated += 1,
                    Reject::Reflection => rejects.reflection += 1,
                }
                continue;
            }
        };
        let (lo, hi) = (r0.saturating_sub(hw), (r0 + hw).min(h - 1));
        // Background under the stripe: the straight line between the two sides, each side the
        // mean of the two rows just beyond `gap` (rows outside the image skipped), so a sloping
        // ambient gradient does not drag the centre toward its bright side.
        let side_mean = |r: isize, step: isize| {
            let (mut sum, mut n) = (0.0f32, 0u32);
            for x in [r, r + step] {
                if x >= 0 && (x as usize) < h {
                    sum += at(x as usize, c);
                    n += 1;
                }
            }
            (n > 0).then(|| sum / n as f32)
        };
        let (up, down) = (r0 as isize - gap as isize, (r0 + gap) as isize);
        let (bg_up, bg_down) = match (side_mean(up, -1), side_mean(down, 1)) {
            (Some(a), Some(b)) => (a, b),
            (Some(a), None) => (a, a),
            (None, Some(b)) => (b, b),
            (None, None) => (bg, bg),
        };
        let floor = cfg.centroid_floor * height;
        let samples: Vec<(f64, f64)> = (lo..=hi)
            .filter_map(|r| {
                let f = (r as f32 - up as f32) / (down - up) as f32;
                let y = at(r, c) - (bg_up + (bg_down - bg_up) * f);
                (y > floor).then_some(((r as f64) - r0 as f64, y as f64))
            })
            .collect();
        let Some(dv) = gaussian_centre(&samples) else {
            rejects.no_stripe += 1;
            continue;
        };
        out.push(StripePoint {
            u: c as f64,
            v: r0 as f64 + dv,
            peak: height,
        });
    }
    let kept = keep_long_runs(&out, cfg);
    rejects.isolated += (out.len() - kept.len()) as u64;
    (kept, rejects)
}

/// Why a column holds no stripe centre.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reject {
    NoStripe,
    Saturated,
    Reflection,
}

/// Sub-pixel centre (relative row) of a Gaussian profile from background-free samples
/// (row offset, intensity): a weighted least-squares parabola through log intensity, which is
/// exact for a Gaussian. Weights y² make each sample count by its signal-to-noise ratio
/// (the error of log y is σ/y). Falls back to the centroid when the fit is not a peak.
fn gaussian_centre(samples: &[(f64, f64)]) -> Option<f64> {
    let (sw, swr) = samples
        .iter()
        .fold((0.0, 0.0), |(a, b), &(r, y)| (a + y, b + y * r));
    if sw <= 0.0 {
        return None;
    }
    let centroid = swr / sw;
    if samples.len() < 3 {
        return Some(centroid);
    }
    // Normal equations of [1 r r²]·(a b c) = ln y.
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = nalgebra::Vector3::<f64>::zeros();
    for &(r, y) in samples {
        let w = y * y;
        let row = nalgebra::Vector3::new(1.0, r, r * r);
        m += w * row * row.transpose();
        rhs += w * y.ln() * row;
    }
    let coef = m.lu().solve(&rhs)?;
    let (b, c) = (coef[1], coef[2]);
    let lo = samples.first()?.0;
    let hi = samples.last()?.0;
    if c < 0.0 {
        let centre = -b / (2.0 * c);
        if centre >= lo && centre <= hi {
            return Some(centre);
        }
    }
    Some(centroid)
}

/// Keeps the centres that belong to runs of at least `min_run_columns` adjacent columns
/// (one skipped column allowed) whose rows change by at most `max_step_px` per step.
fn keep_long_runs(points: &[StripePoint], cfg: &StripeConfig) -> Vec<StripePoint> {
    let mut kept = Vec::with_capacity(points.len());
    let mut start = 0;
    for i in 1..=points.len() {
        let breaks = i == points.len()
            || points[i].u - points[i - 1].u > 2.0
            || (points[i].v - points[i - 1].v).abs() > cfg.max_step_px;
        if breaks {
            if i - start >= cfg.min_run_columns {
                kept.extend_from_slice(&points[start..i]);
            }
            start = i;
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_with_stripe(
        w: usize,
        h: usize,
        centre: impl Fn(usize) -> f64,
        sigma: f64,
    ) -> GrayFrame {
        let mut pixels = vec![20.0f32; w * h];
        for c in 0..w {
            let v0 = centre(c);
            // Pixel-integrated Gaussian: average of 16 sub-samples per pixel.
            for r in 0..h {
                let mut acc = 0.0;
                for s in 0..16 {
                    let y = r as f64 - 0.5 + (s as f64 + 0.5) / 16.0;
                    acc += (-(y - v0).powi(2) / (2.0 * sigma * sigma)).exp();
                }
                pixels[r * w + c] += (180.0 * acc / 16.0) as f32;
            }
        }
        GrayFrame {
            stamp_ns: 0,
            width: w as u32,
            height: h as u32,
            pixels,
            saturation: 255.0,
        }
    }

    /// Repaints every pixel from its row and its stripe-frame value.
    fn repaint(f: &mut GrayFrame, paint: impl Fn(usize, f32) -> f32) {
        let w = f.width as usize;
        for (i, v) in f.pixels.iter_mut().enumerate() {
            *v = paint(i / w, *v);
        }
    }

    #[test]
    fn centre_is_sub_pixel_accurate_on_an_analytic_stripe() {
        let truth = |c: usize| 30.0 + 0.137 * c as f64;
        let f = frame_with_stripe(64, 80, truth, 1.3);
        let (pts, rej) = extract_stripe(&f, &StripeConfig::default());
        assert_eq!(pts.len(), 60);
        assert_eq!(rej, RejectCounts::default());
        let worst = pts
            .iter()
            .map(|p| (p.v - truth(p.u as usize)).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.01, "worst error {worst} px");
    }

    #[test]
    fn a_dark_line_near_the_stripe_is_no_reflection() {
        // As on the block: a 90 DN stripe on a 100 DN top, and 9 rows away the dark line
        // (30 DN) of an edge seen edge-on. The rows beside the line stand 70 DN above it but
        // not above the surface on their other side.
        let w = 30;
        let mut f = frame_with_stripe(w, 60, |_| 20.0, 1.2);
        repaint(&mut f, |r, v| {
            if (29..32).contains(&r) {
                30.0
            } else {
                100.0 + 0.5 * (v - 20.0)
            }
        });
        let (pts, rej) = extract_stripe(&f, &StripeConfig::default());
        assert_eq!(rej.reflection, 0, "{rej:?}");
        assert_eq!(pts.len(), w - 4);
    }

    #[test]
    fn a_bright_band_at_the_image_border_is_no_reflection() {
        // As on pipeline-b-defects at 1280×960: a dim stripe (40 DN over 20) on the pipe's
        // flank, and in the last rows of the image a flange rim 50 DN brighter than its dark
        // face above. Within `gap` rows of the border the rim has no second side to stand
        // above; measured against the face alone it passed for a peak and threw the stripe
        // away in every such column.
        let (w, h) = (30, 80);
        let mut f = frame_with_stripe(w, h, |_| 30.0, 1.2);
        repaint(&mut f, |r, v| {
            if r >= h - 4 {
                55.0
            } else if r >= h - 16 {
                5.0
            } else {
                20.0 + (v - 20.0) * 40.0 / 180.0
            }
        });
        let (pts, rej) = extract_stripe(&f, &StripeConfig::default());
        assert_eq!(rej.reflection, 0, "{rej:?}");
        assert_eq!(pts.len(), w - 4);
        assert!(pts.iter().all(|p| (p.v - 30.0).abs() < 0.05), "{pts:?}");
    }

    #[test]
    fn the_lit_edge_of_a_bright_face_is_no_stripe_and_the_dim_stripe_below_it_is() {
        // As on pipeline-b-defects (seed 2): a flange's lit face (85–95 DN, brightest at its
        // rim) ends in a step onto its dark side (50 DN), and the dim stripe (30 DN over the
        // pipe's 50) lies lower in the same columns. The face's last bright rows are each
        // column's brightest pixels and stand 45 DN above the dark side; taken for the stripe
        // they were triangulated 114 mm above the pipe, and the stripe was lost.
        let (w, h) = (30, 80);
        let mut f = frame_with_stripe(w, h, |_| 60.0, 1.3);
        repaint(&mut f, |r, v| {
            if r < 25 {
                85.0 + 0.4 * r as f32
            } else {
                50.0 + (v - 20.0) * 30.0 / 180.0
            }
        });
        let (pts, rej) = extract_stripe(&f, &StripeConfig::default());
        assert_eq!(pts.len(), w - 4, "{rej:?}");
        assert!(pts.iter().all(|p| (p.v - 60.0).abs() < 0.05), "{pts:?}");
    }

    #[test]
    fn empty_saturated_and_double_columns_are_rejected() {
        let w = 40;
        let mut f = frame_with_stripe(w, 60, |_| 20.0, 1.0);
        // Column 5: no stripe.
        for r in 0..60 {
            f.pixels[r * w + 5] = 20.0;
        }
        // Column 8: saturated plateau.
        for r in 18..23 {
            f.pixels[r * w + 8] = 255.0;
        }
        // Column 11: a reflection as bright as the stripe, far below it.
        f.pixels[45 * w + 11] = f.pixels[20 * w + 11];
        // Column 14: the stripe is missing and a lone bright speck sits far from it.
        for r in 0..60 {
            f.pixels[r * w + 14] = 20.0;
        }
        f.pixels[50 * w + 14] = 120.0;
        let (pts, rej) = extract_stripe(&f, &StripeConfig::default());
        assert_eq!(rej.no_stripe, 1);
        assert_eq!(rej.saturated, 1);
        assert_eq!(rej.reflection, 1);
        assert_eq!(rej.isolated, 1);
        assert_eq!(pts.len(), 36 - 4);
    }
}
