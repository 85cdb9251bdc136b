//! The laser servo's true motion: the sheet angle φ(t) (rotation of the sheet about the servo
//! axis from its zero orientation, [`super::render::LaserSheet::from_config`]) as a function of
//! sim time. Fixed, or a triangle wave between two angles at a constant rate with a rest at each
//! end. The corners are sharp (a real servo ramps its speed over a few ms; at 1°/s and 30 fps that
//! is far below a frame's angle step), which keeps φ(t) exact and cheap.
use serde::{Deserialize, Serialize};

use super::config::ScenarioConfig;

/// φ(t) of one run. Serialised into truth.json as the sweep description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoMotion {
    /// Sheet angle at rest before the first pass (and the whole run when `rate_rad_s` is 0), rad.
    pub from_rad: f64,
    /// The other end of the sweep, rad (= `from_rad` when fixed).
    pub to_rad: f64,
    /// Turning rate while moving, rad/s (0 = fixed).
    pub rate_rad_s: f64,
    /// Rest at each end after a pass, s.
    pub hold_s: f64,
    /// Sim time the first pass starts, s.
    pub start_s: f64,
    /// One-way passes; after the last the servo rests at its end. `None`: back and forth for
    /// ever.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passes: Option<u32>,
}

impl ServoMotion {
    /// A servo that holds one sheet angle.
    pub fn fixed(angle_rad: f64) -> ServoMotion {
        ServoMotion {
            from_rad: angle_rad,
            to_rad: angle_rad,
            rate_rad_s: 0.0,
            hold_s: 0.0,
            start_s: 0.0,
            passes: None,
        }
    }

    /// The scenario's servo motion, the first pass starting at `start_s`.
    pub fn from_config(cfg: &ScenarioConfig, start_s: f64) -> ServoMotion {
        match &cfg.servo.sweep {
            None => ServoMotion::fixed(cfg.laser.servo_angle_deg.to_radians()),
            Some(s) => ServoMotion {
                from_rad: s.from_deg.to_radians(),
                to_rad: s.to_deg.to_radians(),
                rate_rad_s: s.rate_deg_s.abs().to_radians(),
                hold_s: s.hold_s.max(0.0),
                start_s,
                passes: s.passes,
            },
        }
    }

    pub fn is_fixed(&self) -> bool {
        self.rate_rad_s.is_nan() || self.rate_rad_s <= 0.0 || self.from_rad == self.to_rad
    }

    /// Duration of one pass's motion, s.
    pub fn pass_s(&self) -> f64 {
        if self.is_fixed() {
            0.0
        } else {
            (self.to_rad - self.from_rad).abs() / self.rate_rad_s
        }
    }

    /// Sim time the last pass ends (`None` for an endless sweep; `start_s` when fixed).
    pub fn end_s(&self) -> Option<f64> {
        if self.is_fixed() {
            return Some(self.start_s);
        }
        let n = self.passes? as f64;
        Some(self.start_s + n * self.pass_s() + (n - 1.0).max(0.0) * self.hold_s)
    }

    /// (pass index, time into the pass) at sim time t, with the pass count capped.
    fn phase(&self, t: f64) -> (u64, f64) {
        let tau = t - self.start_s;
        if tau <= 0.0 {
            return (0, 0.0);
        }
        let cycle = self.pass_s() + self.hold_s;
        let k = (tau / cycle).floor();
        let s = tau - k * cycle;
        match self.passes {
            Some(n) if k >= n as f64 => (u64::from(n.max(1)) - 1, self.pass_s()),
            _ => (k as u64, s.min(self.pass_s())),
        }
    }

    /// The true sheet angle at sim time t, rad.
    pub fn angle(&self, t: f64) -> f64 {
        if self.is_fixed() {
            return self.from_rad;
        }
        let (k, s) = self.phase(t);
        let (a, b) = if k % 2 == 0 {
            (self.from_rad, self.to_rad)
        } else {
            (self.to_rad, self.from_rad)
        };
        a + (b - a) * (s / self.pass_s())
    }

    /// dφ/dt at sim time t, rad/s (0 at rest, either sign while moving).
    pub fn rate(&self, t: f64) -> f64 {
        if self.is_fixed() {
            return 0.0;
        }
        let tau = t - self.start_s;
        let cycle = self.pass_s() + self.hold_s;
        if tau <= 0.0 || self.end_s().is_some_and(|e| t >= e) {
            return 0.0;
        }
        let k = (tau / cycle).floor();
        if tau - k * cycle >= self.pass_s() {
            return 0.0;
        }
        let sign = (self.to_rad - self.from_rad).signum();
        if (k as u64) % 2 == 0 {
            sign * self.rate_rad_s
        } else {
            -sign * self.rate_rad_s
        }
    }

    /// The smallest and largest angle the run reaches, rad.
    pub fn range(&self) -> [f64; 2] {
        [
            self.from_rad.min(self.to_rad),
            self.from_rad.max(self.to_rad),
        ]
    }
}
