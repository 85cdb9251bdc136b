//! Pose fusion over IMU, DVL and image-aided displacements: the paper's dead reckoning (eqs. 8–9),
//! an error-state EKF with optional gyro/accelerometer bias states and stochastic cloning for
//! the visual displacements, and the paper's AEKF (Algorithm 2) with a covariance safeguard.
//! `docs/FUSION.md` states the models, the defaults' sources and where this departs from the
//! paper.
mod dr;
mod ekf;
mod strapdown;

use crate::error::{Error, Result};
use crate::nav::sync::PoseTrack;
use crate::nav::types::{DvlSample, ImuSample, Pose, VisualDisplacement};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::Serialize;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Dead reckoning with the DVL velocity switched in when healthy (paper eqs. 8–9).
    Dr,
    /// Error-state extended Kalman filter.
    Ekf,
    /// The EKF with the paper's adaptive covariance factor (Algorithm 2).
    Aekf,
}

impl Method {
    /// The name `trajectory.csv` and the CLI use.
    pub fn as_str(&self) -> &'static str {
        match self {
            Method::Dr => "dr",
            Method::Ekf => "ekf",
            Method::Aekf => "aekf",
        }
    }
}

impl FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Method> {
        match s.to_ascii_lowercase().as_str() {
            "dr" => Ok(Method::Dr),
            "ekf" => Ok(Method::Ekf),
            "aekf" => Ok(Method::Aekf),
            _ => Err(Error::Usage(format!(
                "unknown fusion method \"{s}\" (known: dr, ekf, aekf)"
            ))),
        }
    }
}

/// How the AEKF's adaptive factor is computed (Algorithm 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum AdaptiveRule {
    /// Exactly as written: K_n = trace(D_a / D_e) against K_m, η = K_n in the middle branch.
    /// The middle branch can make P indefinite; for updates where it would, the plain Kalman
    /// covariance is kept and the update is counted (`FilterStats::indefinite_updates`).
    Paper,
    /// K_n divided by the measurement dimension (so a consistent filter gives 1 whatever the
    /// sensor), and η bounded so the posterior is never below half the Kalman posterior in any
    /// direction: P stays symmetric positive definite.
    Safeguarded,
}

/// Everything the fusion stage can be told. Noise figures are the design's sensor table
/// (DESIGN.md "Sensor defaults"): what a user copies from the IMU and DVL datasheets.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FusionConfig {
    pub method: Method,
    /// Estimate gyro and accelerometer biases (15 error states instead of 9). Default true;
    /// the paper has none.
    pub bias_states: bool,
    /// Local gravity, m/s². Default 9.81.
    pub gravity_m_s2: f64,
    /// Gyro white noise density, rad/s/√Hz. Default 1.87e-4 (ADIS16448, Kalibr's sample).
    pub gyro_noise_density: f64,
    /// Gyro bias random walk, rad/s²/√Hz. Default 2.66e-5.
    pub gyro_random_walk: f64,
    /// Accelerometer white noise density, m/s²/√Hz. Default 1.86e-3.
    pub accel_noise_density: f64,
    /// Accelerometer bias random walk, m/s³/√Hz. Default 4.33e-4.
    pub accel_random_walk: f64,
    /// σ of the gyro bias at switch-on, rad/s. Default 0.05 °/s.
    pub gyro_turn_on_bias_rad_s: f64,
    /// σ of the accelerometer bias at switch-on, m/s². Default 0.02.
    pub accel_turn_on_bias_m_s2: f64,
    /// DVL per-axis σ = const + prop · speed when a ping reports none. Default 1 mm/s.
    pub dvl_noise_const_m_s: f64,
    /// Default 0.003 (0.3 % of speed).
    pub dvl_noise_prop: f64,
    /// σ of the initial velocity when no DVL ping is near the start, m/s. Default 0.5 (a small
    /// ROV's speed range).
    pub initial_velocity_sigma_m_s: f64,
    /// Specific force averaged over this long from the first sample levels the initial
    /// attitude, s. Default 0.5.
    pub level_window_s: f64,
    /// Gate on a DVL innovation's normalised squared size (χ², 3 dof). Default 16.27 (99.9 %).
    pub dvl_gate_chi2: f64,
    /// Gate on a visual innovation (χ², 6 dof with rotation, 3 without). Default 22.46
    /// (99.9 %, 6 dof); the 3-dof gate is scaled by the χ² quantile ratio 16.27/22.46.
    pub visual_gate_chi2: f64,
    /// After this many consecutive gated-out measurements of one sensor the next is accepted:
    /// a filter whose state drifted during an outage must be able to take the sensor back.
    /// Default 5 (1 s of DVL at 5 Hz).
    pub gate_reopen_after: usize,
    /// No accepted DVL ping for longer than this is an outage, s. Default 1.0.
    pub outage_s: f64,
    /// Use the rotation part of visual displacements (it makes the gyro z bias observable).
    /// Default true.
    pub visual_rotation: bool,
    /// AEKF rule. Default `Safeguarded`.
    pub adaptive_rule: AdaptiveRule,
    /// Algorithm 2's K_m. Default 3.0 (on the normalised ratio with `Safeguarded`: an
    /// innovation three times its predicted variance; the paper gives no value).
    pub adaptive_threshold: f64,
    /// Algorithm 2's lower bound of the middle branch. Default 0.1 (the paper's).
    pub adaptive_lower: f64,
    /// Below this IMU rate a warning says the IMU is too slow for the motion, Hz. Default 50.
    pub min_imu_rate_hz: f64,
    /// A change of angular rate between consecutive samples above this is motion the IMU
    /// samples too slowly, rad/s; more than 1 % of such steps gives a warning. Default 0.1.
    pub max_gyro_step_rad_s: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            method: Method::Aekf,
            bias_states: true,
            gravity_m_s2: 9.81,
            gyro_noise_density: 1.87e-4,
            gyro_random_walk: 2.66e-5,
            accel_noise_density: 1.86e-3,
            accel_random_walk: 4.33e-4,
            gyro_turn_on_bias_rad_s: 0.05f64.to_radians(),
            accel_turn_on_bias_m_s2: 0.02,
            dvl_noise_const_m_s: 1e-3,
            dvl_noise_prop: 3e-3,
            initial_velocity_sigma_m_s: 0.5,
            level_window_s: 0.5,
            dvl_gate_chi2: 16.27,
            visual_gate_chi2: 22.46,
            gate_reopen_after: 5,
            outage_s: 1.0,
            visual_rotation: true,
            adaptive_rule: AdaptiveRule::Safeguarded,
            adaptive_threshold: 3.0,
            adaptive_lower: 0.1,
            min_imu_rate_hz: 50.0,
            max_gyro_step_rad_s: 0.1,
        }
    }
}

/// The stage's inputs, all on header stamps (visual ones on the camera clock).
#[derive(Debug, Clone, Copy)]
pub struct FusionInputs<'a> {
    pub imu: &'a [ImuSample],
    pub dvl: &'a [DvlSample],
    pub visual: &'a [VisualDisplacement],
    /// Pose of the DVL in the IMU (= base) frame.
    pub t_imu_dvl: Isometry3<f64>,
    /// Pose of the camera in the IMU frame.
    pub t_imu_camera: Isometry3<f64>,
    /// Kalibr: t_imu = t_camera + offset.
    pub time_offset_camera_imu_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum DvlStatus {
    Accepted,
    /// Valid ping the health check (innovation gate) turned away.
    Rejected,
    /// The message said the ping is invalid.
    Invalid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct DvlEvent {
    pub stamp_ns: i64,
    pub status: DvlStatus,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DvlHealth {
    /// Windows with no accepted ping for longer than `FusionConfig::outage_s`, (start, end) ns.
    pub outages: Vec<(i64, i64)>,
    pub outage_s: f64,
    pub accepted: usize,
    pub rejected: usize,
    pub invalid: usize,
    pub timeline: Vec<DvlEvent>,
}

/// Filter-internal counts worth reporting.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FilterStats {
    /// Measurements accepted because `gate_reopen_after` earlier ones had been gated out.
    pub gate_reopened: usize,
    /// AEKF updates whose covariance would not have been positive definite (the paper's rule):
    /// the plain Kalman covariance was kept for those.
    pub indefinite_updates: usize,
    /// Mean normalised innovation squared of accepted DVL updates (3 for a consistent filter).
    pub dvl_mean_nis: f64,
}

#[derive(Debug, Clone)]
pub struct FusionOutcome {
    /// T_world_base at every IMU sample (at every valid DVL ping in DVL-only mode).
    pub track: PoseTrack,
    pub dvl_health: DvlHealth,
    pub visual_used: usize,
    pub visual_rejected: usize,
    pub warnings: Vec<String>,
    /// Final bias estimates (zero without bias states and for DR).
    pub gyro_bias: Vector3<f64>,
    pub accel_bias: Vector3<f64>,
    pub stats: FilterStats,
}

/// Runs `cfg.method` over the inputs. Missing streams fall back with a warning: no IMU →
/// DVL-only dead reckoning at constant attitude; no valid DVL → IMU-only with unbounded drift.
/// Errors when there is neither.
pub fn fuse(inputs: &FusionInputs, cfg: &FusionConfig) -> Result<FusionOutcome> {
    check_config(cfg)?;
    let valid_dvl = inputs.dvl.iter().filter(|d| d.velocity.is_some()).count();
    let mut warnings = Vec::new();
    if inputs.imu.len() < 2 {
        if valid_dvl < 2 {
            return Err(Error::input(
                "IMU and DVL",
                format!(
                    "need an IMU stream (got {} samples) or at least 2 valid DVL pings (got {}) \
                     to estimate motion",
                    inputs.imu.len(),
                    valid_dvl
                ),
            ));
        }
        warnings.push(
            "no IMU: DVL-only dead reckoning at constant (level, initial) attitude".to_string(),
        );
        let mut out = dr::dvl_only(inputs, cfg);
        warnings.append(&mut out.warnings);
        out.warnings = warnings;
        return Ok(out);
    }
    warnings.extend(imu_rate_warnings(inputs.imu, cfg));
    if inputs.dvl.is_empty() {
        warnings.push("no DVL: IMU-only dead reckoning, position drift is unbounded".into());
    } else if valid_dvl == 0 {
        warnings.push(format!(
            "every one of the {} DVL pings is invalid: IMU-only dead reckoning, position drift \
             is unbounded",
            inputs.dvl.len()
        ));
    }
    let mut out = match cfg.method {
        Method::Dr => {
            if !inputs.visual.is_empty() {
                warnings.push(
                    "dead reckoning does not use visual displacements (use ekf or aekf)".into(),
                );
            }
            dr::run(inputs, cfg)
        }
        Method::Ekf | Method::Aekf => ekf::run(inputs, cfg, cfg.method == Method::Aekf)?,
    };
    if out.dvl_health.outage_s > 0.0 && valid_dvl > 0 {
        warnings.push(format!(
            "DVL outages: {} window(s), {:.1} s without an accepted ping",
            out.dvl_health.outages.len(),
            out.dvl_health.outage_s
        ));
    }
    warnings.append(&mut out.warnings);
    out.warnings = warnings;
    Ok(out)
}

fn check_config(cfg: &FusionConfig) -> Result<()> {
    let positive = [
        ("gravity_m_s2", cfg.gravity_m_s2),
        ("level_window_s", cfg.level_window_s),
        ("dvl_gate_chi2", cfg.dvl_gate_chi2),
        ("visual_gate_chi2", cfg.visual_gate_chi2),
        ("outage_s", cfg.outage_s),
        ("adaptive_threshold", cfg.adaptive_threshold),
        ("initial_velocity_sigma_m_s", cfg.initial_velocity_sigma_m_s),
    ];
    let non_negative = [
        ("gyro_noise_density", cfg.gyro_noise_density),
        ("gyro_random_walk", cfg.gyro_random_walk),
        ("accel_noise_density", cfg.accel_noise_density),
        ("accel_random_walk", cfg.accel_random_walk),
        ("gyro_turn_on_bias_rad_s", cfg.gyro_turn_on_bias_rad_s),
        ("accel_turn_on_bias_m_s2", cfg.accel_turn_on_bias_m_s2),
        ("dvl_noise_const_m_s", cfg.dvl_noise_const_m_s),
        ("dvl_noise_prop", cfg.dvl_noise_prop),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::Usage(format!("fusion {name} = {v} must be > 0")));
        }
    }
    for (name, v) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Usage(format!("fusion {name} = {v} must be ≥ 0")));
        }
    }
    if cfg.dvl_noise_const_m_s == 0.0 && cfg.dvl_noise_prop == 0.0 {
        return Err(Error::Usage(
            "fusion DVL noise is zero: set dvl_noise_const_m_s or dvl_noise_prop".into(),
        ));
    }
    Ok(())
}

/// The warnings about an IMU sampled too slowly for the motion it measures.
fn imu_rate_warnings(imu: &[ImuSample], cfg: &FusionConfig) -> Vec<String> {
    let mut dts: Vec<f64> = imu
        .windows(2)
        .map(|w| (w[1].stamp_ns - w[0].stamp_ns) as f64 * 1e-9)
        .collect();
    let mut out = Vec::new();
    if dts.is_empty() {
        return out;
    }
    dts.sort_by(f64::total_cmp);
    let median = dts[dts.len() / 2];
    let rate = if median > 0.0 { 1.0 / median } else { 0.0 };
    if rate < cfg.min_imu_rate_hz {
        out.push(format!(
            "IMU rate {rate:.1} Hz is below {:.0} Hz: attitude and velocity integrate with \
             large errors between samples",
            cfg.min_imu_rate_hz
        ));
    }
    let steps = imu
        .windows(2)
        .filter(|w| (w[1].gyro - w[0].gyro).norm() > cfg.max_gyro_step_rad_s)
        .count();
    if steps * 100 > imu.len() - 1 {
        out.push(format!(
            "IMU angular rate changes by more than {} rad/s between consecutive samples in \
             {steps} of {} steps: the IMU samples too slowly for the motion",
            cfg.max_gyro_step_rad_s,
            imu.len() - 1
        ));
    }
    out
}

/// Outage windows and counts from a per-ping timeline over [start, end].
fn dvl_health(timeline: Vec<DvlEvent>, start_ns: i64, end_ns: i64, outage_s: f64) -> DvlHealth {
    let count = |s: DvlStatus| timeline.iter().filter(|e| e.status == s).count();
    let mut outages = Vec::new();
    let mut last = start_ns;
    let accepted: Vec<i64> = timeline
        .iter()
        .filter(|e| e.status == DvlStatus::Accepted)
        .map(|e| e.stamp_ns)
        .chain(std::iter::once(end_ns))
        .collect();
    for t in accepted {
        if (t - last) as f64 * 1e-9 > outage_s {
            outages.push((last, t));
        }
        last = last.max(t);
    }
    DvlHealth {
        outage_s: outages
            .iter()
            .fold(0.0, |s, (a, b)| s + (b - a) as f64 * 1e-9),
        outages,
        accepted: count(DvlStatus::Accepted),
        rejected: count(DvlStatus::Rejected),
        invalid: count(DvlStatus::Invalid),
        timeline,
    }
}

/// Status of a ping outside the span the filter ran over: a valid one counts as rejected.
fn unweighed_status(ping: &DvlSample) -> DvlStatus {
    if ping.velocity.is_some() {
        DvlStatus::Rejected
    } else {
        DvlStatus::Invalid
    }
}

/// Per-axis σ of a ping: the message's when it gives one, else the datasheet model.
fn dvl_sigma(ping: &DvlSample, v: &Vector3<f64>, cfg: &FusionConfig) -> f64 {
    ping.sigma_m_s
        .filter(|s| s.is_finite() && *s > 0.0)
        .unwrap_or(cfg.dvl_noise_const_m_s + cfg.dvl_noise_prop * v.norm())
}

fn pose(stamp_ns: i64, p: Vector3<f64>, q: UnitQuaternion<f64>, v: Vector3<f64>) -> Pose {
    Pose {
        stamp_ns,
        position: p,
        orientation: q,
        velocity: v,
    }
}
