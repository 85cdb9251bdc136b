//! Navigation: where the vehicle was at each camera frame. `types` holds the plain data the
//! stages exchange; `sync` aligns the streams on header stamps and interpolates poses; `fusion`
//! runs dead reckoning, the EKF and the paper's AEKF over IMU, DVL and image-aided velocity;
//! `visual` measures camera motion from the ambient-lit images; `metrics` compares a trajectory
//! with ground truth. `motion` is the known-speed model of translation mode.
pub mod fusion;
pub mod metrics;
pub mod motion;
pub mod sync;
pub mod types;
pub mod visual;
pub use motion::UniformMotion;
pub use types::{DvlSample, ImuSample, Pose, VisualDisplacement};
