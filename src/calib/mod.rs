//! Calibration: the `calib.json` format (and, in later issues, its estimation).
pub mod file;
pub use file::*;
pub mod detect;
pub mod subpix;
pub use detect::{
    detect_board, BoardCorner, BoardDetection, BoardSpec, DetectConfig, DetectOutcome,
};
