//! Pipe-local coordinates shared by every stage that works on the pipe surface (unrolling,
//! defects, seabed states): axial position from the pipe start, clock angle, distance from the
//! axis. A straight pipe and a curved centreline implement the same trait, so the surface
//! stages never ask which one they have.
use nalgebra::{Point3, Vector3};

use super::{PipeModel, Segment};

/// Maps world points (metres, z up) to pipe-local coordinates.
pub trait PipeFrame: Sync {
    /// `(axial mm from the pipe start, clock deg in [0, 360), distance from the axis mm)`.
    /// Clock 0° is the top; it grows clockwise looking along the axis direction (90° is the
    /// right-hand side). `None` when the point has no foot on the axis (beyond a curved
    /// centreline's ends, or on the axis itself).
    fn to_pipe(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)>;
    /// Nominal outer radius at an axial position (section or flange there), mm.
    fn nominal_radius_mm(&self, axial_mm: f64) -> f64;
    /// Pipe length along its axis / centreline, mm.
    fn length_mm(&self) -> f64;
}

/// The straight cylinder of a [`PipeModel`].
#[derive(Debug, Clone)]
pub struct StraightFrame {
    origin: Point3<f64>,
    axis: Vector3<f64>,
    up: Vector3<f64>,
    right: Vector3<f64>,
    segments: Vec<Segment>,
    section_radius_mm: f64,
    length_mm: f64,
}

impl StraightFrame {
    pub fn new(model: &PipeModel) -> Self {
        let axis = model.axis.direction.normalize();
        // "Top" is world up with its axial part removed; a vertical pipe has no top, and the
        // world y axis stands in for it so the frame stays defined.
        let mut up = Vector3::z() - axis * axis.z;
        if up.norm() < 1e-9 {
            up = Vector3::y() - axis * axis.y;
        }
        let up = up.normalize();
        StraightFrame {
            origin: model.axis.point,
            axis,
            up,
            right: axis.cross(&up),
            segments: model.segments.clone(),
            section_radius_mm: 0.5 * model.diameter_mm,
            length_mm: model.length_mm,
        }
    }
}

/// Clock angle in [0, 360) of a radial offset given by its up and right components.
pub fn clock_deg(up: f64, right: f64) -> f64 {
    right.atan2(up).to_degrees().rem_euclid(360.0)
}

impl PipeFrame for StraightFrame {
    fn to_pipe(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let d = p - self.origin;
        let s = d.dot(&self.axis);
        let radial = d - self.axis * s;
        let r = radial.norm();
        if r.is_nan() || r <= 0.0 || !s.is_finite() {
            return None;
        }
        let clock = clock_deg(radial.dot(&self.up), radial.dot(&self.right));
        Some((s * 1e3, clock, r * 1e3))
    }

    fn nominal_radius_mm(&self, axial_mm: f64) -> f64 {
        self.segments
            .iter()
            .find(|g| axial_mm >= g.start_mm && axial_mm <= g.end_mm)
            .map(|g| 0.5 * g.diameter_mm)
            .unwrap_or(self.section_radius_mm)
    }

    fn length_mm(&self) -> f64 {
        self.length_mm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_is_zero_on_top_and_ninety_on_the_right_looking_along_the_axis() {
        // Looking along +x with z up, the right-hand side is −y.
        assert!((clock_deg(1.0, 0.0) - 0.0).abs() < 1e-12);
        let right: Vector3<f64> = Vector3::x().cross(&Vector3::z());
        assert!((right - (-Vector3::y())).norm() < 1e-12);
        assert!((clock_deg(0.0, 1.0) - 90.0).abs() < 1e-12);
        assert!((clock_deg(-1.0, 0.0) - 180.0).abs() < 1e-12);
        assert!((clock_deg(0.0, -1.0) - 270.0).abs() < 1e-12);
    }
}
