//! Ray–light-plane triangulation in the camera frame.
use super::StripePoint;
use crate::camera::{intersect_plane, CameraModel};
use nalgebra::Point3;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPoint {
    pub p: Point3<f64>,
    pub intensity: f32,
}

/// Rays meeting the plane at less than this cosine (≈ 3°) amplify stripe noise ~20× into depth.
const MIN_RAY_PLANE_COS: f64 = 0.05;

/// Triangulates stripe centres against the light plane `plane` (camera frame). Points whose
/// ray misses the plane or hits it beyond `max_range_m` are dropped.
pub fn triangulate(
    camera: &CameraModel,
    plane: &[f64; 4],
    stripe: &[StripePoint],
    max_range_m: f64,
) -> Vec<CameraPoint> {
    stripe
        .iter()
        .filter_map(|s| {
            let ray = camera.back_project(s.u, s.v)?;
            let p = intersect_plane(&ray, plane, MIN_RAY_PLANE_COS)?;
            (p.coords.norm() <= max_range_m).then_some(CameraPoint {
                p,
                intensity: s.peak,
            })
        })
        .collect()
}
