//! uwsld — underwater structured-light pipeline inspection, as a library.
//!
//! Stages (one direction): `log` (decode) → `scan` (stripe → 3D in the camera frame, using
//! `camera` and `calib`) → world frame via motion → `assess` (pipe model) → `report` (files),
//! with `sim` (ground truth) and `eval` (comparison) beside them. The library never prints.
pub mod assess;
pub mod calib;
pub mod camera;
pub mod error;
pub mod eval;
pub mod fsutil;
pub mod fuse_run;
pub mod log;
pub mod nav;
pub mod pipeline;
pub mod register;
pub mod report;
pub mod scan;
pub mod sim;

pub use error::{Error, Result};
