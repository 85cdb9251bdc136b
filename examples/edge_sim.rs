//! A short plain pipe with one table-15 dent on its top and one 25° round, rendered at the
//! scenarios' camera with chosen physics switched off, to tell which effect moves an axial
//! edge (`cargo run --release --example edge_sim -- OUT_DIR`; knobs by environment:
//! EDGE_SIGMA_MM, EDGE_BLUR_PX, EDGE_INSCATTER, EDGE_PARTICLES, EDGE_NOISE_DN, EDGE_SWAY).
use uwsld::sim::config::ScenarioConfig;
use uwsld::sim::scene::{DefectKind, DefectSpec};

fn knob(name: &str) -> Option<f64> {
    std::env::var(name).ok().and_then(|v| v.parse().ok())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).ok_or("usage: edge_sim OUT_DIR")?);
    let mut c = ScenarioConfig::by_name("pipeline-a-defects").ok_or("no scenario")?;
    c.name = "edge-sim".into();
    c.scene.sections = 1;
    c.scene.section_length_m = 0.075;
    c.motion.margin_m = 0.01;
    let dent = |id: &str, axial: f64, clock: f64| {
        DefectSpec::flat(
            id,
            DefectKind::Depression,
            axial,
            clock,
            0.012,
            0.011,
            0.002,
            1.2e-3,
        )
    };
    c.scene.defects = vec![dent("E1", 0.022, 335.0), dent("E2", 0.053, 0.0)];
    if let Some(s) = knob("EDGE_SIGMA_MM") {
        c.laser.sigma_m = s * 1e-3;
    }
    if let Some(b) = knob("EDGE_BLUR_PX") {
        c.water.forward_scatter_px = b;
    }
    if let Some(v) = knob("EDGE_INSCATTER") {
        c.water.laser_inscatter_per_m = v;
    }
    if let Some(v) = knob("EDGE_PARTICLES") {
        c.water.particles_per_frame = v as u32;
    }
    if let Some(v) = knob("EDGE_NOISE_DN") {
        c.camera.read_noise_dn = v;
    }
    if knob("EDGE_SWAY") == Some(0.0) {
        c.motion.sway_deg = [0.0; 3];
        c.motion.wobble_m = [0.0; 3];
    }
    let plan = uwsld::sim::plan_for(c, 1)?;
    std::fs::create_dir_all(&out)?;
    let truth = uwsld::sim::write_log(&plan, &out.join("log.mcap"), &mut |_, _| {})?;
    truth.save(&out.join("truth.json"))?;
    truth.calibration.save(&out.join("truth_calib.json"))?;
    Ok(())
}
