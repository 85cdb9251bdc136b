//! Calibration: the `calib.json` format (and, in later issues, its estimation).
pub mod file;
pub use file::*;
