//! Translation-only motion: position of the vehicle (base frame origin) in the world frame as
//! a function of time since the first camera frame.
use crate::error::{Error, Result};
use crate::log::Message;
use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionSource {
    UniformSpeed,
    Dvl,
}

impl MotionSource {
    /// The name `trajectory.csv` and `report.json` use.
    pub fn as_str(&self) -> &'static str {
        match self {
            MotionSource::UniformSpeed => "speed",
            MotionSource::Dvl => "dvl",
        }
    }
}

/// DVL samples further apart than this are a gap in the stream (5 Hz nominal: 0.2 s).
const DVL_GAP_S: f64 = 1.0;

#[derive(Debug, Clone)]
pub enum MotionModel {
    /// Constant speed along the vehicle's x axis (the paper's uniform translation mode).
    Uniform { speed_m_s: f64 },
    /// Velocity samples (time s since t0, velocity in the world frame), integrated by the
    /// trapezoid rule; `cumulative[i]` is the position at `t[i]`.
    Dvl {
        t: Vec<f64>,
        v: Vec<Vector3<f64>>,
        cumulative: Vec<Vector3<f64>>,
        outage_s: f64,
    },
}

impl MotionModel {
    pub fn uniform(speed_m_s: f64) -> Self {
        MotionModel::Uniform { speed_m_s }
    }

    /// Builds the DVL model from decoded DVL messages (either type), rotated into the base frame
    /// by `r_base_dvl`. Attitude is taken as constant (translation mode), so base = world axes.
    /// With `along_track_only`, only the velocity along the vehicle's x axis is kept: the
    /// translation mode moves along x, and integrating the DVL's lateral and vertical noise
    /// (1 mm/s per ping) would bend a straight pipe by millimetres.
    pub fn from_dvl(
        messages: &[Message],
        r_base_dvl: &UnitQuaternion<f64>,
        topic: &str,
        along_track_only: bool,
    ) -> Result<(MotionModel, Vec<String>)> {
        let mut warnings = Vec::new();
        let mut samples: Vec<(i64, Vector3<f64>)> = Vec::new();
        let mut invalid = 0usize;
        for m in messages {
            let (stamp, vel, cov0) = match m {
                Message::Dvl(d) => (d.header.stamp_ns, d.velocity, d.velocity_covariance[0]),
                Message::TwistCov(t) => (t.header.stamp_ns, t.linear, t.covariance[0]),
                _ => continue,
            };
            let v = Vector3::from(vel);
            if !v.iter().all(|c| c.is_finite()) || cov0 < 0.0 || cov0.is_nan() {
                invalid += 1;
                continue;
            }
            let mut v_base = r_base_dvl * v;
            if along_track_only {
                v_base.y = 0.0;
                v_base.z = 0.0;
            }
            samples.push((stamp, v_base));
        }
        if samples.len() < 2 {
            return Err(Error::input(
                topic,
                format!(
                    "DVL topic has {} valid velocity messages ({} invalid); at least 2 are needed \
                     to integrate motion (or give --speed)",
                    samples.len(),
                    invalid
                ),
            ));
        }
        if invalid > 0 {
            warnings.push(format!(
                "{invalid} invalid DVL messages on {topic} were skipped"
            ));
        }
        let before = samples.len();
        samples.sort_by_key(|s| s.0);
        samples.dedup_by_key(|s| s.0);
        if samples.len() < before {
            warnings.push(format!(
                "{} DVL messages on {topic} repeated a stamp and were dropped",
                before - samples.len()
            ));
        }
        let t: Vec<f64> = samples.iter().map(|s| s.0 as f64 * 1e-9).collect();
        let v: Vec<Vector3<f64>> = samples.iter().map(|s| s.1).collect();
        let mut cumulative = vec![Vector3::zeros(); t.len()];
        let mut outage_s = 0.0;
        for i in 1..t.len() {
            let dt = t[i] - t[i - 1];
            if dt > DVL_GAP_S {
                outage_s += dt;
            }
            cumulative[i] = cumulative[i - 1] + (v[i] + v[i - 1]) * (0.5 * dt);
        }
        if outage_s > 0.0 {
            warnings.push(format!(
                "DVL on {topic} has {outage_s:.1} s of gaps longer than {DVL_GAP_S} s; velocity \
                 was interpolated across them"
            ));
        }
        Ok((
            MotionModel::Dvl {
                t,
                v,
                cumulative,
                outage_s,
            },
            warnings,
        ))
    }

    pub fn source(&self) -> MotionSource {
        match self {
            MotionModel::Uniform { .. } => MotionSource::UniformSpeed,
            MotionModel::Dvl { .. } => MotionSource::Dvl,
        }
    }

    pub fn outage_s(&self) -> Option<f64> {
        match self {
            MotionModel::Uniform { .. } => None,
            MotionModel::Dvl { outage_s, .. } => Some(*outage_s),
        }
    }

    /// Absolute position integral at absolute time `ta` (s), constant velocity extrapolation
    /// outside the samples.
    fn integral_at(
        t: &[f64],
        v: &[Vector3<f64>],
        cumulative: &[Vector3<f64>],
        ta: f64,
    ) -> Vector3<f64> {
        let n = t.len();
        if ta <= t[0] {
            return v[0] * (ta - t[0]);
        }
        if ta >= t[n - 1] {
            return cumulative[n - 1] + v[n - 1] * (ta - t[n - 1]);
        }
        let i = t.partition_point(|&x| x <= ta) - 1;
        let dt = ta - t[i];
        let span = t[i + 1] - t[i];
        let vi = v[i] + (v[i + 1] - v[i]) * (dt / span);
        cumulative[i] + (v[i] + vi) * (0.5 * dt)
    }

    fn velocity_at(t: &[f64], v: &[Vector3<f64>], ta: f64) -> Vector3<f64> {
        let n = t.len();
        if ta <= t[0] {
            return v[0];
        }
        if ta >= t[n - 1] {
            return v[n - 1];
        }
        let i = t.partition_point(|&x| x <= ta) - 1;
        v[i] + (v[i + 1] - v[i]) * ((ta - t[i]) / (t[i + 1] - t[i]))
    }
}

/// A motion model anchored at the first camera frame: positions are relative to the pose there.
#[derive(Debug, Clone)]
pub struct AnchoredMotion {
    pub model: MotionModel,
    pub t0_ns: i64,
}

impl AnchoredMotion {
    pub fn position_at(&self, stamp_ns: i64) -> Vector3<f64> {
        let t0 = self.t0_ns as f64 * 1e-9;
        let t = (stamp_ns - self.t0_ns) as f64 * 1e-9;
        match &self.model {
            MotionModel::Uniform { speed_m_s } => Vector3::new(speed_m_s * t, 0.0, 0.0),
            MotionModel::Dvl {
                t: ts,
                v,
                cumulative,
                ..
            } => {
                MotionModel::integral_at(ts, v, cumulative, t0 + t)
                    - MotionModel::integral_at(ts, v, cumulative, t0)
            }
        }
    }

    pub fn velocity_at(&self, stamp_ns: i64) -> Vector3<f64> {
        match &self.model {
            MotionModel::Uniform { speed_m_s } => Vector3::new(*speed_m_s, 0.0, 0.0),
            MotionModel::Dvl { t: ts, v, .. } => {
                MotionModel::velocity_at(ts, v, stamp_ns as f64 * 1e-9)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::{Header, TwistCovMsg};

    fn twist(stamp_s: f64, vx: f64) -> Message {
        Message::TwistCov(TwistCovMsg {
            header: Header {
                stamp_ns: (stamp_s * 1e9) as i64,
                frame_id: "dvl".into(),
            },
            linear: [vx, 0.0, 0.0],
            angular: [0.0; 3],
            covariance: [1e-6; 36],
        })
    }

    #[test]
    fn dvl_integration_is_exact_for_linear_velocity() {
        // v(t) = 0.01 + 0.002 t: the trapezoid rule is exact for a linear integrand.
        let msgs: Vec<Message> = (0..50)
            .map(|i| twist(100.0 + i as f64 * 0.2, 0.01 + 0.002 * i as f64 * 0.2))
            .collect();
        let (m, w) =
            MotionModel::from_dvl(&msgs, &UnitQuaternion::identity(), "/dvl", false).unwrap();
        assert!(w.is_empty());
        let a = AnchoredMotion {
            model: m,
            t0_ns: 101_000_000_000,
        };
        let d = a.position_at(104_300_000_000);
        let exact = |t: f64| 0.01 * t + 0.001 * t * t;
        let want = exact(4.3) - exact(1.0);
        assert!((d.x - want).abs() < 1e-12, "{} vs {}", d.x, want);
    }

    #[test]
    fn invalid_dvl_messages_are_skipped_and_counted() {
        let mut msgs = vec![twist(0.0, 0.01), twist(0.2, f64::NAN), twist(0.4, 0.01)];
        if let Message::TwistCov(t) = &mut msgs[2] {
            t.covariance[0] = -1.0;
        }
        let err =
            MotionModel::from_dvl(&msgs, &UnitQuaternion::identity(), "/dvl", false).unwrap_err();
        assert!(err.to_string().contains("2 invalid"), "{err}");
    }
}
