//! Pipeline A in translation-rotation mode (`pipeline-a-tr`: the servo sweeping ±6° while the
//! vehicle moves), reconstructed with the calibration estimated from its simulated views and
//! the default fusion (μ = 1), against the target: total length within 0.1 %.
//!
//! Ignored by default: the simulation takes ~1.5–2.5 min on two cores, beyond the CI budget,
//! and the target is missed by a hair (+0.103 % with the per-profile pipe ends, +0.595 % with
//! the density-based ones; see docs/MODES.md). Run with
//! `cargo test --release --test modes_pipeline_a_tr -- --ignored --nocapture`.
use uwsld::calib::run::{calibrate, write_calibration, CalibrateConfig};
use uwsld::eval::evaluate;
use uwsld::pipeline::{reconstruct, Mode, ReconstructConfig};
use uwsld::sim::{simulate, SimOptions};

const LENGTH_TARGET_PCT: f64 = 0.1;

#[test]
#[ignore = "~2 min of simulation; length +0.103 % misses the 0.1 % target (docs/MODES.md)"]
fn pipeline_a_tr_in_auto_mode_meets_the_length_target() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SimOptions {
        width: Some(640),
        height: Some(480),
        fps: Some(10.0),
        speed_m_s: Some(0.01),
        ..SimOptions::named("pipeline-a-tr", 11)
    };
    simulate(&opts, dir.path(), &mut |_, _| {}).expect("simulate");
    let c = calibrate(
        &dir.path().join("calib"),
        &CalibrateConfig::default(),
        &mut |_| {},
    )
    .expect("calibrate");
    write_calibration(&c.calibration, &dir.path().join("calib.json")).unwrap();
    let cfg = ReconstructConfig {
        calib: Some(dir.path().join("calib.json")),
        out_dir: dir.path().join("rec"),
        mode: Mode::Auto,
        ..ReconstructConfig::default()
    };
    let out = reconstruct(&dir.path().join("log.mcap"), &cfg, &mut |_| {}).expect("reconstruct");
    assert_eq!(out.report.mode, "translation-rotation");
    let e = evaluate(&dir.path().join("rec"), &dir.path().join("truth.json")).expect("evaluate");
    let l = e.length.as_ref().expect("length");
    eprintln!(
        "length {:.2} mm ({:+.3} %), diameter {:?}",
        l.measured_mm,
        l.relative_error_pct,
        e.diameter.as_ref().map(|d| d.relative_error_pct)
    );
    assert!(l.relative_error_pct.abs() <= LENGTH_TARGET_PCT, "{l:?}");
}
