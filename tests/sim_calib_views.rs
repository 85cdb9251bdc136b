//! Calibration views from the simulator: files and formats, exact corner projections checked
//! against the back-traced port model, rendered intensities consistent with the truth (edge
//! positions to a hundredth of a pixel, square colours around every corner, the laser stripe),
//! determinism, and the committed tiny log unchanged.
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Vector3;
use uwsld::sim::board::{
    corner_truth, plan_calibration, BoardPose, BoardSpec, CalibTruth, ViewKind, ViewRenderer,
    ViewScene,
};
use uwsld::sim::optics::CameraModel;
use uwsld::sim::{camera_model, scenario_config, simulate, SimOptions};

fn opts(scenario: &str, w: Option<u32>, h: Option<u32>) -> SimOptions {
    SimOptions {
        scenario: scenario.into(),
        seed: 3,
        width: w,
        height: h,
        fps: None,
        speed_m_s: None,
    }
}

fn read_gray(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        img.color(),
        image::ColorType::L8,
        "{} is not 8-bit gray",
        path.display()
    );
    let g = img.into_luma8();
    (g.width(), g.height(), g.into_raw())
}

/// Where the water ray of pixel (u, v) meets the board plane, in board coordinates.
fn back_trace(cam: &CameraModel, pose: &BoardPose, u: f64, v: f64) -> Vector3<f64> {
    let ray = cam.pixel_ray(u, v).expect("pixel has a ray");
    let (r, t) = (pose.rotation(), pose.translation());
    let n = r.column(2).into_owned();
    let s = n.dot(&(t - ray.origin.coords)) / n.dot(&ray.dir);
    r.transpose() * (ray.origin.coords + ray.dir * s - t)
}

fn simulate_calib(dir: &Path, scenario: &str, w: Option<u32>, h: Option<u32>) -> PathBuf {
    let s = simulate(&opts(scenario, w, h), dir, &mut |_, _| {}).expect("simulate");
    s.calib_dir
}

#[test]
fn calibration_session_files_exist_and_parse() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cw");
    let s = simulate(
        &opts("checkerboard-water", Some(640), Some(480)),
        &out,
        &mut |_, _| {},
    )
    .unwrap();
    assert!(s.log_path.is_none() && s.truth_path.is_none());
    assert!(!out.join("log.mcap").exists() && !out.join("truth.json").exists());
    let calib = uwsld::calib::CalibrationFile::load(&s.calib_path).unwrap();
    let dir = s.calib_dir;

    let board: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("board.json")).unwrap()).unwrap();
    assert_eq!(board["cols"], 9);
    assert_eq!(board["rows"], 6);
    assert_eq!(board["square_m"], 0.01);
    let port: uwsld::calib::FlatPort =
        serde_json::from_str(&std::fs::read_to_string(dir.join("port.json")).unwrap()).unwrap();
    assert_eq!(Some(port), calib.camera.port, "port.json is the true port");

    let truth = CalibTruth::load(&dir.join("corners_truth.json")).unwrap();
    assert_eq!((truth.width, truth.height), (640, 480));
    assert_eq!(truth.views.len(), 20);
    assert_eq!(truth.laser_views.len(), 6);
    let count = |k: ViewKind| truth.views.iter().filter(|v| v.kind == k).count();
    assert_eq!(
        (
            count(ViewKind::Board),
            count(ViewKind::Partial),
            count(ViewKind::Empty)
        ),
        (17, 2, 1)
    );
    let all = 54;
    for v in &truth.views {
        let (w, h, _) = read_gray(&dir.join(&v.name));
        assert_eq!((w, h), (640, 480), "{}", v.name);
        match v.kind {
            ViewKind::Board => {
                assert_eq!(v.corners.len(), all);
                assert_eq!(v.corners_inside, all, "{}", v.name);
                assert!(v.pose.is_some());
            }
            ViewKind::Partial => {
                assert!(v.corners_inside > 0 && v.corners_inside < all, "{}", v.name);
            }
            ViewKind::Empty => assert!(v.pose.is_none() && v.corners.is_empty()),
        }
    }
    let tilts: Vec<f64> = truth.views.iter().filter_map(|v| v.tilt_deg).collect();
    let max_tilt = tilts.iter().cloned().fold(0.0, f64::max);
    assert!(max_tilt > 40.0 && max_tilt <= 50.0, "max tilt {max_tilt}");
    let plane = calib.laser.unwrap().plane;
    for l in &truth.laser_views {
        for name in [&l.name, &l.board_image] {
            assert_eq!(read_gray(&dir.join(name)).0, 640, "{name}");
        }
        assert_eq!(l.corners_inside, all, "{}", l.name);
        assert_eq!(l.laser_plane, plane, "{}: the true light plane", l.name);
    }
}

#[test]
fn corner_projections_back_trace_onto_their_object_points() {
    // Full pipeline-A resolution from the plan alone, and the written file at a smaller size.
    let cfg = scenario_config(&opts("checkerboard-water", None, None)).unwrap();
    let cam = camera_model(&cfg);
    let plan = plan_calibration(&cfg, &cam, 3).unwrap();
    let board = BoardSpec::from_config(&cfg.calib);
    let mut worst = 0.0f64;
    let mut checked = 0;
    let poses = plan
        .views
        .iter()
        .filter_map(|v| v.scene.pose)
        .chain(plan.laser_views.iter().filter_map(|l| l.laser_on.pose));
    for pose in poses {
        for c in corner_truth(&cam, &board, &pose) {
            let Some([u, v]) = c.pixel else { continue };
            let b = back_trace(&cam, &pose, u, v);
            let err = (b - Vector3::from(c.object)).norm();
            worst = worst.max(err);
            checked += 1;
        }
    }
    eprintln!("1280x960: {checked} corners, worst back-trace miss {worst:.2e} m");
    assert!(checked > 20 * 50);
    assert!(worst < 1e-9, "worst back-trace miss {worst:e} m");

    let tmp = tempfile::tempdir().unwrap();
    let dir = simulate_calib(tmp.path(), "checkerboard-water", Some(320), Some(240));
    let truth = CalibTruth::load(&dir.join("corners_truth.json")).unwrap();
    let cfg = scenario_config(&opts("checkerboard-water", Some(320), Some(240))).unwrap();
    let cam = camera_model(&cfg);
    for v in &truth.views {
        let Some(pose) = v.pose else { continue };
        for c in &v.corners {
            let [u, px_v] = c.pixel.unwrap();
            let err = (back_trace(&cam, &pose, u, px_v) - Vector3::from(c.object)).norm();
            assert!(
                err < 1e-9,
                "{} corner {},{}: {err:e} m",
                v.name,
                c.col,
                c.row
            );
            let inside = (0.0..=319.0).contains(&u) && (0.0..=239.0).contains(&px_v);
            assert_eq!(inside, c.inside);
        }
    }
}

/// Board y (or x) on the board line where its projection reaches image row (or column) `target`.
fn solve_on_line(
    cam: &CameraModel,
    pose: &BoardPose,
    point: impl Fn(f64) -> [f64; 3],
    range: (f64, f64),
    target: f64,
    image_axis: usize,
) -> Option<(f64, f64)> {
    let at = |s: f64| cam.project(&pose.to_camera(&point(s))).map(|(u, v)| [u, v]);
    let (mut lo, mut hi) = range;
    let (a, b) = (at(lo)?[image_axis] - target, at(hi)?[image_axis] - target);
    if a.signum() == b.signum() {
        return None;
    }
    let rising = b > a;
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        let f = at(mid)?[image_axis] - target;
        if (f > 0.0) == rising {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let p = at(0.5 * (lo + hi))?;
    Some((p[0], p[1]))
}

/// Sub-pixel placement of the square edges in a noise-free, unblurred render: in a pixel cut by
/// one straight edge, the share of the first colour is the edge's offset from the pixel's left
/// (top) side, which the exact forward projection predicts. A half-pixel convention slip would
/// show as 0.5.
fn edge_errors(r: &ViewRenderer, scene: &ViewScene) -> Vec<f64> {
    let cam = r.camera();
    let board = *r.board();
    let pose = scene.pose.unwrap();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let img = r.radiance(scene);
    let s = board.square_m;
    let mut errors = Vec::new();
    // image_axis 0: board lines x = k S crossed along image rows; 1: y = k S along columns.
    for image_axis in 0..2 {
        let (lines, span) = if image_axis == 0 {
            (board.cols, board.rows)
        } else {
            (board.rows, board.cols)
        };
        for k in 0..lines {
            for seg in -1..span as i32 {
                // Keep a quarter square away from the corners, where a second edge enters.
                let range = ((seg as f64 + 0.25) * s, (seg as f64 + 0.75) * s);
                let point = |q: f64| {
                    if image_axis == 0 {
                        [k as f64 * s, q, 0.0]
                    } else {
                        [q, k as f64 * s, 0.0]
                    }
                };
                let other = 1 - image_axis;
                let ends = [range.0, range.1].map(|q| {
                    let (u, v) = cam.project(&pose.to_camera(&point(q))).unwrap();
                    [u, v][other]
                });
                let (a, b) = (ends[0].min(ends[1]).ceil(), ends[0].max(ends[1]).floor());
                let mut line = a;
                while line <= b {
                    let cross = |t: f64| {
                        solve_on_line(cam, &pose, point, range, t, other)
                            .map(|(u, v)| [u, v][image_axis])
                    };
                    if let (Some(c), Some(c0), Some(c1)) =
                        (cross(line), cross(line - 0.5), cross(line + 0.5))
                    {
                        let x = c.round();
                        let pix = |d: f64| {
                            let (xx, yy) = if image_axis == 0 {
                                (x + d, line)
                            } else {
                                (line, x + d)
                            };
                            if xx < 0.0 || yy < 0.0 || xx >= w as f64 || yy >= h as f64 {
                                return None;
                            }
                            Some(img[yy as usize * w + xx as usize] as f64)
                        };
                        // The edge must enter and leave through this pixel's two long sides.
                        let within = |e: f64| (e - x).abs() < 0.5;
                        if within(c0) && within(c1) {
                            if let (Some(m), Some(l), Some(rr)) = (pix(0.0), pix(-3.0), pix(3.0)) {
                                let share = (m - rr) / (l - rr);
                                let predicted = c - (x - 0.5);
                                errors.push(share - predicted);
                            }
                        }
                    }
                    line += 1.0;
                }
            }
        }
    }
    errors
}

#[test]
fn square_edges_are_rendered_where_the_forward_model_puts_them() {
    let cfg = scenario_config(&opts("checkerboard-water", Some(640), Some(480))).unwrap();
    let cam = camera_model(&cfg);
    let plan = plan_calibration(&cfg, &cam, 3).unwrap();
    let r = ViewRenderer::new(&cfg, cam);
    let mut all = Vec::new();
    for v in plan
        .views
        .iter()
        .filter(|v| v.kind == ViewKind::Board)
        .take(4)
    {
        let mut scene = v.scene.clone();
        scene.blur_px = 0.0;
        let e = edge_errors(&r, &scene);
        assert!(e.len() > 100, "{}: only {} edge crossings", v.name, e.len());
        all.extend(e);
    }
    let rms = (all.iter().map(|e| e * e).sum::<f64>() / all.len() as f64).sqrt();
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let max = all.iter().map(|e| e.abs()).fold(0.0, f64::max);
    eprintln!(
        "{} edge crossings: mean {mean:.4} px, RMS {rms:.4} px, max {max:.4} px",
        all.len()
    );
    // 16×16 stratified subsamples: per-pixel coverage noise σ ≤ 0.5/16^1.5 ≈ 0.008.
    assert!(mean.abs() < 0.003, "edge bias {mean} px");
    assert!(rms < 0.012, "edge RMS {rms} px");
    assert!(max < 0.04, "worst edge {max} px");
}

#[test]
fn squares_around_every_corner_alternate_dark_and_bright() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = simulate_calib(tmp.path(), "checkerboard-water", Some(640), Some(480));
    let truth = CalibTruth::load(&dir.join("corners_truth.json")).unwrap();
    let cfg = scenario_config(&opts("checkerboard-water", Some(640), Some(480))).unwrap();
    let cam = camera_model(&cfg);
    let s = truth.board.square_m;
    let mut checked = 0;
    for v in truth.views.iter().filter(|v| v.kind != ViewKind::Empty) {
        let (w, h, img) = read_gray(&dir.join(&v.name));
        let pose = v.pose.unwrap();
        for c in v.corners.iter().filter(|c| c.inside) {
            // Square (i, j) spans x in [(i−1)S, iS]; the four around corner (col, row).
            let mut dark = Vec::new();
            let mut bright = Vec::new();
            for (i, j) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (si, sj) = (c.col + i, c.row + j);
                let centre = [(si as f64 - 0.5) * s, (sj as f64 - 0.5) * s, 0.0];
                let (u, pv) = cam.project(&pose.to_camera(&centre)).unwrap();
                let (x, y) = (u.round(), pv.round());
                if x < 0.0 || y < 0.0 || x >= w as f64 || y >= h as f64 {
                    continue;
                }
                // Mean of a 3×3 patch against the noise.
                let mut sum = 0.0;
                let mut n = 0.0;
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                        if xx >= 0 && yy >= 0 && xx < w as i64 && yy < h as i64 {
                            sum += img[yy as usize * w as usize + xx as usize] as f64;
                            n += 1.0;
                        }
                    }
                }
                if BoardSpec::square_is_black(si, sj) {
                    dark.push(sum / n);
                } else {
                    bright.push(sum / n);
                }
            }
            if dark.is_empty() || bright.is_empty() {
                continue;
            }
            let max_dark = dark.iter().cloned().fold(0.0, f64::max);
            let min_bright = bright.iter().cloned().fold(255.0, f64::min);
            assert!(
                min_bright > max_dark + 40.0,
                "{} corner ({},{}): dark {dark:?} bright {bright:?}",
                v.name,
                c.col,
                c.row
            );
            checked += 1;
        }
    }
    assert!(checked > 17 * 54, "{checked} corners checked");
}

#[test]
fn the_laser_stripe_lies_on_the_sheet() {
    let cfg = scenario_config(&opts("checkerboard-water", Some(640), Some(480))).unwrap();
    let cam = camera_model(&cfg);
    let plan = plan_calibration(&cfg, &cam, 3).unwrap();
    let r = ViewRenderer::new(&cfg, cam.clone());
    let board = *r.board();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut worst = 0.0f64;
    let mut n = 0;
    for l in &plan.laser_views {
        let mut on = l.laser_on.clone();
        on.blur_px = 0.0;
        let mut off = on.clone();
        off.laser = None;
        let (a, b) = (r.radiance(&on), r.radiance(&off));
        let stripe: Vec<f64> = a.iter().zip(&b).map(|(x, y)| (x - y) as f64).collect();
        let pose = on.pose.unwrap();
        let (sheet, _) = on.laser.unwrap();
        let [p0, p1] = l.stripe_board_m;
        // Stripe centre points along the board, each where the stripe is on one white square.
        for k in 1..40 {
            let f = k as f64 / 40.0;
            let q = [
                p0[0] + f * (p1[0] - p0[0]),
                p0[1] + f * (p1[1] - p0[1]),
                0.0,
            ];
            let pc = pose.to_camera(&q);
            assert!(
                (sheet.normal.dot(&(pc - sheet.emitter))).abs() < 1e-9,
                "stripe end points lie on the sheet"
            );
            let i = ((q[0] / board.square_m).floor() + 1.0) as u32;
            let j = ((q[1] / board.square_m).floor() + 1.0) as u32;
            let frac = |x: f64| (x / board.square_m).rem_euclid(1.0);
            if BoardSpec::square_is_black(i, j)
                || !(0.25..0.75).contains(&frac(q[0]))
                || !(0.25..0.75).contains(&frac(q[1]))
            {
                continue;
            }
            let (u, v) = cam.project(&pc).unwrap();
            // Stripe centroid down the pixel column nearest u, against the exact crossing of
            // the sheet with the board at that column.
            let col = u.round();
            let Some((_, v_exact)) = solve_on_line(
                &cam,
                &pose,
                |s: f64| {
                    let d = [p1[0] - p0[0], p1[1] - p0[1]];
                    [p0[0] + s * d[0], p0[1] + s * d[1], 0.0]
                },
                (f - 0.1, f + 0.1),
                col,
                0,
            ) else {
                continue;
            };
            let (lo, hi) = ((v - 8.0).max(0.0) as usize, ((v + 8.0) as usize).min(h - 1));
            let (mut sw, mut swv) = (0.0, 0.0);
            for y in lo..=hi {
                let val = stripe[y * w + col as usize].max(0.0);
                sw += val;
                swv += val * y as f64;
            }
            let err = swv / sw - v_exact;
            worst = worst.max(err.abs());
            n += 1;
        }
    }
    eprintln!("{n} stripe columns, worst centroid offset {worst:.4} px");
    assert!(n >= 20, "{n} stripe samples");
    assert!(worst < 0.05, "stripe centroid off by {worst} px");
}

#[test]
fn same_seed_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let a = simulate_calib(
        &tmp.path().join("a"),
        "checkerboard-water",
        Some(320),
        Some(240),
    );
    let b = simulate_calib(
        &tmp.path().join("b"),
        "checkerboard-water",
        Some(320),
        Some(240),
    );
    let mut names: Vec<_> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    // board.json, port.json, mounting.json, corners_truth.json; 20 views; 6 laser pairs.
    assert_eq!(names.len(), 4 + 20 + 12, "{names:?}");
    for n in &names {
        assert_eq!(
            std::fs::read(a.join(n)).unwrap(),
            std::fs::read(b.join(n)).unwrap(),
            "{n:?}"
        );
    }
    let mut o = opts("checkerboard-water", Some(320), Some(240));
    o.seed = 4;
    let c = simulate(&o, &tmp.path().join("c"), &mut |_, _| {})
        .unwrap()
        .calib_dir;
    assert_ne!(
        std::fs::read(a.join("view_00.png")).unwrap(),
        std::fs::read(c.join("view_00.png")).unwrap()
    );
}

#[test]
fn tiny_log_unchanged_and_its_views_usable() {
    let tmp = tempfile::tempdir().unwrap();
    let mut o = opts("tiny", None, None);
    o.seed = 7;
    let s = simulate(&o, tmp.path(), &mut |_, _| {}).unwrap();
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/tiny");
    for (mine, name) in [
        (s.log_path.unwrap(), "log.mcap"),
        (s.truth_path.unwrap(), "truth.json"),
        (s.calib_path, "truth_calib.json"),
    ] {
        assert!(
            std::fs::read(&mine).unwrap() == std::fs::read(committed.join(name)).unwrap(),
            "{name} differs from testdata/tiny"
        );
    }
    let truth = CalibTruth::load(&s.calib_dir.join("corners_truth.json")).unwrap();
    assert_eq!((truth.width, truth.height), (160, 120));
    let mut min_spacing = f64::INFINITY;
    let b = truth.board;
    for v in truth.views.iter().filter(|v| v.kind == ViewKind::Board) {
        assert_eq!(v.corners_inside, (b.cols * b.rows) as usize, "{}", v.name);
        let px = |c: u32, r: u32| v.corners[(r * b.cols + c) as usize].pixel.unwrap();
        for r in 0..b.rows {
            for c in 0..b.cols {
                let p = px(c, r);
                if c + 1 < b.cols {
                    let q = px(c + 1, r);
                    min_spacing = min_spacing.min((p[0] - q[0]).hypot(p[1] - q[1]));
                }
                if r + 1 < b.rows {
                    let q = px(c, r + 1);
                    min_spacing = min_spacing.min((p[0] - q[0]).hypot(p[1] - q[1]));
                }
            }
        }
    }
    eprintln!(
        "tiny: board {}x{}, closest corners {min_spacing:.1} px",
        b.cols, b.rows
    );
    assert!(min_spacing >= 8.0, "corners {min_spacing} px apart");
}

#[test]
#[ignore = "timing report: cargo test --test sim_calib_views -- --ignored --nocapture"]
fn render_time_per_view() {
    for (w, h) in [(1280, 960), (640, 480), (480, 360)] {
        let cfg = scenario_config(&opts("checkerboard-water", Some(w), Some(h))).unwrap();
        let cam = camera_model(&cfg);
        let t0 = Instant::now();
        let plan = plan_calibration(&cfg, &cam, 3).unwrap();
        let t1 = Instant::now();
        let r = ViewRenderer::new(&cfg, cam);
        let t2 = Instant::now();
        let n = 6;
        for v in plan.views.iter().take(n) {
            std::hint::black_box(r.render(&v.scene, v.noise_seed));
        }
        let t3 = Instant::now();
        eprintln!(
            "{w}x{h}: plan {:.3} s, corner rays {:.3} s, {:.3} s per view",
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t3 - t2).as_secs_f64() / n as f64
        );
    }
}
