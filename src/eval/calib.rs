//! An estimated calibration against the simulator's true one (`truth_calib.json`): what the
//! calibration got wrong, in the units that matter downstream.
use crate::calib::laser::axis::direction_angle_deg;
use crate::calib::{CalibrationFile, LaserCalib};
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
    /// The sheets compared at the same servo readings (a rotating laser: its calibrated
    /// range; a fixed one: its plane), and the axes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub laser: Option<LaserErrors>,
}

/// One servo reading's sheet, estimated against true.
#[derive(Debug, Clone, Serialize)]
pub struct SheetError {
    pub reading_rad: f64,
    /// Angle between the normals, degrees.
    pub normal_deg: f64,
    /// Distance of the estimated sheet from the true sheet's point in the camera's y–z plane
    /// at the working depth ([`WORKING_DEPTH_M`]), along the estimated normal, mm.
    pub offset_mm: f64,
    /// The largest such distance over the depths [`WORKING_DEPTHS_M`], mm: what a normal error
    /// adds over the depth range the stripe is seen at.
    pub offset_over_depths_mm: f64,
    /// |d| estimated − |d| true: the sheets' distances from the camera centre, mm.
    pub distance_diff_mm: f64,
}

/// A laser calibration against the truth, compared sheet by sheet at the same readings (the
/// `plane` field alone means nothing: it trades off against `angle_offset_rad`).
#[derive(Debug, Clone, Serialize)]
pub struct LaserErrors {
    pub sheets: Vec<SheetError>,
    pub worst_normal_deg: f64,
    pub worst_offset_mm: f64,
    /// Angle between the axis directions, degrees (both lasers rotating).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axis_direction_deg: Option<f64>,
    /// Distance of the true axis line from the estimated one at the true axis point nearest
    /// the camera, mm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub axis_line_mm: Option<f64>,
    /// Estimated minus true sheet angle at the same reading, measured about the true axis
    /// between the sheet normals projected across it, degrees.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle_offset_deg: Option<f64>,
}

fn normal3(p: &[f64; 4]) -> Vector3<f64> {
    Vector3::new(p[0], p[1], p[2])
}

/// The depths (camera z, m) the sheets are judged over: where this project's scenes put the
/// stripe (the pipe top at ~0.33 m, the block scene's floor at 0.52 m) with margin. A sheet
/// turned near-parallel to the optical axis crosses it metres away, where no stripe is imaged,
/// so the crossing alone is no working point.
pub const WORKING_DEPTHS_M: [f64; 2] = [0.25, 0.65];

/// The depth (camera z, m) a sheet's offset is judged at: between the pipe top (~0.33 m) and
/// the block scene's floor (0.52 m).
pub const WORKING_DEPTH_M: f64 = 0.45;

fn sheet_error(reading: f64, est: &[f64; 4], truth: &[f64; 4]) -> SheetError {
    let (ne, nt) = (normal3(est), normal3(truth));
    let normal_deg = direction_angle_deg(&ne, &nt);
    // Points of the true sheet's line in the y–z plane (the distance between two planes is
    // affine along it, so over a depth range its largest value is at an end); the sheet's foot
    // from the centre when it runs along the depth direction there.
    let on_true_sheet = |z: f64| {
        if nt.y.abs() > 1e-6 {
            Vector3::new(0.0, -(nt.z * z + truth[3]) / nt.y, z)
        } else {
            -nt * truth[3]
        }
    };
    let off = |p: Vector3<f64>| (ne.dot(&p) + est[3]).abs();
    let over_depths = WORKING_DEPTHS_M
        .iter()
        .map(|&z| off(on_true_sheet(z)))
        .fold(0.0, f64::max);
    SheetError {
        reading_rad: reading,
        normal_deg,
        offset_mm: off(on_true_sheet(WORKING_DEPTH_M)) * 1e3,
        offset_over_depths_mm: over_depths * 1e3,
        distance_diff_mm: (est[3].abs() - truth[3].abs()) * 1e3,
    }
}

/// Compare two laser calibrations at the given servo readings.
pub fn compare_laser(estimated: &LaserCalib, truth: &LaserCalib, readings: &[f64]) -> LaserErrors {
    let sheets: Vec<SheetError> = readings
        .iter()
        .map(|&r| sheet_error(r, &estimated.plane_at(r), &truth.plane_at(r)))
        .collect();
    let worst_normal_deg = sheets.iter().map(|s| s.normal_deg).fold(0.0, f64::max);
    let worst_offset_mm = sheets.iter().map(|s| s.offset_mm).fold(0.0, f64::max);
    let (mut axis_direction_deg, mut axis_line_mm, mut angle_offset_deg) = (None, None, None);
    if let (Some(ae), Some(at)) = (&estimated.axis, &truth.axis) {
        let (de, dt) = (
            Vector3::from(ae.direction).normalize(),
            Vector3::from(at.direction).normalize(),
        );
        axis_direction_deg = Some(direction_angle_deg(&de, &dt));
        let (pe, pt) = (Vector3::from(ae.point), Vector3::from(at.point));
        let foot = pt - dt * pt.dot(&dt);
        axis_line_mm = Some((foot - pe).cross(&de).norm() * 1e3);
        if let Some(&r) = readings.first() {
            let (ne, nt) = (normal3(&estimated.plane_at(r)), normal3(&truth.plane_at(r)));
            let across = |n: Vector3<f64>| n - dt * n.dot(&dt);
            let (a, b) = (across(ne), across(nt));
            angle_offset_deg = Some(b.cross(&a).dot(&dt).atan2(a.dot(&b)).to_degrees());
        }
    }
    LaserErrors {
        sheets,
        worst_normal_deg,
        worst_offset_mm,
        axis_direction_deg,
        axis_line_mm,
        angle_offset_deg,
    }
}

/// The readings a laser calibration is judged at: its calibrated range in 7 steps, or reading
/// 0 for a fixed laser.
pub fn judged_readings(estimated: &LaserCalib) -> Vec<f64> {
    match (estimated.axis.as_ref(), estimated.calibrated_range_rad) {
        (Some(_), Some([lo, hi])) => (0..7).map(|k| lo + (hi - lo) * k as f64 / 6.0).collect(),
        _ => vec![0.0],
    }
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
    let laser = match (&estimated.laser, &truth.laser) {
        (Some(a), Some(b)) => Some(compare_laser(a, b, &judged_readings(a))),
        _ => None,
    };
    let plane = match (&estimated.laser, &truth.laser) {
        (Some(a), Some(b)) if a.axis.is_some() && b.axis.is_some() => {
            laser.as_ref().and_then(|l| {
                l.sheets
                    .iter()
                    .map(|s| (s.normal_deg, s.distance_diff_mm.abs()))
                    .reduce(|x, y| (x.0.max(y.0), x.1.max(y.1)))
            })
        }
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
        laser,
    }
}
