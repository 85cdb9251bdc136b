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
