//! `uwsld fuse` on the committed simulated log (testdata/tiny, with ground truth).
#[path = "support/cli.rs"]
mod cli;
use cli::uwsld;

const LOG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/tiny/log.mcap");
const CALIB: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/testdata/tiny/truth_calib.json"
);

#[test]
fn fuse_writes_the_trajectory_and_the_error_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let out_s = out.to_str().unwrap();
    let (code, stdout, stderr) = uwsld(&[
        "fuse", LOG, "--method", "ekf", "--calib", CALIB, "--out", out_s, "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("MAE/m") && stderr.contains("RMSE/m"),
        "{stderr}"
    );
    assert!(stderr.contains("DVL health"), "{stderr}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert!(rows[0].starts_with("t_s,x_m"));
    assert!(rows.len() > 100, "{} rows", rows.len());
    assert!(rows[1..].iter().all(|r| r.ends_with(",ekf")));
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("--json parses");
    assert_eq!(v["method"], "ekf");
    let rmse_x = v["errors"]["axes"][0]["rmse_m"].as_f64().unwrap();
    let distance = v["errors"]["distance_m"].as_f64().unwrap();
    eprintln!("tiny log, ekf: x RMSE {rmse_x} m over {distance} m");
    // Over the ≈0.58 m of the tiny log, DVL-aided fusion stays within a centimetre.
    assert!(rmse_x < 0.01, "{rmse_x}");
    assert!((distance - 0.58).abs() < 0.05, "{distance}");
}

#[test]
fn fuse_without_calib_warns_and_image_aid_says_it_needs_the_calibration() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let (code, _, stderr) = uwsld(&[
        "fuse",
        LOG,
        "--method",
        "dr",
        "--image-aid",
        "on",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("DVL frame is taken as the IMU frame"),
        "{stderr}"
    );
    assert!(stderr.contains("image aid needs --calib"), "{stderr}");
    assert!(out.join("trajectory.csv").exists());
}

#[test]
fn fuse_bad_input_exits_2_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.mcap");
    let (code, _, stderr) = uwsld(&["fuse", missing.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("nope.mcap"), "{stderr}");
    let (code, _, stderr) = uwsld(&["fuse", LOG, "--method", "kalman"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("kalman"), "{stderr}");
    let (code, _, stderr) = uwsld(&["fuse", LOG, "--topic-imu", "/no/such"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("/no/such"), "{stderr}");
    // A log with neither IMU nor DVL.
    let empty = dir.path().join("images.mcap");
    let mut w = uwsld::log::LogWriter::create(&empty, Default::default()).unwrap();
    let id = w
        .add_topic("/ground_truth/pose", uwsld::log::MessageKind::PoseStamped)
        .unwrap();
    let msg = uwsld::log::Message::Pose(uwsld::log::PoseStampedMsg {
        header: uwsld::log::Header {
            stamp_ns: 1_000,
            frame_id: "w".into(),
        },
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    });
    w.write(id, 1_000, &msg).unwrap();
    w.finish().unwrap();
    let (code, _, stderr) = uwsld(&["fuse", empty.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("no IMU") && stderr.contains("no DVL"),
        "{stderr}"
    );
}
