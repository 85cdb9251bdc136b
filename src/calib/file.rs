//! `calib.json` (`"format": "uwsld-calibration/1"`): the one calibration file every stage reads.
use crate::error::{Error, Result};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const CALIBRATION_FORMAT: &str = "uwsld-calibration/1";

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CalibrationFile {
    pub format: String,
    pub camera: CameraCalib,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub laser: Option<LaserCalib>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extrinsics: Option<Extrinsics>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CameraCalib {
    /// "pinhole-brown" (single-viewpoint, refraction folded into K and dist) or "flat-port".
    pub model: String,
    pub width: u32,
    pub height: u32,
    /// [fx, fy, cx, cy, skew] in pixels.
    #[serde(rename = "K")]
    pub k: [f64; 5],
    /// [k1, k2, p1, p2, k3], OpenCV order, on normalised in-air image coordinates.
    pub dist: [f64; 5],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub port: Option<FlatPort>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_px: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_view_rms_px: Vec<f64>,
    /// Standard deviations of [fx, fy, cx, cy, skew, k1, k2, p1, p2, k3] when estimated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_dev: Option<Vec<f64>>,
}

/// A flat window in front of the lens; all vectors in the camera frame.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FlatPort {
    /// Unit normal of the glass pointing from the camera into the water.
    pub normal: [f64; 3],
    /// Distance from the lens centre to the inner glass face along `normal`, m.
    pub d0_m: f64,
    pub glass_thickness_m: f64,
    pub n_glass: f64,
    pub n_water: f64,
}

/// The laser sheet. A fixed laser has only `plane`. A rotating one turns `plane` about `axis`
/// by the sheet angle, which is the servo reading plus `angle_offset_rad` (the encoder's zero
/// is wherever the servo's maker put it, not where the sheet was calibrated).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LaserCalib {
    /// Light plane a x + b y + c z + d = 0 in the camera frame at sheet angle 0 (servo reading
    /// = −`angle_offset_rad`); (a, b, c) unit, d in m.
    pub plane: [f64; 4],
    /// The servo's rotation axis in the camera frame; None for a fixed laser.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<Axis>,
    /// Added to a servo reading to give the sheet angle about `axis` from `plane`, rad.
    #[serde(default)]
    pub angle_offset_rad: f64,
    /// Servo readings [min, max] the calibration views covered, rad; planes outside it are
    /// extrapolated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated_range_rad: Option<[f64; 2]>,
}

impl LaserCalib {
    /// The light plane at servo reading `reading_rad` (paper eqs. 13–14, with the axis allowed
    /// off the plane): the sheet is turned about the axis line, so its normal turns by Rodrigues'
    /// rotation and its distance from the axis line is kept. A fixed laser (no axis) gives
    /// `plane` at any reading. Normalised like `plane`: unit normal, d ≤ 0.
    pub fn plane_at(&self, reading_rad: f64) -> [f64; 4] {
        let Some(axis) = &self.axis else {
            return self.plane;
        };
        let d = nalgebra::Vector3::from(axis.direction);
        let Some(d) = nalgebra::Unit::try_new(d, 1e-12) else {
            return self.plane;
        };
        let rot = Rotation3::from_axis_angle(&d, reading_rad + self.angle_offset_rad);
        let n0 = nalgebra::Vector3::new(self.plane[0], self.plane[1], self.plane[2]);
        let p = nalgebra::Vector3::from(axis.point);
        let n = rot * n0;
        // Points y of the plane move to p + R (y − p); n·(p + R(y − p)) = n0·(y − p) + n·p.
        let offset = self.plane[3] + n0.dot(&p) - n.dot(&p);
        let s = if offset > 0.0 { -1.0 } else { 1.0 };
        [s * n.x, s * n.y, s * n.z, s * offset]
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Axis {
    pub point: [f64; 3],
    pub direction: [f64; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Extrinsics {
    /// Pose of the camera in the IMU (= vehicle body, `base`) frame, 4x4 row-major.
    #[serde(rename = "T_imu_camera")]
    pub t_imu_camera: [f64; 16],
    /// Pose of the DVL in the camera frame, 4x4 row-major.
    #[serde(rename = "T_camera_dvl")]
    pub t_camera_dvl: [f64; 16],
    #[serde(default)]
    pub time_offset_camera_imu_s: f64,
}

/// The 4×4 row-major matrix (as `calib.json` and `truth.json` store poses) of a rigid transform.
pub fn row_major_from_rigid(t: &Isometry3<f64>) -> [f64; 16] {
    let m = t.to_homogeneous();
    std::array::from_fn(|i| m[(i / 4, i % 4)])
}

/// The rigid transform a 4×4 row-major matrix holds; None when it holds none (non-finite
/// entries, a rotation block off orthonormal by more than 1e-6, or a last row other than
/// [0 0 0 1]).
pub fn rigid_from_row_major(m: &[f64; 16]) -> Option<Isometry3<f64>> {
    if !m.iter().all(|v| v.is_finite()) || m[12..] != [0.0, 0.0, 0.0, 1.0] {
        return None;
    }
    let mat = Matrix4::from_row_slice(m);
    let r = mat.fixed_view::<3, 3>(0, 0).into_owned();
    if (r.transpose() * r - Matrix3::identity()).norm() > 1e-6
        || (r.determinant() - 1.0).abs() > 1e-6
    {
        return None;
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Some(Isometry3::from_parts(
        Translation3::new(mat[(0, 3)], mat[(1, 3)], mat[(2, 3)]),
        rot,
    ))
}

impl FlatPort {
    /// What makes this port unusable, naming the field; None when it is usable.
    pub fn problem(&self) -> Option<&'static str> {
        let [x, y, z] = self.normal;
        let n = (x * x + y * y + z * z).sqrt();
        if !(n.is_finite() && (n - 1.0).abs() < 1e-3) {
            Some("normal must be a unit vector")
        } else if z <= 0.5 {
            Some("normal must point roughly along the optical axis (+z)")
        } else if !(self.d0_m.is_finite() && self.d0_m >= 0.0) {
            Some("d0_m must be >= 0")
        } else if !(self.glass_thickness_m.is_finite() && self.glass_thickness_m >= 0.0) {
            Some("glass_thickness_m must be >= 0")
        } else if !(self.n_glass.is_finite() && self.n_glass >= 1.0) {
            Some("n_glass must be >= 1")
        } else if !(self.n_water.is_finite() && self.n_water >= 1.0) {
            Some("n_water must be >= 1")
        } else {
            None
        }
    }
}

impl Extrinsics {
    /// What makes these extrinsics unusable, naming the field; None when both poses are rigid
    /// and the time offset is a number.
    pub fn problem(&self) -> Option<&'static str> {
        if self.imu_camera().is_none() {
            Some("T_imu_camera is not a rigid transform")
        } else if self.camera_dvl().is_none() {
            Some("T_camera_dvl is not a rigid transform")
        } else if !self.time_offset_camera_imu_s.is_finite() {
            Some("time_offset_camera_imu_s is not a number")
        } else {
            None
        }
    }

    /// Pose of the camera on the vehicle; `validate` has checked it is rigid.
    pub fn imu_camera(&self) -> Option<Isometry3<f64>> {
        rigid_from_row_major(&self.t_imu_camera)
    }
    /// Pose of the DVL in the camera frame; `validate` has checked it is rigid.
    pub fn camera_dvl(&self) -> Option<Isometry3<f64>> {
        rigid_from_row_major(&self.t_camera_dvl)
    }
}

impl CalibrationFile {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file: CalibrationFile = serde_json::from_str(&text)
            .map_err(|e| Error::input(path, format!("not a valid calibration file: {e}")))?;
        file.validate(path)?;
        Ok(file)
    }

    /// Reject files that parse but cannot describe a camera, naming the field.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let bad =
            |field: &str, why: &str| Err(Error::input(path, format!("field `{field}`: {why}")));
        if self.format != CALIBRATION_FORMAT {
            return bad(
                "format",
                &format!(
                    "expected \"{CALIBRATION_FORMAT}\", found \"{}\"",
                    self.format
                ),
            );
        }
        let c = &self.camera;
        if c.model != "pinhole-brown" && c.model != "flat-port" {
            return bad(
                "camera.model",
                &format!(
                    "unknown model \"{}\" (expected pinhole-brown or flat-port)",
                    c.model
                ),
            );
        }
        if c.width == 0 || c.height == 0 {
            return bad("camera.width/height", "must be positive");
        }
        if c.k.iter().chain(c.dist.iter()).any(|v| !v.is_finite()) {
            return bad("camera.K/dist", "contains a non-finite number");
        }
        if c.k[0] <= 0.0 || c.k[1] <= 0.0 {
            return bad("camera.K", "focal lengths must be positive");
        }
        if c.model == "flat-port" {
            match &c.port {
                None => return bad("camera.port", "required for model flat-port"),
                Some(p) => {
                    if let Some(why) = p.problem() {
                        return bad("camera.port", why);
                    }
                }
            }
        }
        if let Some(l) = &self.laser {
            let n = (l.plane[0].powi(2) + l.plane[1].powi(2) + l.plane[2].powi(2)).sqrt();
            if !l.plane.iter().all(|v| v.is_finite()) || (n - 1.0).abs() > 1e-3 {
                return bad(
                    "laser.plane",
                    "normal (a, b, c) must be a finite unit vector",
                );
            }
            if let Some(a) = &l.axis {
                let n = a.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
                if !a.point.iter().chain(&a.direction).all(|v| v.is_finite())
                    || (n - 1.0).abs() > 1e-3
                {
                    return bad(
                        "laser.axis",
                        "point must be finite and direction a finite unit vector",
                    );
                }
            }
            if !l.angle_offset_rad.is_finite() {
                return bad("laser.angle_offset_rad", "must be finite");
            }
            if let Some([lo, hi]) = l.calibrated_range_rad {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return bad(
                        "laser.calibrated_range_rad",
                        "must be two finite angles [min, max] with min <= max",
                    );
                }
            }
        }
        if let Some(why) = self.extrinsics.as_ref().and_then(Extrinsics::problem) {
            return bad("extrinsics", why);
        }
        Ok(())
    }

    /// Write atomically (temporary name, then rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        let text =
            serde_json::to_string_pretty(self).map_err(|e| Error::Internal(e.to_string()))?;
        crate::fsutil::write_atomic(path, text.as_bytes())
    }
}
