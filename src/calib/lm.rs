//! Levenberg–Marquardt bundle over the camera intrinsics and every view's board pose.
//!
//! The normal equations are block-sparse: the intrinsics couple to every view, each pose only
//! to its own view's corners. The pose blocks are eliminated (Schur complement), so a step
//! costs one small solve per view plus one solve of at most 10×10, and the same reduced
//! matrix gives the intrinsics' covariance.
use super::intrinsics::RayModel;
use nalgebra::{
    DMatrix, DVector, Matrix2, Matrix2x3, Matrix6, Rotation3, SMatrix, Vector2, Vector3, Vector6,
};

/// Full intrinsic vector: fx fy cx cy skew k1 k2 p1 p2 k3.
pub(crate) const N_INTRINSICS: usize = 10;
pub(crate) type Intrinsics = [f64; N_INTRINSICS];

/// Which intrinsics the optimiser moves: each free parameter drives one or more entries of the
/// full vector (fx and fy together when the aspect ratio is fixed).
#[derive(Debug, Clone)]
pub(crate) struct IntrinsicLayout {
    pub groups: Vec<Vec<usize>>,
}

impl IntrinsicLayout {
    pub fn new(fix_aspect_ratio: bool, fix_skew: bool, fix_k3: bool, fix_tangential: bool) -> Self {
        let mut groups = Vec::new();
        if fix_aspect_ratio {
            groups.push(vec![0, 1]);
        } else {
            groups.push(vec![0]);
            groups.push(vec![1]);
        }
        groups.push(vec![2]);
        groups.push(vec![3]);
        if !fix_skew {
            groups.push(vec![4]);
        }
        groups.push(vec![5]);
        groups.push(vec![6]);
        if !fix_tangential {
            groups.push(vec![7]);
            groups.push(vec![8]);
        }
        if !fix_k3 {
            groups.push(vec![9]);
        }
        IntrinsicLayout { groups }
    }

    /// Only the poses move.
    pub fn poses_only() -> Self {
        IntrinsicLayout { groups: Vec::new() }
    }

    pub fn n_free(&self) -> usize {
        self.groups.len()
    }

    /// The free parameter that drives full index `full`, if any.
    pub fn free_index_of(&self, full: usize) -> Option<usize> {
        self.groups.iter().position(|g| g.contains(&full))
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Pose {
    pub rotation: Rotation3<f64>,
    pub translation: Vector3<f64>,
}

/// One view's corners: board-frame points, observed pixels, and which are in the fit.
#[derive(Debug, Clone)]
pub(crate) struct BundleView {
    pub object: Vec<Vector3<f64>>,
    pub image: Vec<Vector2<f64>>,
    pub active: Vec<bool>,
}

pub(crate) struct Bundle<'a> {
    pub model: &'a dyn RayModel,
    pub layout: IntrinsicLayout,
    pub views: Vec<BundleView>,
}

/// Brown–Conrady distortion (OpenCV order) and its Jacobian with respect to the point.
fn distort_with_jacobian(k: &Intrinsics, n: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
    let [_, _, _, _, _, k1, k2, p1, p2, k3] = *k;
    let (x, y) = (n.x, n.y);
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    let dradial = k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3);
    let d = Vector2::new(
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    );
    let j = Matrix2::new(
        radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x,
        2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
        2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y,
        radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x,
    );
    (d, j)
}

fn distorted_to_pixel(k: &Intrinsics, d: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(k[0] * d.x + k[4] * d.y + k[2], k[1] * d.y + k[3])
}

/// Predicted pixel of a board point; None where the ray model has no answer.
pub(crate) fn predict(
    model: &dyn RayModel,
    k: &Intrinsics,
    pose: &Pose,
    object: &Vector3<f64>,
) -> Option<Vector2<f64>> {
    let p = pose.rotation * object + pose.translation;
    let n = model.normalized(&p)?;
    let (d, _) = distort_with_jacobian(k, &n);
    let px = distorted_to_pixel(k, &d);
    (px.x.is_finite() && px.y.is_finite()).then_some(px)
}

/// Predicted pixel with its Jacobians: with respect to the full intrinsic vector, and to the
/// pose increment (δθ, δt) applied as R ← exp(δθ)·R, t ← t + δt.
fn predict_with_jacobians(
    model: &dyn RayModel,
    k: &Intrinsics,
    pose: &Pose,
    object: &Vector3<f64>,
) -> Option<(
    Vector2<f64>,
    SMatrix<f64, 2, N_INTRINSICS>,
    SMatrix<f64, 2, 6>,
)> {
    let rx = pose.rotation * object;
    let p = rx + pose.translation;
    let (n, jn) = model.normalized_with_jacobian(&p)?;
    let (d, jd) = distort_with_jacobian(k, &n);
    let px = distorted_to_pixel(k, &d);
    if !(px.x.is_finite() && px.y.is_finite()) {
        return None;
    }
    let kj = Matrix2::new(k[0], k[4], 0.0, k[1]);
    let (x, y) = (n.x, n.y);
    let r2 = x * x + y * y;
    let mut ji = SMatrix::<f64, 2, N_INTRINSICS>::zeros();
    ji[(0, 0)] = d.x;
    ji[(1, 1)] = d.y;
    ji[(0, 2)] = 1.0;
    ji[(1, 3)] = 1.0;
    ji[(0, 4)] = d.y;
    let through_k = |dx: f64, dy: f64| kj * Vector2::new(dx, dy);
    let columns = [
        (5, through_k(x * r2, y * r2)),
        (6, through_k(x * r2 * r2, y * r2 * r2)),
        (7, through_k(2.0 * x * y, r2 + 2.0 * y * y)),
        (8, through_k(r2 + 2.0 * x * x, 2.0 * x * y)),
        (9, through_k(x * r2 * r2 * r2, y * r2 * r2 * r2)),
    ];
    for (c, v) in columns {
        ji[(0, c)] = v.x;
        ji[(1, c)] = v.y;
    }
    let dpix_dp: Matrix2x3<f64> = kj * jd * jn;
    // d(exp(δθ)·RX)/dδθ = −[RX]×.
    let minus_skew = nalgebra::Matrix3::new(0.0, rx.z, -rx.y, -rx.z, 0.0, rx.x, rx.y, -rx.x, 0.0);
    let mut jp = SMatrix::<f64, 2, 6>::zeros();
    jp.fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(dpix_dp * minus_skew));
    jp.fixed_view_mut::<2, 3>(0, 3).copy_from(&dpix_dp);
    Some((px, ji, jp))
}

/// Normal equations in block form.
struct NormalEquations {
    hcc: DMatrix<f64>,
    gc: DVector<f64>,
    hcp: Vec<DMatrix<f64>>,
    hpp: Vec<Matrix6<f64>>,
    gp: Vec<Vector6<f64>>,
}

impl Bundle<'_> {
    /// Sum of squared residuals over the active corners; infinite if any cannot be projected.
    pub fn cost(&self, k: &Intrinsics, poses: &[Pose]) -> f64 {
        let mut sse = 0.0;
        for (view, pose) in self.views.iter().zip(poses) {
            for ((x, obs), &on) in view.object.iter().zip(&view.image).zip(&view.active) {
                if !on {
                    continue;
                }
                match predict(self.model, k, pose, x) {
                    Some(px) => sse += (px - obs).norm_squared(),
                    None => return f64::INFINITY,
                }
            }
        }
        sse
    }

    pub fn active_corners(&self) -> usize {
        self.views
            .iter()
            .map(|v| v.active.iter().filter(|&&a| a).count())
            .sum()
    }

    fn normal_equations(&self, k: &Intrinsics, poses: &[Pose]) -> Option<NormalEquations> {
        let nf = self.layout.n_free();
        let mut hcc = SMatrix::<f64, N_INTRINSICS, N_INTRINSICS>::zeros();
        let mut gc = SMatrix::<f64, N_INTRINSICS, 1>::zeros();
        let mut hcp = Vec::with_capacity(self.views.len());
        let mut hpp = Vec::with_capacity(self.views.len());
        let mut gp = Vec::with_capacity(self.views.len());
        for (view, pose) in self.views.iter().zip(poses) {
            let mut hcp_v = SMatrix::<f64, N_INTRINSICS, 6>::zeros();
            let mut hpp_v = Matrix6::<f64>::zeros();
            let mut gp_v = Vector6::<f64>::zeros();
            for ((x, obs), &on) in view.object.iter().zip(&view.image).zip(&view.active) {
                if !on {
                    continue;
                }
                let (px, ji, jp) = predict_with_jacobians(self.model, k, pose, x)?;
                let r = px - obs;
                // Free columns packed first; the rest stay zero.
                let mut jc = SMatrix::<f64, 2, N_INTRINSICS>::zeros();
                for (j, group) in self.layout.groups.iter().enumerate() {
                    for &full in group {
                        jc[(0, j)] += ji[(0, full)];
                        jc[(1, j)] += ji[(1, full)];
                    }
                }
                hcc += jc.transpose() * jc;
                gc += jc.transpose() * r;
                hcp_v += jc.transpose() * jp;
                hpp_v += jp.transpose() * jp;
                gp_v += jp.transpose() * r;
            }
            hcp.push(DMatrix::from_fn(nf, 6, |i, j| hcp_v[(i, j)]));
            hpp.push(hpp_v);
            gp.push(gp_v);
        }
        Some(NormalEquations {
            hcc: DMatrix::from_fn(nf, nf, |i, j| hcc[(i, j)]),
            gc: DVector::from_fn(nf, |i, _| gc[i]),
            hcp,
            hpp,
            gp,
        })
    }

    /// Solves the damped system (H + λ·diag H) δ = −g through the Schur complement over the
    /// poses. None when a block is not positive definite at this damping.
    fn solve_step(ne: &NormalEquations, lambda: f64) -> Option<(DVector<f64>, Vec<Vector6<f64>>)> {
        let nf = ne.hcc.nrows();
        let damp = |d: f64, floor: f64| d.max(floor) * (1.0 + lambda);
        let mut s = ne.hcc.clone();
        let floor_c = 1e-12 * (0..nf).map(|i| ne.hcc[(i, i)]).fold(0.0, f64::max);
        for i in 0..nf {
            s[(i, i)] = damp(ne.hcc[(i, i)], floor_c);
        }
        let mut rhs = -ne.gc.clone();
        let mut pose_solvers = Vec::with_capacity(ne.hpp.len());
        for ((hpp, hcp), gp) in ne.hpp.iter().zip(&ne.hcp).zip(&ne.gp) {
            let mut a = *hpp;
            let floor_p = 1e-12 * (0..6).map(|i| hpp[(i, i)]).fold(0.0, f64::max);
            for i in 0..6 {
                a[(i, i)] = damp(hpp[(i, i)], floor_p.max(1e-300));
            }
            let chol = a.cholesky()?;
            if nf > 0 {
                // Y = Hcp A⁻¹ (nf×6), via A⁻¹ Hpc.
                let a_inv_hpc = chol.solve(&SMatrix::<f64, 6, N_INTRINSICS>::from_fn(|i, j| {
                    if j < nf {
                        hcp[(j, i)]
                    } else {
                        0.0
                    }
                }));
                let a_inv_gp = chol.solve(gp);
                for i in 0..nf {
                    for j in 0..nf {
                        let mut acc = 0.0;
                        for q in 0..6 {
                            acc += hcp[(i, q)] * a_inv_hpc[(q, j)];
                        }
                        s[(i, j)] -= acc;
                    }
                    let mut acc = 0.0;
                    for q in 0..6 {
                        acc += hcp[(i, q)] * a_inv_gp[q];
                    }
                    rhs[i] += acc;
                }
            }
            pose_solvers.push(chol);
        }
        let dc = if nf > 0 {
            solve_scaled_spd(&s, &rhs)?
        } else {
            DVector::zeros(0)
        };
        let mut dp = Vec::with_capacity(ne.hpp.len());
        for ((chol, hcp), gp) in pose_solvers.iter().zip(&ne.hcp).zip(&ne.gp) {
            let mut b = -gp;
            if nf > 0 {
                b -= hcp.transpose() * &dc;
            }
            let step = chol.solve(&b);
            if step.iter().any(|x| !x.is_finite()) {
                return None;
            }
            dp.push(step);
        }
        Some((dc, dp))
    }

    fn apply_step(
        &self,
        k: &Intrinsics,
        poses: &[Pose],
        dc: &DVector<f64>,
        dp: &[Vector6<f64>],
    ) -> (Intrinsics, Vec<Pose>) {
        let mut k_new = *k;
        for (j, group) in self.layout.groups.iter().enumerate() {
            for &full in group {
                k_new[full] += dc[j];
            }
        }
        let poses_new = poses
            .iter()
            .zip(dp)
            .map(|(p, d)| Pose {
                rotation: Rotation3::new(Vector3::new(d[0], d[1], d[2])) * p.rotation,
                translation: p.translation + Vector3::new(d[3], d[4], d[5]),
            })
            .collect();
        (k_new, poses_new)
    }

    /// Minimises the squared reprojection error in place.
    pub fn optimise(
        &self,
        k: &mut Intrinsics,
        poses: &mut Vec<Pose>,
        max_iterations: usize,
    ) -> LmOutcome {
        let n_res = 2 * self.active_corners();
        let mut cost = self.cost(k, poses);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        let mut converged = false;
        if !cost.is_finite() {
            return LmOutcome {
                iterations,
                converged,
                cost,
            };
        }
        while iterations < max_iterations {
            // A cost at rounding level (RMS ≈ 1e-12 px) leaves nothing to gain.
            if cost <= 1e-24 * n_res as f64 {
                converged = true;
                break;
            }
            iterations += 1;
            let Some(ne) = self.normal_equations(k, poses) else {
                break;
            };
            let mut accepted = false;
            let mut small_change = false;
            while lambda < 1e12 {
                if let Some((dc, dp)) = Self::solve_step(&ne, lambda) {
                    let (k_try, poses_try) = self.apply_step(k, poses, &dc, &dp);
                    let cost_try = self.cost(&k_try, &poses_try);
                    if cost_try < cost {
                        small_change = cost - cost_try <= 1e-12 * cost;
                        *k = k_try;
                        *poses = poses_try;
                        cost = cost_try;
                        lambda = (lambda / 4.0).max(1e-12);
                        accepted = true;
                        break;
                    }
                }
                lambda *= 8.0;
            }
            if !accepted {
                // No damping yields a descent: the current point is a minimum to working
                // precision.
                converged = true;
                break;
            }
            if small_change {
                converged = true;
                break;
            }
        }
        LmOutcome {
            iterations,
            converged,
            cost,
        }
    }

    /// (JᵀJ)⁻¹ restricted to the free intrinsics, at the given point, without damping; None
    /// when the intrinsics are not determined (singular reduced system).
    pub fn intrinsic_covariance_unscaled(
        &self,
        k: &Intrinsics,
        poses: &[Pose],
    ) -> Option<DMatrix<f64>> {
        let ne = self.normal_equations(k, poses)?;
        let nf = ne.hcc.nrows();
        let mut s = ne.hcc.clone();
        for (hpp, hcp) in ne.hpp.iter().zip(&ne.hcp) {
            let chol = hpp.cholesky()?;
            let hcp6 =
                SMatrix::<f64, 6, N_INTRINSICS>::from_fn(
                    |i, j| if j < nf { hcp[(j, i)] } else { 0.0 },
                );
            let x = chol.solve(&hcp6);
            for i in 0..nf {
                for j in 0..nf {
                    s[(i, j)] -= (0..6).map(|q| hcp[(i, q)] * x[(q, j)]).sum::<f64>();
                }
            }
        }
        let d: Vec<f64> = (0..nf).map(|i| s[(i, i)]).collect();
        if d.iter().any(|&v| v.is_nan() || v <= 0.0) {
            return None;
        }
        let scaled = DMatrix::from_fn(nf, nf, |i, j| s[(i, j)] / (d[i] * d[j]).sqrt());
        let inv = scaled.cholesky()?.inverse();
        let cov = DMatrix::from_fn(nf, nf, |i, j| inv[(i, j)] / (d[i] * d[j]).sqrt());
        cov.iter().all(|x| x.is_finite()).then_some(cov)
    }
}

/// Solves a symmetric positive definite system after Jacobi scaling, which removes the
/// unit mismatch between focal lengths (pixels) and distortion coefficients.
fn solve_scaled_spd(s: &DMatrix<f64>, rhs: &DVector<f64>) -> Option<DVector<f64>> {
    let n = s.nrows();
    let d: Vec<f64> = (0..n).map(|i| s[(i, i)]).collect();
    if d.iter().any(|&v| !(v > 0.0 && v.is_finite())) {
        return None;
    }
    let scaled = DMatrix::from_fn(n, n, |i, j| s[(i, j)] / (d[i] * d[j]).sqrt());
    let b = DVector::from_fn(n, |i, _| rhs[i] / d[i].sqrt());
    let y = scaled.cholesky()?.solve(&b);
    let x = DVector::from_fn(n, |i, _| y[i] / d[i].sqrt());
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct LmOutcome {
    pub iterations: usize,
    pub converged: bool,
    pub cost: f64,
}
