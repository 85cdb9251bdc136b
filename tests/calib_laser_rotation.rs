//! The rotating laser's calibration on the simulator's `laser-rotation-calib` session (8 servo
//! angles × 6 board poses clustered over the 32° the camera sees, the laser rolled 0.3° in its
//! holder, angles.csv with noisy quantised readings), calibrated as `uwsld calibrate` does it
//! (intrinsics from the simulated views, never the true camera) and judged against the
//! simulator's true sheet (`truth_calib.json`) at every calibration reading and for the axis:
//! from the folder, from `laser_session.mcap`, and from a log holding the checkerboard views
//! too; then the log's bad inputs. One simulation serves every test.
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use uwsld::calib::run::{calibrate, CalibrateConfig, CalibrateOutcome};
use uwsld::calib::CalibrationFile;
use uwsld::eval::calib::LaserErrors;
use uwsld::log::{LogReader, LogWriter, Message, MessageKind, WriterOptions};
use uwsld::sim::{simulate, SimOptions};

struct Session {
    _dir: tempfile::TempDir,
    root: PathBuf,
}

fn session() -> &'static Session {
    static SESSION: OnceLock<Session> = OnceLock::new();
    SESSION.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        simulate(
            &SimOptions::named("laser-rotation-calib", 3),
            dir.path(),
            &mut |_, _| {},
        )
        .expect("simulate laser-rotation-calib");
        Session {
            root: dir.path().to_path_buf(),
            _dir: dir,
        }
    })
}

fn truth() -> CalibrationFile {
    CalibrationFile::load(&session().root.join("truth_calib.json")).unwrap()
}

fn calib_dir() -> PathBuf {
    session().root.join("calib")
}

struct Judged {
    outcome: CalibrateOutcome,
    errors: LaserErrors,
    readings: Vec<f64>,
}

fn judge(what: &str, input: &Path) -> Judged {
    let outcome = calibrate(input, &CalibrateConfig::default(), &mut |_| {}).expect("calibrate");
    let laser = outcome.calibration.laser.clone().expect("a laser");
    let fit = outcome.report.laser.as_ref().expect("a laser fit");
    let rotation = fit.rotation.as_ref().expect("a rotating laser");
    let readings: Vec<f64> = rotation.angles.iter().map(|a| a.reading_rad).collect();
    let errors =
        uwsld::eval::calib::compare_laser(&laser, truth().laser.as_ref().unwrap(), &readings);
    let ce = uwsld::eval::calib::compare(&outcome.calibration, &truth());
    eprintln!(
        "{what}: fx {:+.3} %, lens up to {:.3} px; {} laser views",
        ce.fx_pct,
        ce.max_lens_displacement_px,
        fit.views.iter().filter(|v| v.skipped.is_none()).count()
    );
    for s in &errors.sheets {
        eprintln!(
            "{what}: reading {:+.5} rad: normal {:.4}°, offset {:.4} mm",
            s.reading_rad, s.normal_deg, s.offset_mm
        );
    }
    for s in &errors.sheets {
        eprintln!(
            "{what}: reading {:+.5} rad: offset over depths {:?} m {:.4} mm",
            s.reading_rad,
            uwsld::eval::calib::WORKING_DEPTHS_M,
            s.offset_over_depths_mm
        );
    }
    eprintln!(
        "{what}: axis direction {:.4}° (cone free {}, ± {:.2}°), axis line {:.3} mm, sheet angle \
         {:+.4}°",
        errors.axis_direction_deg.unwrap(),
        rotation.cone_free,
        rotation.cone_sd_deg,
        errors.axis_line_mm.unwrap(),
        errors.angle_offset_deg.unwrap()
    );
    Judged {
        outcome,
        errors,
        readings,
    }
}

fn assert_sheets_within_targets(what: &str, j: &Judged) {
    for s in &j.errors.sheets {
        assert!(
            s.normal_deg <= 0.05,
            "{what}: reading {}: normal {}°",
            s.reading_rad,
            s.normal_deg
        );
        assert!(
            s.offset_mm <= 0.1,
            "{what}: reading {}: offset {} mm",
            s.reading_rad,
            s.offset_mm
        );
    }
}

fn folder() -> &'static Judged {
    static FOLDER: OnceLock<Judged> = OnceLock::new();
    FOLDER.get_or_init(|| judge("folder", &calib_dir()))
}

#[test]
fn every_calibration_reading_gets_its_sheet_within_the_targets() {
    let c = folder();
    let laser = c.outcome.calibration.laser.as_ref().unwrap();
    assert!(laser.axis.is_some(), "a rotating laser has an axis");
    assert_eq!(c.readings.len(), 8, "eight servo angles");
    let [lo, hi] = laser.calibrated_range_rad.expect("a calibrated range");
    assert!(lo <= c.readings[0] && hi >= c.readings[7]);
    // The written file turns a reading into the sheet: plane_at is what was judged above, and
    // its reference sheet is the calibration reading nearest 0.
    assert!(c
        .readings
        .iter()
        .any(|r| (r + laser.angle_offset_rad).abs() < 1e-12));
    assert_sheets_within_targets("folder", c);
}

#[test]
fn the_lean_is_observed_and_fitted() {
    let c = folder();
    let rotation = c.outcome.report.laser.as_ref().unwrap().rotation.as_ref();
    let rotation = rotation.unwrap();
    eprintln!(
        "lean {:+.4}° ± {:.4}° (truth {:+.4}°), fitted: {}",
        rotation.sheet_lean_deg,
        rotation.cone_sd_deg,
        uwsld::sim::config::ROTATING_LASER_TILT_DEG,
        rotation.cone_free
    );
    // Clustered readings at both ends of the 32° sweep with six boards each measure the
    // quadratic term through which the lean shows ...
    assert!(rotation.cone_free && rotation.cone_sd_deg <= 0.1);
    assert!(!c
        .outcome
        .report
        .warnings
        .iter()
        .any(|w| w.contains("not observable")));
    // ... and it is the laser's roll in its holder (the simulator's 0.3°), within 2 sd.
    let lean = uwsld::sim::config::ROTATING_LASER_TILT_DEG;
    assert!(
        (rotation.sheet_lean_deg - lean).abs() <= 2.0 * rotation.cone_sd_deg,
        "lean {}°",
        rotation.sheet_lean_deg
    );
}

#[test]
fn the_axis_direction_is_within_the_target() {
    let axis = folder().errors.axis_direction_deg.unwrap();
    eprintln!("axis direction {axis:.4}° from the truth");
    assert!(axis <= 0.1, "axis direction {axis}°");
}

/// Board size in the image (max of bbox width / W, height / H of the squares, their edges
/// sampled since the flat port curves them) of a planned laser view.
fn planned_fill(
    view: &uwsld::sim::board::PlannedLaserView,
    spec: &uwsld::sim::board::BoardSpec,
    cam: &uwsld::sim::optics::CameraModel,
) -> f64 {
    let pose = view.laser_off.pose.as_ref().expect("a board pose");
    let [x0, x1, y0, y1] = spec.squares_rect();
    let mut e = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..=16 {
        let f = i as f64 / 16.0;
        for p in [
            [x0 + f * (x1 - x0), y0, 0.0],
            [x0 + f * (x1 - x0), y1, 0.0],
            [x0, y0 + f * (y1 - y0), 0.0],
            [x1, y0 + f * (y1 - y0), 0.0],
        ] {
            let (u, v) = cam
                .project(&pose.to_camera(&p))
                .expect("in front of the camera");
            e = [e[0].min(u), e[1].max(u), e[2].min(v), e[3].max(v)];
        }
    }
    ((e[1] - e[0]) / cam.width as f64).max((e[3] - e[2]) / cam.height as f64)
}

#[test]
fn one_angle_can_take_other_boards_than_the_rest() {
    // The sweep's far end (φ = 19.1°) with small boards only, as a session that wants its
    // boards there far from the camera would have it; the other angles keep their boards.
    let cfg = uwsld::sim::ScenarioConfig::laser_rotation_calib();
    let cam = uwsld::sim::camera_model(&cfg);
    let spec = uwsld::sim::board::BoardSpec::from_config(&cfg.calib);
    let last = cfg.calib.laser_angles_deg.len() - 1;
    let fills: Vec<[f64; 2]> = (0..=last).map(|k| cfg.calib.laser_fill_of(k)).collect();
    let mut small = cfg.clone();
    small.calib.laser_fill_by_angle = fills.clone();
    small.calib.laser_fill_by_angle[last] = [0.15, 0.22];
    let plan = uwsld::sim::board::plan_calibration(&cfg, &cam, 3).unwrap();
    let plan_small = uwsld::sim::board::plan_calibration(&small, &cam, 3).unwrap();
    let per_angle = cfg.calib.laser_views;
    assert_eq!(plan.laser_views.len(), plan_small.laser_views.len());
    for (k, (a, b)) in plan
        .laser_views
        .iter()
        .zip(&plan_small.laser_views)
        .enumerate()
    {
        let (fa, fb) = (planned_fill(a, &spec, &cam), planned_fill(b, &spec, &cam));
        if k / per_angle == last {
            assert!((0.14..=0.23).contains(&fb), "{}: fill {fb}", b.name);
        } else {
            assert_eq!(a.laser_off.pose, b.laser_off.pose, "{}", a.name);
            let [lo, hi] = fills[k / per_angle];
            assert!(
                (lo - 0.01..=hi + 0.01).contains(&fa),
                "{}: fill {fa}",
                a.name
            );
        }
    }
}

/// A log's messages, in order, rewritten by `edit` (None drops a message).
fn rewrite_log(
    from: &Path,
    to: &Path,
    prefix: &[(String, i64, Message)],
    mut edit: impl FnMut(&str, Message) -> Option<Message>,
) {
    let reader = LogReader::open(from).unwrap();
    let mut w = LogWriter::create(to, WriterOptions::default()).unwrap();
    let camera = w
        .add_topic("/camera/image_raw", MessageKind::Image)
        .unwrap();
    // The servo topic only once a servo message is written: a log without one has none.
    let mut servo = None;
    for (topic, t, m) in prefix {
        assert_eq!(topic, "/camera/image_raw");
        w.write(camera, *t, m).unwrap();
    }
    for item in reader.messages(&[]) {
        let item = item.unwrap();
        let is_camera = item.topic == "/camera/image_raw";
        if let Some(m) = edit(&item.topic, item.msg) {
            let id = match (is_camera, servo) {
                (true, _) => camera,
                (false, Some(id)) => id,
                (false, None) => {
                    let id = w
                        .add_topic("/laser/joint_states", MessageKind::JointState)
                        .unwrap();
                    servo = Some(id);
                    id
                }
            };
            w.write(id, item.log_time_ns, &m).unwrap();
        }
    }
    w.finish().unwrap();
}

fn sidecars(dir: &Path) {
    for f in ["board.json", "port.json", "mounting.json"] {
        std::fs::copy(calib_dir().join(f), dir.join(f)).unwrap();
    }
}

#[test]
fn the_session_log_gives_the_folders_figures() {
    let session_log = judge("session log", &calib_dir().join("laser_session.mcap"));
    let rot = session_log.outcome.report.laser.as_ref().unwrap();
    let used = |fit: &uwsld::calib::laser::LaserPlaneFit| {
        fit.views.iter().filter(|v| v.skipped.is_none()).count()
    };
    let folder_fit = folder().outcome.report.laser.as_ref().unwrap();
    // Every view the folder could use is found in the log and used (the log does not list
    // the views whose board carries no stripe; the folder lists and skips them).
    assert_eq!(used(rot), used(folder_fit), "every usable laser view found");
    // The readings: robust means of the JointState around each view, against angles.csv's
    // 1 s means of the same stream.
    for (a, b) in session_log.readings.iter().zip(&folder().readings) {
        assert!((a - b).abs() < 0.05f64.to_radians(), "reading {a} vs {b}");
    }
    // Its intrinsics come from the laser-off twins alone, and still the sheets hold.
    assert_sheets_within_targets("session log", &session_log);

    // The checkerboard views too, as frames before the session's: the same images as the
    // folder's, so the same intrinsics within the twins' extra views.
    let tmp = tempfile::tempdir().unwrap();
    let mut prefix = Vec::new();
    let mut names: Vec<String> = std::fs::read_dir(calib_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("view_") && n.ends_with(".png"))
        .collect();
    names.sort();
    for (k, name) in names.iter().enumerate() {
        let img = image::open(calib_dir().join(name)).unwrap().to_luma8();
        let stamp = 1_000_000 * (k as i64 + 1);
        prefix.push((
            "/camera/image_raw".to_string(),
            stamp,
            Message::Image(uwsld::log::ImageMsg {
                header: uwsld::log::Header {
                    stamp_ns: stamp,
                    frame_id: "camera_optical_frame".into(),
                },
                height: img.height(),
                width: img.width(),
                encoding: "mono8".into(),
                is_bigendian: false,
                step: img.width(),
                data: img.into_raw(),
            }),
        ));
    }
    let both = tmp.path().join("both.mcap");
    rewrite_log(
        &calib_dir().join("laser_session.mcap"),
        &both,
        &prefix,
        |_, m| Some(m),
    );
    sidecars(tmp.path());
    let both = judge("boards + session log", &both);
    assert_sheets_within_targets("boards + session log", &both);
    let (fx_folder, fx_both) = (
        folder().outcome.calibration.camera.k[0],
        both.outcome.calibration.camera.k[0],
    );
    assert!(
        (fx_folder - fx_both).abs() / fx_folder < 5e-4,
        "fx {fx_both} vs the folder's {fx_folder}"
    );
}

#[test]
fn a_log_without_servo_readings_or_with_nan_readings() {
    let tmp = tempfile::tempdir().unwrap();
    sidecars(tmp.path());
    let session_log = calib_dir().join("laser_session.mcap");
    let run = |log: &Path| calibrate(log, &CalibrateConfig::default(), &mut |_| {});

    // The first two angles' views (laser on and off: `per_angle` frames each) and the
    // JointState of their time keep these runs short.
    let per_angle = 2 * uwsld::sim::ScenarioConfig::laser_rotation_calib()
        .calib
        .laser_views;
    let end_ns = {
        let reader = LogReader::open(&session_log).unwrap();
        let stamps: Vec<i64> = reader
            .messages(&["/camera/image_raw"])
            .map(|m| m.unwrap().log_time_ns)
            .collect();
        stamps[2 * per_angle - 1] + 500_000_000
    };
    // No JointState, the views at two angles: the stripes show the sheet moved.
    let moved = tmp.path().join("moved.mcap");
    let mut frames = 0;
    rewrite_log(&session_log, &moved, &[], |t, m| {
        frames += usize::from(t == "/camera/image_raw");
        (t == "/camera/image_raw" && frames <= 2 * per_angle).then_some(m)
    });
    let err = run(&moved).err().expect("an error").to_string();
    assert!(
        err.contains("JointState") && err.contains("/laser/joint_states") && err.contains("moved"),
        "{err}"
    );

    // No JointState, the first angle's views only: one fixed sheet, with a warning.
    let still = tmp.path().join("still.mcap");
    let mut frames = 0;
    rewrite_log(&session_log, &still, &[], |t, m| {
        if t != "/camera/image_raw" {
            return None;
        }
        frames += 1;
        (frames <= per_angle).then_some(m)
    });
    let outcome = run(&still).expect("a fixed laser");
    let laser = outcome.calibration.laser.as_ref().unwrap();
    assert!(laser.axis.is_none());
    assert!(
        outcome
            .report
            .warnings
            .iter()
            .any(|w| w.contains("no JointState") && w.contains("fixed")),
        "{:?}",
        outcome.report.warnings
    );
    // Its plane is the true sheet at that view's angle.
    let reading = folder().readings[0];
    let e = uwsld::eval::calib::compare_laser(
        &uwsld::calib::LaserCalib {
            axis: None,
            ..laser.clone()
        },
        &uwsld::calib::LaserCalib {
            plane: truth().laser.unwrap().plane_at(reading),
            axis: None,
            angle_offset_rad: 0.0,
            calibrated_range_rad: None,
        },
        &[0.0],
    );
    assert!(
        e.worst_normal_deg <= 0.05 && e.worst_offset_mm <= 0.1,
        "{e:?}"
    );

    // Every fifth JointState NaN: skipped and counted, both angles still read.
    let nan = tmp.path().join("nan.mcap");
    let mut k = 0;
    let mut nans = 0;
    let mut frames = 0;
    rewrite_log(&session_log, &nan, &[], |t, mut m| {
        let keep = if t == "/camera/image_raw" {
            frames += 1;
            frames <= 2 * per_angle
        } else {
            m.header().stamp_ns <= end_ns
        };
        if !keep {
            return None;
        }
        if let Message::JointState(js) = &mut m {
            k += 1;
            if k % 5 == 0 {
                js.position[0] = f64::NAN;
                nans += 1;
            }
        }
        Some(m)
    });
    let outcome = run(&nan).expect("calibrates");
    assert!(
        outcome
            .report
            .warnings
            .iter()
            .any(|w| w.contains(&format!("{nans} JointState message(s)"))),
        "{:?}",
        outcome.report.warnings
    );
    let rot = outcome.report.laser.as_ref().unwrap().rotation.as_ref();
    assert_eq!(rot.unwrap().angles.len(), 2);
}
