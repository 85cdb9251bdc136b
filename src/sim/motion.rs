//! True vehicle motion: constant or fluctuating speed along sim +x with a small attitude sway
//! and position wobble. Analytic (position, velocity and acceleration in closed form), so
//! truth.json can carry it, any time can be queried, and the IMU's specific force is exact.
use nalgebra::{Complex, Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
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
    /// Along-track speed fluctuation; `None` is the constant `velocity`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_profile: Option<SpeedProfile>,
}

/// Relative speed fluctuation f(t): the base moves at `velocity · (1 + f(t))`. f is 0 until
/// `hold_until_s`, then a sum of sines faded in over `fade_s` by the quintic smoothstep
/// 10u³ − 15u⁴ + 6u⁵, whose first two derivatives vanish at both ends, so velocity,
/// acceleration and jerk are all continuous. Sines times a polynomial integrate in closed form,
/// which keeps the position analytic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedProfile {
    pub hold_until_s: f64,
    pub fade_s: f64,
    /// Per component: relative amplitude, period (s) and phase at `hold_until_s` (rad).
    pub amplitude: Vec<f64>,
    pub period_s: Vec<f64>,
    pub phase_rad: Vec<f64>,
}

/// Coefficients of the fade 10u³ − 15u⁴ + 6u⁵ in τ = u·T, lowest power first.
fn fade_poly(fade_s: f64) -> [f64; 6] {
    let t = fade_s;
    [
        0.0,
        0.0,
        0.0,
        10.0 / t.powi(3),
        -15.0 / t.powi(4),
        6.0 / t.powi(5),
    ]
}

/// k-th derivative of the polynomial `c` (lowest power first) at τ.
fn poly_derivative(c: &[f64; 6], k: usize, tau: f64) -> f64 {
    let mut sum = 0.0;
    for n in (k..c.len()).rev() {
        let falling: f64 = ((n - k + 1)..=n).map(|m| m as f64).product();
        sum = sum * tau + c[n] * falling;
    }
    sum
}

/// An antiderivative of p(τ)·sin(ωτ + φ): Im of e^{i(ωτ+φ)} Σₖ (−1)ᵏ p⁽ᵏ⁾(τ) / (iω)^{k+1}
/// (differentiate it and the sum telescopes to p).
fn poly_sin_antiderivative(c: &[f64; 6], w: f64, phase: f64, tau: f64) -> f64 {
    let iw = Complex::new(0.0, w);
    let mut sum = Complex::new(0.0, 0.0);
    let mut denom = iw;
    for k in 0..c.len() {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        sum += Complex::new(sign * poly_derivative(c, k, tau), 0.0) / denom;
        denom *= iw;
    }
    (Complex::from_polar(1.0, w * tau + phase) * sum).im
}

impl SpeedProfile {
    fn components(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        self.amplitude
            .iter()
            .zip(&self.period_s)
            .zip(&self.phase_rad)
            .map(|((&a, &p), &ph)| (a, omega(p), ph))
    }

    /// Fade weight and its τ-derivative.
    fn fade(&self, tau: f64) -> (f64, f64) {
        if tau <= 0.0 {
            return (0.0, 0.0);
        }
        if tau >= self.fade_s {
            return (1.0, 0.0);
        }
        let c = fade_poly(self.fade_s);
        (poly_derivative(&c, 0, tau), poly_derivative(&c, 1, tau))
    }

    /// f(t).
    pub fn relative(&self, t: f64) -> f64 {
        let tau = t - self.hold_until_s;
        let (g, _) = self.fade(tau);
        if g == 0.0 {
            return 0.0;
        }
        g * self
            .components()
            .map(|(a, w, ph)| a * (w * tau + ph).sin())
            .sum::<f64>()
    }

    /// df/dt.
    pub fn relative_rate(&self, t: f64) -> f64 {
        let tau = t - self.hold_until_s;
        let (g, dg) = self.fade(tau);
        if g == 0.0 && dg == 0.0 {
            return 0.0;
        }
        self.components()
            .map(|(a, w, ph)| a * (dg * (w * tau + ph).sin() + g * w * (w * tau + ph).cos()))
            .sum()
    }

    /// ∫₀ᵗ f(s) ds, s.
    pub fn integral(&self, t: f64) -> f64 {
        let tau = t - self.hold_until_s;
        if tau <= 0.0 {
            return 0.0;
        }
        let c = fade_poly(self.fade_s);
        let in_fade = tau.min(self.fade_s);
        let mut sum = 0.0;
        for (a, w, ph) in self.components() {
            if w == 0.0 {
                continue;
            }
            sum += a
                * (poly_sin_antiderivative(&c, w, ph, in_fade)
                    - poly_sin_antiderivative(&c, w, ph, 0.0));
            if tau > self.fade_s {
                sum += a * ((w * self.fade_s + ph).cos() - (w * tau + ph).cos()) / w;
            }
        }
        sum
    }
}

fn omega(period: f64) -> f64 {
    if period > 0.0 {
        std::f64::consts::TAU / period
    } else {
        0.0
    }
}

impl Trajectory {
    /// Time-like along-track progress: t plus the fluctuation's integral, so that the
    /// position along the track is `start + velocity · progress(t)`.
    pub fn progress(&self, t: f64) -> f64 {
        match &self.speed_profile {
            None => t,
            Some(s) => t + s.integral(t),
        }
    }

    /// Along-track speed as a multiple of `velocity`.
    pub fn speed_factor(&self, t: f64) -> f64 {
        self.speed_profile
            .as_ref()
            .map_or(1.0, |s| 1.0 + s.relative(t))
    }

    pub fn position(&self, t: f64) -> Point3<f64> {
        let mut p = Vector3::from(self.start) + Vector3::from(self.velocity) * self.progress(t);
        for k in 0..3 {
            let w = omega(self.wobble_period_s[k]);
            p[k] += self.wobble_amp_m[k] * (w * t + self.wobble_phase_rad[k]).sin();
        }
        Point3::from(p)
    }

    pub fn velocity(&self, t: f64) -> Vector3<f64> {
        let mut v = Vector3::from(self.velocity) * self.speed_factor(t);
        for k in 0..3 {
            let w = omega(self.wobble_period_s[k]);
            v[k] += self.wobble_amp_m[k] * w * (w * t + self.wobble_phase_rad[k]).cos();
        }
        v
    }

    pub fn acceleration(&self, t: f64) -> Vector3<f64> {
        let mut a = match &self.speed_profile {
            None => Vector3::zeros(),
            Some(s) => Vector3::from(self.velocity) * s.relative_rate(t),
        };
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
