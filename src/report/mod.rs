//! Output files of `reconstruct`: `cloud.ply`, `report.json`, `report.html`, `trajectory.csv`. Each is written
//! under a temporary name and renamed, so a crash never leaves a half-written file.
pub mod cloud;
pub mod html;
pub mod json;
pub mod trajectory;

pub use cloud::{read_ply, write_ply, CloudPoint};
pub use html::{
    render_html, write_html, DefectOutline, HeightMap, HtmlInput, HtmlLayout, ProfileSeries,
    Supplied,
};
pub use json::*;
pub use trajectory::{write_trajectory_csv, TrajectorySample};
