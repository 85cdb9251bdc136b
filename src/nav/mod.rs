//! Navigation: the vehicle's motion along the scan. This models are a known uniform
//! speed and DVL dead reckoning with constant attitude; IMU fusion (EKF/AEKF) comes later.
pub mod motion;
pub use motion::{AnchoredMotion, MotionModel, MotionSource};
