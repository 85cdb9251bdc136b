//! Seabed as a robust quadratic surface z = f(x, y) fitted to per-cell low quantiles, plus a
//! level per slice across the cloud's long direction where the sand is terraced.
use nalgebra::{Point3, SMatrix, SVector};
use rayon::prelude::*;
use serde::Serialize;

use super::{median_mut, quantile_mut, PipeFitConfig};

/// z = c0 + c1 u + c2 v + c3 u² + c4 u v + c5 v², with u = (x − x0)/s, v = (y − y0)/s
/// (metres); normalised coordinates keep the fit well conditioned over any extent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeabedModel {
    pub origin: [f64; 2],
    pub scale_m: f64,
    pub coefficients: [f64; 6],
    /// Robust sigma of the seabed cells about the surface (sand relief plus noise).
    pub sigma_mm: f64,
    /// Grid cells that carried the fit / all occupied cells.
    pub cells_used: usize,
    pub cells: usize,
    /// Sand terraces the smooth surface cannot follow; `None` when it fits every slice.
    pub terraces: Option<SeabedTerraces>,
}

/// Levels added to the smooth surface per slice across the cloud's long direction: a pipe
/// buried along one stretch and spanning free along the next sits on sand that steps by
/// several centimetres, which a quadratic smooths into a slope that puts whole stretches of
/// sand among the pipe candidates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeabedTerraces {
    /// Unit horizontal direction the slices follow one another along (x, y).
    pub direction: [f64; 2],
    /// Position along `direction`, from the surface's origin, where the first slice starts (m).
    pub start_m: f64,
    pub slice_m: f64,
    /// Each slice's sand level above the smooth surface (m).
    pub levels_m: Vec<f64>,
}

impl SeabedTerraces {
    fn level_at(&self, along_m: f64) -> f64 {
        let k = ((along_m - self.start_m) / self.slice_m).floor();
        let last = self.levels_m.len().saturating_sub(1);
        let k = if k.is_finite() {
            k.clamp(0.0, last as f64) as usize
        } else {
            0
        };
        self.levels_m.get(k).copied().unwrap_or(0.0)
    }
}

impl SeabedModel {
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let u = (x - self.origin[0]) / self.scale_m;
        let v = (y - self.origin[1]) / self.scale_m;
        let smooth = eval(&self.coefficients, u, v);
        match &self.terraces {
            Some(t) => {
                let along =
                    t.direction[0] * (x - self.origin[0]) + t.direction[1] * (y - self.origin[1]);
                smooth + t.level_at(along)
            }
            None => smooth,
        }
    }
}

pub(crate) fn fit_seabed(
    pts: &[Point3<f64>],
    frames: Option<&[u32]>,
    cfg: &PipeFitConfig,
    warnings: &mut Vec<String>,
) -> SeabedModel {
    // Bounding box from quantiles, so far outliers cannot blow up the grid.
    let step = (pts.len() / 20_000).max(1);
    let mut xs: Vec<f64> = pts.iter().step_by(step).map(|p| p.x).collect();
    let mut ys: Vec<f64> = pts.iter().step_by(step).map(|p| p.y).collect();
    let (x_lo, x_hi) = (quantile_mut(&mut xs, 0.001), quantile_mut(&mut xs, 0.999));
    let (y_lo, y_hi) = (quantile_mut(&mut ys, 0.001), quantile_mut(&mut ys, 0.999));
    let extent = (x_hi - x_lo).max(y_hi - y_lo).max(1e-6);
    let cell = (cfg.seabed_cell_mm * 1e-3).max(extent / 1024.0);
    // Clamped before the cast: absurd coordinates must not overflow the grid size.
    let nx = ((x_hi - x_lo) / cell).floor().clamp(0.0, 1024.0) as usize + 1;
    let ny = ((y_hi - y_lo) / cell).floor().clamp(0.0, 1024.0) as usize + 1;

    let mut keyed: Vec<(u32, f64)> = pts
        .par_iter()
        .filter_map(|p| {
            let i = ((p.x - x_lo) / cell).floor();
            let j = ((p.y - y_lo) / cell).floor();
            if i < 0.0 || j < 0.0 || i >= nx as f64 || j >= ny as f64 {
                return None;
            }
            Some(((j as usize * nx + i as usize) as u32, p.z))
        })
        .collect();
    keyed.par_sort_unstable_by_key(|k| k.0);

    // (u, v, z) per cell with enough points for a meaningful quantile.
    let x0 = 0.5 * (x_lo + x_hi);
    let y0 = 0.5 * (y_lo + y_hi);
    let scale = (0.5 * extent).max(1e-3);
    let mut cells: Vec<[f64; 3]> = Vec::new();
    for (key, z) in run_quantiles(&keyed, 5, cfg.seabed_quantile) {
        let ci = (key as usize % nx) as f64;
        let cj = (key as usize / nx) as f64;
        let x = x_lo + (ci + 0.5) * cell;
        let y = y_lo + (cj + 0.5) * cell;
        cells.push([(x - x0) / scale, (y - y0) / scale, z]);
    }

    let flat = |z: f64, used: usize, total: usize| SeabedModel {
        origin: [x0, y0],
        scale_m: scale,
        coefficients: [z, 0.0, 0.0, 0.0, 0.0, 0.0],
        sigma_mm: 0.0,
        cells_used: used,
        cells: total,
        terraces: None,
    };
    if cells.len() < 8 {
        let mut all: Vec<f64> = pts.iter().step_by(step).map(|p| p.z).collect();
        let z = quantile_mut(&mut all, cfg.seabed_quantile);
        warnings.push(format!(
            "seabed poorly sampled ({} grid cells): taken as the level plane z = {z:.4} m",
            cells.len()
        ));
        return flat(z, cells.len(), cells.len());
    }

    // Asymmetric trimming: cells on the pipe sit far above the sand, so start from the lower
    // half and keep cells close to or below the surface.
    let mut zsorted: Vec<f64> = cells.iter().map(|c| c[2]).collect();
    let zmed = median_mut(&mut zsorted);
    let mut keep: Vec<bool> = cells.iter().map(|c| c[2] <= zmed).collect();
    let mut coef = [zmed, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut sigma = 0.0;
    for _ in 0..30 {
        let used = keep.iter().filter(|k| **k).count();
        let quadratic = used >= 12;
        let Some(c) = lsq(&cells, &keep, quadratic) else {
            break;
        };
        coef = c;
        let res: Vec<f64> = cells
            .iter()
            .map(|c| c[2] - eval(&coef, c[0], c[1]))
            .collect();
        let mut absr: Vec<f64> = res
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r.abs())
            .collect();
        // Floor: sub-millimetre sand must not make the trimming reject ordinary relief.
        sigma = (1.4826 * median_mut(&mut absr)).max(5e-4);
        let new_keep: Vec<bool> = res
            .iter()
            .map(|r| *r < 3.0 * sigma && *r > -6.0 * sigma)
            .collect();
        if new_keep == keep {
            break;
        }
        keep = new_keep;
    }
    let used = keep.iter().filter(|k| **k).count();
    if used < cells.len() / 4 {
        warnings.push(format!(
            "seabed fit rests on {used} of {} grid cells: the cloud may hold little seabed",
            cells.len()
        ));
    }
    let terraces = fit_terraces(pts, frames, [x0, y0], scale, &coef, cfg);
    SeabedModel {
        origin: [x0, y0],
        scale_m: scale,
        coefficients: coef,
        sigma_mm: sigma * 1e3,
        cells_used: used,
        cells: cells.len(),
        terraces,
    }
}

/// The slices' levels about the smooth surface, or `None` when every slice's sand lies within
/// the pipe clearance of it (the smooth surface alone then decides, as it always has) or the
/// scan direction is not known. The slices must lie along the stripes: a slice along the pipe
/// would hold only pipe and call it sand, and the cloud's shape cannot tell the two apart (a
/// short scan is wider than long), so the direction comes from the profiles.
fn fit_terraces(
    pts: &[Point3<f64>],
    frames: Option<&[u32]>,
    origin: [f64; 2],
    scale: f64,
    coef: &[f64; 6],
    cfg: &PipeFitConfig,
) -> Option<SeabedTerraces> {
    let stripe = stripe_direction(pts, frames?)?;
    let direction = [-stripe[1], stripe[0]];
    let slice = cfg.seabed_slice_mm * 1e-3;
    // Square cells one slice wide, each its points' low quantile: the slice's level is then
    // taken over the swath's width, whatever the point density on the pipe and on the sand.
    let mut keyed: Vec<((i64, i64), f64)> = pts
        .par_iter()
        .map(|p| {
            let (dx, dy) = (p.x - origin[0], p.y - origin[1]);
            let along = direction[0] * dx + direction[1] * dy;
            let across = direction[0] * dy - direction[1] * dx;
            let key = (
                (along / slice).floor() as i64,
                (across / slice).floor() as i64,
            );
            (key, p.z - eval(coef, dx / scale, dy / scale))
        })
        .collect();
    keyed.par_sort_unstable_by(|a, b| a.0.cmp(&b.0));
    let cells: Vec<(i64, f64)> = run_quantiles(&keyed, 1, cfg.seabed_quantile)
        .into_iter()
        .map(|((k, _), z)| (k, z))
        .collect();
    let (first, last) = (cells.first()?.0, cells.last()?.0);
    let slices = usize::try_from(last - first + 1).ok()?;
    // Slices finer than the cloud is long are absurd configurations, not terraces.
    if slices > 200_000 {
        return None;
    }
    let mut levels: Vec<Option<f64>> = vec![None; slices];
    // Enough cells that the quantile is sand across the swath (0.3 m is 60 cells).
    for (key, level) in run_quantiles(&cells, 8, cfg.seabed_slice_quantile) {
        levels[(key - first) as usize] = Some(level);
    }
    let clearance = cfg.pipe_clearance_mm * 1e-3;
    if !levels.iter().flatten().any(|l| l.abs() > clearance) {
        return None;
    }
    // Thin slices take their nearest measured neighbour's level (two linear sweeps).
    let mut before: Vec<Option<usize>> = vec![None; slices];
    let mut after: Vec<Option<usize>> = vec![None; slices];
    for k in 0..slices {
        before[k] = if levels[k].is_some() {
            Some(k)
        } else {
            k.checked_sub(1).and_then(|b| before[b])
        };
    }
    for k in (0..slices).rev() {
        after[k] = if levels[k].is_some() {
            Some(k)
        } else {
            after.get(k + 1).copied().flatten()
        };
    }
    let levels_m: Vec<f64> = (0..slices)
        .map(|k| {
            let nearest = match (before[k], after[k]) {
                (Some(b), Some(a)) => {
                    if k - b <= a - k {
                        b
                    } else {
                        a
                    }
                }
                (Some(b), None) => b,
                (None, Some(a)) => a,
                (None, None) => k,
            };
            levels[nearest].unwrap_or(0.0)
        })
        .collect();
    Some(SeabedTerraces {
        direction,
        start_m: first as f64 * slice,
        slice_m: slice,
        levels_m,
    })
}

/// The horizontal direction (unit x, y) the profiles run along: each frame's points' principal
/// direction, averaged as doubled angles weighted by how elongated the frame is. `None` when
/// no frame holds a line of points.
fn stripe_direction(pts: &[Point3<f64>], frames: &[u32]) -> Option<[f64; 2]> {
    // Per frame: count, Σx, Σy, Σxx, Σxy, Σyy about a fixed origin (metres stay small).
    let (ox, oy) = (pts.first()?.x, pts.first()?.y);
    let mut sums: std::collections::HashMap<u32, [f64; 6]> = std::collections::HashMap::new();
    for (p, &f) in pts.iter().zip(frames) {
        let (x, y) = (p.x - ox, p.y - oy);
        let e = sums.entry(f).or_insert([0.0; 6]);
        e[0] += 1.0;
        e[1] += x;
        e[2] += y;
        e[3] += x * x;
        e[4] += x * y;
        e[5] += y * y;
    }
    let (mut c2, mut s2) = (0.0, 0.0);
    for e in sums.values().filter(|e| e[0] >= 20.0) {
        let n = e[0];
        let (mx, my) = (e[1] / n, e[2] / n);
        let sxx = e[3] / n - mx * mx;
        let sxy = e[4] / n - mx * my;
        let syy = e[5] / n - my * my;
        // (sxx − syy, 2 sxy) points along the doubled principal angle, its length the
        // eigenvalue gap: a line of points counts fully, a blob not at all.
        c2 += sxx - syy;
        s2 += 2.0 * sxy;
    }
    let strength = c2.hypot(s2);
    if strength.is_nan() || strength <= 0.0 {
        return None;
    }
    let angle = 0.5 * s2.atan2(c2);
    Some([angle.cos(), angle.sin()])
}

/// The `q` quantile of the values of each run of equal keys in key-sorted pairs, for runs of at
/// least `min_count`.
fn run_quantiles<K: Copy + PartialEq>(
    keyed: &[(K, f64)],
    min_count: usize,
    q: f64,
) -> Vec<(K, f64)> {
    let mut out = Vec::new();
    let mut values: Vec<f64> = Vec::new();
    for run in keyed.chunk_by(|a, b| a.0 == b.0) {
        if run.len() >= min_count {
            values.clear();
            values.extend(run.iter().map(|k| k.1));
            out.push((run[0].0, quantile_mut(&mut values, q)));
        }
    }
    out
}

fn eval(c: &[f64; 6], u: f64, v: f64) -> f64 {
    c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v
}

fn lsq(cells: &[[f64; 3]], keep: &[bool], quadratic: bool) -> Option<[f64; 6]> {
    let mut a = SMatrix::<f64, 6, 6>::zeros();
    let mut b = SVector::<f64, 6>::zeros();
    let m = if quadratic { 6 } else { 3 };
    let mut count = 0;
    for (c, k) in cells.iter().zip(keep) {
        if !*k {
            continue;
        }
        count += 1;
        let (u, v) = (c[0], c[1]);
        let f = [1.0, u, v, u * u, u * v, v * v];
        for r in 0..m {
            for s in 0..m {
                a[(r, s)] += f[r] * f[s];
            }
            b[r] += f[r] * c[2];
        }
    }
    if count < m {
        return None;
    }
    for r in m..6 {
        a[(r, r)] = 1.0;
    }
    // Tiny ridge: a narrow strip of cells leaves one quadratic direction unconstrained.
    for r in 1..6 {
        a[(r, r)] += 1e-9 * count as f64;
    }
    let x = a.cholesky()?.solve(&b);
    let mut out = [0.0; 6];
    out.copy_from_slice(x.as_slice());
    out.iter().all(|v| v.is_finite()).then_some(out)
}
