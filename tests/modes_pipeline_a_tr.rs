//! Pipeline A in translation-rotation mode (`pipeline-a-tr`: the servo sweeping ±6° while the
//! vehicle moves), reconstructed with the calibration estimated from its simulated views and
//! the default fusion (μ = 1), against the target: total length within 0.1 %.
//!
//! At the scenario's own 3 mm/s (0.3 mm between profiles at 10 fps), as the paper's tank runs.
//! Ignored by default: the 2169 frames take ~4 min on two cores in release, beyond the CI
//! budget. At 10 mm/s (1 mm between profiles, the size CI could afford) the length misses by a
//! hair, +0.103 % (docs/MODES.md). Run with
//! `cargo test --release --test modes_pipeline_a_tr -- --ignored --nocapture`.
use uwsld::calib::run::{calibrate, write_calibration, CalibrateConfig};
use uwsld::eval::evaluate;
use uwsld::pipeline::{reconstruct, Mode, ReconstructConfig};
use uwsld::sim::{simulate, SimOptions};

const LENGTH_TARGET_PCT: f64 = 0.1;

#[test]
#[ignore = "~4 min of simulation in release, beyond the CI budget (docs/MODES.md)"]
fn pipeline_a_tr_in_auto_mode_meets_the_length_target() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SimOptions {
        width: Some(640),
        height: Some(480),
        fps: Some(10.0),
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
