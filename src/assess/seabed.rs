//! Seabed as a robust quadratic surface z = f(x, y) fitted to per-cell low quantiles.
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
}

impl SeabedModel {
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let u = (x - self.origin[0]) / self.scale_m;
        let v = (y - self.origin[1]) / self.scale_m;
        let c = &self.coefficients;
        c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v
    }
}

pub(crate) fn fit_seabed(
    pts: &[Point3<f64>],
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
    let mut zs: Vec<f64> = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let key = keyed[i].0;
        let mut j = i;
        while j < keyed.len() && keyed[j].0 == key {
            j += 1;
        }
        if j - i >= 5 {
            zs.clear();
            zs.extend(keyed[i..j].iter().map(|k| k.1));
            let z = quantile_mut(&mut zs, cfg.seabed_quantile);
            let ci = (key as usize % nx) as f64;
            let cj = (key as usize / nx) as f64;
            let x = x_lo + (ci + 0.5) * cell;
            let y = y_lo + (cj + 0.5) * cell;
            cells.push([(x - x0) / scale, (y - y0) / scale, z]);
        }
        i = j;
    }

    let flat = |z: f64, used: usize, total: usize| SeabedModel {
        origin: [x0, y0],
        scale_m: scale,
        coefficients: [z, 0.0, 0.0, 0.0, 0.0, 0.0],
        sigma_mm: 0.0,
        cells_used: used,
        cells: total,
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
    SeabedModel {
        origin: [x0, y0],
        scale_m: scale,
        coefficients: coef,
        sigma_mm: sigma * 1e3,
        cells_used: used,
        cells: cells.len(),
    }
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
