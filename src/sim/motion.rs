//! True vehicle motion: constant speed along sim +x with a small attitude sway and position
//! wobble (a motion platform). Analytic, so truth.json can carry it and any time can be queried.
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Pose of `base` in the sim world as a function of sim time (s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Base position at t = 0, m.
    pub start: [f64; 3],
    /// Constant velocity, m/s (sim world).
    pub velocity: [f64; 3],
    /// Mean heading (yaw), rad.
    pub heading_rad: f64,
    /// [roll, pitch, yaw] sway amplitudes (rad), periods (s), phases (rad).
    pub sway_amp_rad: [f64; 3],
    pub sway_period_s: [f64; 3],
    pub sway_phase_rad: [f64; 3],
    /// [x, y, z] wobble amplitudes (m), periods (s), phases (rad).
    pub wobble_amp_m: [f64; 3],
    pub wobble_period_s: [f64; 3],
    pub wobble_phase_rad: [f64; 3],
}

fn omega(period: f64) -> f64 {
    if period > 0.0 {
        std::f64::consts::TAU / period
    } else {
        0.0
    }
}

impl Trajectory {
    pub fn position(&self, t: f64) -> Point3<f64> {
        let mut p = Vector3::from(self.start) + Vector3::from(self.velocity) * t;
        for k in 0..3 {
            let w = omega(self.wobble_period_s[k]);
            p[k] += self.wobble_amp_m[k] * (w * t + self.wobble_phase_rad[k]).sin();
        }
        Point3::from(p)
    }

    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        let mut v = Vector3::from(self.velocity);
        for k in 0..3 {
            let w = omega(self.wobble_period_s[k]);
            v[k] += self.wobble_amp_m[k] * w * (w * t + self.wobble_phase_rad[k]).cos();
        }
        v
    }

    pub fn acceleration(&self, t: f64) -> Vector3<f64> {
        let mut a = Vector3::zeros();
        for k in 0..3 {
            let w = omega(self.wobble_period_s[k]);
            a[k] -= self.wobble_amp_m[k] * w * w * (w * t + self.wobble_phase_rad[k]).sin();
        }
        a
    }

    fn angles(&self, t: f64) -> [f64; 3] {
        let mut e = [0.0; 3];
        for (k, ek) in e.iter_mut().enumerate() {
            let w = omega(self.sway_period_s[k]);
            *ek = self.sway_amp_rad[k] * (w * t + self.sway_phase_rad[k]).sin();
        }
        e[2] += self.heading_rad;
        e
    }

    pub fn rotation(&self, t: f64) -> Rotation3<f64> {
        let [r, p, y] = self.angles(t);
        Rotation3::from_euler_angles(r, p, y)
    }

    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.position(t).coords),
            UnitQuaternion::from_rotation_matrix(&self.rotation(t)),
        )
    }

    /// Angular velocity in the body frame, rad/s (central difference of the rotation; the sway
    /// is slow, so the O(h²) error is far below any sensor noise).
    pub fn angular_velocity_body(&self, t: f64) -> Vector3<f64> {
        let h = 1e-4;
        let r0 = self.rotation(t - h);
        let r1 = self.rotation(t + h);
        let r = self.rotation(t);
        // R(t−h)ᵀR(t+h) ≈ exp([ω]× 2h); its skew part gives ω·sin(2h|ω|)/|ω| with an O(θ³)
        // error, where an acos-based angle would lose half the digits at these tiny angles.
        let m = (r0.transpose() * r1).into_inner();
        let d = Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        ) / (4.0 * h);
        // That rate is in the body frame at t−h; rotate it to t.
        let corr = r.transpose() * r0;
        corr * d
    }
}
