//! Bad input at the command line: each case gets a clear message naming the problem, exit code 2,
//! and no partial output.
use std::path::{Path, PathBuf};
use std::process::Command;
use uwsld::log::{Header, ImageMsg, LogWriter, Message, MessageKind, WriterOptions};

fn uwsld(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_uwsld"))
        .args(args)
        .output()
        .expect("run uwsld");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn image(stamp_ns: i64, encoding: &str, w: u32, h: u32) -> Message {
    let bpp = match encoding {
        "rgb8" | "bgr8" => 3,
        "mono16" => 2,
        "yuv422" => 2,
        _ => 1,
    };
    Message::Image(ImageMsg {
        header: Header {
            stamp_ns,
            frame_id: "camera".into(),
        },
        height: h,
        width: w,
        encoding: encoding.into(),
        is_bigendian: false,
        step: w * bpp,
        data: vec![10; (w * h * bpp) as usize],
    })
}

/// A log with the given image topics (and encodings), a few frames each.
fn write_log(path: &Path, topics: &[(&str, &str)]) {
    let mut w = LogWriter::create(path, WriterOptions::default()).unwrap();
    let ids: Vec<_> = topics
        .iter()
        .map(|(t, _)| w.add_topic(t, MessageKind::Image).unwrap())
        .collect();
    for i in 0..3 {
        for (id, (_, enc)) in ids.iter().zip(topics) {
            let stamp = 1_000_000_000 + i * 33_000_000;
            w.write(*id, stamp, &image(stamp, enc, 16, 12)).unwrap();
        }
    }
    w.finish().unwrap();
}

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new() -> Self {
        Case {
            dir: tempfile::tempdir().unwrap(),
        }
    }
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn out(&self) -> PathBuf {
        self.path("out")
    }
    /// `reconstruct` at a known speed (so motion is never what fails), plus `extra`.
    fn reconstruct(&self, log: &Path, extra: &[&str]) -> (i32, String) {
        self.reconstruct_raw(log, &[&["--speed", "0.01"], extra].concat())
    }

    /// `reconstruct LOG --out OUT [--calib calib.json] EXTRA…`, checking that a failed run
    /// leaves no output behind.
    fn reconstruct_raw(&self, log: &Path, extra: &[&str]) -> (i32, String) {
        let calib = self.path("calib.json");
        if !calib.exists() {
            std::fs::write(&calib, VALID_CALIB).unwrap();
        }
        let out = self.out();
        let mut args = vec![
            "reconstruct",
            log.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        if !extra.contains(&"--calib") {
            args.extend(["--calib", calib.to_str().unwrap()]);
        }
        args.extend_from_slice(extra);
        let r = uwsld(&args);
        assert!(
            !self.out().join("cloud.ply").exists() && !self.out().join("report.json").exists(),
            "a failed run left output behind"
        );
        r
    }
}

const VALID_CALIB: &str = r#"{
  "format": "uwsld-calibration/1",
  "camera": {"model": "pinhole-brown", "width": 16, "height": 12,
             "K": [20.0, 20.0, 8.0, 6.0, 0.0], "dist": [0.0, 0.0, 0.0, 0.0, 0.0]},
  "laser": {"plane": [0.0, 0.9578, 0.2873, -0.1], "angle_offset_rad": 0.0}
}"#;

#[test]
fn not_an_mcap_file() {
    let c = Case::new();
    let log = c.path("notes.mcap");
    std::fs::write(&log, b"this is a text file, not a log\n").unwrap();
    let (code, err) = c.reconstruct(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("notes.mcap") && err.to_lowercase().contains("mcap"),
        "{err}"
    );
}

#[test]
fn missing_log_file() {
    let c = Case::new();
    let (code, err) = c.reconstruct(&c.path("nope.mcap"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nope.mcap"), "{err}");
}

#[test]
fn empty_log() {
    let c = Case::new();
    let log = c.path("empty.mcap");
    let w = LogWriter::create(&log, WriterOptions::default()).unwrap();
    w.finish().unwrap();
    let (code, err) = c.reconstruct(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("empty.mcap"), "{err}");
    assert!(err.contains("no camera topic"), "{err}");
}

#[test]
fn no_camera_topic_lists_the_topics_found() {
    let c = Case::new();
    let log = c.path("imu_only.mcap");
    let mut w = LogWriter::create(&log, WriterOptions::default()).unwrap();
    let id = w.add_topic("/imu/data", MessageKind::Imu).unwrap();
    w.write(
        id,
        5,
        &Message::Imu(uwsld::log::ImuMsg {
            header: Header {
                stamp_ns: 5,
                frame_id: "imu".into(),
            },
            orientation: [0.0, 0.0, 0.0, 1.0],
            orientation_covariance: [0.0; 9],
            angular_velocity: [0.0; 3],
            angular_velocity_covariance: [0.0; 9],
            linear_acceleration: [0.0, 0.0, 9.81],
            linear_acceleration_covariance: [0.0; 9],
        }),
    )
    .unwrap();
    w.finish().unwrap();
    let (code, err) = c.reconstruct(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("no camera topic") && err.contains("/imu/data"),
        "{err}"
    );
}

#[test]
fn unsupported_image_encoding_is_named() {
    let c = Case::new();
    let log = c.path("yuv.mcap");
    write_log(&log, &[("/camera/image_raw", "yuv422")]);
    let (code, err) = c.reconstruct(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("yuv422"), "{err}");
}

#[test]
fn two_image_topics_need_topic_camera() {
    let c = Case::new();
    let log = c.path("two.mcap");
    write_log(
        &log,
        &[("/left/image_raw", "mono8"), ("/right/image_raw", "mono8")],
    );
    let (code, err) = c.reconstruct(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("/left/image_raw")
            && err.contains("/right/image_raw")
            && err.contains("--topic-camera"),
        "{err}"
    );
}

#[test]
fn calibration_missing_or_malformed() {
    let c = Case::new();
    let log = c.path("ok.mcap");
    write_log(&log, &[("/camera/image_raw", "mono8")]);
    let missing = c.path("missing_calib.json");
    let (code, err) = c.reconstruct(&log, &["--calib", missing.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing_calib.json"), "{err}");

    let bad = c.path("bad_calib.json");
    std::fs::write(&bad, "{ \"format\": \"uwsld-calibration/1\", \"camera\": ").unwrap();
    let (code, err) = c.reconstruct(&log, &["--calib", bad.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad_calib.json"), "{err}");

    let nan = c.path("nan_calib.json");
    std::fs::write(&nan, VALID_CALIB.replace("\"K\": [20.0", "\"K\": [-20.0")).unwrap();
    let (code, err) = c.reconstruct(&log, &["--calib", nan.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("camera.K"), "{err}");
}

#[test]
fn frames_without_stripe_are_a_clear_error() {
    let c = Case::new();
    let log = c.path("dark.mcap");
    write_log(&log, &[("/camera/image_raw", "mono8")]);
    let (code, err) = c.reconstruct(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no laser stripe"), "{err}");
}

#[test]
fn no_dvl_and_no_speed_names_what_is_missing() {
    let c = Case::new();
    let log = c.path("camera_only.mcap");
    write_log(&log, &[("/camera/image_raw", "mono8")]);
    let (code, err) = c.reconstruct_raw(&log, &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("no DVL topic")
            && err.contains("--speed")
            && err.contains("/camera/image_raw"),
        "{err}"
    );
}

#[test]
fn a_negative_speed_is_a_usage_error() {
    let c = Case::new();
    let log = c.path("ok.mcap");
    write_log(&log, &[("/camera/image_raw", "mono8")]);
    let (code, err) = c.reconstruct_raw(&log, &["--speed", "-0.01"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--speed must be a positive number"), "{err}");
}
