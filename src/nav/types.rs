//! Plain data shared by the navigation stages: sensor samples in, poses out. Stamps are header
//! stamps in integer nanoseconds on the IMU clock unless a field says otherwise; the camera
//! clock relates to it by the calibration's `time_offset_camera_imu_s` (Kalibr convention:
//! t_imu = t_camera + offset).
use nalgebra::{Matrix3, Matrix3x2, UnitQuaternion, Vector3};

/// One IMU sample in the IMU frame (= `base` for uwsld: `T_imu_camera` places the camera on it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    pub stamp_ns: i64,
    /// Angular rate, rad/s.
    pub gyro: Vector3<f64>,
    /// Specific force, m/s² (+9.81 on z when level and at rest).
    pub accel: Vector3<f64>,
}

/// One DVL bottom-track ping in the DVL frame. `velocity` is None when the message says the
/// ping is invalid (NaN velocity, covariance[0] < 0, no good beams).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlSample {
    pub stamp_ns: i64,
    pub velocity: Option<Vector3<f64>>,
    /// Per-axis σ the message reports (√covariance[0]), m/s, when it reports one.
    pub sigma_m_s: Option<f64>,
}

/// Camera motion measured from two images (image-aided odometry): the camera at `to_ns`
/// relative to the camera at `from_ns`, both camera-clock stamps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisualDisplacement {
    pub from_ns: i64,
    pub to_ns: i64,
    /// Position of the camera at `to` in the camera frame at `from`, m.
    pub translation_m: Vector3<f64>,
    /// Orientation of the camera at `to` in the camera frame at `from`.
    pub rotation: UnitQuaternion<f64>,
    /// Covariance of `translation_m`, m².
    pub translation_cov: Matrix3<f64>,
    /// σ of the rotation about each camera axis, rad.
    pub rotation_sigma_rad: Vector3<f64>,
    /// Image patches that agreed with the solution.
    pub inliers: usize,
    /// How `translation_m` depends on the pitch and roll it was solved with (those of
    /// `rotation`, which the images cannot resolve from a translation and the prior supplies):
    /// if the true rotation is `rotation`·Exp((δx, δy, 0)) in the `to` camera frame, the true
    /// translation is `translation_m + tilt_jacobian · (δx, δy)`. Zero: no coupling modelled.
    pub tilt_jacobian: Matrix3x2<f64>,
}

/// Pose of `base` in `world` (local level, z up, origin at the first fused pose) at a stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub stamp_ns: i64,
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    /// World-frame velocity, m/s.
    pub velocity: Vector3<f64>,
}
