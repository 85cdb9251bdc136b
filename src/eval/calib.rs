//! An estimated calibration against the simulator's true one (`truth_calib.json`): what the
//! calibration got wrong, in the units that matter downstream.
use crate::calib::CalibrationFile;
use nalgebra::Vector3;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct CalibrationErrors {
    /// (estimated − true) / true of fx, fy, cx, cy, in percent.
    pub fx_pct: f64,
    pub fy_pct: f64,
    pub cx_pct: f64,
    pub cy_pct: f64,
    /// Largest pixel displacement between the estimated and true lens models over the image
    /// (each pixel's true ray projected with the estimate), px.
    pub max_lens_displacement_px: f64,
    /// Angle between the estimated and true light-plane normals, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_normal_deg: Option<f64>,
    /// Difference of the planes' distances from the camera centre, mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plane_offset_mm: Option<f64>,
}

fn pct(est: f64, truth: f64) -> f64 {
    100.0 * (est - truth) / truth
}

/// Compare two calibrations of the same camera. The lens displacement is measured through the
/// in-air lens model only (the port, when both have one, is the same housing drawing).
pub fn compare(estimated: &CalibrationFile, truth: &CalibrationFile) -> CalibrationErrors {
    let (e, t) = (&estimated.camera, &truth.camera);
    let le = crate::camera::PinholeBrown::from_calib(e);
    let lt = crate::camera::PinholeBrown::from_calib(t);
    let mut max_disp: f64 = 0.0;
    let step = (t.width.max(t.height) / 64).max(1);
    for v in (0..t.height).step_by(step as usize).chain([t.height - 1]) {
        for u in (0..t.width).step_by(step as usize).chain([t.width - 1]) {
            let ideal = lt.pixel_to_normalized(u as f64, v as f64);
            let back = le.distorted_to_pixel(le.distort(ideal));
            max_disp = max_disp.max((back.x - u as f64).hypot(back.y - v as f64));
        }
    }
    let plane = match (&estimated.laser, &truth.laser) {
        (Some(a), Some(b)) => {
            let na = Vector3::new(a.plane[0], a.plane[1], a.plane[2]);
            let nb = Vector3::new(b.plane[0], b.plane[1], b.plane[2]);
            let cos = (na.dot(&nb) / (na.norm() * nb.norm())).clamp(-1.0, 1.0);
            let sign = cos.signum();
            let angle = cos.abs().acos().to_degrees();
            let offset = (a.plane[3] / na.norm() * sign - b.plane[3] / nb.norm()) * 1e3;
            Some((angle, offset.abs()))
        }
        _ => None,
    };
    CalibrationErrors {
        fx_pct: pct(e.k[0], t.k[0]),
        fy_pct: pct(e.k[1], t.k[1]),
        cx_pct: pct(e.k[2], t.k[2]),
        cy_pct: pct(e.k[3], t.k[3]),
        max_lens_displacement_px: max_disp,
        plane_normal_deg: plane.map(|p| p.0),
        plane_offset_mm: plane.map(|p| p.1),
    }
}
