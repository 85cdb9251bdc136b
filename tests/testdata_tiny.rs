//! The committed sample log (`testdata/tiny`, 160×120 at 5 fps, 4 mm between stripes): the
//! reconstruction of a log nobody regenerates per run, truncated-log handling and `info`.
#[path = "support/cli.rs"]
mod cli;
use cli::uwsld;
use std::path::{Path, PathBuf};

fn testdata() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/tiny")
}

/// The calibration `uwsld calibrate` estimates from the committed views in `tiny/calib/`
/// (flat port, light plane, mounting drawing), written into `dir`.
fn estimated_calibration(dir: &Path) -> PathBuf {
    let calib = dir.join("calib.json");
    let views = testdata().join("calib");
    let (code, _, err) = uwsld(&[
        "calibrate",
        views.to_str().unwrap(),
        "--out",
        calib.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    calib
}

fn reconstruct_with(log: &Path, calib: &Path, out: &Path) -> (i32, String, String) {
    uwsld(&[
        "reconstruct",
        log.to_str().unwrap(),
        "--calib",
        calib.to_str().unwrap(),
        "--speed",
        "0.02",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ])
}

fn reconstruct(log: &Path, out: &Path) -> (i32, String, String) {
    let calib = estimated_calibration(out.parent().unwrap());
    reconstruct_with(log, &calib, out)
}

fn evaluate(out: &Path) -> serde_json::Value {
    let truth = testdata().join("truth.json");
    let (code, json, err) = uwsld(&[
        "evaluate",
        out.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    eprintln!("{err}");
    serde_json::from_str(&json).unwrap()
}

/// At 160×120 a pixel spans ~1.6 mm at the working range (0.3 m) and stripes are 4 mm apart,
/// so the bounds are those of that resolution (the full-resolution targets are in
/// accuracy_pipeline_a). Run twice: with the calibration estimated from the committed views
/// (what a user gets), and with the true one, which isolates the reconstruction's own error
/// from the calibration's.
#[test]
fn committed_log_reconstructs_within_its_resolution() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let (code, _, err) = reconstruct(&testdata().join("log.mcap"), &out);
    assert_eq!(code, 0, "{err}");
    let e = evaluate(&out);
    let diameter_pct = e["diameter"]["relative_error_pct"].as_f64().unwrap();
    let length_pct = e["length"]["relative_error_pct"].as_f64().unwrap();
    let rmse = e["surface_all"]["rmse_mm"].as_f64().unwrap();
    eprintln!("estimated calibration: RMSE {rmse:.3} mm, diameter {diameter_pct:+.3} %, length {length_pct:+.3} %");
    assert!(diameter_pct.abs() <= 1.5, "diameter error {diameter_pct} %");
    assert!(length_pct.abs() <= 0.3, "length error {length_pct} %");
    // The light plane estimated at this resolution is off by ~0.05° and ~0.1 mm, which the
    // shallow triangulation angle (17°) turns into ~1 px of range error: 2 px is the bound.
    assert!(rmse <= 3.1, "surface RMSE {rmse} mm");
    for f in ["cloud.ply", "report.json", "trajectory.csv"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Issue 6's "very sparse cloud": 4 mm between profiles is far too sparse to place defect
    // edges, so the two true defects are not measured, and the report says why instead of
    // inventing or guessing them.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["defects"].as_array().map(Vec::len), Some(0));
    assert!(
        report["warnings"].as_array().unwrap().iter().any(|w| w
            .as_str()
            .is_some_and(|w| w.starts_with("defects not measured: cloud too sparse"))),
        "{}",
        report["warnings"]
    );

    let out_true = dir.path().join("out_true_calib");
    let (code, _, err) = reconstruct_with(
        &testdata().join("log.mcap"),
        &testdata().join("truth_calib.json"),
        &out_true,
    );
    assert_eq!(code, 0, "{err}");
    let e = evaluate(&out_true);
    let rmse = e["surface_all"]["rmse_mm"].as_f64().unwrap();
    eprintln!("true calibration: RMSE {rmse:.3} mm");
    assert!(
        rmse <= 1.5,
        "surface RMSE with the true calibration {rmse} mm"
    );
}

#[test]
fn truncated_log_keeps_every_complete_frame_and_warns() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(testdata().join("log.mcap")).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let out = dir.path().join("out");
    let (code, json, err) = reconstruct(&cut, &out);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("truncated"), "{err}");
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    let used = report["input"]["frames_used"].as_u64().unwrap();
    // The committed log has 144 frames; 60 % of its bytes hold a bit over half of them.
    assert!((60..144).contains(&used), "frames used {used}");
    assert!(report["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|w| w.as_str().unwrap().contains("truncated")));

    let early = dir.path().join("early.mcap");
    std::fs::write(&early, &bytes[..2000]).unwrap();
    let out2 = dir.path().join("out2");
    let (code, _, err) = reconstruct(&early, &out2);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("early.mcap"), "{err}");
    assert!(!out2.join("cloud.ply").exists() && !out2.join("report.json").exists());
}

#[test]
fn info_lists_topics_rates_and_span() {
    let log = testdata().join("log.mcap");
    let (code, json, err) = uwsld(&["info", log.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let s: serde_json::Value = serde_json::from_str(&json).unwrap();
    let topics = s["topics"].as_array().unwrap();
    let camera = topics
        .iter()
        .find(|t| t["topic"] == "/camera/image_raw")
        .expect("camera topic");
    assert_eq!(camera["count"], 144);
    // 5 fps scenario: rate from stamps, jitter of 0.3 ms does not move it.
    assert!((camera["rate_hz"].as_f64().unwrap() - 5.0).abs() < 0.05);
    let imu = topics
        .iter()
        .find(|t| t["topic"] == "/imu/data")
        .expect("imu topic");
    assert!((imu["rate_hz"].as_f64().unwrap() - 200.0).abs() < 1.0);
    assert!(s["duration_s"].as_f64().unwrap() > 28.0);
    let (code, _, text) = uwsld(&["info", log.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(
        text.contains("/dvl/data") && text.contains("marine_acoustic_msgs/msg/Dvl"),
        "{text}"
    );
}

/// The committed log with the scene's texture removed (everything but a few rows around each
/// column's stripe set to one grey level): the image aid must say why it measured nothing and
/// the pose must come from the IMU and DVL, not fail.
#[test]
fn textureless_frames_fall_back_to_imu_and_dvl_and_say_so() {
    use uwsld::log::{LogReader, LogWriter, Message, WriterOptions};
    let dir = tempfile::tempdir().unwrap();
    let flat = dir.path().join("flat.mcap");
    let reader = LogReader::open(testdata().join("log.mcap")).unwrap();
    let mut writer = LogWriter::create(&flat, WriterOptions::default()).unwrap();
    let mut ids = std::collections::HashMap::new();
    for t in reader.topics() {
        if let Some(kind) = t.kind {
            ids.insert(t.topic.clone(), writer.add_topic(&t.topic, kind).unwrap());
        }
    }
    let topics: Vec<&str> = ids.keys().map(|k| k.as_str()).collect();
    for item in reader.messages(&topics) {
        let item = item.unwrap();
        let mut msg = item.msg;
        if let Message::Image(img) = &mut msg {
            let (w, h) = (img.width as usize, img.height as usize);
            let mut out = vec![60u8; w * h];
            for u in 0..w {
                let peak = (0..h).max_by_key(|&v| img.data[v * w + u]).unwrap_or(0);
                for v in peak.saturating_sub(3)..(peak + 4).min(h) {
                    out[v * w + u] = img.data[v * w + u].max(60);
                }
            }
            img.data = out;
        }
        writer
            .write(ids[&item.topic], item.log_time_ns, &msg)
            .unwrap();
    }
    writer.finish().unwrap();
    let calib = estimated_calibration(dir.path());
    let out = dir.path().join("out");
    let (code, json, err) = uwsld(&[
        "reconstruct",
        flat.to_str().unwrap(),
        "--calib",
        calib.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    let aid = &report["motion"]["navigation"]["image_aid"];
    eprintln!("image aid on textureless frames: {aid}");
    assert_eq!(aid["used"], 0, "{aid}");
    let failures = aid["failures"].as_object().expect("failures by reason");
    assert!(failures.keys().any(|k| k.contains("textureless")), "{aid}");
    assert!(
        err.contains("image aid gave no measurement"),
        "the fallback must be named: {err}"
    );
    assert_eq!(report["motion"]["source"], "aekf");
}
