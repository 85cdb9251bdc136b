//! (module under construction)
// TEMPORARY STUBS (replaced by feat-assess).
use crate::error::Result;
use nalgebra::Point3;
#[derive(Debug, Clone, Default)]
pub struct PipeFitConfig;
pub struct Axis {
    pub point: [f64; 3],
    pub direction: [f64; 3],
}
pub enum SegmentKind {
    Section,
    Flange,
}
impl SegmentKind {
    pub fn as_str(&self) -> &'static str {
        "section"
    }
}
pub struct Segment {
    pub kind: SegmentKind,
    pub start_mm: f64,
    pub end_mm: f64,
    pub length_mm: f64,
    pub diameter_mm: f64,
}
pub struct PipeModel {
    pub diameter_mm: f64,
    pub axis: Axis,
    pub length_mm: f64,
    pub segments: Vec<Segment>,
    pub fit_rmse_mm: f64,
    pub pipe_points: usize,
    pub warnings: Vec<String>,
}
pub fn fit_pipe(_p: &[Point3<f64>], _c: &PipeFitConfig) -> Result<PipeModel> {
    todo!()
}
