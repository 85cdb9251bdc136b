//! Calibration: the `calib.json` format and its estimation from checkerboard views
//! (board detection, intrinsics, the fixed laser's light plane).
pub mod debug;
pub mod detect;
pub mod export;
pub mod file;
pub mod intrinsics;
pub mod laser;
mod lm;
pub mod run;
pub mod subpix;
pub mod views;
pub mod zhang;
pub use detect::{
    detect_board, BoardCorner, BoardDetection, BoardSpec, DetectConfig, DetectOutcome,
};
pub use file::*;
pub use intrinsics::{
    calibrate_intrinsics, estimate_board_pose, IntrinsicsConfig, IntrinsicsDiagnostics,
    IntrinsicsResult, Pinhole, RayModel, ViewObservations, ViewResult,
};
