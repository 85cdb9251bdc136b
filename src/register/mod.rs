//! Registration-side cloud processing. For now: removing points that belong to no surface.
pub mod outliers;
pub use outliers::{remove_small_components, OutlierConfig};
