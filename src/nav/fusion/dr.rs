//! Dead reckoning: IMU propagation (eq. 8) with the DVL switched in by a health check λ (eq. 9).
use super::strapdown::{self, Kinematic, Reading};
use super::{
    dvl_health, dvl_sigma, pose, DvlEvent, DvlStatus, FilterStats, FusionConfig, FusionInputs,
    FusionOutcome,
};
use crate::nav::sync::PoseTrack;
use nalgebra::{UnitQuaternion, Vector3};

/// World velocity of `base` a DVL ping implies: v_w = R_wb (R_bd v_d − ω × r_lever).
pub(super) fn base_velocity(
    q: &UnitQuaternion<f64>,
    inputs: &FusionInputs,
    v_dvl: &Vector3<f64>,
    omega: &Vector3<f64>,
) -> Vector3<f64> {
    let lever = inputs.t_imu_dvl.translation.vector;
    q * (inputs.t_imu_dvl.rotation * v_dvl - omega.cross(&lever))
}

/// σ² of the IMU-predicted velocity `tau` seconds after the last DVL fix, `elapsed` seconds
/// after the start, from the datasheet noise: white accelerometer noise, the accelerometer
/// turn-on bias, and gravity leaking through the tilt the gyro turn-on bias has built up
/// since the start (dead reckoning never corrects its attitude).
fn prediction_variance(cfg: &FusionConfig, tau: f64, elapsed: f64) -> f64 {
    let white = cfg.accel_noise_density.powi(2) * tau;
    let accel_bias = (cfg.accel_turn_on_bias_m_s2 * tau).powi(2);
    let tilt = (cfg.gravity_m_s2 * cfg.gyro_turn_on_bias_rad_s * elapsed * tau).powi(2);
    white + accel_bias + tilt
}

pub(super) fn run(inputs: &FusionInputs, cfg: &FusionConfig) -> FusionOutcome {
    let imu = inputs.imu;
    let gravity = Vector3::new(0.0, 0.0, -cfg.gravity_m_s2);
    let zero = Vector3::zeros();
    let (q0, _, _) = strapdown::level(imu, cfg.level_window_s);
    let t0 = imu[0].stamp_ns;
    let t_end = imu[imu.len() - 1].stamp_ns;
    let mut k = Kinematic {
        p: zero,
        v: zero,
        q: q0,
    };
    let window_ns = (cfg.level_window_s * 1e9) as i64;
    if let Some((ping, v)) = inputs
        .dvl
        .iter()
        .filter(|d| (d.stamp_ns - t0).abs() <= window_ns)
        .find_map(|d| d.velocity.map(|v| (d, v)))
    {
        let _ = ping;
        k.v = base_velocity(&q0, inputs, &v, &imu[0].gyro);
    }
    let mut poses = Vec::with_capacity(imu.len());
    poses.push(pose(t0, k.p, k.q, k.v));
    let mut timeline = Vec::with_capacity(inputs.dvl.len());
    let mut next_ping = inputs.dvl.partition_point(|d| d.stamp_ns < t0);
    for d in &inputs.dvl[..next_ping] {
        timeline.push(DvlEvent {
            stamp_ns: d.stamp_ns,
            status: super::unweighed_status(d),
        });
    }
    let mut last_fix: Option<(i64, Vector3<f64>, Vector3<f64>)> = None;
    let mut rejected_in_row = 0usize;
    let mut stats = FilterStats::default();
    let mut nis_sum = 0.0;
    for w in imu.windows(2) {
        let mut from = Reading::of(&w[0]);
        while let Some(ping) = inputs.dvl.get(next_ping) {
            if ping.stamp_ns > w[1].stamp_ns {
                break;
            }
            next_ping += 1;
            let at = Reading::between(&w[0], &w[1], ping.stamp_ns.max(from.t_ns));
            strapdown::step(&mut k, &from, &at, &zero, &zero, &gravity);
            from = at;
            let Some(v_dvl) = ping.velocity else {
                timeline.push(DvlEvent {
                    stamp_ns: ping.stamp_ns,
                    status: DvlStatus::Invalid,
                });
                continue;
            };
            let v_w = base_velocity(&k.q, inputs, &v_dvl, &at.gyro);
            let sigma = dvl_sigma(ping, &v_dvl, cfg);
            let tau = last_fix.map_or(f64::INFINITY, |(t, _, _)| (at.t_ns - t) as f64 * 1e-9);
            let elapsed = (at.t_ns - t0) as f64 * 1e-9;
            let variance = sigma * sigma + prediction_variance(cfg, tau.min(1e6), elapsed);
            let nis = (v_w - k.v).norm_squared() / variance;
            // λ = 1: a valid ping whose velocity agrees with the IMU prediction (or the first).
            let healthy = last_fix.is_none() || nis <= cfg.dvl_gate_chi2;
            let reopen = !healthy && rejected_in_row >= cfg.gate_reopen_after;
            if healthy || reopen {
                if reopen {
                    stats.gate_reopened += 1;
                }
                nis_sum += nis.min(1e6);
                rejected_in_row = 0;
                // Eq. 9: position from the DVL track when the previous fix is recent, else
                // the IMU's.
                if let Some((t_fix, p_fix, v_fix)) = last_fix {
                    let dt = (at.t_ns - t_fix) as f64 * 1e-9;
                    if dt <= cfg.outage_s {
                        k.p = p_fix + (v_fix + v_w) * (0.5 * dt);
                    }
                }
                k.v = v_w;
                last_fix = Some((at.t_ns, k.p, v_w));
                timeline.push(DvlEvent {
                    stamp_ns: ping.stamp_ns,
                    status: DvlStatus::Accepted,
                });
            } else {
                rejected_in_row += 1;
                timeline.push(DvlEvent {
                    stamp_ns: ping.stamp_ns,
                    status: DvlStatus::Rejected,
                });
            }
        }
        let to = Reading::of(&w[1]);
        if to.t_ns > from.t_ns {
            strapdown::step(&mut k, &from, &to, &zero, &zero, &gravity);
        }
        poses.push(pose(to.t_ns, k.p, k.q, k.v));
    }
    for d in &inputs.dvl[next_ping..] {
        timeline.push(DvlEvent {
            stamp_ns: d.stamp_ns,
            status: super::unweighed_status(d),
        });
    }
    let health = dvl_health(timeline, t0, t_end, cfg.outage_s);
    if health.accepted > 0 {
        stats.dvl_mean_nis = nis_sum / health.accepted as f64;
    }
    FusionOutcome {
        track: PoseTrack::new(poses),
        dvl_health: health,
        visual_used: 0,
        visual_rejected: 0,
        warnings: Vec::new(),
        gyro_bias: zero,
        accel_bias: zero,
        stats,
    }
}

/// No IMU: integrate the DVL velocity (trapezoid) at the initial attitude, level with yaw 0
/// (the DVL's own mounting rotation from `t_imu_dvl` still applies).
pub(super) fn dvl_only(inputs: &FusionInputs, cfg: &FusionConfig) -> FusionOutcome {
    let q = UnitQuaternion::identity();
    let zero = Vector3::zeros();
    let mut poses = Vec::new();
    let mut timeline = Vec::new();
    let mut last: Option<(i64, Vector3<f64>, Vector3<f64>)> = None;
    for d in inputs.dvl {
        let Some(v_dvl) = d.velocity else {
            timeline.push(DvlEvent {
                stamp_ns: d.stamp_ns,
                status: DvlStatus::Invalid,
            });
            continue;
        };
        let v = base_velocity(&q, inputs, &v_dvl, &zero);
        let p = match last {
            Some((t, p, v0)) => p + (v0 + v) * (0.5 * (d.stamp_ns - t) as f64 * 1e-9),
            None => zero,
        };
        poses.push(pose(d.stamp_ns, p, q, v));
        last = Some((d.stamp_ns, p, v));
        timeline.push(DvlEvent {
            stamp_ns: d.stamp_ns,
            status: DvlStatus::Accepted,
        });
    }
    let track = PoseTrack::new(poses);
    let (t0, t1) = track.span_ns().unwrap_or((0, 0));
    FusionOutcome {
        track,
        dvl_health: dvl_health(timeline, t0, t1, cfg.outage_s),
        visual_used: 0,
        visual_rejected: inputs.visual.len(),
        warnings: if inputs.visual.is_empty() {
            Vec::new()
        } else {
            vec!["visual displacements need the IMU attitude and were not used".into()]
        },
        gyro_bias: zero,
        accel_bias: zero,
        stats: FilterStats::default(),
    }
}
