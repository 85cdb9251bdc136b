//! Rotation mode end to end on the simulated table-9 block (`block-rotation`, test-sized
//! resolution and frame rate): simulate → calibrate from the simulated views (never
//! truth_calib.json) → reconstruct with `--mode auto` → evaluate against truth.json's
//! dimensions; and the rotating-laser bad inputs on the same log.
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use uwsld::calib::run::{calibrate, write_calibration, CalibrateConfig};
use uwsld::calib::CalibrationFile;
use uwsld::eval::evaluate;
use uwsld::log::{LogReader, LogWriter, WriterOptions};
use uwsld::pipeline::{reconstruct, Mode, ReconstructConfig};
use uwsld::sim::{simulate, SimOptions};
use uwsld::Error;

/// The table-9 target: every dimension within 1 %.
const DIMENSION_TARGET_PCT: f64 = 1.0;

fn shared() -> &'static tempfile::TempDir {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let opts = SimOptions {
            width: Some(640),
            height: Some(480),
            fps: Some(10.0),
            ..SimOptions::named("block-rotation", 3)
        };
        simulate(&opts, dir.path(), &mut |_, _| {}).expect("simulate block-rotation");
        let c = calibrate(
            &dir.path().join("calib"),
            &CalibrateConfig::default(),
            &mut |_| {},
        )
        .expect("calibrate from the simulated views");
        write_calibration(&c.calibration, &dir.path().join("calib.json")).unwrap();
        dir
    })
}

fn config(dir: &Path, calib: PathBuf, out: &str, mode: Mode) -> ReconstructConfig {
    ReconstructConfig {
        calib: Some(calib),
        out_dir: dir.join(out),
        mode,
        ..ReconstructConfig::default()
    }
}

#[test]
fn block_rotation_in_auto_mode_measures_every_dimension_within_one_percent() {
    let dir = shared().path();
    let cfg = config(dir, dir.join("calib.json"), "auto", Mode::Auto);
    let out = reconstruct(&dir.join("log.mcap"), &cfg, &mut |_| {}).expect("reconstruct");
    let r = &out.report;
    assert_eq!(r.mode, "rotation", "{}", r.mode_selection.reason);
    assert!(
        r.motion.source.starts_with("stationary"),
        "{}",
        r.motion.source
    );
    assert!(r.servo.as_ref().is_some_and(|s| s.sheet_follows_servo));
    let e = evaluate(&dir.join("auto"), &dir.join("truth.json")).expect("evaluate");
    let table: String = e
        .dimensions
        .iter()
        .map(|d| {
            format!(
                "  {} {:>8.3} vs {:>6.1} mm: {:+.3} mm ({:+.3} %)\n",
                d.name, d.measured_mm, d.truth_mm, d.error_mm, d.relative_error_pct
            )
        })
        .collect();
    eprintln!("block-rotation, estimated calibration:\n{table}");
    assert_eq!(e.dimensions.len(), 9, "{table}{:?}", e.warnings);
    for d in &e.dimensions {
        assert!(
            d.relative_error_pct.abs() <= DIMENSION_TARGET_PCT,
            "{}: {table}",
            d.name
        );
    }
}

/// The log without its servo stream.
fn log_without_servo(dir: &Path) -> PathBuf {
    let path = dir.join("no_servo.mcap");
    if path.exists() {
        return path;
    }
    let reader = LogReader::open(dir.join("log.mcap")).unwrap();
    let tmp = dir.join(format!("no_servo.{}.tmp", std::process::id()));
    let mut w = LogWriter::create(&tmp, WriterOptions::default()).unwrap();
    let mut ids = Vec::new();
    let topics: Vec<(String, uwsld::log::MessageKind)> = reader
        .topics()
        .iter()
        .filter(|t| t.topic != "/laser/joint_states")
        .filter_map(|t| t.kind.map(|k| (t.topic.clone(), k)))
        .collect();
    for (t, k) in &topics {
        ids.push((t.clone(), w.add_topic(t, *k).unwrap()));
    }
    let names: Vec<&str> = topics.iter().map(|t| t.0.as_str()).collect();
    for item in reader.messages(&names) {
        let item = item.unwrap();
        let id = ids.iter().find(|(t, _)| *t == item.topic).unwrap().1;
        w.write(id, item.log_time_ns, &item.msg).unwrap();
    }
    w.finish().unwrap();
    std::fs::rename(&tmp, &path).unwrap();
    path
}

#[test]
fn rotation_mode_without_servo_data_is_an_input_error() {
    let dir = shared().path();
    let log = log_without_servo(dir);
    let cfg = config(dir, dir.join("calib.json"), "no_servo", Mode::Rotation);
    let e = reconstruct(&log, &cfg, &mut |_| {}).unwrap_err();
    assert!(matches!(e, Error::Input { .. }), "{e}");
    assert!(e.to_string().contains("JointState"), "{e}");
}

#[test]
fn a_calibration_without_an_axis_cannot_follow_a_sweeping_servo() {
    let dir = shared().path();
    let mut calib = CalibrationFile::load(&dir.join("calib.json")).unwrap();
    if let Some(l) = calib.laser.as_mut() {
        l.axis = None;
    }
    let path = dir.join("calib_no_axis.json");
    calib.save(&path).unwrap();
    for mode in [Mode::Auto, Mode::Rotation, Mode::Translation] {
        let cfg = config(dir, path.clone(), "no_axis", mode);
        let e = reconstruct(&dir.join("log.mcap"), &cfg, &mut |_| {}).unwrap_err();
        assert!(matches!(e, Error::Input { .. }), "{mode:?}: {e}");
        assert!(e.to_string().contains("laser.axis"), "{mode:?}: {e}");
    }
}

#[test]
fn frames_beyond_the_calibrated_servo_range_are_dropped_and_counted() {
    let dir = shared().path();
    let mut calib = CalibrationFile::load(&dir.join("calib.json")).unwrap();
    let laser = calib.laser.as_mut().expect("laser");
    let [lo, hi] = laser.calibrated_range_rad.expect("calibrated range");
    // Keep the lower half of the calibrated readings: the sweep's upper half is out of range.
    let mid = 0.5 * (lo + hi);
    laser.calibrated_range_rad = Some([lo, mid]);
    let path = dir.join("calib_half_range.json");
    calib.save(&path).unwrap();
    let cfg = config(dir, path, "half_range", Mode::Rotation);
    let out = reconstruct(&dir.join("log.mcap"), &cfg, &mut |_| {}).expect("reconstruct");
    let s = out.report.servo.as_ref().expect("servo summary");
    let frames = out.report.input.frames_total;
    // The sweep is at constant rate: about the readings above mid + margin are dropped.
    let span = s.max_reading_deg - s.min_reading_deg;
    let above =
        (s.max_reading_deg - (mid.to_degrees() + cfg.servo_range_margin_rad.to_degrees())) / span;
    let expected = above * frames as f64;
    assert!(
        (s.frames_out_of_range as f64 - expected).abs() <= 0.1 * frames as f64,
        "{} frames out of range, expected ≈ {expected:.0} of {frames}",
        s.frames_out_of_range
    );
    assert!(out.report.input.frames_used + s.frames_out_of_range <= frames);
    assert!(
        out.report
            .warnings
            .iter()
            .any(|w| w.contains("outside the calibrated range")),
        "{:?}",
        out.report.warnings
    );
}

/// Issue 6's "cloud with no pipe": the block scene reconstructed with the target left to
/// `auto`. No pipe may be reported and no defects invented; the page says why it has no
/// height map. (Forced to `--target pipe`, the cylinder fit accepts the block's tiers as a
/// 52 mm "pipe" with an 8.6 mm fit RMSE: docs/KNOWN-ISSUES.md.)
#[test]
fn a_cloud_without_a_pipe_reports_no_pipe_and_no_defects() {
    let dir = shared().path();
    let cfg = config(dir, dir.join("calib.json"), "no-pipe", Mode::Auto);
    let out = reconstruct(&dir.join("log.mcap"), &cfg, &mut |_| {}).expect("reconstruct");
    let r = &out.report;
    assert!(r.pipe.is_none(), "a pipe was invented: {:?}", r.pipe);
    assert!(r.defects.is_empty(), "{:?}", r.defects);
    let page = std::fs::read_to_string(&out.html_path).unwrap();
    assert!(page.contains("no pipe was fitted to this cloud"));
}
