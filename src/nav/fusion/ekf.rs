//! Error-state EKF (and the AEKF on top of it). Nominal state: position, velocity, attitude
//! R_wb, gyro and accelerometer biases; error state δp, δv, δθ (local: R = R̂·Exp(δθ)), δb_g,
//! δb_a, plus a (δp, δθ) clone per open visual keyframe. Without bias states the bias blocks of
//! P stay zero, so the biases stay at zero and the filter is the paper's 9-state one.
//!
//! The clones never move between updates, so only the core block and the core–clone
//! cross-covariance evolve: the cross block is F_k…F_1·P_xc, kept as an accumulated transition
//! applied at the next update instead of at every IMU sample.
use super::dr::base_velocity;
use super::strapdown::{self, Kinematic, Reading};
use super::{
    dvl_health, dvl_sigma, pose, AdaptiveRule, DvlEvent, DvlStatus, FilterStats, FusionConfig,
    FusionInputs, FusionOutcome,
};
use crate::error::Result;
use crate::nav::sync::PoseTrack;
use crate::nav::types::VisualDisplacement;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, UnitQuaternion, Vector3};
use std::collections::HashMap;

type M15 = SMatrix<f64, 15, 15>;
const P: usize = 0;
const V: usize = 3;
const TH: usize = 6;
const BG: usize = 9;
const BA: usize = 12;
const CORE: usize = 15;

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[derive(Debug, Clone, Copy)]
struct Clone6 {
    /// The keyframe's camera-clock stamp the visual measurements name as `from_ns`.
    key_ns: i64,
    p: Vector3<f64>,
    q: UnitQuaternion<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sensor {
    Dvl,
    Visual,
}

struct Filter<'c> {
    cfg: &'c FusionConfig,
    adaptive: Option<AdaptiveRule>,
    x: Kinematic,
    bg: Vector3<f64>,
    ba: Vector3<f64>,
    gravity: Vector3<f64>,
    core: M15,
    /// Transition accumulated since the cross-covariance was last brought up to date.
    phi: M15,
    phi_pending: bool,
    cross: DMatrix<f64>,
    pcc: DMatrix<f64>,
    clones: Vec<Clone6>,
    rejected_in_row: [usize; 2],
    stats: FilterStats,
    dvl_nis_sum: f64,
    dvl_nis_n: usize,
}

enum Verdict {
    Accepted,
    Rejected,
}

impl<'c> Filter<'c> {
    fn propagate(&mut self, r0: &Reading, r1: &Reading) {
        if r1.t_ns <= r0.t_ns {
            return;
        }
        let (dt, rot0, f_mean, dq) =
            strapdown::step(&mut self.x, r0, r1, &self.bg, &self.ba, &self.gravity);
        let mut f = M15::identity();
        let i3 = Matrix3::identity();
        let rfx = rot0 * skew(&f_mean);
        f.fixed_view_mut::<3, 3>(P, V).copy_from(&(i3 * dt));
        f.fixed_view_mut::<3, 3>(P, TH)
            .copy_from(&(rfx * (-0.5 * dt * dt)));
        f.fixed_view_mut::<3, 3>(V, TH).copy_from(&(rfx * -dt));
        f.fixed_view_mut::<3, 3>(TH, TH)
            .copy_from(&dq.to_rotation_matrix().into_inner().transpose());
        if self.cfg.bias_states {
            f.fixed_view_mut::<3, 3>(P, BA)
                .copy_from(&(rot0 * (-0.5 * dt * dt)));
            f.fixed_view_mut::<3, 3>(V, BA).copy_from(&(rot0 * -dt));
            f.fixed_view_mut::<3, 3>(TH, BG).copy_from(&(i3 * -dt));
        }
        self.core = f * self.core * f.transpose();
        let c = self.cfg;
        let mut q_diag = [(V, c.accel_noise_density), (TH, c.gyro_noise_density)].to_vec();
        if c.bias_states {
            q_diag.push((BG, c.gyro_random_walk));
            q_diag.push((BA, c.accel_random_walk));
        }
        for (block, density) in q_diag {
            for i in block..block + 3 {
                self.core[(i, i)] += density * density * dt;
            }
        }
        if !self.clones.is_empty() {
            self.phi = f * self.phi;
            self.phi_pending = true;
        }
    }

    fn flush(&mut self) {
        if self.phi_pending {
            self.cross = DMatrix::from_fn(CORE, CORE, |i, j| self.phi[(i, j)]) * &self.cross;
            self.phi = M15::identity();
            self.phi_pending = false;
        }
    }

    fn dim(&self) -> usize {
        CORE + 6 * self.clones.len()
    }

    fn full_covariance(&mut self) -> DMatrix<f64> {
        self.flush();
        let n = self.dim();
        let mut p = DMatrix::zeros(n, n);
        p.view_mut((0, 0), (CORE, CORE)).copy_from(&self.core);
        if n > CORE {
            p.view_mut((0, CORE), (CORE, n - CORE))
                .copy_from(&self.cross);
            p.view_mut((CORE, 0), (n - CORE, CORE))
                .copy_from(&self.cross.transpose());
            p.view_mut((CORE, CORE), (n - CORE, n - CORE))
                .copy_from(&self.pcc);
        }
        p
    }

    fn set_covariance(&mut self, p: &DMatrix<f64>) {
        let n = p.nrows();
        self.core.copy_from(&p.view((0, 0), (CORE, CORE)));
        self.cross = p.view((0, CORE), (CORE, n - CORE)).into_owned();
        self.pcc = p.view((CORE, CORE), (n - CORE, n - CORE)).into_owned();
    }

    /// Clones the current (δp, δθ) for keyframe `key_ns`.
    fn add_clone(&mut self, key_ns: i64) {
        let mut p = self.full_covariance();
        let n = p.nrows();
        let mut j = DMatrix::zeros(6, n);
        for i in 0..3 {
            j[(i, P + i)] = 1.0;
            j[(3 + i, TH + i)] = 1.0;
        }
        let jp = &j * &p;
        let jpj = &jp * j.transpose();
        let mut grown = DMatrix::zeros(n + 6, n + 6);
        grown.view_mut((0, 0), (n, n)).copy_from(&p);
        grown.view_mut((n, 0), (6, n)).copy_from(&jp);
        grown.view_mut((0, n), (n, 6)).copy_from(&jp.transpose());
        grown.view_mut((n, n), (6, 6)).copy_from(&jpj);
        p = grown;
        self.clones.push(Clone6 {
            key_ns,
            p: self.x.p,
            q: self.x.q,
        });
        self.set_covariance(&p);
    }

    fn drop_clone(&mut self, index: usize) {
        let p = self.full_covariance();
        let start = CORE + 6 * index;
        let keep: Vec<usize> = (0..p.nrows())
            .filter(|&i| i < start || i >= start + 6)
            .collect();
        let reduced = p.select_rows(&keep).select_columns(&keep);
        self.clones.remove(index);
        self.set_covariance(&reduced);
    }

    /// Algorithm 2's adaptive factor η for an innovation `y` with predicted covariance `s`
    /// (of which `hph` is the state's share).
    fn adaptive_factor(
        &self,
        rule: AdaptiveRule,
        y: &DVector<f64>,
        s: &DMatrix<f64>,
        hph: &DMatrix<f64>,
    ) -> f64 {
        let m = y.len() as f64;
        let ratio: f64 = (0..y.len()).map(|i| y[i] * y[i] / s[(i, i)]).sum();
        let k_n = match rule {
            AdaptiveRule::Paper => ratio,
            AdaptiveRule::Safeguarded => ratio / m,
        };
        let k_m = self.cfg.adaptive_threshold;
        let eta = if k_n > k_m {
            1.0 / (k_n + 1e-8) - 1.0
        } else if k_n > self.cfg.adaptive_lower {
            k_n
        } else {
            0.0
        };
        match rule {
            AdaptiveRule::Paper => eta,
            AdaptiveRule::Safeguarded if eta > 0.0 => {
                // ρ = largest eigenvalue of S⁻¹HPHᵀ (< 1): η ≤ (1/ρ − 1)/2 keeps the posterior
                // at least half the Kalman posterior along every direction.
                let Some(chol) = s.clone().cholesky() else {
                    return 0.0;
                };
                let l_inv = chol
                    .l()
                    .try_inverse()
                    .unwrap_or_else(|| DMatrix::zeros(0, 0));
                if l_inv.nrows() == 0 {
                    return 0.0;
                }
                let whitened = &l_inv * hph * l_inv.transpose();
                let rho = whitened.symmetric_eigenvalues().max();
                if rho <= 0.0 {
                    eta
                } else {
                    eta.min(0.5 * (1.0 / rho - 1.0))
                }
            }
            AdaptiveRule::Safeguarded => eta,
        }
    }

    /// One EKF update with residual `y = z − h(x̂)`, Jacobian `h` over the whole error state and
    /// noise `r`, gated at `gate` (normalised innovation squared).
    fn update(
        &mut self,
        sensor: Sensor,
        y: DVector<f64>,
        h: DMatrix<f64>,
        r: DMatrix<f64>,
        gate: f64,
    ) -> Verdict {
        let p = self.full_covariance();
        let ph_t = &p * h.transpose();
        let hph = &h * &ph_t;
        let s = &hph + &r;
        let Some(chol) = s.clone().cholesky() else {
            return Verdict::Rejected;
        };
        let nis = y.dot(&chol.solve(&y));
        let slot = sensor as usize;
        if !(nis.is_finite()) {
            return Verdict::Rejected;
        }
        if nis > gate {
            if self.rejected_in_row[slot] < self.cfg.gate_reopen_after {
                self.rejected_in_row[slot] += 1;
                return Verdict::Rejected;
            }
            self.stats.gate_reopened += 1;
        }
        self.rejected_in_row[slot] = 0;
        if sensor == Sensor::Dvl {
            self.dvl_nis_sum += nis;
            self.dvl_nis_n += 1;
        }
        // K = P Hᵀ S⁻¹ = (S⁻¹ H P)ᵀ.
        let k = chol.solve(&ph_t.transpose()).transpose();
        let dx = &k * &y;
        let n = p.nrows();
        let ikh = DMatrix::identity(n, n) - &k * &h;
        let mut p_new = &ikh * &p * ikh.transpose() + &k * &r * k.transpose();
        if let Some(rule) = self.adaptive {
            let eta = self.adaptive_factor(rule, &y, &s, &hph);
            if eta != 0.0 {
                // KHP⁻ = P⁻Hᵀ S⁻¹ H P⁻: Algorithm 2's P = (I − KH)P⁻ − η KHP⁻.
                let khp = &k * ph_t.transpose();
                let adapted = &p_new - khp * eta;
                if is_positive_semidefinite(&adapted) {
                    p_new = adapted;
                } else {
                    self.stats.indefinite_updates += 1;
                }
            }
        }
        let p_new = (&p_new + p_new.transpose()) * 0.5;
        self.inject(&dx);
        self.set_covariance(&p_new);
        Verdict::Accepted
    }

    fn inject(&mut self, dx: &DVector<f64>) {
        let block = |i: usize| Vector3::new(dx[i], dx[i + 1], dx[i + 2]);
        self.x.p += block(P);
        self.x.v += block(V);
        self.x.q *= UnitQuaternion::from_scaled_axis(block(TH));
        if self.cfg.bias_states {
            self.bg += block(BG);
            self.ba += block(BA);
        }
        for (c, clone) in self.clones.iter_mut().enumerate() {
            let base = CORE + 6 * c;
            clone.p += block(base);
            clone.q *= UnitQuaternion::from_scaled_axis(block(base + 3));
        }
    }

    fn dvl_update(
        &mut self,
        inputs: &FusionInputs,
        v_dvl: &Vector3<f64>,
        sigma: f64,
        gyro: &Vector3<f64>,
    ) -> Verdict {
        let r_id = inputs.t_imu_dvl.rotation.to_rotation_matrix().into_inner();
        let lever = inputs.t_imu_dvl.translation.vector;
        let rot = self.x.q.to_rotation_matrix().into_inner();
        let omega = gyro - self.bg;
        let v_body = rot.transpose() * self.x.v;
        let predicted = r_id.transpose() * (v_body + omega.cross(&lever));
        let y = DVector::from_column_slice((v_dvl - predicted).as_slice());
        let n = self.dim();
        let mut h = DMatrix::zeros(3, n);
        h.view_mut((0, V), (3, 3))
            .copy_from(&(r_id.transpose() * rot.transpose()));
        h.view_mut((0, TH), (3, 3))
            .copy_from(&(r_id.transpose() * skew(&v_body)));
        if self.cfg.bias_states {
            h.view_mut((0, BG), (3, 3))
                .copy_from(&(r_id.transpose() * skew(&lever)));
        }
        let r = DMatrix::identity(3, 3) * (sigma * sigma);
        self.update(Sensor::Dvl, y, h, r, self.cfg.dvl_gate_chi2)
    }

    /// The camera's motion since keyframe clone `c`, measured as `m`.
    fn visual_update(
        &mut self,
        inputs: &FusionInputs,
        c: usize,
        m: &VisualDisplacement,
    ) -> Verdict {
        let r_bc = inputs
            .t_imu_camera
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let t_bc = inputs.t_imu_camera.translation.vector;
        let clone = self.clones[c];
        let rf = clone.q.to_rotation_matrix().into_inner();
        let rt = self.x.q.to_rotation_matrix().into_inner();
        let w = self.x.p - clone.p + rt * t_bc;
        let predicted = r_bc.transpose() * (rf.transpose() * w - t_bc);
        let with_rotation = self.cfg.visual_rotation;
        let rows = if with_rotation { 6 } else { 3 };
        let n = self.dim();
        let base = CORE + 6 * c;
        let mut y = DVector::zeros(rows);
        let mut h = DMatrix::zeros(rows, n);
        let mut r = DMatrix::zeros(rows, rows);
        let bcf = r_bc.transpose() * rf.transpose();
        y.rows_mut(0, 3).copy_from(&(m.translation_m - predicted));
        h.view_mut((0, P), (3, 3)).copy_from(&bcf);
        h.view_mut((0, base), (3, 3)).copy_from(&(-bcf));
        h.view_mut((0, TH), (3, 3))
            .copy_from(&(-(bcf * rt) * skew(&t_bc)));
        h.view_mut((0, base + 3), (3, 3))
            .copy_from(&(r_bc.transpose() * skew(&(rf.transpose() * w))));
        r.view_mut((0, 0), (3, 3)).copy_from(&m.translation_cov);
        // The rotation residual (measured ⊖ predicted, `to` camera frame) and its Jacobian
        // rows: used as an observation when `with_rotation`, and always to couple the
        // translation to the pitch and roll it was solved with (`tilt_jacobian`).
        let a = rf.transpose() * rt;
        let predicted_rot = r_bc.transpose() * a * r_bc;
        let predicted_q = UnitQuaternion::from_matrix(&predicted_rot);
        let residual = (predicted_q.inverse() * m.rotation).scaled_axis();
        let mut h_rot = DMatrix::zeros(3, n);
        h_rot.view_mut((0, TH), (3, 3)).copy_from(&r_bc.transpose());
        h_rot
            .view_mut((0, base + 3), (3, 3))
            .copy_from(&(-(r_bc.transpose() * a.transpose())));
        if m.tilt_jacobian.iter().any(|v| *v != 0.0) {
            // t_meas = t_pred(x) − J·δ(x) with δ = h_rot(x) − z_rot = −residual (x, y).
            let j = m.tilt_jacobian;
            let correction = j * residual.fixed_rows::<2>(0);
            let y_t = y.rows(0, 3) - correction;
            y.rows_mut(0, 3).copy_from(&y_t);
            let coupling = DMatrix::from_fn(3, 2, |i, k| j[(i, k)]) * h_rot.rows(0, 2);
            let h_t = h.rows(0, 3) - coupling;
            h.rows_mut(0, 3).copy_from(&h_t);
        }
        if with_rotation {
            y.rows_mut(3, 3).copy_from(&residual);
            h.rows_mut(3, 3).copy_from(&h_rot);
            for i in 0..3 {
                r[(3 + i, 3 + i)] = m.rotation_sigma_rad[i].powi(2);
            }
        }
        let gate = if with_rotation {
            self.cfg.visual_gate_chi2
        } else {
            self.cfg.visual_gate_chi2 * (16.27 / 22.46)
        };
        self.update(Sensor::Visual, y, h, r, gate)
    }
}

/// PSD up to rounding: Cholesky of P plus a relative jitter.
fn is_positive_semidefinite(p: &DMatrix<f64>) -> bool {
    let scale = p.diagonal().iter().fold(0.0f64, |m, d| m.max(d.abs()));
    if (0..p.nrows()).any(|i| p[(i, i)] < -1e-12 * scale) {
        return false;
    }
    let jitter = DMatrix::identity(p.nrows(), p.ncols()) * (1e-12 * scale.max(1e-300));
    let sym = (p + p.transpose()) * 0.5 + jitter;
    sym.cholesky().is_some()
}

fn measurement_usable(m: &VisualDisplacement) -> bool {
    let finite = m.translation_m.iter().all(|c| c.is_finite())
        && m.translation_cov.iter().all(|c| c.is_finite())
        && m.rotation.coords.iter().all(|c| c.is_finite())
        && m.rotation_sigma_rad
            .iter()
            .all(|s| s.is_finite() && *s > 0.0);
    finite && m.to_ns > m.from_ns && m.translation_cov.cholesky().is_some()
}

#[derive(Debug, Clone, Copy)]
enum EventKind {
    Dvl(usize),
    VisualTo(usize),
    Clone(i64),
}

impl EventKind {
    /// At equal stamps: DVL, then visual updates, then new clones (a keyframe is first updated
    /// against its predecessor, then cloned).
    fn order(&self) -> u8 {
        match self {
            EventKind::Dvl(_) => 0,
            EventKind::VisualTo(_) => 1,
            EventKind::Clone(_) => 2,
        }
    }
}

pub(super) fn run(
    inputs: &FusionInputs,
    cfg: &FusionConfig,
    adaptive: bool,
) -> Result<FusionOutcome> {
    let imu = inputs.imu;
    let t0 = imu[0].stamp_ns;
    let t_end = imu[imu.len() - 1].stamp_ns;
    let offset_ns = (inputs.time_offset_camera_imu_s * 1e9).round() as i64;
    let g = cfg.gravity_m_s2;
    let (q0, up, _) = strapdown::level(imu, cfg.level_window_s);

    // Initial velocity: the first valid ping near the start, else zero with a wide σ.
    let window_ns = (cfg.level_window_s * 1e9) as i64;
    let first_ping = inputs
        .dvl
        .iter()
        .filter(|d| (d.stamp_ns - t0).abs() <= window_ns)
        .find_map(|d| d.velocity.map(|v| (d, v)));
    let (v0, sigma_v0) = match first_ping {
        Some((d, v)) => (
            base_velocity(&q0, inputs, &v, &imu[0].gyro),
            dvl_sigma(d, &v, cfg) * 3.0,
        ),
        None => (Vector3::zeros(), cfg.initial_velocity_sigma_m_s),
    };
    let mut core = M15::zeros();
    let level_plane = Matrix3::identity() - up * up.transpose();
    let sigma_ba = cfg.accel_turn_on_bias_m_s2;
    // Levelling reads the accelerometer bias as tilt: δθ⊥ = [u]× b_a / g, so tilt and bias
    // start correlated; white noise averaged over the window adds σ²/T.
    let tilt_var = level_plane
        * ((sigma_ba * sigma_ba + cfg.accel_noise_density.powi(2) / cfg.level_window_s) / (g * g));
    for i in 0..3 {
        core[(V + i, V + i)] = sigma_v0 * sigma_v0;
    }
    core.fixed_view_mut::<3, 3>(TH, TH).copy_from(&tilt_var);
    if cfg.bias_states {
        for i in 0..3 {
            core[(BG + i, BG + i)] = cfg.gyro_turn_on_bias_rad_s.powi(2);
            core[(BA + i, BA + i)] = sigma_ba * sigma_ba;
        }
        let cross = skew(&up) * (sigma_ba * sigma_ba / g);
        core.fixed_view_mut::<3, 3>(TH, BA).copy_from(&cross);
        core.fixed_view_mut::<3, 3>(BA, TH)
            .copy_from(&cross.transpose());
    }
    let mut filter = Filter {
        cfg,
        adaptive: adaptive.then_some(cfg.adaptive_rule),
        x: Kinematic {
            p: Vector3::zeros(),
            v: v0,
            q: q0,
        },
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
        gravity: Vector3::new(0.0, 0.0, -g),
        core,
        phi: M15::identity(),
        phi_pending: false,
        cross: DMatrix::zeros(CORE, 0),
        pcc: DMatrix::zeros(0, 0),
        clones: Vec::new(),
        rejected_in_row: [0; 2],
        stats: FilterStats::default(),
        dvl_nis_sum: 0.0,
        dvl_nis_n: 0,
    };

    let mut warnings = Vec::new();
    let mut visual_rejected = 0usize;
    let mut events: Vec<(i64, EventKind)> = Vec::new();
    let mut timeline: Vec<DvlEvent> = Vec::new();
    for (i, d) in inputs.dvl.iter().enumerate() {
        if d.stamp_ns < t0 || d.stamp_ns > t_end {
            timeline.push(DvlEvent {
                stamp_ns: d.stamp_ns,
                status: super::unweighed_status(d),
            });
        } else {
            events.push((d.stamp_ns, EventKind::Dvl(i)));
        }
    }
    // Measurements still to come per keyframe: a clone is dropped after its last one.
    let mut remaining: HashMap<i64, usize> = HashMap::new();
    let mut outside = 0usize;
    for (i, m) in inputs.visual.iter().enumerate() {
        let from = m.from_ns + offset_ns;
        let to = m.to_ns + offset_ns;
        if !measurement_usable(m) || from < t0 || to > t_end {
            visual_rejected += 1;
            outside += usize::from(measurement_usable(m));
            continue;
        }
        events.push((to, EventKind::VisualTo(i)));
        *remaining.entry(m.from_ns).or_insert(0) += 1;
    }
    if outside > 0 {
        warnings.push(format!(
            "{outside} visual displacements lie outside the IMU's time span and were not used"
        ));
    }
    for &key in remaining.keys() {
        events.push((key + offset_ns, EventKind::Clone(key)));
    }
    events.sort_by_key(|(t, k)| (*t, k.order()));

    let mut visual_used = 0usize;
    let mut poses = Vec::with_capacity(imu.len());
    let mut next = 0usize;
    // Events at the very first stamp happen before any propagation.
    let mut handle =
        |filter: &mut Filter, kind: EventKind, at: &Reading, timeline: &mut Vec<DvlEvent>| {
            match kind {
                EventKind::Dvl(i) => {
                    let d = &inputs.dvl[i];
                    let status = match d.velocity {
                        None => DvlStatus::Invalid,
                        Some(v) => {
                            match filter.dvl_update(inputs, &v, dvl_sigma(d, &v, cfg), &at.gyro) {
                                Verdict::Accepted => DvlStatus::Accepted,
                                Verdict::Rejected => DvlStatus::Rejected,
                            }
                        }
                    };
                    timeline.push(DvlEvent {
                        stamp_ns: d.stamp_ns,
                        status,
                    });
                }
                EventKind::Clone(key) => filter.add_clone(key),
                EventKind::VisualTo(i) => {
                    let m = &inputs.visual[i];
                    match filter.clones.iter().position(|c| c.key_ns == m.from_ns) {
                        Some(c) => {
                            match filter.visual_update(inputs, c, m) {
                                Verdict::Accepted => visual_used += 1,
                                Verdict::Rejected => visual_rejected += 1,
                            }
                            if let Some(left) = remaining.get_mut(&m.from_ns) {
                                *left = left.saturating_sub(1);
                                if *left == 0 {
                                    if let Some(c) =
                                        filter.clones.iter().position(|c| c.key_ns == m.from_ns)
                                    {
                                        filter.drop_clone(c);
                                    }
                                }
                            }
                        }
                        None => visual_rejected += 1,
                    }
                }
            }
        };
    let start = Reading::of(&imu[0]);
    while next < events.len() && events[next].0 <= t0 {
        handle(&mut filter, events[next].1, &start, &mut timeline);
        next += 1;
    }
    poses.push(pose(t0, filter.x.p, filter.x.q, filter.x.v));
    for w in imu.windows(2) {
        let mut from = Reading::of(&w[0]);
        while next < events.len() && events[next].0 <= w[1].stamp_ns {
            let at = Reading::between(&w[0], &w[1], events[next].0.max(from.t_ns));
            filter.propagate(&from, &at);
            from = at;
            handle(&mut filter, events[next].1, &at, &mut timeline);
            next += 1;
        }
        let to = Reading::of(&w[1]);
        filter.propagate(&from, &to);
        poses.push(pose(to.t_ns, filter.x.p, filter.x.q, filter.x.v));
    }
    timeline.sort_by_key(|e| e.stamp_ns);
    let health = dvl_health(timeline, t0, t_end, cfg.outage_s);
    let mut stats = filter.stats.clone();
    if filter.dvl_nis_n > 0 {
        stats.dvl_mean_nis = filter.dvl_nis_sum / filter.dvl_nis_n as f64;
    }
    if stats.indefinite_updates > 0 {
        warnings.push(format!(
            "{} AEKF updates would have made the covariance indefinite (paper rule); the Kalman \
             covariance was kept for them",
            stats.indefinite_updates
        ));
    }
    Ok(FusionOutcome {
        track: PoseTrack::new(poses),
        dvl_health: health,
        visual_used,
        visual_rejected,
        warnings,
        gyro_bias: filter.bg,
        accel_bias: filter.ba,
        stats,
    })
}
