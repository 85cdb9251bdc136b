//! `uwsld calibrate` end to end on boards rendered by an ideal pinhole camera of known
//! intrinsics, and its answers to bad input: a clear message, exit code 2, no output file.
#[path = "support/cli.rs"]
mod cli;
use cli::uwsld;
#[path = "support/board_images.rs"]
mod board_images;
use board_images::{render_board, varied_poses, PinholeTruth};
use std::path::Path;

const W: u32 = 640;
const H: u32 = 480;
const TRUTH: PinholeTruth = PinholeTruth {
    fx: 520.0,
    fy: 518.0,
    cx: 322.5,
    cy: 237.0,
};

fn write_boards(dir: &Path, n: usize, w: u32, h: u32) {
    std::fs::create_dir_all(dir).unwrap();
    for (i, (rot, t)) in varied_poses(n, 9, 6, 0.02).iter().enumerate() {
        let img = render_board(w, h, &TRUTH, 9, 6, 0.02, rot, t);
        img.save(dir.join(format!("view_{i:02}.png"))).unwrap();
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn recovers_known_pinhole_intrinsics_and_writes_all_formats() {
    let tmp = tempfile::tempdir().unwrap();
    let views = tmp.path().join("views");
    write_boards(&views, 8, W, H);
    // An unreadable file among the views is skipped and named, not fatal.
    std::fs::write(views.join("broken.png"), b"not a png").unwrap();
    let out = tmp.path().join("calib.json");
    let (code, stdout, stderr) = uwsld(&[
        "calibrate",
        s(&views),
        "--board",
        "9x6",
        "--square",
        "0.02",
        "--out",
        s(&out),
        "--json",
        "--debug-dir",
        s(&tmp.path().join("debug")),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("broken.png"), "{stderr}");
    let debug = image::open(tmp.path().join("debug/view_00.debug.png")).unwrap();
    assert_eq!((debug.width(), debug.height()), (W, H));
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["views_used"], 8, "{stderr}");
    let calib = uwsld::calib::CalibrationFile::load(&out).unwrap();
    assert_eq!(calib.camera.model, "pinhole-brown");
    let k = calib.camera.k;
    for (got, want, name) in [
        (k[0], TRUTH.fx, "fx"),
        (k[1], TRUTH.fy, "fy"),
        (k[2], TRUTH.cx, "cx"),
        (k[3], TRUTH.cy, "cy"),
    ] {
        let rel = (got - want).abs() / want;
        eprintln!("{name}: {got:.3} (truth {want}), {:.4} %", rel * 100.0);
        assert!(rel < 0.002, "{name} {got} vs {want}");
    }
    let rms = calib.camera.rms_px.unwrap();
    eprintln!("rms {rms:.4} px");
    assert!(rms < 0.1, "rms {rms}");
    for f in ["calib.camera_info.yaml", "calib.opencv.yaml"] {
        let text = std::fs::read_to_string(tmp.path().join(f)).unwrap();
        assert!(text.contains(&format!("{:.10e}", k[0])), "{f}: {text}");
    }
}

#[test]
fn missing_or_empty_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nope");
    let (code, _, err) = uwsld(&[
        "calibrate",
        s(&missing),
        "--board",
        "9x6",
        "--square",
        "0.02",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nope") && err.contains("no such"), "{err}");
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let (code, _, err) = uwsld(&["calibrate", s(&empty), "--board", "9x6", "--square", "0.02"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no images"), "{err}");
}

#[test]
fn images_without_a_board_or_too_few_views() {
    let tmp = tempfile::tempdir().unwrap();
    let blank = tmp.path().join("blank");
    std::fs::create_dir_all(&blank).unwrap();
    for i in 0..3 {
        image::GrayImage::from_fn(W, H, |x, y| {
            image::Luma([((x * 7 + y * 3 + i) % 50 + 80) as u8])
        })
        .save(blank.join(format!("b{i}.png")))
        .unwrap();
    }
    let out = tmp.path().join("calib.json");
    let (code, _, err) = uwsld(&[
        "calibrate",
        s(&blank),
        "--board",
        "9x6",
        "--square",
        "0.02",
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no 9x6 board was found"), "{err}");
    assert!(!out.exists());

    let two = tmp.path().join("two");
    write_boards(&two, 2, W, H);
    let (code, _, err) = uwsld(&[
        "calibrate",
        s(&two),
        "--board",
        "9x6",
        "--square",
        "0.02",
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("only 2 of 2") && err.contains("at least 3"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn wrong_board_size_says_what_was_seen() {
    let tmp = tempfile::tempdir().unwrap();
    let views = tmp.path().join("views");
    write_boards(&views, 3, W, H);
    let (code, _, err) = uwsld(&["calibrate", s(&views), "--board", "7x5", "--square", "0.02"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no 7x5 board"), "{err}");
    assert!(
        err.contains("9x6"),
        "the grid actually seen is named: {err}"
    );
}

#[test]
fn mixed_image_sizes_are_refused_and_listed() {
    let tmp = tempfile::tempdir().unwrap();
    let views = tmp.path().join("views");
    write_boards(&views, 3, W, H);
    image::GrayImage::new(320, 240)
        .save(views.join("small.png"))
        .unwrap();
    let (code, _, err) = uwsld(&["calibrate", s(&views), "--board", "9x6", "--square", "0.02"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("640x480") && err.contains("320x240") && err.contains("small.png"),
        "{err}"
    );
}

#[test]
fn board_flag_needs_square_and_board_json_is_read() {
    let tmp = tempfile::tempdir().unwrap();
    let views = tmp.path().join("views");
    write_boards(&views, 3, W, H);
    let (code, _, err) = uwsld(&["calibrate", s(&views), "--board", "9x6"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--square"), "{err}");
    let (code, _, err) = uwsld(&["calibrate", s(&views)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("board.json"), "{err}");
    std::fs::write(views.join("board.json"), r#"{"cols": 9, "rows": "six"}"#).unwrap();
    let (code, _, err) = uwsld(&["calibrate", s(&views)]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("board.json"), "{err}");
}

#[test]
fn calibrates_from_the_image_topic_of_a_log() {
    use uwsld::log::{Header, ImageMsg, LogWriter, Message, MessageKind, WriterOptions};
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("boards.mcap");
    let mut w = LogWriter::create(&log, WriterOptions::default()).unwrap();
    let topic = w
        .add_topic("/camera/image_raw", MessageKind::Image)
        .unwrap();
    // Each pose twice in a row, as a slow camera would record it; --every 2 keeps one of each.
    for (i, (rot, t)) in varied_poses(6, 9, 6, 0.02).iter().enumerate() {
        let img = render_board(W, H, &TRUTH, 9, 6, 0.02, rot, t);
        for k in 0..2 {
            let stamp = 1_000_000_000 + (2 * i + k) as i64 * 100_000_000;
            let msg = Message::Image(ImageMsg {
                header: Header {
                    stamp_ns: stamp,
                    frame_id: "camera".into(),
                },
                height: H,
                width: W,
                encoding: "mono8".into(),
                is_bigendian: false,
                step: W,
                data: img.as_raw().clone(),
            });
            w.write(topic, stamp, &msg).unwrap();
        }
    }
    w.finish().unwrap();
    let out = tmp.path().join("calib.json");
    let (code, stdout, err) = uwsld(&[
        "calibrate",
        s(&log),
        "--every",
        "2",
        "--board",
        "9x6",
        "--square",
        "0.02",
        "--out",
        s(&out),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["views_total"], 6, "{err}");
    assert_eq!(report["views_used"], 6, "{err}");
    let k = uwsld::calib::CalibrationFile::load(&out).unwrap().camera.k;
    assert!((k[0] - TRUTH.fx).abs() / TRUTH.fx < 0.002, "fx {}", k[0]);

    // Without --every, a long log is thinned to at most `max_views` frames.
    let opts = uwsld::calib::views::LogViewOptions {
        max_views: 6,
        ..Default::default()
    };
    let set = uwsld::calib::views::load_views(&log, &opts).unwrap();
    assert_eq!((set.every, set.views.len()), (2, 6));
}

#[test]
fn a_bad_port_file_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let views = tmp.path().join("views");
    write_boards(&views, 3, W, H);
    std::fs::write(
        views.join("port.json"),
        r#"{"normal": [0, 0, 1], "d0_m": 0.0005, "glass_thickness_m": 0.005, "n_glass": 0.5, "n_water": 1.333}"#,
    )
    .unwrap();
    let (code, _, err) = uwsld(&["calibrate", s(&views), "--board", "9x6", "--square", "0.02"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("port.json") && err.contains("n_glass"),
        "{err}"
    );
}

/// The paper's figure (5 mm JGS-2 quartz, n 1.458: d0 = 0.545 mm) comes out for a lens of
/// about 92° field in air (docs/REFRACTION.md); the field must be given.
#[test]
fn calibrate_port_reproduces_the_papers_d0() {
    let (code, stdout, err) = uwsld(&[
        "calibrate",
        "port",
        "--glass-thickness",
        "0.005",
        "--n-glass",
        "1.458",
        "--half-fov-deg",
        "46.26",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let d0_mm = v["d0_m"].as_f64().unwrap() * 1e3;
    eprintln!("d0 = {d0_mm:.4} mm");
    assert!((d0_mm - 0.545).abs() < 0.001, "d0 {d0_mm} mm");
    let (code, _, err) = uwsld(&["calibrate", "port", "--glass-thickness", "0.005"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--half-fov-deg"), "{err}");
    let (code, _, err) = uwsld(&[
        "calibrate",
        "port",
        "--n-glass",
        "0.9",
        "--half-fov-deg",
        "30",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("n_glass"), "{err}");
}

/// The committed tiny scenario's calibration folder (one fixed laser angle, six laser views),
/// copied so a test can change it.
fn tiny_calib_copy(dir: &Path) -> std::path::PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/tiny/calib");
    let dst = dir.join("calib");
    std::fs::create_dir_all(&dst).unwrap();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, dst.join(p.file_name().unwrap())).unwrap();
    }
    dst
}

fn write_angles(dir: &Path, rows: &[(&str, &str)]) {
    let mut text = String::from("file,angle_rad\n");
    for (f, a) in rows {
        text.push_str(&format!("{f},{a}\n"));
    }
    std::fs::write(dir.join("angles.csv"), text).unwrap();
}

fn calibrate_dir(dir: &Path) -> (i32, String, String, std::path::PathBuf) {
    let out = dir.join("out.json");
    let (code, stdout, err) = uwsld(&["calibrate", s(dir), "--out", s(&out), "--json"]);
    (code, stdout, err, out)
}

#[test]
fn angles_csv_faults_name_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tiny_calib_copy(tmp.path());
    let all: Vec<String> = (0..6).map(|k| format!("laser_{k:02}.png")).collect();
    // A laser view without a row.
    let rows: Vec<(&str, &str)> = all[..5].iter().map(|f| (f.as_str(), "0.0")).collect();
    write_angles(&dir, &rows);
    let (code, _, err, out) = calibrate_dir(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("angles.csv") && err.contains("laser_05.png"),
        "{err}"
    );
    assert!(!out.exists());
    // An unparsable angle on the third line, then a NaN on the fourth.
    for (bad, line) in [("zero", "line 3"), ("NaN", "line 4")] {
        let mut rows: Vec<(&str, &str)> = all.iter().map(|f| (f.as_str(), "0.0")).collect();
        if bad == "zero" {
            rows[1].1 = bad;
        } else {
            rows[2].1 = bad;
        }
        write_angles(&dir, &rows);
        let (code, _, err, _) = calibrate_dir(&dir);
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains("angles.csv") && err.contains(line),
            "{bad}: {err}"
        );
    }
    // A wrong header.
    std::fs::write(dir.join("angles.csv"), "name,angle\nlaser_00.png,0\n").unwrap();
    let (code, _, err, _) = calibrate_dir(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("angles.csv") && err.contains("line 1"),
        "{err}"
    );
}

#[test]
fn a_rotating_laser_needs_two_planes_and_readings_that_match_the_views() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tiny_calib_copy(tmp.path());
    // Every view at its own reading: no reading has two boards, so no plane at all.
    let names: Vec<String> = (0..6).map(|k| format!("laser_{k:02}.png")).collect();
    let angles = ["0.0", "0.1", "0.2", "0.3", "0.4", "0.5"];
    let rows: Vec<(&str, &str)> = names.iter().map(String::as_str).zip(angles).collect();
    write_angles(&dir, &rows);
    let (code, _, err, out) = calibrate_dir(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("6 servo readings")
            && err.contains("at least 2")
            && err.contains("laser_03.png"),
        "{err}"
    );
    assert!(!out.exists());
    // Two readings 5.7° apart over views of one fixed sheet: the planes do not turn.
    let angles = ["0.0", "0.0", "0.0", "0.1", "0.1", "0.1"];
    let rows: Vec<(&str, &str)> = names.iter().map(String::as_str).zip(angles).collect();
    write_angles(&dir, &rows);
    let (code, _, err, _) = calibrate_dir(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("do not match the views"), "{err}");
}

#[test]
fn stripe_free_laser_views_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tiny_calib_copy(tmp.path());
    // laser_02 loses its stripe: the laser-on image is its laser-off twin.
    std::fs::copy(dir.join("laser_02_board.png"), dir.join("laser_02.png")).unwrap();
    let (code, stdout, err, _) = calibrate_dir(&dir);
    assert_eq!(code, 0, "{err}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let warnings = report["warnings"].to_string();
    assert!(
        warnings.contains("laser_02.png") && warnings.contains("no stripe"),
        "{warnings}"
    );
    // All of them stripe-free: an error naming each.
    for k in 0..6 {
        std::fs::copy(
            dir.join(format!("laser_{k:02}_board.png")),
            dir.join(format!("laser_{k:02}.png")),
        )
        .unwrap();
    }
    let (code, _, err, _) = calibrate_dir(&dir);
    assert_eq!(code, 2, "{err}");
    for k in 0..6 {
        assert!(err.contains(&format!("laser_{k:02}.png")), "{err}");
    }
}
