//! The inertial step both estimators share: eq. 8 with the jerk and angular-acceleration terms
//! taken from consecutive samples, and the initial levelling.
use crate::nav::types::ImuSample;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Gyro and specific force at one instant.
#[derive(Debug, Clone, Copy)]
pub(super) struct Reading {
    pub t_ns: i64,
    pub gyro: Vector3<f64>,
    pub accel: Vector3<f64>,
}

impl Reading {
    pub fn of(s: &ImuSample) -> Reading {
        Reading {
            t_ns: s.stamp_ns,
            gyro: s.gyro,
            accel: s.accel,
        }
    }

    /// Linear interpolation between two samples (events between IMU samples need one).
    pub fn between(a: &ImuSample, b: &ImuSample, t_ns: i64) -> Reading {
        let span = (b.stamp_ns - a.stamp_ns) as f64;
        let s = if span > 0.0 {
            ((t_ns - a.stamp_ns) as f64 / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Reading {
            t_ns,
            gyro: a.gyro.lerp(&b.gyro, s),
            accel: a.accel.lerp(&b.accel, s),
        }
    }
}

/// Position, velocity and attitude of `base` in `world`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kinematic {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub q: UnitQuaternion<f64>,
}

/// One step from reading `r0` to `r1` with biases removed. With the world acceleration
/// a = R(f − b_a) + g at both ends, the jerk j = (a₁ − a₀)/Δt and the angular acceleration
/// α = (ω₁ − ω₀)/Δt, eq. 8 reads
///   p₁ = p₀ + v₀Δt + ½a₀Δt² + ⅙jΔt³,  v₁ = v₀ + a₀Δt + ½jΔt²,
///   q₁ = q₀ ⊗ Exp(ω₀Δt + ½αΔt²)
/// (the paper's quaternion series truncated after the α term is the first-order expansion of
/// this exponential; the exponential keeps q unit). Returns R₀ and the mean bias-free specific
/// force the covariance propagation linearises about.
pub(super) fn step(
    k: &mut Kinematic,
    r0: &Reading,
    r1: &Reading,
    bg: &Vector3<f64>,
    ba: &Vector3<f64>,
    gravity: &Vector3<f64>,
) -> (f64, Matrix3<f64>, Vector3<f64>, UnitQuaternion<f64>) {
    let dt = (r1.t_ns - r0.t_ns) as f64 * 1e-9;
    let w0 = r0.gyro - bg;
    let alpha = (r1.gyro - r0.gyro) / dt.max(1e-12);
    let dq = UnitQuaternion::from_scaled_axis(w0 * dt + alpha * (0.5 * dt * dt));
    let rot0 = k.q.to_rotation_matrix().into_inner();
    let q1 = k.q * dq;
    let rot1 = q1.to_rotation_matrix().into_inner();
    let f0 = r0.accel - ba;
    let f1 = r1.accel - ba;
    let a0 = rot0 * f0 + gravity;
    let a1 = rot1 * f1 + gravity;
    let jerk_dt = a1 - a0; // j·Δt
    k.p += k.v * dt + a0 * (0.5 * dt * dt) + jerk_dt * (dt * dt / 6.0);
    k.v += a0 * dt + jerk_dt * (0.5 * dt);
    k.q = q1;
    (dt, rot0, 0.5 * (f0 + f1), dq)
}

/// Level attitude (roll, pitch from the mean specific force over the first `window_s`, yaw 0)
/// and the unit "up" direction in the body frame it came from.
pub(super) fn level(
    imu: &[ImuSample],
    window_s: f64,
) -> (UnitQuaternion<f64>, Vector3<f64>, usize) {
    let t0 = imu[0].stamp_ns;
    let window_ns = (window_s * 1e9) as i64;
    let used: Vec<&ImuSample> = imu
        .iter()
        .take_while(|s| s.stamp_ns - t0 <= window_ns)
        .collect();
    let mean = used.iter().map(|s| s.accel).sum::<Vector3<f64>>() / used.len() as f64;
    let roll = mean.y.atan2(mean.z);
    let pitch = (-mean.x).atan2((mean.y * mean.y + mean.z * mean.z).sqrt());
    let q = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
    let up = q.inverse() * Vector3::z();
    (q, up, used.len())
}
