//! (module under construction)
// TEMPORARY STUBS (replaced by feat-sim).
use crate::error::Result;
use std::path::Path;
pub struct SimOptions {
    pub scenario: String,
    pub seed: u64,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub fps: Option<f64>,
    pub speed_m_s: Option<f64>,
}
#[derive(serde::Serialize)]
pub struct SimSummary {
    pub frames: usize,
}
pub fn simulate(
    _o: &SimOptions,
    _d: &Path,
    _p: &mut dyn FnMut(usize, usize),
) -> Result<SimSummary> {
    todo!()
}
pub struct Seg {
    pub kind: String,
    pub length_mm: f64,
}
pub struct TruthPipe {
    pub diameter_mm: f64,
    pub length_mm: f64,
    pub segments: Vec<Seg>,
}
pub struct Motion {
    pub speed_m_s: f64,
}
pub struct Truth {
    pub pipe: TruthPipe,
    pub motion: Motion,
}
pub struct Scene;
impl Scene {
    pub fn surface_distance(&self, _p: nalgebra::Point3<f64>) -> f64 {
        0.0
    }
    pub fn pipe_surface_distance(&self, _p: nalgebra::Point3<f64>) -> f64 {
        0.0
    }
}
impl Truth {
    pub fn load(_p: &Path) -> Result<Self> {
        todo!()
    }
    pub fn scene(&self) -> Scene {
        Scene
    }
    pub fn t_sim_world(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::identity()
    }
}
