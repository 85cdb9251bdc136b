//! From a camera frame to 3D stripe points in the camera frame: sub-pixel stripe centres per
//! image column, then ray–light-plane triangulation.
pub mod stripe;
pub mod triangulate;

pub use stripe::{extract_stripe, RejectCounts, StripeConfig, StripePoint};
pub use triangulate::{triangulate, CameraPoint};
