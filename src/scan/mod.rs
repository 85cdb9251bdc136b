//! From a camera frame to 3D stripe points in the camera frame: sub-pixel stripe centres per
//! image column, then ray–light-plane triangulation; and the servo track that picks a rotating
//! laser's plane per frame.
pub mod servo;
pub mod stripe;
pub mod triangulate;

pub use servo::{ServoConfig, ServoReport, ServoTrack};
pub use stripe::{extract_stripe, RejectCounts, StripeConfig, StripePoint};
pub use triangulate::{triangulate, CameraPoint};
