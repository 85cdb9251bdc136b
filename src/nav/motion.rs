//! The paper's uniform translation mode (eqs. 11–12): a known constant platform speed along the
//! vehicle's x axis at constant attitude, anchored at the first camera frame. Every other motion
//! comes from `fusion`.
use nalgebra::Vector3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformMotion {
    pub speed_m_s: f64,
    /// Camera stamp of the first frame: the world origin.
    pub t0_ns: i64,
}

impl UniformMotion {
    pub fn position_at(&self, stamp_ns: i64) -> Vector3<f64> {
        Vector3::new(
            self.speed_m_s * (stamp_ns - self.t0_ns) as f64 * 1e-9,
            0.0,
            0.0,
        )
    }

    pub fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.speed_m_s, 0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_grows_at_the_speed_from_the_anchor() {
        let m = UniformMotion {
            speed_m_s: 0.003,
            t0_ns: 5_000_000_000,
        };
        assert_eq!(m.position_at(5_000_000_000), Vector3::zeros());
        assert!((m.position_at(7_500_000_000).x - 0.0075).abs() < 1e-15);
    }
}
