//! Calibration: the `calib.json` format and its estimation (camera intrinsics so far).
pub mod file;
pub mod intrinsics;
mod lm;
pub mod zhang;
pub use file::*;
pub use intrinsics::{
    calibrate_intrinsics, estimate_board_pose, IntrinsicsConfig, IntrinsicsDiagnostics,
    IntrinsicsResult, Pinhole, RayModel, ViewObservations, ViewResult,
};
