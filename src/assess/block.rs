//! Dimensions of the stepped calibration block (paper table 9) from a world-frame cloud.
//!
//! The block stands on a flat floor: three tiers, each narrower along the block's length than
//! the one below, all of one width. The scanner sees the floor and the three tier tops; its
//! profiles (one per camera frame) run across the block. Stages: floor plane (robust) → tier
//! tops as the three levels the heights above it pile up at → the block's heading from the tops'
//! footprint, refined by the tops' long edges → widths from each profile's ends on a top,
//! lengths from where the sheet's passes cross a top's front and back edges, heights from the
//! levels. A width's edges are taken half a sample beyond the last sample on a top (the true
//! edge lies anywhere in the gap to the next sample), which removes the half-spacing bias of
//! extreme samples; a length's edges lie between the sheet centres of the last frame on the
//! top and the next, intersected over the passes (see `strip_length`).
use super::median;
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Every tunable of [`measure_block`], with its default.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockConfig {
    /// Height histogram bin. Default 0.5 mm: finer than the noise of one level (≈ 0.1–0.3 mm)
    /// is pointless, coarser blurs the floor's tilt residue into neighbouring bins.
    pub level_bin_mm: f64,
    /// A level holds at least this share of the points (the floor: of all points; a tier top:
    /// of the points above the floor) in its histogram peak. Default 0.02: the smallest top
    /// (tier 3, 50 × 60 mm) holds ≈ 30 % of the points above the floor; walls and strays
    /// spread over many bins and stay below it.
    pub min_level_fraction: f64,
    /// Points within this height of a level's centre belong to it (before the robust refit,
    /// which then keeps 3.5 robust sigmas). Default 2 mm: far above the noise, far below the
    /// 25 mm steps.
    pub level_band_mm: f64,
    /// Levels closer than this are one level. Default 5 mm.
    pub min_step_mm: f64,
    /// Profiles within this distance of a top's ends along the block, or of the start of the
    /// tier above, are not used for widths (the stripe there straddles an edge). Default 2 mm.
    pub end_margin_mm: f64,
    /// A profile needs this many points on a top to give a width. Default 20.
    pub min_profile_points: usize,
    /// Across-track strips (from the block's centreline, mm) where the tier-1 lengths are
    /// measured: `Y1` on the left (+v) and `Y2` on the right. Defaults [10, 25] and [−25, −10]
    /// (the contract's strips: clear of the side edges, where the sheet grazes).
    pub left_strip_mm: [f64; 2],
    pub right_strip_mm: [f64; 2],
    /// Strip of the tier-3 length `Y3`. Default [−25, 25].
    pub centre_strip_mm: [f64; 2],
    /// Profiles used at each end of a top to measure the local profile spacing. Default 8.
    pub spacing_profiles: usize,
    /// The three tops must hold this share of the points above the floor, or the cloud is not
    /// a block. Default 0.6: a block scan's walls and strays are a few %, while a pipe's
    /// surface spreads over every height and three 4 mm bands hold a small part of it.
    pub min_top_share: f64,
}

impl Default for BlockConfig {
    fn default() -> Self {
        BlockConfig {
            level_bin_mm: 0.5,
            min_level_fraction: 0.02,
            level_band_mm: 2.0,
            min_step_mm: 5.0,
            end_margin_mm: 2.0,
            min_profile_points: 20,
            left_strip_mm: [10.0, 25.0],
            right_strip_mm: [-25.0, -10.0],
            centre_strip_mm: [-25.0, 25.0],
            spacing_profiles: 8,
            min_top_share: 0.6,
        }
    }
}

/// One measured dimension (report.json `dimensions[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dimension {
    /// `X1`…`X3`, `Y1`…`Y3`, `Z1`…`Z3`.
    pub name: String,
    pub description: String,
    pub measured_mm: f64,
    /// One standard deviation from the points' own scatter and the sampling (the gap in which
    /// an edge can lie); calibration and pose errors are not in it.
    pub uncertainty_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockMeasurement {
    pub dimensions: Vec<Dimension>,
    /// Heading of the block's length in the world frame (from world +x, about the floor
    /// normal), degrees.
    pub yaw_deg: f64,
    /// Robust sigma of the floor points about the floor plane, mm.
    pub floor_sigma_mm: f64,
    /// Points on the floor and on each tier top.
    pub level_points: [usize; 4],
    pub warnings: Vec<String>,
}

/// A tier-top point in the block frame: u along the block, v across (left +), mm.
#[derive(Debug, Clone, Copy)]
struct Local {
    u: f64,
    v: f64,
    /// Height above the floor plane, mm.
    h: f64,
    frame: u32,
}

/// Measures the block's table-9 dimensions. `points` are world-frame metres (z up), `frames`
/// the camera frame of each point (its profile); non-finite points are skipped.
///
/// Errors: [`Error::Input`] when the cloud holds no floor and three tier tops, or a top too
/// sparse to measure; [`Error::Usage`] when `frames` does not match `points`.
pub fn measure_block(
    points: &[Point3<f64>],
    frames: &[u32],
    cfg: &BlockConfig,
) -> Result<BlockMeasurement> {
    if frames.len() != points.len() {
        return Err(Error::Usage(format!(
            "measure_block: {} points but {} frame indices",
            points.len(),
            frames.len()
        )));
    }
    let (pts, frames): (Vec<Vector3<f64>>, Vec<u32>) = points
        .iter()
        .zip(frames)
        .filter(|(p, _)| p.coords.iter().all(|c| c.is_finite()))
        .map(|(p, &f)| (p.coords * 1e3, f))
        .unzip();
    let mut warnings = Vec::new();
    let (normal, offset, floor_sigma) = floor_plane(&pts, cfg)?;
    let heights: Vec<f64> = pts.iter().map(|p| normal.dot(p) + offset).collect();
    let tiers = tier_levels(&heights, cfg)?;
    let floor_idx = level_members(&heights, 0.0, floor_sigma, cfg);
    let mut tier_idx: Vec<Vec<usize>> = Vec::new();
    let mut tier_h = [0.0f64; 3];
    let mut tier_se = [0.0f64; 3];
    for (k, &level) in tiers.iter().enumerate() {
        let (centre, sigma) = robust_level(&heights, level, cfg);
        let idx = level_members(&heights, centre, sigma, cfg);
        let hs: Vec<f64> = idx.iter().map(|&i| heights[i]).collect();
        tier_h[k] = mean(&hs);
        tier_se[k] = std_dev(&hs) / (hs.len().max(1) as f64).sqrt();
        tier_idx.push(idx);
    }
    let above = heights.iter().filter(|&&h| h > cfg.min_step_mm).count();
    let on_tops: usize = tier_idx.iter().map(Vec::len).sum();
    if (on_tops as f64) < cfg.min_top_share * above as f64 {
        return Err(Error::input(
            std::path::Path::new("cloud"),
            format!(
                "not a stepped block: the three flattest levels hold {on_tops} of the {above} \
                 points above the floor (a block's tops hold most of them)"
            ),
        ));
    }
    let floor_hs: Vec<f64> = floor_idx.iter().map(|&i| heights[i]).collect();
    let floor_h = mean(&floor_hs);
    let floor_se = std_dev(&floor_hs) / (floor_hs.len().max(1) as f64).sqrt();

    // The block frame: z the floor normal, u the long axis of the tops' footprint.
    let ex = {
        let x = Vector3::x() - normal * normal.x;
        if x.norm() > 1e-6 {
            x.normalize()
        } else {
            normal.cross(&Vector3::y()).normalize()
        }
    };
    let ey = normal.cross(&ex);
    let top_xy: Vec<Vector2<f64>> = tier_idx
        .iter()
        .flatten()
        .map(|&i| Vector2::new(ex.dot(&pts[i]), ey.dot(&pts[i])))
        .collect();
    let mut yaw = principal_heading(&top_xy);
    let to_local = |yaw: f64, i: usize| {
        let (s, c) = yaw.sin_cos();
        let (x, y) = (ex.dot(&pts[i]), ey.dot(&pts[i]));
        Local {
            u: c * x + s * y,
            v: -s * x + c * y,
            h: heights[i],
            frame: frames[i],
        }
    };
    let mut tops: Vec<Vec<Local>> = Vec::new();
    let mut widths = Vec::new();
    // Twice: the second pass corrects the heading by the slope the first found along the
    // tops' long edges (a footprint's principal axis leans toward denser-sampled corners).
    for pass in 0..2 {
        tops = tier_idx
            .iter()
            .map(|idx| idx.iter().map(|&i| to_local(yaw, i)).collect())
            .collect();
        let extents: Vec<[f64; 2]> = tops.iter().map(|t| u_extent(t)).collect::<Result<_>>()?;
        widths = Vec::new();
        let mut slopes = Vec::new();
        for k in 0..3 {
            // Tier k's top is exposed outside tier k+1's extent.
            let covered = extents.get(k + 1).copied();
            let w = profile_widths(&tops[k], extents[k], covered, cfg);
            if w.widths.len() < 3 {
                return Err(Error::input(
                    std::path::Path::new("cloud"),
                    format!(
                        "tier {} top: only {} profiles cross it fully; too few to measure its width",
                        k + 1,
                        w.widths.len()
                    ),
                ));
            }
            slopes.extend(w.slope);
            widths.push(w);
        }
        if pass == 0 && !slopes.is_empty() {
            yaw += mean(&slopes).atan();
        }
    }
    // The block's centreline, from tier 1's edges, places the length strips.
    let centre_v = widths[0].centre_v;
    let mut dims = Vec::new();
    for (k, w) in widths.iter().enumerate() {
        dims.push(Dimension {
            name: format!("X{}", k + 1),
            description: format!("width of the top of tier {} (across the block)", k + 1),
            measured_mm: w.width,
            uncertainty_mm: w.se,
        });
    }
    let strip = |s: [f64; 2]| [centre_v + s[0], centre_v + s[1]];
    let lengths = [
        (
            0,
            strip(cfg.left_strip_mm),
            "Y1",
            "length of tier 1's top along its left side",
        ),
        (
            0,
            strip(cfg.right_strip_mm),
            "Y2",
            "length of tier 1's top along its right side",
        ),
        (
            2,
            strip(cfg.centre_strip_mm),
            "Y3",
            "length of tier 3's top",
        ),
    ];
    for (k, band, name, description) in lengths {
        let (len, unc) = strip_length(&tops[k], band, cfg).ok_or_else(|| {
            Error::input(
                std::path::Path::new("cloud"),
                format!("{name}: too few profiles on tier {} in its strip", k + 1),
            )
        })?;
        dims.push(Dimension {
            name: name.into(),
            description: description.into(),
            measured_mm: len,
            uncertainty_mm: unc,
        });
    }
    let lower = [
        (floor_h, floor_se),
        (tier_h[0], tier_se[0]),
        (tier_h[1], tier_se[1]),
    ];
    for k in 0..3 {
        let what = match k {
            0 => "tier 1 top above the floor".to_string(),
            _ => format!("tier {} top above tier {} top", k + 1, k),
        };
        dims.push(Dimension {
            name: format!("Z{}", k + 1),
            description: what,
            measured_mm: tier_h[k] - lower[k].0,
            uncertainty_mm: tier_se[k].hypot(lower[k].1),
        });
    }
    if floor_idx.len() < 100 {
        warnings.push(format!(
            "only {} floor points: Z1 rests on a thin floor sample",
            floor_idx.len()
        ));
    }
    Ok(BlockMeasurement {
        dimensions: dims,
        yaw_deg: yaw.to_degrees(),
        floor_sigma_mm: floor_sigma,
        level_points: [
            floor_idx.len(),
            tier_idx[0].len(),
            tier_idx[1].len(),
            tier_idx[2].len(),
        ],
        warnings,
    })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn std_dev(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt()
}

/// Median and MAD-based sigma.
fn median_sigma(v: &[f64]) -> (f64, f64) {
    let mut w = v.to_vec();
    let m = median(&mut w);
    let mut dev: Vec<f64> = v.iter().map(|x| (x - m).abs()).collect();
    (m, 1.4826 * median(&mut dev))
}

/// Peaks of a height histogram holding at least `min_count` points, lowest first: (centre,
/// count), merged when closer than `min_step`.
fn histogram_levels(
    heights: &[f64],
    bin: f64,
    min_count: usize,
    min_step: f64,
) -> Vec<(f64, usize)> {
    let mut hist: BTreeMap<i64, usize> = BTreeMap::new();
    for &h in heights {
        *hist.entry((h / bin).floor() as i64).or_insert(0) += 1;
    }
    // Weighted three-bin sums, so a level split across a bin boundary still counts whole and
    // a level inside one bin still peaks there.
    let count = |b: i64| -> usize {
        let at = |k: i64| hist.get(&k).copied().unwrap_or(0);
        at(b - 1) + 2 * at(b) + at(b + 1)
    };
    let mut peaks: Vec<(f64, usize)> = Vec::new();
    let candidates: std::collections::BTreeSet<i64> =
        hist.keys().flat_map(|&b| [b - 1, b, b + 1]).collect();
    for b in candidates {
        let c = count(b);
        if c >= 2 * min_count && c >= count(b - 1) && c > count(b + 1) {
            peaks.push(((b as f64 + 0.5) * bin, c / 2));
        }
    }
    let mut merged: Vec<(f64, usize)> = Vec::new();
    for p in peaks {
        match merged.last_mut() {
            Some(last) if p.0 - last.0 < min_step => {
                if p.1 > last.1 {
                    *last = p;
                }
            }
            _ => merged.push(p),
        }
    }
    merged
}

/// The floor: the lowest well-populated height level, refined to a plane by least squares over
/// its points with MAD rejection. Returns the plane's unit normal (z up), offset (mm; height of
/// a point p is n·p + offset, 0 on the floor) and the floor's robust sigma.
fn floor_plane(pts: &[Vector3<f64>], cfg: &BlockConfig) -> Result<(Vector3<f64>, f64, f64)> {
    let min_count = ((pts.len() as f64 * cfg.min_level_fraction) as usize).max(30);
    let no_floor = |why: String| Error::input(std::path::Path::new("cloud"), why);
    let mut normal = Vector3::z();
    let mut offset;
    // Coarse bins first: a tilted world frame (fused attitude) spreads the floor over a few mm.
    let zs: Vec<f64> = pts.iter().map(|p| p.z).collect();
    let levels = histogram_levels(&zs, 4.0 * cfg.level_bin_mm, min_count, cfg.min_step_mm);
    let first = levels.first().ok_or_else(|| {
        no_floor(format!(
            "no height level holds {min_count} of {} points",
            pts.len()
        ))
    })?;
    offset = -first.0;
    let mut band = 2.0 * cfg.level_band_mm;
    let mut sigma = band;
    for _ in 0..6 {
        let near: Vec<Vector3<f64>> = pts
            .iter()
            .filter(|p| (normal.dot(p) + offset).abs() <= band)
            .copied()
            .collect();
        if near.len() < 3 {
            return Err(no_floor("no floor points".into()));
        }
        let c = near.iter().sum::<Vector3<f64>>() / near.len() as f64;
        let cov: Matrix3<f64> = near.iter().map(|p| (p - c) * (p - c).transpose()).sum();
        let eig = SymmetricEigen::new(cov);
        let i = eig.eigenvalues.imin();
        let mut n: Vector3<f64> = eig.eigenvectors.column(i).into_owned();
        if n.z < 0.0 {
            n = -n;
        }
        if n.z < 0.9 {
            return Err(no_floor(format!(
                "the lowest level is tilted {:.0}° from the world's up axis: not a floor",
                n.z.acos().to_degrees()
            )));
        }
        normal = n;
        offset = -n.dot(&c);
        let residuals: Vec<f64> = near.iter().map(|p| normal.dot(p) + offset).collect();
        sigma = median_sigma(&residuals).1.max(1e-3);
        band = (3.5 * sigma)
            .min(cfg.level_band_mm)
            .max(4.0 * cfg.level_bin_mm.min(0.25));
    }
    Ok((normal, offset, sigma))
}

/// The three tier tops: the levels above the floor, highest three by count, lowest first.
fn tier_levels(heights: &[f64], cfg: &BlockConfig) -> Result<[f64; 3]> {
    let above: Vec<f64> = heights
        .iter()
        .copied()
        .filter(|&h| h > cfg.min_step_mm)
        .collect();
    // A share of the points above the floor: the floor's own count (it may be most of the
    // scan) says nothing about how populated a top must be.
    let min_count = ((above.len() as f64 * cfg.min_level_fraction) as usize).max(30);
    let mut levels = histogram_levels(&above, cfg.level_bin_mm, min_count, cfg.min_step_mm);
    if levels.len() < 3 {
        return Err(Error::input(
            std::path::Path::new("cloud"),
            format!(
                "found {} level(s) above the floor holding ≥ {min_count} points; a stepped block \
                 has three tier tops",
                levels.len()
            ),
        ));
    }
    levels.sort_by_key(|l| std::cmp::Reverse(l.1));
    let mut top3: Vec<f64> = levels[..3].iter().map(|l| l.0).collect();
    top3.sort_by(f64::total_cmp);
    Ok([top3[0], top3[1], top3[2]])
}

/// A level's robust centre and sigma from the points within the band of `level`.
fn robust_level(heights: &[f64], level: f64, cfg: &BlockConfig) -> (f64, f64) {
    let mut centre = level;
    let mut sigma = cfg.level_band_mm;
    for _ in 0..4 {
        let band = (3.5 * sigma).min(cfg.level_band_mm);
        let near: Vec<f64> = heights
            .iter()
            .copied()
            .filter(|h| (h - centre).abs() <= band)
            .collect();
        if near.len() < 3 {
            break;
        }
        let (m, s) = median_sigma(&near);
        centre = m;
        sigma = s.max(1e-3);
    }
    (centre, sigma)
}

fn level_members(heights: &[f64], centre: f64, sigma: f64, cfg: &BlockConfig) -> Vec<usize> {
    let band = (3.5 * sigma).min(cfg.level_band_mm);
    (0..heights.len())
        .filter(|&i| (heights[i] - centre).abs() <= band)
        .collect()
}

/// Heading (rad from +x, within ±90°) of the principal axis of a footprint.
fn principal_heading(xy: &[Vector2<f64>]) -> f64 {
    let c = xy.iter().sum::<Vector2<f64>>() / xy.len().max(1) as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in xy {
        let d = p - c;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    0.5 * (2.0 * sxy).atan2(sxx - syy)
}

/// Extent of a top along u, from the 0.5 % and 99.5 % quantiles (strays cannot stretch it).
fn u_extent(top: &[Local]) -> Result<[f64; 2]> {
    if top.len() < 10 {
        return Err(Error::input(
            std::path::Path::new("cloud"),
            format!("a tier top holds only {} points", top.len()),
        ));
    }
    let mut u: Vec<f64> = top.iter().map(|p| p.u).collect();
    u.sort_by(f64::total_cmp);
    let q = |f: f64| u[((u.len() - 1) as f64 * f).round() as usize];
    Ok([q(0.005), q(0.995)])
}

/// Points of each profile (camera frame), in frame order.
fn by_profile<'a>(points: impl Iterator<Item = &'a Local>) -> BTreeMap<u32, Vec<Local>> {
    let mut m: BTreeMap<u32, Vec<Local>> = BTreeMap::new();
    for p in points {
        m.entry(p.frame).or_default().push(*p);
    }
    m
}

struct Widths {
    widths: Vec<f64>,
    width: f64,
    se: f64,
    centre_v: f64,
    /// Mean slope dv/du of the two long edges over the profiles, when it could be fitted.
    slope: Option<f64>,
}

/// Widths of a top from its profiles clear of its ends and of the tier above: each profile's
/// extreme samples moved out by half its sample spacing.
fn profile_widths(
    top: &[Local],
    extent: [f64; 2],
    covered: Option<[f64; 2]>,
    cfg: &BlockConfig,
) -> Widths {
    let m = cfg.end_margin_mm;
    let usable = |u: f64| {
        u > extent[0] + m
            && u < extent[1] - m
            && covered.is_none_or(|c| u < c[0] - m || u > c[1] + m)
    };
    let mut widths = Vec::new();
    let mut edges: Vec<(f64, f64, f64)> = Vec::new();
    for (_, mut prof) in by_profile(top.iter()) {
        if prof.len() < cfg.min_profile_points {
            continue;
        }
        let mut us: Vec<f64> = prof.iter().map(|p| p.u).collect();
        let u = median(&mut us);
        if !usable(u) {
            continue;
        }
        prof.sort_by(|a, b| a.v.total_cmp(&b.v));
        let mut gaps: Vec<f64> = prof.windows(2).map(|w| w[1].v - w[0].v).collect();
        let spacing = median(&mut gaps);
        // A profile broken by a gap (a shadow, a missed stretch) does not span the top.
        if gaps.iter().any(|&g| g > 10.0 * spacing.max(0.05)) {
            continue;
        }
        let (lo, hi) = (
            prof[0].v - 0.5 * spacing,
            prof[prof.len() - 1].v + 0.5 * spacing,
        );
        widths.push(hi - lo);
        edges.push((u, lo, hi));
    }
    // Robust mean: widths within 3 robust sigmas of the median.
    let (med, sig) = median_sigma(&widths);
    let keep: Vec<usize> = (0..widths.len())
        .filter(|&i| (widths[i] - med).abs() <= 3.0 * sig.max(0.01))
        .collect();
    let kept: Vec<f64> = keep.iter().map(|&i| widths[i]).collect();
    let kept_edges: Vec<(f64, f64, f64)> = keep.iter().map(|&i| edges[i]).collect();
    let width = mean(&kept);
    let se = std_dev(&kept) / (kept.len().max(1) as f64).sqrt();
    let centre_v = mean(
        &kept_edges
            .iter()
            .map(|e| 0.5 * (e.1 + e.2))
            .collect::<Vec<_>>(),
    );
    let slope = line_slope(&kept_edges.iter().map(|e| (e.0, e.1)).collect::<Vec<_>>())
        .zip(line_slope(
            &kept_edges.iter().map(|e| (e.0, e.2)).collect::<Vec<_>>(),
        ))
        .map(|(a, b)| 0.5 * (a + b));
    Widths {
        widths: kept,
        width,
        se,
        centre_v,
        slope,
    }
}

/// Least-squares slope of y on x; None when x does not spread.
fn line_slope(xy: &[(f64, f64)]) -> Option<f64> {
    if xy.len() < 3 {
        return None;
    }
    let mx = xy.iter().map(|p| p.0).sum::<f64>() / xy.len() as f64;
    let my = xy.iter().map(|p| p.1).sum::<f64>() / xy.len() as f64;
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 1.0).then(|| sxy / sxx)
}

/// Length of a top within an across-track strip, from where the light sheet crosses its front
/// and back edges. Returns (length, uncertainty), mm.
///
/// Each frame's sheet meets the top along one profile; between frames the sheet moves smoothly
/// (the platform's travel, the servo's sweep), so within one pass of the sheet over the top its
/// centre's position along the block is a smooth function of the frame index. A top's edge lies
/// between the centre of the last frame of a pass whose sheet lands on the top and the centre of
/// the next frame, whose sheet has left it. Both centres come from the line of position against
/// frame through the clean profiles just inside the end, never from the end profiles' own
/// points: a sheet straddling the edge lights the top and the face beside it in one blurred
/// stripe, which pulls its centroid inward (0.1–0.25 mm on the simulated block) and lifts or
/// lowers it by up to a few mm (the nearest profile often falls out of the top's level band;
/// that frame then counts as off the top, which is where most of its sheet is). Every pass that
/// crosses an edge gives such an interval; the edge lies in all of them, so the estimate is the
/// middle of their intersection and its uncertainty the intersection's width / √12. Passes of a
/// sweep interleave, so the intersection is much narrower than one pass's profile spacing.
fn strip_length(top: &[Local], strip: [f64; 2], cfg: &BlockConfig) -> Option<(f64, f64)> {
    let mut profiles: Vec<Profile> =
        by_profile(top.iter().filter(|p| p.v >= strip[0] && p.v <= strip[1]))
            .into_iter()
            .filter(|(_, prof)| prof.len() >= 3)
            .map(|(frame, prof)| {
                let mut u: Vec<f64> = prof.iter().map(|p| p.u).collect();
                let h: Vec<f64> = prof.iter().map(|p| p.h).collect();
                Profile {
                    u: median(&mut u),
                    h: mean(&h),
                    frame,
                }
            })
            .collect();
    let k = cfg.spacing_profiles.max(2);
    if profiles.len() < 4 * k {
        return None;
    }
    // The level and the profiles' scatter about it, from the middle half along the block
    // (clear of both ends).
    profiles.sort_by(|a, b| a.u.total_cmp(&b.u));
    let n = profiles.len();
    let middle: Vec<f64> = profiles[n / 4..3 * n / 4].iter().map(|p| p.h).collect();
    let (level, scatter) = median_sigma(&middle);
    let pulled = |p: &Profile| (p.h - level).abs() > PULLED_SIGMAS * scatter.max(0.01);
    let (u_min, u_max) = (profiles[0].u, profiles[n - 1].u);
    let on_top: std::collections::BTreeSet<u32> = profiles.iter().map(|p| p.frame).collect();
    profiles.sort_by_key(|p| p.frame);

    // Edge intervals: [lo, hi] of the front (index 0) and back (index 1) edge.
    let mut bounds = [[f64::NEG_INFINITY, f64::INFINITY]; 2];
    let mut crossings = [0usize; 2];
    for pass in passes(&profiles) {
        for from_start in [true, false] {
            let seq: Vec<Profile> = if from_start {
                pass.to_vec()
            } else {
                pass.iter().rev().copied().collect()
            };
            let end = seq[0].frame;
            let Some(outer) = (if from_start {
                end.checked_sub(1)
            } else {
                end.checked_add(1)
            }) else {
                continue;
            };
            // The next frame still on the top: the sweep turned there, no edge was crossed.
            if on_top.contains(&outer) {
                continue;
            }
            let Some(centre) = centre_line(&seq, k, &pulled) else {
                continue;
            };
            let (c_on, c_off) = (centre(end as f64), centre(outer as f64));
            // The sheet must leave past every profile seen on the top, or the pass ended at a
            // gap in the data inside it.
            if c_off > c_on && c_off > u_max {
                bounds[1] = [bounds[1][0].max(c_on), bounds[1][1].min(c_off)];
                crossings[1] += 1;
            } else if c_off < c_on && c_off < u_min {
                bounds[0] = [bounds[0][0].max(c_off), bounds[0][1].min(c_on)];
                crossings[0] += 1;
            }
        }
    }
    // Without a crossing seen whole (a pass too short to fit, frames missing at the end), the
    // extreme profile moved out by half the profile spacing stands in for the middle of the gap.
    let spacing = {
        let mut by_u = profiles.clone();
        by_u.sort_by(|a, b| a.u.total_cmp(&b.u));
        let mut g: Vec<f64> = by_u.windows(2).map(|w| w[1].u - w[0].u).collect();
        median(&mut g)
    };
    if crossings[0] == 0 {
        bounds[0] = [u_min - spacing, u_min];
    }
    if crossings[1] == 0 {
        bounds[1] = [u_max, u_max + spacing];
    }
    let mid = |b: [f64; 2]| 0.5 * (b[0] + b[1]);
    let len = mid(bounds[1]) - mid(bounds[0]);
    // Each edge lies uniformly within its interval: σ = width / √12. Crossed bounds (the passes
    // disagree by a misjudged straddling frame) are as uncertain as their disagreement.
    let width = |b: [f64; 2]| (b[1] - b[0]).abs();
    let unc = width(bounds[0]).hypot(width(bounds[1])) / 12f64.sqrt();
    Some((len, unc))
}

/// A profile's points on a top within a strip.
#[derive(Debug, Clone, Copy)]
struct Profile {
    /// Median position along the block, mm.
    u: f64,
    /// Mean height above the floor, mm.
    h: f64,
    frame: u32,
}

/// A profile whose mean height is further than this many robust sigmas (of the profiles' mean
/// heights) from the top's level straddles the top's edge. 4: a flat top's profiles exceed it
/// by chance about once in 10⁴, while on the simulated block the straddling profiles stand out
/// by 10–80 sigmas.
const PULLED_SIGMAS: f64 = 4.0;

/// Passes of the sheet over a top: runs of profiles (in frame order) in consecutive frames, at
/// most one frame missing between neighbours, moving one way along the block.
fn passes(by_frame: &[Profile]) -> Vec<&[Profile]> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=by_frame.len() {
        let breaks = i == by_frame.len() || {
            let (a, b) = (&by_frame[i - 1], &by_frame[i]);
            let turned = i - start >= 2 && {
                let before = by_frame[i - 1].u - by_frame[i - 2].u;
                (b.u - a.u) * before < 0.0
            };
            b.frame - a.frame > 2 || turned
        };
        if breaks {
            out.push(&by_frame[start..i]);
            start = i;
        }
    }
    out
}

/// The sheet centre's position along the block against frame index, near one end of a pass:
/// the least-squares line through `k` clean profiles next to the end (`seq` runs from the end
/// inward). Profiles at the end that are off the level (`pulled`) or off the line of the ones
/// inside them (a straddling sheet's centroid pulled inward) are passed over, up to a quarter
/// of the pass or `k`, whichever is fewer. None when no run of `k` profiles lies on a line
/// within a quarter of their spacing, or they skip frames.
fn centre_line(
    seq: &[Profile],
    k: usize,
    pulled: &dyn Fn(&Profile) -> bool,
) -> Option<impl Fn(f64) -> f64> {
    let max_skip = (seq.len() / 4).min(k);
    let first_clean = seq.iter().position(|p| !pulled(p))?;
    for skip in first_clean..=max_skip {
        let window = seq.get(skip..skip + k)?;
        if window
            .windows(2)
            .any(|w| w[0].frame.abs_diff(w[1].frame) > 2)
        {
            continue;
        }
        let fu: Vec<(f64, f64)> = window.iter().map(|p| (p.frame as f64, p.u)).collect();
        let Some(slope) = line_slope(&fu) else {
            continue;
        };
        let mf = fu.iter().map(|p| p.0).sum::<f64>() / fu.len() as f64;
        let mu = fu.iter().map(|p| p.1).sum::<f64>() / fu.len() as f64;
        let step = (fu[fu.len() - 1].1 - fu[0].1).abs() / (fu.len() - 1) as f64;
        let max_residual = fu
            .iter()
            .map(|p| (p.1 - (mu + slope * (p.0 - mf))).abs())
            .fold(0.0, f64::max);
        if max_residual < 0.25 * step {
            return Some(move |frame: f64| mu + slope * (frame - mf));
        }
    }
    None
}
