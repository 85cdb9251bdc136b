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
    /// The surface defects are measured from, at an axial position and clock angle (deg), as
    /// a distance from the axis, mm: the nominal radius, unless the frame knows the section
    /// to be out of round ([`OvalSurfaceFrame`]).
    fn surface_radius_mm(&self, axial_mm: f64, _clock_deg: f64) -> f64 {
        self.nominal_radius_mm(axial_mm)
    }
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

/// An angle (deg) wrapped to (−180, 180]: clock angles signed about the top, so the seen top
/// arc is one piece with 0° in the middle.
pub fn wrap180(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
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

/// A section's fitted cross-section: r̄ + a·cos 2θ + b·sin 2θ about a centre offset from the
/// frame's axis, θ the clock angle about that centre (`assess::ovality`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SectionCurve {
    pub start_mm: f64,
    pub end_mm: f64,
    /// Centre offset from the axis toward the top and toward the right (clock 90°), mm.
    pub centre_up_mm: f64,
    pub centre_right_mm: f64,
    pub mean_radius_mm: f64,
    pub cos2_mm: f64,
    pub sin2_mm: f64,
}

impl SectionCurve {
    /// Distance from the frame's axis to the curve along the clock direction `clock_deg`.
    pub fn radius_along(&self, clock_deg: f64) -> f64 {
        let (sin, cos) = clock_deg.to_radians().sin_cos();
        let mut rho = self.mean_radius_mm;
        // The ray from the axis meets the curve almost square on (the centre is off by far
        // less than the radius), so ρ moves by the radial miss each step.
        for _ in 0..6 {
            let (up, right) = (
                rho * cos - self.centre_up_mm,
                rho * sin - self.centre_right_mm,
            );
            let t = right.atan2(up);
            let miss = up.hypot(right)
                - (self.mean_radius_mm
                    + self.cos2_mm * (2.0 * t).cos()
                    + self.sin2_mm * (2.0 * t).sin());
            rho -= miss;
            if miss.abs() < 1e-9 {
                break;
            }
        }
        rho
    }
}

/// A frame whose out-of-round sections are measured from their fitted cross-sections: an
/// ovalised section's flanks stand proud of (or sink below) the round surface by up to a
/// quarter of its out-of-roundness, which the defect search would otherwise take for growths
/// (or dents) at the seen arc's edge.
pub struct OvalSurfaceFrame<'a> {
    base: &'a dyn PipeFrame,
    sections: Vec<SectionCurve>,
}

impl<'a> OvalSurfaceFrame<'a> {
    pub fn new(base: &'a dyn PipeFrame, sections: Vec<SectionCurve>) -> Self {
        OvalSurfaceFrame { base, sections }
    }
}

impl PipeFrame for OvalSurfaceFrame<'_> {
    fn to_pipe(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        self.base.to_pipe(p)
    }
    fn nominal_radius_mm(&self, axial_mm: f64) -> f64 {
        self.base.nominal_radius_mm(axial_mm)
    }
    fn surface_radius_mm(&self, axial_mm: f64, clock_deg: f64) -> f64 {
        match self
            .sections
            .iter()
            .find(|c| axial_mm >= c.start_mm && axial_mm <= c.end_mm)
        {
            Some(c) => c.radius_along(clock_deg),
            None => self.base.surface_radius_mm(axial_mm, clock_deg),
        }
    }
    fn length_mm(&self) -> f64 {
        self.base.length_mm()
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

    /// The curve read along clock directions from an axis the centre is offset from: the
    /// point found lies on the curve about its own centre.
    #[test]
    fn a_section_curve_is_read_along_the_frames_clock_directions() {
        let c = SectionCurve {
            start_mm: 0.0,
            end_mm: 100.0,
            centre_up_mm: -0.8,
            centre_right_mm: 0.3,
            mean_radius_mm: 25.0,
            cos2_mm: -0.25,
            sin2_mm: 0.1,
        };
        for k in 0..36 {
            let clock = k as f64 * 10.0;
            let rho = c.radius_along(clock);
            let (sin, cos) = clock.to_radians().sin_cos();
            let (up, right) = (rho * cos - c.centre_up_mm, rho * sin - c.centre_right_mm);
            let t = right.atan2(up);
            let on_curve =
                c.mean_radius_mm + c.cos2_mm * (2.0 * t).cos() + c.sin2_mm * (2.0 * t).sin();
            assert!((up.hypot(right) - on_curve).abs() < 1e-9, "{clock}°");
        }
    }
}
