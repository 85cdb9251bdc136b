//! Robust cylinder fit: trimmed PCA for the axis direction, an algebraic circle fit of the
//! cross-section for the start, then IRLS Gauss–Newton (Tukey biweight) on radial residuals.
use nalgebra::{Matrix3, Point3, SMatrix, SVector, Vector3};
use rayon::prelude::*;

use super::{median_mut, PipeFitConfig};

#[derive(Debug, Clone)]
pub(crate) struct Cylinder {
    /// On the axis, near the middle of the pipe points.
    pub point: Point3<f64>,
    pub direction: Vector3<f64>,
    pub radius: f64,
    /// Robust sigma of radial residuals (m).
    pub sigma: f64,
    pub rmse: f64,
    pub inliers: usize,
    pub converged: bool,
}

/// Unit vectors completing `d` to an orthonormal frame.
pub(crate) fn perp_basis(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if d.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let e1 = d.cross(&helper).normalize();
    let e2 = d.cross(&e1);
    (e1, e2)
}

fn orient(d: Vector3<f64>) -> Vector3<f64> {
    let flip = if d.x.abs() > 1e-9 {
        d.x < 0.0
    } else {
        d.y < 0.0
    };
    if flip {
        -d
    } else {
        d
    }
}

fn subsample(pts: &[Point3<f64>], max: usize) -> Vec<Point3<f64>> {
    let step = pts.len().div_ceil(max.max(1)).max(1);
    pts.iter().step_by(step).copied().collect()
}

/// Centroid and principal direction.
fn pca(pts: &[Point3<f64>]) -> Option<(Point3<f64>, Vector3<f64>)> {
    if pts.len() < 3 {
        return None;
    }
    let n = pts.len() as f64;
    let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cov = pts.iter().fold(Matrix3::zeros(), |a, p| {
        let d = p.coords - c;
        a + d * d.transpose()
    }) / n;
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imax();
    let d = eig.eigenvectors.column(k).into_owned();
    let d = d.try_normalize(1e-12)?;
    Some((Point3::from(c), d))
}

/// Axis point, direction and the points near that line (the trimmed set).
type InitialAxis = (Point3<f64>, Vector3<f64>, Vec<Point3<f64>>);

fn initial_axis(pts: &[Point3<f64>]) -> Option<InitialAxis> {
    // Start from the coordinate-wise median so far outliers cannot steer the first PCA.
    let med = |f: fn(&Point3<f64>) -> f64| {
        let mut v: Vec<f64> = pts.iter().map(f).collect();
        median_mut(&mut v)
    };
    let m = Point3::new(med(|p| p.x), med(|p| p.y), med(|p| p.z));
    let mut dist: Vec<f64> = pts.iter().map(|p| (p - m).norm()).collect();
    let r = 3.0 * median_mut(&mut dist);
    let near: Vec<Point3<f64>> = pts
        .iter()
        .filter(|p| (*p - m).norm() <= r)
        .copied()
        .collect();
    let (mut c, mut d) = pca(&near)?;
    let mut sel = near.clone();
    for _ in 0..3 {
        let mut off: Vec<f64> = near.iter().map(|p| line_dist(p, &c, &d)).collect();
        let lim = 3.0 * median_mut(&mut off);
        sel = near
            .iter()
            .filter(|p| line_dist(p, &c, &d) <= lim)
            .copied()
            .collect();
        (c, d) = pca(&sel)?;
    }
    Some((c, orient(d), sel))
}

fn line_dist(p: &Point3<f64>, c: &Point3<f64>, d: &Vector3<f64>) -> f64 {
    let w = p - c;
    (w - d * w.dot(d)).norm()
}

/// Kåsa circle fit of the cross-section; returns the axis point and radius.
fn circle_init(
    pts: &[Point3<f64>],
    c: &Point3<f64>,
    d: &Vector3<f64>,
) -> Option<(Point3<f64>, f64)> {
    let (e1, e2) = perp_basis(d);
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for p in pts {
        let w = p - c;
        let (u, v) = (w.dot(&e1), w.dot(&e2));
        let f = Vector3::new(u, v, 1.0);
        a += f * f.transpose();
        b += f * -(u * u + v * v);
    }
    let x = a.lu().solve(&b)?;
    let (cu, cv) = (-0.5 * x[0], -0.5 * x[1]);
    let r2 = cu * cu + cv * cv - x[2];
    if r2.is_nan() || r2 <= 0.0 {
        return None;
    }
    Some((c + e1 * cu + e2 * cv, r2.sqrt()))
}

struct State {
    p: Point3<f64>,
    d: Vector3<f64>,
    r: f64,
}

fn residual(s: &State, x: &Point3<f64>) -> f64 {
    line_dist(x, &s.p, &s.d) - s.r
}

fn robust_sigma(pts: &[Point3<f64>], s: &State, floor: f64) -> f64 {
    let step = (pts.len() / 100_000).max(1);
    let mut a: Vec<f64> = pts
        .iter()
        .step_by(step)
        .map(|x| residual(s, x).abs())
        .collect();
    (1.4826 * median_mut(&mut a)).max(floor)
}

/// One IRLS Gauss–Newton step with Tukey weights at scale `c` (m). Returns the step size (m).
fn gn_step(pts: &[Point3<f64>], s: &mut State, c: f64) -> Option<f64> {
    let (e1, e2) = perp_basis(&s.d);
    type Acc = (SMatrix<f64, 5, 5>, SVector<f64, 5>, f64, f64);
    let zero = || -> Acc { (SMatrix::zeros(), SVector::zeros(), 0.0, 0.0) };
    let (h, g, wsum, wt) = pts
        .par_chunks(4096)
        .map(|chunk| {
            let mut acc = zero();
            for x in chunk {
                let w = x - s.p;
                let t = w.dot(&s.d);
                let q = w - s.d * t;
                let dist = q.norm();
                if dist < 1e-12 {
                    continue;
                }
                let r = dist - s.r;
                let z = r / c;
                if z.abs() >= 1.0 {
                    continue;
                }
                let wt = (1.0 - z * z).powi(2);
                let n = q / dist;
                let (n1, n2) = (n.dot(&e1), n.dot(&e2));
                let j = SVector::<f64, 5>::from([-n1, -n2, -t * n1, -t * n2, -1.0]);
                acc.0 += j * j.transpose() * wt;
                acc.1 += j * (wt * r);
                acc.2 += wt;
                acc.3 += wt * t;
            }
            acc
        })
        // The chunks' sums are added in order: rayon's own reduce pairs them as the threads
        // happen to split the work, and the last bits, then the fit, differed run to run.
        .collect::<Vec<Acc>>()
        .into_iter()
        .fold(zero(), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2, a.3 + b.3));
    if wsum < 5.0 {
        return None;
    }
    // Tiny ridge: a pipe seen end-on or a perfect arc leaves near-null directions.
    let mut hh = h;
    for i in 0..5 {
        hh[(i, i)] *= 1.0 + 1e-9;
    }
    let delta = hh.cholesky()?.solve(&(-g));
    if delta.iter().any(|v| !v.is_finite()) {
        return None;
    }
    s.p += e1 * delta[0] + e2 * delta[1];
    s.d = (s.d + e1 * delta[2] + e2 * delta[3]).normalize();
    s.r += delta[4];
    // Re-centre the axis point on the weighted points (the line does not move): it keeps
    // the point and direction parameters decoupled in the next step.
    s.p += s.d * (wt / wsum);
    let len_scale = 0.1; // metres: puts the direction update on a comparable footing
    Some(
        (delta[0].powi(2) + delta[1].powi(2) + delta[4].powi(2)).sqrt()
            + len_scale * (delta[2].powi(2) + delta[3].powi(2)).sqrt(),
    )
}

pub(crate) fn fit_cylinder(cand: &[Point3<f64>], cfg: &PipeFitConfig) -> Option<Cylinder> {
    let coarse = subsample(cand, cfg.coarse_points);
    let (c, d, near) = initial_axis(&coarse)?;
    // On the trimmed set only: one far stray would dominate the algebraic circle fit.
    let (p, r) = circle_init(&near, &c, &d)?;
    let mut s = State { p, d, r };
    let floor = cfg.min_scale_mm * 1e-3;
    let mut converged = false;
    let mut iters = 0;
    let mut sigma = robust_sigma(&coarse, &s, floor);
    // Coarse phase on a subsample: the scale shrinks from the initial misfit to the noise.
    while iters < cfg.max_iterations {
        iters += 1;
        let step = gn_step(&coarse, &mut s, cfg.tukey_c * sigma)?;
        let new_sigma = robust_sigma(&coarse, &s, floor);
        let settled = (new_sigma - sigma).abs() < 0.01 * sigma;
        sigma = new_sigma;
        if step < 1e-8 && settled {
            converged = true;
            break;
        }
    }
    if !(s.r.is_finite() && s.r > 0.0) {
        return None;
    }
    // Final phase on all points: a few steps suffice from the converged subsample fit.
    if cand.len() > coarse.len() {
        converged = false;
        for _ in 0..8 {
            let step = gn_step(cand, &mut s, cfg.tukey_c * sigma)?;
            sigma = robust_sigma(cand, &s, floor);
            if step < 1e-9 {
                converged = true;
                break;
            }
        }
    }
    if !(s.r.is_finite() && s.r > 0.0) {
        return None;
    }
    s.d = orient(s.d);
    let lim = cfg.inlier_sigmas * sigma;
    let (inliers, ss) = cand
        .par_iter()
        .map(|x| {
            let r = residual(&s, x);
            if r.abs() <= lim {
                (1usize, r * r)
            } else {
                (0, 0.0)
            }
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold((0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    Some(Cylinder {
        point: s.p,
        direction: s.d,
        radius: s.r,
        sigma,
        rmse: if inliers > 0 {
            (ss / inliers as f64).sqrt()
        } else {
            f64::NAN
        },
        inliers,
        converged,
    })
}
