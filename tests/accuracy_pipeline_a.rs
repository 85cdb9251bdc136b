//! Accuracy of translation-mode reconstruction on simulated Pipeline A (paper section 7.4,
//! table 10), judged against the simulator's analytic surface and true dimensions.
//!
//! The reconstruction is fed the calibration `uwsld calibrate` estimates from the simulated
//! checkerboard and stripe-on-board views in `DIR/calib/` (lens behind the flat port, light
//! plane; extrinsics from the mounting drawing). `truth_calib.json` only measures its error.
#[path = "support/trajectory_csv.rs"]
mod trajectory_csv;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use std::path::Path;
use std::sync::OnceLock;
use uwsld::calib::run::{calibrate, write_calibration, CalibrateConfig};
use uwsld::calib::CalibrationFile;
use uwsld::eval::{evaluate, Evaluation};
use uwsld::fuse_run::{self, FuseRunConfig};
use uwsld::pipeline::{reconstruct, ReconstructConfig};
use uwsld::sim::{simulate, SimOptions, Truth};

/// Pipeline A at a test-sized resolution and frame rate; speed 10 mm/s so the log stays small.
fn simulate_pipeline_a(dir: &Path, seed: u64) -> Truth {
    let opts = SimOptions {
        scenario: "pipeline-a".into(),
        seed,
        width: Some(640),
        height: Some(480),
        fps: Some(10.0),
        speed_m_s: Some(0.01),
    };
    simulate(&opts, dir, &mut |_, _| {}).expect("simulate pipeline-a");
    Truth::load(&dir.join("truth.json")).expect("truth.json")
}

/// The pose-fusion issue's targets for the default estimator on pipeline-a-variable.
const LENGTH_TARGET_PCT: f64 = 0.1;
const SEGMENT_TARGET_MM: f64 = 0.5;

/// `uwsld calibrate DIR/calib --out DIR/calib.json`: the estimated calibration every run here
/// reconstructs with.
fn calibrate_from_views(dir: &Path) -> uwsld::calib::run::CalibrateOutcome {
    let outcome = calibrate(&dir.join("calib"), &CalibrateConfig::default(), &mut |_| {})
        .expect("calibrate from the simulated views");
    write_calibration(&outcome.calibration, &dir.join("calib.json")).unwrap();
    outcome
}

/// One simulated log shared by the tests of this file (simulation dominates their cost).
fn shared_log() -> &'static (tempfile::TempDir, Truth) {
    static LOG: OnceLock<(tempfile::TempDir, Truth)> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let truth = simulate_pipeline_a(dir.path(), 11);
        let outcome = calibrate_from_views(dir.path());
        let true_calib = CalibrationFile::load(&dir.path().join("truth_calib.json")).unwrap();
        eprintln!(
            "estimated calibration: {} views, RMS {:.4} px; against truth {:?}",
            outcome.report.views_used,
            outcome.report.rms_px,
            uwsld::eval::calib::compare(&outcome.calibration, &true_calib)
        );
        (dir, truth)
    })
}

fn run(dir: &Path, speed: Option<f64>, out: &str) -> Evaluation {
    let cfg = ReconstructConfig {
        calib: Some(dir.join("calib.json")),
        out_dir: dir.join(out),
        speed_m_s: speed,
        ..ReconstructConfig::default()
    };
    reconstruct(&dir.join("log.mcap"), &cfg, &mut |_| {}).expect("reconstruct");
    evaluate(&dir.join(out), &dir.join("truth.json")).expect("evaluate")
}

fn describe(e: &Evaluation) -> String {
    let mut s = format!(
        "surface RMSE {:.3} mm (pipe {:.3}), p95 {:.3}, max {:.3}",
        e.surface_all.rmse_mm, e.surface_pipe.rmse_mm, e.surface_all.p95_mm, e.surface_all.max_mm
    );
    for l in e
        .diameter
        .iter()
        .chain(e.length.iter())
        .chain(e.segments.iter())
    {
        s += &format!(
            "\n  {:<10} {:>8.2} vs {:>8.2} mm: {:+.3} mm ({:+.3} %)",
            l.name, l.measured_mm, l.truth_mm, l.error_mm, l.relative_error_pct
        );
    }
    s
}

/// The known-speed reconstruction of the shared log (into `known_speed/`), run once for the
/// tests that judge it.
fn known_speed_run() -> &'static Evaluation {
    static RUN: OnceLock<Evaluation> = OnceLock::new();
    RUN.get_or_init(|| {
        let (dir, truth) = shared_log();
        run(dir.path(), truth.motion.speed_m_s, "known_speed")
    })
}

#[test]
fn pipeline_a_with_known_speed_meets_the_paper_targets() {
    let e = known_speed_run();
    let text = describe(e);
    eprintln!("known speed:\n{text}");
    assert!(e.surface_all.rmse_mm <= 0.5, "{text}");
    let d = e.diameter.as_ref().expect("diameter");
    assert!(d.relative_error_pct.abs() <= 0.5, "{text}");
    let l = e.length.as_ref().expect("length");
    assert!(l.relative_error_pct.abs() <= 0.1, "{text}");
    assert_eq!(e.segments.len(), 5, "{text}");
    for s in &e.segments {
        assert!(s.error_mm.abs() <= 0.5, "{}: {text}", s.name);
    }
}

/// Along-track position (m) of the pipe top under the camera for each row of a run's
/// trajectory.csv, with the base poses given (world = base at the first frame).
fn along_track_of_pipe_top(poses: &[(f64, Isometry3<f64>)], depth_m: f64) -> Vec<(f64, f64)> {
    // The camera 0.02 m ahead of the base, looking down (the simulated mounting).
    let under_camera = Point3::new(0.02, 0.0, -0.03 - depth_m);
    poses
        .iter()
        .map(|(t, pose)| (*t, (pose * under_camera).x))
        .collect()
}

/// RMS of a series less its least-squares line in time.
fn detrended_rms(series: &[(f64, f64)]) -> f64 {
    let n = series.len() as f64;
    let tm = series.iter().map(|s| s.0).sum::<f64>() / n;
    let vm = series.iter().map(|s| s.1).sum::<f64>() / n;
    let stt: f64 = series.iter().map(|s| (s.0 - tm).powi(2)).sum();
    let slope = series.iter().map(|s| (s.1 - vm) * (s.0 - tm)).sum::<f64>() / stt;
    (series
        .iter()
        .map(|s| (s.1 - vm - slope * (s.0 - tm)).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

#[test]
fn known_speed_positions_follow_the_sway_the_images_measure() {
    // The simulated platform sways (0.01–0.02° of attitude, 30–60 µm of position) as it runs
    // at its constant speed, which moves each profile along the pipe by up to ~0.1 mm. With
    // --speed and the image aid on, that sway is measured and added to the uniform line;
    // judged against the log's ground-truth poses, where the pipe top under the camera was.
    let (dir, truth) = shared_log();
    known_speed_run();
    let out = dir.path().join("known_speed");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(
        report["motion"]["source"], "speed+images",
        "{}",
        report["warnings"]
    );
    let start_ns = report["input"]["start_stamp_ns"]
        .as_i64()
        .expect("start stamp");
    let reader = uwsld::log::LogReader::open(dir.path().join("log.mcap")).unwrap();
    let nav = fuse_run::read_nav_streams(&reader, None, None, false).unwrap();
    let gt = uwsld::nav::sync::PoseTrack::new(nav.truth.clone());
    let iso = |p: &[f64; 3], q: &[f64; 4]| {
        Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
        )
    };
    let rows = trajectory_csv::read_trajectory_csv(&out.join("trajectory.csv"));
    let cfg = uwsld::sim::config::ScenarioConfig::pipeline_a();
    // Camera to pipe top: the camera's height less the pipe's diameter.
    let depth = cfg.motion.camera_height_m - 0.03 - cfg.scene.pipe_diameter_m;
    let gt_at = |t: f64| {
        let p = gt
            .at(start_ns + (t * 1e9).round() as i64)
            .expect("ground truth at a frame");
        Isometry3::from_parts(Translation3::from(p.position), p.orientation)
    };
    let first = gt_at(0.0).inverse();
    let with_images: Vec<(f64, Isometry3<f64>)> = rows
        .iter()
        .map(|r| (r.t_s, iso(&r.position, &r.orientation)))
        .collect();
    let line: Vec<(f64, Isometry3<f64>)> = rows
        .iter()
        .map(|r| {
            let v = truth.motion.speed_m_s.unwrap();
            (r.t_s, Isometry3::translation(v * r.t_s, 0.0, 0.0))
        })
        .collect();
    let truth_poses: Vec<(f64, Isometry3<f64>)> =
        rows.iter().map(|r| (r.t_s, first * gt_at(r.t_s))).collect();
    let at_truth = along_track_of_pipe_top(&truth_poses, depth);
    let error = |poses: &[(f64, Isometry3<f64>)]| {
        let e: Vec<(f64, f64)> = along_track_of_pipe_top(poses, depth)
            .iter()
            .zip(&at_truth)
            .map(|(a, b)| (a.0, a.1 - b.1))
            .collect();
        detrended_rms(&e)
    };
    let (e_images, e_line) = (error(&with_images), error(&line));
    let sway = detrended_rms(&at_truth);
    eprintln!(
        "along-track error of the pipe top, rms after a line: uniform line {:.4} mm, with the \
         images' sway {:.4} mm ({} frames placed, sway rms {:.4} mm); true track's own {:.4} mm",
        e_line * 1e3,
        e_images * 1e3,
        report["motion"]["sway"]["frames_placed"],
        report["motion"]["sway"]["rms_mm"],
        sway * 1e3
    );
    assert!(
        e_line > 0.03e-3,
        "the platform must sway for this test to mean anything"
    );
    assert!(e_images < 0.5 * e_line, "{e_images:e} against {e_line:e} m");
}

#[test]
fn pipeline_a_with_the_default_fusion_meets_the_length_targets() {
    // Without --speed: the AEKF with bias states and image aid (the default estimator). The
    // level frame carries the fusion's small constant tilt (an unobservable horizontal
    // accelerometer bias), which raises the surface RMSE against the sim's level truth but
    // moves the cloud rigidly, so only lengths and the cross-section are asserted.
    let (dir, _) = shared_log();
    let e = run(dir.path(), None, "fused");
    let text = describe(&e);
    eprintln!("default fusion (AEKF + bias states + image aid):\n{text}");
    let d = e.diameter.as_ref().expect("diameter");
    assert!(d.relative_error_pct.abs() <= 0.5, "{text}");
    let l = e.length.as_ref().expect("length");
    assert!(l.relative_error_pct.abs() <= LENGTH_TARGET_PCT, "{text}");
    assert_eq!(e.segments.len(), 5, "{text}");
    for s in &e.segments {
        assert!(s.error_mm.abs() <= SEGMENT_TARGET_MM, "{}: {text}", s.name);
    }
}

/// Pipeline A with the variable speed of paper 7.1 (3 mm/s, then irregular fluctuation) and a
/// 0.1° attitude sway, at a test-sized resolution and 5 fps (0.6 mm between profiles).
fn variable_log() -> &'static (tempfile::TempDir, Truth) {
    static LOG: OnceLock<(tempfile::TempDir, Truth)> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let opts = SimOptions {
            width: Some(640),
            height: Some(480),
            fps: Some(5.0),
            ..SimOptions::named("pipeline-a-variable", 21)
        };
        simulate(&opts, dir.path(), &mut |_, _| {}).expect("simulate pipeline-a-variable");
        calibrate_from_views(dir.path());
        let truth = Truth::load(&dir.path().join("truth.json")).unwrap();
        (dir, truth)
    })
}

#[test]
fn pipeline_a_variable_speed_with_the_default_fusion() {
    let (dir, truth) = variable_log();
    assert_eq!(truth.motion.speed_m_s, None, "the speed must vary");
    let fused = run(dir.path(), None, "fused");
    let text = describe(&fused);
    eprintln!("pipeline-a-variable, default fusion:\n{text}");
    let cfg = ReconstructConfig {
        calib: Some(dir.path().join("calib.json")),
        out_dir: dir.path().join("no_image_aid"),
        image_aid: false,
        ..ReconstructConfig::default()
    };
    reconstruct(&dir.path().join("log.mcap"), &cfg, &mut |_| {}).expect("reconstruct");
    let without = evaluate(
        &dir.path().join("no_image_aid"),
        &dir.path().join("truth.json"),
    )
    .expect("evaluate");
    let text_without = describe(&without);
    eprintln!("pipeline-a-variable, IMU + DVL only:\n{text_without}");
    let l = fused.length.as_ref().expect("length");
    let l0 = without.length.as_ref().expect("length");
    // LENGTH_TARGET_PCT and SEGMENT_TARGET_MM are the targets.
    assert!(l.relative_error_pct.abs() <= LENGTH_TARGET_PCT, "{text}");
    assert_eq!(fused.segments.len(), 5, "{text}");
    for s in &fused.segments {
        assert!(s.error_mm.abs() <= SEGMENT_TARGET_MM, "{}: {text}", s.name);
    }
    // The images must be what holds the length: without them the DVL's noise shows.
    assert!(
        l.error_mm.abs() < l0.error_mm.abs(),
        "{text}\n{text_without}"
    );

    // The fused trajectory against /ground_truth/pose: the 0.2 % of the distance
    // travelled, as the RMSE of the position error (the maximum is reported).
    let fuse_cfg = FuseRunConfig {
        calib: Some(dir.path().join("calib.json")),
        out_dir: dir.path().join("fuse"),
        ..FuseRunConfig::default()
    };
    let fused_track = fuse_run::run(&dir.path().join("log.mcap"), &fuse_cfg).expect("fuse");
    let e = fused_track
        .errors
        .expect("the simulated log has ground truth");
    let pct = |m: f64| 100.0 * m / e.distance_m;
    eprintln!(
        "fused trajectory over {:.3} m: RMSE {:.3} mm ({:.3} %), final {:.3} mm ({:.3} %), max \
         {:.3} mm ({:.3} %); after rigid alignment max {:.3} mm ({:.3} %)",
        e.distance_m,
        e.position_rmse_m() * 1e3,
        pct(e.position_rmse_m()),
        e.final_error_m * 1e3,
        pct(e.final_error_m),
        e.max_error_m * 1e3,
        pct(e.max_error_m),
        e.aligned.max_error_m * 1e3,
        pct(e.aligned.max_error_m)
    );
    assert!(
        pct(e.position_rmse_m()) <= 0.2,
        "RMSE {:.3} %",
        pct(e.position_rmse_m())
    );
}
