//! Sensor models: what each instrument reports given the true motion. Each stream has its own
//! seeded generator, so changing one sensor never changes the bytes of another.
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::config::{CameraConfig, DvlConfig, DvlOutageMode, ImuConfig, ServoConfig};
use super::motion::Trajectory;
use super::noise;
use super::scene::Scene;
use crate::log::msg::{DvlMsg, Header, ImuMsg, JointStateMsg, PoseStampedMsg, TwistCovMsg};

/// Sim time 0 as a header stamp (2026-01-01T00:00:00Z), so stamps look like real ones.
pub const EPOCH_NS: i64 = 1_767_225_600_000_000_000;

pub fn stamp_ns(t: f64) -> i64 {
    EPOCH_NS + (t * 1e9).round() as i64
}

pub fn sim_time(stamp: i64) -> f64 {
    (stamp - EPOCH_NS) as f64 * 1e-9
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

fn gauss3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(gauss(rng), gauss(rng), gauss(rng))
}

fn header(t_stamp_ns: i64, frame: &str) -> Header {
    Header {
        stamp_ns: t_stamp_ns,
        frame_id: frame.to_string(),
    }
}

fn quat_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// The sensor errors a run drew, recorded in truth.json.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImuTruth {
    pub gyro_bias_initial_rad_s: [f64; 3],
    pub accel_bias_initial_m_s2: [f64; 3],
    pub gyro_bias_final_rad_s: [f64; 3],
    pub accel_bias_final_m_s2: [f64; 3],
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DvlTruth {
    /// Constant velocity bias in the DVL frame, m/s.
    pub bias_m_s: [f64; 3],
    pub pings: usize,
    pub dropouts: usize,
    /// Outage windows (no valid velocity inside); absent from truth files of runs without.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outages: Vec<OutageTruth>,
}

/// One DVL outage window, closed at both ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutageTruth {
    pub start_s: f64,
    pub end_s: f64,
    /// The window's ends as header stamps, ns.
    pub start_stamp_ns: i64,
    pub end_stamp_ns: i64,
    /// "invalid" (pings marked invalid) | "absent" (no pings)
    pub mode: String,
    /// Pings that fell inside (sent invalid or not sent).
    pub pings: usize,
}

/// The outage windows of a run on [t0, t1], sim seconds: `cfg.outages` windows, one in each
/// equal slot of the middle 80 % of the run, so they stay clear of its first and last 10 %
/// and of each other. A window longer than its slot is cut to the slot.
pub fn dvl_outage_windows(cfg: &DvlConfig, t0: f64, t1: f64, seed: u64) -> Vec<(f64, f64)> {
    let span = t1 - t0;
    if cfg.outages == 0 || span.is_nan() || span <= 0.0 {
        return Vec::new();
    }
    let mut rng = noise::rng_for(seed, noise::stream::DVL_OUTAGE, 0);
    let lo = t0 + 0.1 * span;
    let slot = 0.8 * span / cfg.outages as f64;
    let [dmin, dmax] = cfg.outage_duration_s;
    (0..cfg.outages)
        .map(|i| {
            let d = (dmin + rng.random::<f64>() * (dmax - dmin).max(0.0)).clamp(0.0, slot);
            let start = lo + i as f64 * slot + rng.random::<f64>() * (slot - d);
            (start, start + d)
        })
        .collect()
}

/// IMU (= `base` frame) samples on [t0, t1] at the configured rate, Kalibr discrete model:
/// white noise σ_d = σ_c·√rate, bias random walk σ_b·√Δt per step, Gaussian turn-on bias.
pub fn imu_samples(
    cfg: &ImuConfig,
    traj: &Trajectory,
    t0: f64,
    t1: f64,
    seed: u64,
) -> (Vec<ImuMsg>, ImuTruth) {
    let mut rng = noise::rng_for(seed, noise::stream::IMU, 0);
    let dt = 1.0 / cfg.rate_hz;
    let sg = cfg.gyro_noise_density / dt.sqrt();
    let sa = cfg.accel_noise_density / dt.sqrt();
    let wg = cfg.gyro_random_walk * dt.sqrt();
    let wa = cfg.accel_random_walk * dt.sqrt();
    let mut bg = gauss3(&mut rng) * cfg.gyro_turn_on_bias_deg_s.to_radians();
    let mut ba = gauss3(&mut rng) * cfg.accel_turn_on_bias_m_s2;
    let mut truth = ImuTruth {
        gyro_bias_initial_rad_s: bg.into(),
        accel_bias_initial_m_s2: ba.into(),
        ..Default::default()
    };
    let mut out = Vec::new();
    let n0 = (t0 * cfg.rate_hz).ceil() as i64;
    let n1 = (t1 * cfg.rate_hz).floor() as i64;
    let diag = |v: f64| [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v];
    for k in n0..=n1 {
        let t = k as f64 * dt;
        let w = traj.angular_velocity_body(t);
        let r = traj.rotation(t);
        let f = r.transpose() * (traj.acceleration(t) + Vector3::new(0.0, 0.0, cfg.gravity_m_s2));
        let wm = w + bg + gauss3(&mut rng) * sg;
        let fm = f + ba + gauss3(&mut rng) * sa;
        bg += gauss3(&mut rng) * wg;
        ba += gauss3(&mut rng) * wa;
        let mut oc = [0.0; 9];
        oc[0] = -1.0; // no orientation estimate (REP-145)
        out.push(ImuMsg {
            header: header(stamp_ns(t), "imu_link"),
            orientation: [0.0, 0.0, 0.0, 1.0],
            orientation_covariance: oc,
            angular_velocity: wm.into(),
            angular_velocity_covariance: diag(sg * sg),
            linear_acceleration: fm.into(),
            linear_acceleration_covariance: diag(sa * sa),
        });
    }
    truth.gyro_bias_final_rad_s = bg.into();
    truth.accel_bias_final_m_s2 = ba.into();
    (out, truth)
}

/// Bottom-track DVL pings: the velocity of the DVL over the ground in the DVL frame, with
/// per-axis white noise (constant + proportional), a constant bias, dropouts, outages
/// ([`dvl_outage_windows`] of [t0, t1]), and beam ranges to whatever the beams hit (seabed or
/// pipe).
#[allow(clippy::too_many_arguments)]
pub fn dvl_samples(
    cfg: &DvlConfig,
    traj: &Trajectory,
    scene: &Scene,
    t_base_dvl: &Isometry3<f64>,
    nominal_speed: f64,
    t0: f64,
    t1: f64,
    seed: u64,
) -> (Vec<DvlMsg>, DvlTruth) {
    let mut rng = noise::rng_for(seed, noise::stream::DVL, 0);
    let bias = Vector3::new(
        rng.random::<f64>() * 2.0 - 1.0,
        rng.random::<f64>() * 2.0 - 1.0,
        rng.random::<f64>() * 2.0 - 1.0,
    ) * (cfg.bias_prop_max * nominal_speed);
    let mut truth = DvlTruth {
        bias_m_s: bias.into(),
        ..Default::default()
    };
    let alpha = cfg.beam_angle_deg.to_radians();
    let beams: Vec<Vector3<f64>> = [45.0f64, 135.0, 225.0, 315.0]
        .iter()
        .map(|a| {
            let p = a.to_radians();
            Vector3::new(alpha.sin() * p.cos(), alpha.sin() * p.sin(), alpha.cos())
        })
        .collect();
    let windows = dvl_outage_windows(cfg, t0, t1, seed);
    let mode = match cfg.outage_mode {
        DvlOutageMode::Invalid => "invalid",
        DvlOutageMode::Absent => "absent",
    };
    truth.outages = windows
        .iter()
        .map(|&(a, b)| OutageTruth {
            start_s: a,
            end_s: b,
            start_stamp_ns: stamp_ns(a),
            end_stamp_ns: stamp_ns(b),
            mode: mode.into(),
            pings: 0,
        })
        .collect();
    let mut out = Vec::new();
    let n0 = (t0 * cfg.rate_hz).ceil() as i64;
    let n1 = (t1 * cfg.rate_hz).floor() as i64;
    for k in n0..=n1 {
        let t = k as f64 / cfg.rate_hz;
        let outage = windows.iter().position(|&(a, b)| (a..=b).contains(&t));
        let t_wb = traj.pose(t);
        let r_wb = t_wb.rotation;
        let lever = r_wb * t_base_dvl.translation.vector;
        let omega_w = r_wb * traj.angular_velocity_body(t);
        let v_w = traj.velocity(t) + omega_w.cross(&lever);
        let t_wd = t_wb * t_base_dvl;
        let v_d = t_wd.rotation.inverse() * v_w;
        let speed = v_d.norm();
        let sigma = cfg.noise_const_m_s + cfg.noise_prop * speed;
        let vm = v_d + bias + gauss3(&mut rng) * sigma;
        let dropped = rng.random::<f64>() < cfg.dropout_prob;
        let origin = Point3::from(t_wd.translation.vector);
        let mut ranges = Vec::with_capacity(4);
        let mut beam_vel = Vec::with_capacity(4);
        for b in &beams {
            let dir_w = t_wd.rotation * b;
            let range = scene
                .intersect(&origin, &dir_w, 50.0)
                .map(|h| h.t)
                .unwrap_or(f64::NAN);
            ranges.push(range + gauss(&mut rng) * cfg.altitude_noise_m);
            beam_vel.push(b.dot(&vm));
        }
        let altitude = ranges.iter().sum::<f64>() / 4.0 * alpha.cos();
        let mut cov = [0.0; 9];
        cov[0] = sigma * sigma;
        cov[4] = sigma * sigma;
        cov[8] = sigma * sigma;
        let v_world_meas = t_wd.rotation * vm;
        let mut msg = DvlMsg {
            header: header(stamp_ns(t), "dvl_link"),
            velocity_mode: 1, // bottom track
            dvl_type: 0,      // piston
            velocity: vm.into(),
            velocity_covariance: cov,
            altitude,
            course_gnd: v_world_meas.y.atan2(v_world_meas.x),
            speed_gnd: v_world_meas.xy().norm(),
            num_good_beams: 4,
            sound_speed: 1500.0,
            beam_ranges_valid: true,
            beam_velocities_valid: true,
            beam_unit_vec: beams.iter().map(|b| [b.x, b.y, b.z]).collect(),
            range: ranges,
            range_covariance: vec![cfg.altitude_noise_m.powi(2); 4],
            beam_velocity: beam_vel,
            beam_velocity_covariance: vec![sigma * sigma; 4],
        };
        // The ping's random draws are made either way, so an outage leaves every other ping's
        // noise as it would be without it.
        if let Some(w) = outage {
            truth.outages[w].pings += 1;
            if cfg.outage_mode == DvlOutageMode::Absent {
                continue;
            }
        } else if dropped {
            truth.dropouts += 1;
        }
        truth.pings += 1;
        if dropped || outage.is_some() {
            msg.velocity = [f64::NAN; 3];
            msg.velocity_covariance[0] = -1.0;
            msg.num_good_beams = 0;
            msg.beam_velocities_valid = false;
            msg.beam_ranges_valid = false;
            msg.altitude = f64::NAN;
            msg.speed_gnd = f64::NAN;
            msg.course_gnd = f64::NAN;
        }
        out.push(msg);
    }
    (out, truth)
}

/// The same ping as `geometry_msgs/msg/TwistWithCovarianceStamped`: linear velocity in the DVL
/// frame, its σ² on the covariance diagonal; an invalid ping keeps its NaN velocity and
/// covariance[0] = −1. A DVL measures no rotation, so the angular part is zero with
/// covariance −1 (unknown) on its diagonal.
pub fn twist_from_dvl(m: &DvlMsg) -> TwistCovMsg {
    let mut covariance = [0.0; 36];
    for i in 0..3 {
        covariance[i * 7] = m.velocity_covariance[i * 4];
        covariance[(i + 3) * 7] = -1.0;
    }
    TwistCovMsg {
        header: m.header.clone(),
        linear: m.velocity,
        angular: [0.0; 3],
        covariance,
    }
}

/// Servo encoder feedback: the angle `latency_s` ago, plus noise, quantised to the encoder step.
pub fn servo_samples(
    cfg: &ServoConfig,
    angle_rad: impl Fn(f64) -> f64,
    t0: f64,
    t1: f64,
    seed: u64,
) -> Vec<JointStateMsg> {
    let mut rng = noise::rng_for(seed, noise::stream::SERVO, 0);
    servo_readings(cfg, angle_rad, |_| 0.0, t0, t1, &mut rng)
}

/// The encoder step, rad: 2π / 2^bits.
pub fn servo_step_rad(cfg: &ServoConfig) -> f64 {
    std::f64::consts::TAU / f64::from(1u32 << cfg.bits.min(30))
}

/// JointState readings at `rate_hz` on [t0, t1] (sim time): `reading(t − latency)` plus the
/// encoder noise, quantised; `velocity[0]` is `rate(t − latency)` as a servo driver reports its
/// commanded speed. `reading` is the angle the encoder measures (sheet angle minus its zero).
pub fn servo_readings(
    cfg: &ServoConfig,
    reading: impl Fn(f64) -> f64,
    rate: impl Fn(f64) -> f64,
    t0: f64,
    t1: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<JointStateMsg> {
    let step = servo_step_rad(cfg);
    let n0 = (t0 * cfg.rate_hz).ceil() as i64;
    let n1 = (t1 * cfg.rate_hz).floor() as i64;
    (n0..=n1)
        .map(|k| {
            let t = k as f64 / cfg.rate_hz;
            let a = reading(t - cfg.latency_s) + gauss(rng) * cfg.noise_deg.to_radians();
            JointStateMsg {
                header: header(stamp_ns(t), "laser_link"),
                name: vec!["laser_servo".into()],
                position: vec![(a / step).round() * step],
                velocity: vec![rate(t - cfg.latency_s)],
                effort: vec![],
            }
        })
        .collect()
}

/// True pose of `base` in the sim world at `rate_hz`.
pub fn ground_truth_poses(
    traj: &Trajectory,
    rate_hz: f64,
    t0: f64,
    t1: f64,
) -> Vec<PoseStampedMsg> {
    let n0 = (t0 * rate_hz).ceil() as i64;
    let n1 = (t1 * rate_hz).floor() as i64;
    (n0..=n1)
        .map(|k| {
            let t = k as f64 / rate_hz;
            let p = traj.pose(t);
            PoseStampedMsg {
                header: header(stamp_ns(t), "sim_world"),
                position: p.translation.vector.into(),
                orientation: quat_xyzw(&p.rotation),
            }
        })
        .collect()
}

/// Camera exposure times (true, sim clock) and their header stamps: the camera clock lags the
/// IMU clock by the calibrated offset (t_imu = t_stamp + offset) and each stamp jitters.
pub fn camera_times(cfg: &CameraConfig, t_first: f64, frames: usize, seed: u64) -> Vec<(f64, i64)> {
    let mut rng = noise::rng_for(seed, noise::stream::CAMERA_TIMING, 0);
    (0..frames)
        .map(|i| {
            let t = t_first + i as f64 / cfg.fps;
            let stamp = t - cfg.time_offset_camera_imu_s + gauss(&mut rng) * cfg.stamp_jitter_s;
            (t, stamp_ns(stamp))
        })
        .collect()
}
