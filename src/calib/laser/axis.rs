//! The rotating sheet: a servo axis line, the sheet at a reference reading, and the reading
//! offset, estimated first from the per-angle light planes and then refined against every
//! stripe point of every angle.
//!
//! Representation (see `docs/LASER-CALIBRATION.md`): `plane` and `angle_offset_rad` trade off,
//! so the model stores as `plane` the sheet at the calibration reading nearest 0 and sets
//! `angle_offset_rad` to minus that reading. `plane` is then a sheet the calibration saw, and
//! `LaserCalib::plane_at` (the one function turning a reading into a plane) rotates it by the
//! reading's difference from the reference.
use crate::calib::file::{Axis, LaserCalib};
use nalgebra::{Matrix3, SMatrix, SVector, Unit, Vector3};

/// A light plane fitted to the stripe points of one servo reading.
#[derive(Debug, Clone)]
pub struct ReadingPlane {
    pub reading_rad: f64,
    /// a x + b y + c z + d = 0, unit normal, d < 0.
    pub plane: [f64; 4],
}

/// A stripe point and the servo reading of its view.
#[derive(Debug, Clone, Copy)]
pub struct SheetPoint {
    pub reading_rad: f64,
    pub point: Vector3<f64>,
    /// Relative weight in the joint refinement (1 for equal points): the inverse variance of
    /// what the point stands for, shared among the points that stand for it.
    pub weight: f64,
}

/// The sheet model the calibration writes: the axis line, the sheet at the reference reading
/// and its distance from the axis.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetModel {
    /// Unit axis direction; the sheet turns positively about it as the reading grows.
    pub direction: Vector3<f64>,
    /// The axis line's point nearest the camera centre.
    pub point: Vector3<f64>,
    /// Unit normal of the sheet at `reference_reading_rad`.
    pub normal: Vector3<f64>,
    /// Signed distance of the axis line from the sheet: n·(x − point) + h = 0 on the sheet.
    /// Zero when the axis lies in the sheet (the paper's assumption).
    pub axis_distance_m: f64,
    pub reference_reading_rad: f64,
}

impl SheetModel {
    /// The model in `calib.json` form.
    pub fn to_laser_calib(&self, calibrated_range_rad: Option<[f64; 2]>) -> LaserCalib {
        let n = self.normal;
        let mut plane = [n.x, n.y, n.z, self.axis_distance_m - n.dot(&self.point)];
        if plane[3] > 0.0 {
            plane = plane.map(|v| -v);
        }
        LaserCalib {
            plane,
            axis: Some(Axis {
                point: self.point.into(),
                direction: self.direction.into(),
            }),
            angle_offset_rad: -self.reference_reading_rad,
            calibrated_range_rad,
        }
    }
}

/// Every default of the axis estimation in one place.
#[derive(Debug, Clone)]
pub struct AxisConfig {
    /// Levenberg–Marquardt iterations per weighting at most. Default 50.
    pub max_iterations: usize,
    /// Rounds of Huber reweighting at most (each re-estimates the residuals' robust sigma).
    /// Default 6.
    pub reweightings: usize,
    /// Huber threshold of the joint refinement, in robust sigmas of the point-to-plane
    /// residuals: within it a point counts fully, beyond it linearly. Default 1.345 (95 %
    /// efficiency on Gaussian residuals).
    pub huber_sigma: f64,
    /// Points beyond this many robust sigmas are left out of the refinement. Default 4.
    pub outlier_sigma: f64,
}

impl Default for AxisConfig {
    fn default() -> Self {
        AxisConfig {
            max_iterations: 50,
            reweightings: 6,
            huber_sigma: 1.345,
            outlier_sigma: 4.0,
        }
    }
}

/// Two unit vectors completing `v` to an orthonormal basis.
fn tangent_basis(v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if v.x.abs() < 0.6 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = v.cross(&helper).normalize();
    (t1, v.cross(&t1))
}

fn normal_of(plane: &[f64; 4]) -> Vector3<f64> {
    Vector3::new(plane[0], plane[1], plane[2])
}

/// The sheet model from the per-angle planes alone (no points).
///
/// The normals turn about the axis, so they lie on a cone about it; for the sweeps a servo
/// makes (tens of degrees) the cone's opening is barely observable from the normals, so the
/// start takes the axis perpendicular to all normals (smallest eigenvector of Σ n nᵀ; with two
/// planes this is the paper's n₁ × n₂) and leaves the cone to the joint refinement. The axis
/// line then keeps one distance from every plane: n_i·p + d_i = h, linear in (p ⊥ axis, h).
/// With two planes that system has one unknown too many; the axis is put in both sheets
/// (h = 0, the planes' intersection line), and `axis_distance_observable` is false.
pub fn initial_model(planes: &[ReadingPlane]) -> Option<(SheetModel, bool)> {
    if planes.len() < 2 {
        return None;
    }
    let mut scatter = Matrix3::zeros();
    for p in planes {
        let n = normal_of(&p.plane);
        scatter += n * n.transpose();
    }
    let eig = scatter.symmetric_eigen();
    let smallest = (0..3).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))?;
    let mut direction: Vector3<f64> = eig.eigenvectors.column(smallest).into_owned();
    let lo = planes
        .iter()
        .min_by(|a, b| a.reading_rad.total_cmp(&b.reading_rad))?;
    let hi = planes
        .iter()
        .max_by(|a, b| a.reading_rad.total_cmp(&b.reading_rad))?;
    if hi.reading_rad - lo.reading_rad <= 0.0 {
        return None;
    }
    if normal_of(&lo.plane)
        .cross(&normal_of(&hi.plane))
        .dot(&direction)
        < 0.0
    {
        direction = -direction;
    }
    let (e1, e2) = tangent_basis(&direction);
    let observable = planes.len() >= 3;
    let (point, h) = if observable {
        let rows = planes.len();
        let a = nalgebra::DMatrix::from_fn(rows, 3, |i, j| {
            let n = normal_of(&planes[i].plane);
            match j {
                0 => n.dot(&e1),
                1 => n.dot(&e2),
                _ => -1.0,
            }
        });
        let b = nalgebra::DVector::from_fn(rows, |i, _| -planes[i].plane[3]);
        let x = a.svd(true, true).solve(&b, 1e-12).ok()?;
        (e1 * x[0] + e2 * x[1], x[2])
    } else {
        let (n1, n2) = (normal_of(&lo.plane), normal_of(&hi.plane));
        let m = Matrix3::from_rows(&[n1.transpose(), n2.transpose(), direction.transpose()]);
        let p = m
            .lu()
            .solve(&Vector3::new(-lo.plane[3], -hi.plane[3], 0.0))?;
        (p, 0.0)
    };
    let reference = planes
        .iter()
        .min_by(|a, b| a.reading_rad.abs().total_cmp(&b.reading_rad.abs()))?;
    let model = SheetModel {
        direction,
        point,
        normal: normal_of(&reference.plane),
        axis_distance_m: h,
        reference_reading_rad: reference.reading_rad,
    };
    model
        .point
        .iter()
        .chain(model.direction.iter())
        .all(|v| v.is_finite())
        .then_some((model, observable))
}

/// 1-σ of a direction (the larger principal value of its two tangent steps' covariance), deg.
fn direction_sd_of(tangent_covariance: &nalgebra::Matrix2<f64>) -> f64 {
    tangent_covariance
        .symmetric_eigen()
        .eigenvalues
        .max()
        .max(0.0)
        .sqrt()
        .to_degrees()
}

/// Huber threshold of the cone fit to the normals, in robust sigmas.
const CONE_HUBER_SIGMA: f64 = 1.345;
/// The cone fit's robust sigma never falls below this (rad, 0.001°).
const MIN_CONE_SIGMA_RAD: f64 = 1.745e-5;

/// The cone the sheet's normals turn on, from the per-reading planes' normals alone.
#[derive(Debug, Clone)]
pub struct NormalCone {
    /// Unit axis, oriented so the normals turn positively about it as the reading grows.
    pub direction: Vector3<f64>,
    /// n·direction, the same for every normal on the cone: the sine of the sheet's lean
    /// towards the axis.
    pub sin_lean: f64,
    /// 1-σ of the lean, degrees, from the normals' scatter about the cone (planes − 3 degrees
    /// of freedom); infinite with 3 planes or fewer.
    pub lean_sd_deg: f64,
    /// 1-σ of the axis direction (the larger principal value), degrees, likewise.
    pub direction_sd_deg: f64,
}

impl NormalCone {
    pub fn lean_deg(&self) -> f64 {
        self.sin_lean.clamp(-1.0, 1.0).asin().to_degrees()
    }
}

/// The axis and the lean from the normals alone: the direction `a` and constant `c`
/// minimising Σ (nᵢ·a − c)², i.e. `a` the smallest eigenvector of the normals' scatter about
/// their mean (with the lean fixed at 0 it would be the uncentred scatter, as in
/// [`initial_model`]). The lean lives in the normals only: a plane's offset carries it as
/// cos(lean), and the offsets carry the board poses' depth errors (a few tenths of a mm per
/// view), which a joint fit of the lean and the axis direction to every point follows
/// instead: on the simulated 35° session the joint fit put the lean at −0.20 ± 0.57° and the
/// axis 0.52° off, the normals 0.28 ± 0.07° (truth 0.30°) and 0.03°.
pub fn normal_cone(planes: &[ReadingPlane]) -> Option<NormalCone> {
    if planes.len() < 3 {
        return None;
    }
    let normals: Vec<Vector3<f64>> = planes.iter().map(|p| normal_of(&p.plane)).collect();
    let by_reading = |a: &&ReadingPlane, b: &&ReadingPlane| a.reading_rad.total_cmp(&b.reading_rad);
    let lo = normal_of(&planes.iter().min_by(by_reading)?.plane);
    let hi = normal_of(&planes.iter().max_by(by_reading)?.plane);
    // Huber-reweighted: one reading's plane through boards that happen to sit at one depth can
    // be ten times worse than the rest (0.10° against 0.01° on the simulated session), and
    // the lean's signal is a few hundredths of a degree.
    let mut weights = vec![1.0; normals.len()];
    let mut fit = None;
    for _ in 0..10 {
        let total: f64 = weights.iter().sum();
        let mean = normals
            .iter()
            .zip(&weights)
            .fold(Vector3::zeros(), |acc, (n, w)| acc + n * *w)
            / total;
        let mut scatter = Matrix3::zeros();
        for (n, w) in normals.iter().zip(&weights) {
            scatter += (n - mean) * (n - mean).transpose() * *w;
        }
        let eig = scatter.symmetric_eigen();
        let smallest = (0..3).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))?;
        let mut direction: Vector3<f64> = eig.eigenvectors.column(smallest).into_owned();
        if lo.cross(&hi).dot(&direction) < 0.0 {
            direction = -direction;
        }
        let sin_lean = mean.dot(&direction);
        let residuals: Vec<f64> = normals
            .iter()
            .map(|n| n.dot(&direction) - sin_lean)
            .collect();
        // The floor keeps planes within a thousandth of a degree of the cone at full weight.
        let sigma = robust_sigma(&residuals).max(MIN_CONE_SIGMA_RAD);
        weights = residuals
            .iter()
            .map(|r| {
                let a = r.abs() / sigma;
                if a > CONE_HUBER_SIGMA {
                    CONE_HUBER_SIGMA / a
                } else {
                    1.0
                }
            })
            .collect();
        fit = Some((direction, sin_lean, residuals));
    }
    let (direction, sin_lean, residuals) = fit?;
    // Linearised about the fit: the direction's two tangent steps and the constant.
    let (t1, t2) = tangent_basis(&direction);
    let mut jtj = Matrix3::zeros();
    let mut sum_sq = 0.0;
    for ((n, w), r) in normals.iter().zip(&weights).zip(&residuals) {
        let j = Vector3::new(n.dot(&t1), n.dot(&t2), -1.0);
        jtj += j * j.transpose() * *w;
        sum_sq += w * r * r;
    }
    let dof = normals.len() as f64 - 3.0;
    let covariance = (dof > 0.0)
        .then(|| jtj.try_inverse())
        .flatten()
        .map(|c| c * (sum_sq / dof));
    let (lean_sd_deg, direction_sd_deg) = match covariance {
        Some(cov) => {
            let cos_lean = (1.0 - sin_lean * sin_lean).max(1e-12).sqrt();
            (
                (cov[(2, 2)].max(0.0).sqrt() / cos_lean).to_degrees(),
                direction_sd_of(&cov.fixed_view::<2, 2>(0, 0).into_owned()),
            )
        }
        None => (f64::INFINITY, f64::INFINITY),
    };
    direction
        .iter()
        .all(|v| v.is_finite())
        .then_some(NormalCone {
            direction,
            sin_lean,
            lean_sd_deg,
            direction_sd_deg,
        })
}

impl SheetModel {
    /// This model turned onto `cone`: its axis along the cone's, its reference normal moved
    /// onto the cone (kept in its plane through the axis), its axis point across the axis.
    pub fn on_cone(&self, cone: &NormalCone) -> SheetModel {
        let a = cone.direction;
        let across = self.normal - a * self.normal.dot(&a);
        let across = across
            .try_normalize(1e-12)
            .unwrap_or_else(|| tangent_basis(&a).0);
        let sin = cone.sin_lean.clamp(-1.0, 1.0);
        SheetModel {
            direction: a,
            point: self.point - a * self.point.dot(&a),
            normal: across * (1.0 - sin * sin).sqrt() + a * sin,
            axis_distance_m: self.axis_distance_m,
            reference_reading_rad: self.reference_reading_rad,
        }
    }
}

/// What the joint refinement reached.
#[derive(Debug, Clone)]
pub struct Refined {
    pub model: SheetModel,
    /// Point-to-model residuals of every input point, m (outliers included).
    pub residuals: Vec<f64>,
    pub inlier: Vec<bool>,
    pub iterations: usize,
    pub converged: bool,
    /// 1-σ of the axis direction (the larger principal value), degrees, from the normal
    /// matrix with the residual variance taken over `independent_observations` (see
    /// [`refine`]).
    pub direction_sd_deg: f64,
    /// 1-σ of the sheet's lean towards the axis (the cone's freedom), degrees, from the same
    /// covariance; infinite when the cone was not free.
    pub cone_sd_deg: f64,
}

const PARAMS: usize = 7;

/// Which of the model's freedoms the refinement may use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Freedoms {
    /// Estimate the axis distance h (needs three or more planes).
    pub axis_distance: bool,
    /// Let the sheet's normal leave the plane perpendicular to the axis (the normals then turn
    /// on a cone, not a great circle). Off: the axis is parallel to the sheet, as the paper and
    /// a line laser mounted square to its servo have it.
    pub cone: bool,
    /// Estimate the axis direction from the points. Off: the direction, and with `cone` the
    /// lean, stay at the start model's (taken from the normals' cone, [`normal_cone`]).
    pub direction: bool,
}

/// The model moved by a local step: axis direction (2), axis point across the axis (2),
/// reference normal about the axis (1) and towards it (1), axis distance (1).
fn step(m: &SheetModel, delta: &SVector<f64, PARAMS>, free: Freedoms) -> SheetModel {
    let (t1, t2) = tangent_basis(&m.direction);
    let direction = (m.direction + t1 * delta[0] + t2 * delta[1]).normalize();
    let moved = m.point + t1 * delta[2] + t2 * delta[3];
    let point = moved - direction * moved.dot(&direction);
    let about = m.direction.cross(&m.normal);
    let about = about
        .try_normalize(1e-12)
        .unwrap_or_else(|| tangent_basis(&m.normal).0);
    let towards = m.normal.cross(&about);
    let mut normal = m.normal + about * delta[4] + towards * delta[5];
    if !free.cone {
        normal -= direction * normal.dot(&direction);
    }
    SheetModel {
        direction,
        point,
        normal: normal.normalize(),
        axis_distance_m: m.axis_distance_m + delta[6],
        reference_reading_rad: m.reference_reading_rad,
    }
}

fn fixed_params(free: Freedoms) -> Vec<usize> {
    let mut fixed = Vec::new();
    if !free.direction {
        fixed.extend([0, 1]);
    }
    if !free.cone || !free.direction {
        fixed.push(5);
    }
    if !free.axis_distance {
        fixed.push(6);
    }
    fixed
}

/// Signed distance of each point from the model's sheet at its reading.
fn residuals_of(m: &SheetModel, points: &[SheetPoint]) -> Vec<f64> {
    let calib = m.to_laser_calib(None);
    points
        .iter()
        .map(|p| {
            let pl = calib.plane_at(p.reading_rad);
            pl[0] * p.point.x + pl[1] * p.point.y + pl[2] * p.point.z + pl[3]
        })
        .collect()
}

fn robust_sigma(residuals: &[f64]) -> f64 {
    let mut a: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
    if a.is_empty() {
        return 0.0;
    }
    let mid = a.len() / 2;
    1.4826 * *a.select_nth_unstable_by(mid, f64::total_cmp).1
}

fn huber_weights(res: &[f64], cfg: &AxisConfig) -> Vec<f64> {
    let sigma = robust_sigma(res).max(1e-9);
    res.iter()
        .map(|r| {
            let a = r.abs() / sigma;
            if a > cfg.outlier_sigma {
                0.0
            } else if a > cfg.huber_sigma {
                cfg.huber_sigma / a
            } else {
                1.0
            }
        })
        .collect()
}

/// Normal equations of the weighted residuals at `model` (central differences: the
/// residuals are smooth, and 7 parameters over a few thousand points cost milliseconds).
fn normal_equations(
    model: &SheetModel,
    points: &[SheetPoint],
    res: &[f64],
    w: &[f64],
    free: Freedoms,
) -> (SMatrix<f64, PARAMS, PARAMS>, SVector<f64, PARAMS>) {
    let fixed = fixed_params(free);
    let h = 1e-7;
    let mut columns: Vec<Vec<f64>> = vec![vec![0.0; points.len()]; PARAMS];
    for (k, column) in columns.iter_mut().enumerate() {
        if fixed.contains(&k) {
            continue;
        }
        let mut delta = SVector::<f64, PARAMS>::zeros();
        delta[k] = h;
        let plus = residuals_of(&step(model, &delta, free), points);
        delta[k] = -h;
        let minus = residuals_of(&step(model, &delta, free), points);
        for (c, (p, m)) in column.iter_mut().zip(plus.iter().zip(&minus)) {
            *c = (p - m) / (2.0 * h);
        }
    }
    let mut jtj = SMatrix::<f64, PARAMS, PARAMS>::zeros();
    let mut jtr = SVector::<f64, PARAMS>::zeros();
    for i in 0..points.len() {
        let j = SVector::<f64, PARAMS>::from_fn(|k, _| columns[k][i]);
        jtj += j * j.transpose() * w[i];
        jtr += j * (w[i] * res[i]);
    }
    for k in fixed {
        jtj[(k, k)] = 1.0;
        jtr[k] = 0.0;
    }
    (jtj, jtr)
}

/// Refine the model against every stripe point: point-to-plane residuals, Huber weights
/// re-estimated in an outer loop, Levenberg–Marquardt at fixed weights inside it.
///
/// `independent_observations`: how many independent numbers the points carry, for the
/// covariance (None: one per point). Points moved onto their reading's plane carry that
/// plane's error together, three numbers per plane (tilt both ways and shift); with planes of
/// similar point counts the covariance is then the normal matrix's inverse times the residual
/// sum of squares over (3 × planes − parameters), not over (points − parameters), which would
/// shrink it by the square root of the points per plane.
pub fn refine(
    start: &SheetModel,
    points: &[SheetPoint],
    free: Freedoms,
    cfg: &AxisConfig,
    independent_observations: Option<usize>,
) -> Refined {
    let mut model = start.clone();
    if !free.cone {
        model = step(&model, &SVector::zeros(), free);
    }
    let mut res = residuals_of(&model, points);
    let mut iterations = 0;
    let mut converged = false;
    let cost = |r: &[f64], w: &[f64]| -> f64 { r.iter().zip(w).map(|(r, w)| w * r * r).sum() };
    let weighted = |huber: Vec<f64>| -> Vec<f64> {
        huber
            .iter()
            .zip(points)
            .map(|(h, p)| h * p.weight)
            .collect()
    };
    for _ in 0..cfg.reweightings {
        let w = weighted(huber_weights(&res, cfg));
        let mut lambda = 1e-3;
        let mut settled = false;
        let start_of_round = model.clone();
        for _ in 0..cfg.max_iterations {
            iterations += 1;
            let (jtj, jtr) = normal_equations(&model, points, &res, &w, free);
            let before = cost(&res, &w);
            let mut improved = false;
            for _ in 0..12 {
                let mut damped = jtj;
                for k in 0..PARAMS {
                    damped[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
                }
                let Some(delta) = damped.cholesky().map(|c| c.solve(&(-jtr))) else {
                    lambda *= 10.0;
                    continue;
                };
                let candidate = step(&model, &delta, free);
                let cand_res = residuals_of(&candidate, points);
                let after = cost(&cand_res, &w);
                if after <= before {
                    let gain = (before - after) / before.max(1e-300);
                    model = candidate;
                    res = cand_res;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = true;
                    settled = gain < 1e-12 || delta.norm() < 1e-12;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved || settled {
                settled = true;
                break;
            }
        }
        // A round that no longer moves the model ends the reweighting.
        let moved = direction_angle_deg(&model.direction, &start_of_round.direction)
            + (model.point - start_of_round.point).norm() * 1e3
            + direction_angle_deg(&model.normal, &start_of_round.normal);
        if settled && moved < 1e-9 {
            converged = true;
            break;
        }
        converged = settled;
    }
    let inlier: Vec<bool> = huber_weights(&res, cfg).iter().map(|&w| w > 0.0).collect();
    let inliers = inlier.iter().filter(|&&i| i).count();
    // The point weights are relative (mean 1 over the inliers), so the weighted residual sum
    // over the degrees of freedom is the variance of a unit-weight point.
    let unit_w: Vec<f64> = inlier
        .iter()
        .zip(points)
        .map(|(&i, p)| if i { p.weight } else { 0.0 })
        .collect();
    let weight_mean = unit_w.iter().sum::<f64>() / inliers.max(1) as f64;
    let unit_w: Vec<f64> = unit_w.iter().map(|w| w / weight_mean.max(1e-300)).collect();
    let active = PARAMS - fixed_params(free).len();
    let observations = independent_observations.unwrap_or(inliers);
    let dof = (observations as f64 - active as f64).max(1.0);
    let variance = res.iter().zip(&unit_w).map(|(r, w)| w * r * r).sum::<f64>() / dof;
    let (jtj, _) = normal_equations(&model, points, &res, &unit_w, free);
    let covariance = jtj.try_inverse().map(|c| c * variance);
    let direction_sd_deg = covariance
        .filter(|_| free.direction)
        .map(|cov| direction_sd_of(&cov.fixed_view::<2, 2>(0, 0).into_owned()))
        .unwrap_or(f64::INFINITY);
    // The lean is asin(n·a): parameter 5 turns the normal towards the axis by that many
    // radians, and the axis's own steps (parameters 0, 1) change n·a by their part along n.
    let cone_sd_deg = match covariance {
        Some(cov) if free.cone && free.direction => {
            let (t1, t2) = tangent_basis(&model.direction);
            let mut g = SVector::<f64, PARAMS>::zeros();
            g[0] = t1.dot(&model.normal);
            g[1] = t2.dot(&model.normal);
            g[5] = 1.0;
            (g.transpose() * cov * g)[(0, 0)]
                .max(0.0)
                .sqrt()
                .to_degrees()
        }
        _ => f64::INFINITY,
    };
    Refined {
        model,
        residuals: res,
        inlier,
        iterations,
        converged,
        direction_sd_deg,
        cone_sd_deg,
    }
}

/// Angle between two axis directions, degrees.
pub fn direction_angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// Unit form of a direction, when it has one.
pub fn unit(v: Vector3<f64>) -> Option<Vector3<f64>> {
    Unit::try_new(v, 1e-12).map(|u| u.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// A sheet turned about a known axis: the truth the estimates are held to.
    struct TrueSheet {
        direction: Vector3<f64>,
        point: Vector3<f64>,
        normal0: Vector3<f64>,
        emitter: Vector3<f64>,
        zero_offset: f64,
    }

    impl TrueSheet {
        fn example() -> Self {
            // Close to the simulator's rig: emitter 0.1 m beside the camera, the sheet
            // crossing the optical axis at 0.32 m, the axis 6 mm behind the emitter and tilted
            // off camera x.
            let emitter = Vector3::new(0.0, -0.10, 0.0);
            let aim = Vector3::new(0.0, 0.0, 0.32) - emitter;
            let direction = Vector3::new(1.0, 0.02, -0.03).normalize();
            let normal0 = direction.cross(&aim).normalize();
            TrueSheet {
                direction,
                point: emitter + Vector3::new(0.0, 0.0, -0.006),
                normal0,
                emitter,
                zero_offset: 0.05,
            }
        }
        fn plane(&self, reading: f64) -> [f64; 4] {
            let rot = Rotation3::from_axis_angle(
                &Unit::new_normalize(self.direction),
                reading + self.zero_offset,
            );
            let n = rot * self.normal0;
            let e = self.point + rot * (self.emitter - self.point);
            let mut p = [n.x, n.y, n.z, -n.dot(&e)];
            if p[3] > 0.0 {
                p = p.map(|v| -v);
            }
            p
        }
    }

    fn angle_deg(a: &[f64; 4], b: &[f64; 4]) -> f64 {
        direction_angle_deg(&normal_of(a), &normal_of(b))
    }

    /// Deterministic pseudo-noise in [-1, 1].
    fn jitter(i: usize) -> f64 {
        let x = ((i as f64 + 1.0) * 12.9898).sin() * 43_758.545_3;
        2.0 * (x - x.floor()) - 1.0
    }

    /// Stripe points on the true sheet at `reading`, spread over depth and across the image,
    /// pushed off it by up to `noise` m.
    fn points_on(sheet: &TrueSheet, reading: f64, noise: f64, seed: usize) -> Vec<SheetPoint> {
        let pl = sheet.plane(reading);
        let n = normal_of(&pl);
        let (u, v) = tangent_basis(&n);
        let anchor = -n * pl[3];
        (0..400)
            .map(|i| {
                let a = (i % 20) as f64 / 19.0 - 0.5;
                let b = (i / 20) as f64 / 19.0 - 0.5;
                let x = anchor + u * (0.2 * a) + v * (0.2 * b) + n * (noise * jitter(i + seed));
                SheetPoint {
                    reading_rad: reading,
                    point: x,
                    weight: 1.0,
                }
            })
            .collect()
    }

    /// The true sheet's planes at `readings`, without error.
    fn exact_planes(sheet: &TrueSheet, readings: &[f64]) -> Vec<ReadingPlane> {
        readings
            .iter()
            .map(|&r| ReadingPlane {
                reading_rad: r,
                plane: sheet.plane(r),
            })
            .collect()
    }

    const FREE: Freedoms = Freedoms {
        axis_distance: true,
        cone: true,
        direction: true,
    };

    #[test]
    fn noise_free_planes_give_the_exact_axis() {
        let truth = TrueSheet::example();
        let readings = [-0.3, -0.2, -0.1, 0.02, 0.1, 0.2, 0.3];
        let planes = exact_planes(&truth, &readings);
        let (start, observable) = initial_model(&planes).unwrap();
        assert!(observable);
        assert_eq!(start.reference_reading_rad, 0.02);
        let points: Vec<SheetPoint> = readings
            .iter()
            .enumerate()
            .flat_map(|(k, &r)| points_on(&truth, r, 0.0, k * 1000))
            .collect();
        let fit = refine(&start, &points, FREE, &AxisConfig::default(), None);
        let calib = fit.model.to_laser_calib(None);
        for r in [-0.35, -0.3, 0.0, 0.17, 0.3, 0.35] {
            let (a, b) = (calib.plane_at(r), truth.plane(r));
            assert!(
                angle_deg(&a, &b) < 1e-6,
                "reading {r}: {}°",
                angle_deg(&a, &b)
            );
            assert!(
                (a[3] - b[3]).abs() < 1e-9,
                "reading {r}: offset {}",
                a[3] - b[3]
            );
        }
        let axis_err = direction_angle_deg(&fit.model.direction, &truth.direction);
        assert!(axis_err < 1e-5, "axis direction off by {axis_err}°");
        // The axis line: the true point lies on the estimated line.
        let off = (truth.point - fit.model.point)
            .cross(&fit.model.direction)
            .norm();
        assert!(off < 1e-7, "axis line {off} m from the true one");
    }

    #[test]
    fn noisy_points_give_the_axis_within_the_target() {
        let truth = TrueSheet::example();
        let readings = [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3];
        // Per-angle planes a little off (as from noisy views), and 40 µm point noise.
        let planes: Vec<ReadingPlane> = readings
            .iter()
            .enumerate()
            .map(|(k, &r)| {
                let mut p = truth.plane(r);
                p[0] += 2e-4 * jitter(k);
                p[1] += 2e-4 * jitter(k + 50);
                let n = normal_of(&p).norm();
                p = p.map(|v| v / n);
                p[3] += 5e-5 * jitter(k + 99);
                ReadingPlane {
                    reading_rad: r,
                    plane: p,
                }
            })
            .collect();
        let (start, _) = initial_model(&planes).unwrap();
        let points: Vec<SheetPoint> = readings
            .iter()
            .enumerate()
            .flat_map(|(k, &r)| points_on(&truth, r, 4e-5, k * 1000))
            .collect();
        let fit = refine(&start, &points, FREE, &AxisConfig::default(), None);
        let calib = fit.model.to_laser_calib(None);
        let mut worst: (f64, f64) = (0.0, 0.0);
        for &r in &readings {
            let (a, b) = (calib.plane_at(r), truth.plane(r));
            worst.0 = worst.0.max(angle_deg(&a, &b));
            worst.1 = worst.1.max((a[3] - b[3]).abs() * 1e3);
        }
        let axis_err = direction_angle_deg(&fit.model.direction, &truth.direction);
        assert!(worst.0 < 0.05 && worst.1 < 0.1, "planes off by {worst:?}");
        assert!(axis_err < 0.1, "axis off by {axis_err}°");
        assert!(fit.direction_sd_deg.is_finite());
    }

    /// The example sheet rolled `roll_deg` about its aim (the simulator's rolled line laser):
    /// its normal leans that far towards the axis.
    fn rolled(roll_deg: f64) -> TrueSheet {
        let mut sheet = TrueSheet::example();
        let aim = Vector3::new(0.0, 0.0, 0.32) - sheet.emitter;
        sheet.normal0 =
            Rotation3::from_axis_angle(&Unit::new_normalize(aim), roll_deg.to_radians())
                * sheet.normal0;
        sheet
    }

    /// Each reading's plane with its normal tilted both ways by up to `tilt_rad` (uniform; the
    /// error a plane through a few board poses carries).
    fn erred_planes(
        sheet: &TrueSheet,
        readings: &[f64],
        tilt_rad: f64,
        seed: usize,
    ) -> Vec<ReadingPlane> {
        readings
            .iter()
            .enumerate()
            .map(|(k, &r)| {
                let pl = sheet.plane(r);
                let n = normal_of(&pl);
                let (u, v) = tangent_basis(&n);
                let j = |m: usize| jitter(seed * 7919 + k * 31 + m);
                let e = (n + u * (tilt_rad * j(0)) + v * (tilt_rad * j(1))).normalize();
                ReadingPlane {
                    reading_rad: r,
                    plane: [e.x, e.y, e.z, pl[3]],
                }
            })
            .collect()
    }

    /// Cones through the normals of a 0.3° rolled sheet over noise draws: (RMS lean error,
    /// mean reported lean sd, worst axis direction error), degrees.
    fn lean_fits(half_sweep_rad: f64, readings: usize, tilt_deg: f64) -> (f64, f64, f64) {
        let truth = rolled(0.3);
        let true_lean = truth.normal0.dot(&truth.direction).asin().to_degrees();
        let rs: Vec<f64> = (0..readings)
            .map(|i| -half_sweep_rad + 2.0 * half_sweep_rad * i as f64 / (readings - 1) as f64)
            .collect();
        let draws = 40;
        let (mut sq, mut sd, mut worst_axis) = (0.0, 0.0, 0.0f64);
        for seed in 0..draws {
            let cone = normal_cone(&erred_planes(&truth, &rs, tilt_deg.to_radians(), seed))
                .expect("a cone");
            sq += (cone.lean_deg() - true_lean).powi(2);
            sd += cone.lean_sd_deg;
            worst_axis = worst_axis.max(direction_angle_deg(&cone.direction, &truth.direction));
        }
        ((sq / draws as f64).sqrt(), sd / draws as f64, worst_axis)
    }

    #[test]
    fn the_lean_sd_tells_a_determined_lean_from_an_undetermined_one() {
        // The lean shows only as the normals' path curving off a great circle, a sagitta
        // growing with the square of the sweep. Normals good to ~0.006° (1σ of a ±0.01°
        // uniform tilt): over ±11.5° the lean is lost in them, over ±34° it is measured.
        let (narrow_err, narrow_sd, _) = lean_fits(0.2, 7, 0.01);
        let (wide_err, wide_sd, wide_axis) = lean_fits(0.6, 13, 0.01);
        eprintln!(
            "narrow: lean error RMS {narrow_err:.4}°, sd {narrow_sd:.4}°; wide: {wide_err:.4}°, \
             sd {wide_sd:.4}°, axis up to {wide_axis:.4}°"
        );
        assert!(
            narrow_sd > 0.1,
            "narrow sweep: lean sd {narrow_sd}° (error {narrow_err}°)"
        );
        assert!(
            wide_sd < 0.1 && wide_axis < 0.1,
            "wide sweep: lean sd {wide_sd}°, axis up to {wide_axis}°"
        );
        // The reported sd is the lean's real scatter over noise draws, within a factor 2 (the
        // decision between fitting and fixing the lean rests on it).
        for (err, sd) in [(narrow_err, narrow_sd), (wide_err, wide_sd)] {
            assert!(
                (0.5..=2.0).contains(&(err / sd)),
                "lean error RMS {err}° against the reported sd {sd}°"
            );
        }
    }

    #[test]
    fn the_cones_axis_and_lean_refine_to_the_exact_sheets() {
        let truth = rolled(0.3);
        let readings = [-0.5, -0.3, -0.1, 0.02, 0.2, 0.4, 0.5];
        let planes = erred_planes(&truth, &readings, 0.0, 0);
        let cone = normal_cone(&planes).unwrap();
        assert!(direction_angle_deg(&cone.direction, &truth.direction) < 1e-6);
        let true_lean = truth.normal0.dot(&truth.direction).asin().to_degrees();
        assert!((cone.lean_deg() - true_lean).abs() < 1e-6);
        let (start, _) = initial_model(&planes).unwrap();
        let points: Vec<SheetPoint> = readings
            .iter()
            .enumerate()
            .flat_map(|(k, &r)| points_on(&truth, r, 0.0, k * 1000))
            .collect();
        let fixed_direction = Freedoms {
            axis_distance: true,
            cone: true,
            direction: false,
        };
        let fit = refine(
            &start.on_cone(&cone),
            &points,
            fixed_direction,
            &AxisConfig::default(),
            None,
        );
        let calib = fit.model.to_laser_calib(None);
        for r in [-0.5, 0.0, 0.33, 0.5] {
            let (a, b) = (calib.plane_at(r), truth.plane(r));
            assert!(
                angle_deg(&a, &b) < 1e-5,
                "reading {r}: {}°",
                angle_deg(&a, &b)
            );
            assert!((a[3] - b[3]).abs() < 1e-8, "reading {r}: {}", a[3] - b[3]);
        }
        // The direction and the lean stayed the cone's.
        assert!(direction_angle_deg(&fit.model.direction, &cone.direction) < 1e-9);
    }

    #[test]
    fn a_reading_weighted_down_no_longer_pulls_the_model() {
        // One reading's points 0.08 mm off its true sheet (a board pose's depth error, within
        // the Huber outlier limit of the 40 µm point noise): at equal weights the model bends
        // towards it; weighted down, it follows the others.
        let truth = TrueSheet::example();
        let readings = [-0.3, -0.2, -0.1, 0.02, 0.1, 0.2, 0.3];
        let planes = exact_planes(&truth, &readings);
        let (start, _) = initial_model(&planes).unwrap();
        let points_with = |weight_of_last: f64| -> Vec<SheetPoint> {
            readings
                .iter()
                .enumerate()
                .flat_map(|(k, &r)| {
                    let n = normal_of(&truth.plane(r));
                    let last = k + 1 == readings.len();
                    points_on(&truth, r, 4e-5, k * 1000)
                        .into_iter()
                        .map(move |mut p| {
                            if last {
                                p.point += n * 8e-5;
                                p.weight = weight_of_last;
                            }
                            p
                        })
                })
                .collect()
        };
        let free = Freedoms {
            axis_distance: true,
            cone: false,
            direction: true,
        };
        let worst_offset_mm = |weight_of_last: f64| {
            let fit = refine(
                &start,
                &points_with(weight_of_last),
                free,
                &AxisConfig::default(),
                None,
            );
            let calib = fit.model.to_laser_calib(None);
            readings[..readings.len() - 1]
                .iter()
                .map(|&r| (calib.plane_at(r)[3] - truth.plane(r)[3]).abs() * 1e3)
                .fold(0.0, f64::max)
        };
        let (equal, down) = (worst_offset_mm(1.0), worst_offset_mm(1e-6));
        eprintln!(
            "the others' sheets off by {equal:.4} mm at equal weights, {down:.4} mm weighted down"
        );
        assert!(
            down < 0.005 && equal > 3.0 * down,
            "the others' sheets off by {equal} mm at equal weights, {down} mm weighted down"
        );
    }

    #[test]
    fn two_planes_put_the_axis_on_their_intersection() {
        let truth = TrueSheet::example();
        let planes: Vec<ReadingPlane> = [-0.2, 0.2]
            .iter()
            .map(|&r| ReadingPlane {
                reading_rad: r,
                plane: truth.plane(r),
            })
            .collect();
        let (m, observable) = initial_model(&planes).unwrap();
        assert!(!observable);
        assert_eq!(m.axis_distance_m, 0.0);
        for p in &planes {
            let n = normal_of(&p.plane);
            // The axis line lies in both planes.
            for s in [0.0, 0.1] {
                let x = m.point + m.direction * s;
                assert!((n.dot(&x) + p.plane[3]).abs() < 1e-12);
            }
        }
        // Both planes are reproduced at their readings.
        let calib = m.to_laser_calib(None);
        for p in &planes {
            let got = calib.plane_at(p.reading_rad);
            assert!(angle_deg(&got, &p.plane) < 1e-9);
            assert!((got[3] - p.plane[3]).abs() < 1e-12);
        }
    }

    #[test]
    fn one_reading_gives_no_axis() {
        let truth = TrueSheet::example();
        let planes = vec![
            ReadingPlane {
                reading_rad: 0.1,
                plane: truth.plane(0.1),
            };
            2
        ];
        assert!(initial_model(&planes).is_none());
    }
}
