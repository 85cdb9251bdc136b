//! Checkerboard detection on real photographs (`../shared/data/checkerboards`, see its README).
//! Every test prints a skip message and passes when the folder is absent.
use std::path::{Path, PathBuf};
use std::time::Instant;
use uwsld::calib::detect::detect_board_unrefined;
use uwsld::calib::{detect_board, BoardDetection, BoardSpec, DetectConfig, DetectOutcome};

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/checkerboards");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipping: {} not present", dir.display());
        None
    }
}

fn images(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg" || x == "png"))
        .collect();
    out.sort();
    out
}

fn spec(cols: usize, rows: usize) -> BoardSpec {
    BoardSpec {
        cols,
        rows,
        square_m: 0.025,
    }
}

fn corner(det: &BoardDetection, col: usize, row: usize) -> Option<[f64; 2]> {
    det.corners
        .iter()
        .find(|c| c.col == col && c.row == row)
        .map(|c| c.px)
}

/// Detect in every image of `dir`; returns (file name, outcome) and prints count and time.
fn run_folder(dir: &Path, spec: &BoardSpec) -> Vec<(String, DetectOutcome)> {
    let cfg = DetectConfig::default();
    let mut out = Vec::new();
    let mut total_s = 0.0;
    for path in images(dir) {
        let img = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .to_luma8();
        let start = Instant::now();
        let outcome = detect_board(&img, spec, &cfg);
        total_s += start.elapsed().as_secs_f64();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        out.push((name, outcome));
    }
    let found = out
        .iter()
        .filter(|(_, o)| matches!(o, DetectOutcome::Found(_)))
        .count();
    eprintln!(
        "{}: {}x{} board found in {found}/{} views, {:.1} ms per view",
        dir.display(),
        spec.cols,
        spec.rows,
        out.len(),
        1e3 * total_s / out.len().max(1) as f64
    );
    out
}

/// RMS distance of the corners from a homography fitted to them (a straight-line check that
/// needs no truth: what remains is lens distortion plus corner noise).
fn homography_rms(det: &BoardDetection) -> f64 {
    use nalgebra::{DMatrix, Matrix3, Vector3};
    let n = det.corners.len();
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for (k, c) in det.corners.iter().enumerate() {
        let (x, y) = (c.col as f64, c.row as f64);
        let (u, v) = (c.px[0], c.px[1]);
        let rows = [
            [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u],
            [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v],
        ];
        for (r, row) in rows.iter().enumerate() {
            for (j, val) in row.iter().enumerate() {
                a[(2 * k + r, j)] = *val;
            }
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t.expect("v_t");
    let h = vt.row(vt.nrows() - 1);
    let h = Matrix3::from_row_slice(h.clone_owned().as_slice());
    let sum: f64 = det
        .corners
        .iter()
        .map(|c| {
            let p = h * Vector3::new(c.col as f64, c.row as f64, 1.0);
            (p.x / p.z - c.px[0]).powi(2) + (p.y / p.z - c.px[1]).powi(2)
        })
        .sum();
    (sum / n as f64).sqrt()
}

#[test]
fn ximea_stereo_all_boards_found_complete_and_consistently_labelled() {
    let Some(root) = data_dir() else { return };
    let mut col_dirs_by_side = Vec::new();
    for side in ["left", "right"] {
        let results = run_folder(&root.join("ximea_stereo_barry").join(side), &spec(9, 6));
        assert_eq!(results.len(), 25, "{side}: expected 25 views");
        let mut col_dirs = Vec::new();
        let mut line_rms = Vec::new();
        let mut raw_line_rms = Vec::new();
        for (name, outcome) in &results {
            let DetectOutcome::Found(det) = outcome else {
                panic!("{side}/{name}: no board ({outcome:?})");
            };
            assert!(det.complete, "{side}/{name}: incomplete");
            assert_eq!(det.corners.len(), 54);
            // Every labelled cell is a real, convex, right-handed grid cell.
            for row in 0..5 {
                for col in 0..8 {
                    let o = corner(det, col, row).unwrap();
                    let a = corner(det, col + 1, row).unwrap();
                    let b = corner(det, col, row + 1).unwrap();
                    let (ea, eb) = ([a[0] - o[0], a[1] - o[1]], [b[0] - o[0], b[1] - o[1]]);
                    let cross = ea[0] * eb[1] - ea[1] * eb[0];
                    let (la, lb) = (ea[0].hypot(ea[1]), eb[0].hypot(eb[1]));
                    assert!(
                        cross > 0.5 * la * lb,
                        "{side}/{name}: cell ({col},{row}) not right-handed"
                    );
                    for len in [la, lb] {
                        assert!(
                            (len / det.cell_px - 1.0).abs() < 0.5,
                            "{side}/{name}: edge {len:.1} px vs cell {:.1} px",
                            det.cell_px
                        );
                    }
                }
            }
            // The ordering rule that makes views comparable: of the two right-handed labellings
            // of a 9x6 board (half a turn apart), the one whose (0,0) is nearer the image's
            // top-left pixel.
            let extremes = [(0, 0), (8, 0), (8, 5)].map(|(c, r)| corner(det, c, r).unwrap());
            assert!(
                extremes[0][0].hypot(extremes[0][1]) <= extremes[2][0].hypot(extremes[2][1]),
                "{side}/{name}: (8,5) nearer the top-left than (0,0)"
            );
            let o = extremes[0];
            let far = extremes[1];
            col_dirs.push((far[1] - o[1]).atan2(far[0] - o[0]).to_degrees().round());
            line_rms.push(homography_rms(det));
            let img = image::open(root.join("ximea_stereo_barry").join(side).join(name))
                .unwrap()
                .to_luma8();
            let raw = detect_board_unrefined(&img, &spec(9, 6), &DetectConfig::default()).unwrap();
            raw_line_rms.push(homography_rms(&BoardDetection {
                corners: raw,
                complete: true,
                cell_px: det.cell_px,
            }));
        }
        let mean_line: f64 = line_rms.iter().sum::<f64>() / line_rms.len() as f64;
        let mean_raw: f64 = raw_line_rms.iter().sum::<f64>() / raw_line_rms.len() as f64;
        eprintln!(
            "{side}: +col axis directions (deg) {col_dirs:?}; corner RMS about a fitted homography (lens distortion included): refined {mean_line:.3} px, raw finder {mean_raw:.3} px"
        );
        col_dirs_by_side.push(col_dirs);
    }
    // A stereo pair sees the same physical board: the two labellings must agree view by view.
    for (k, (l, r)) in col_dirs_by_side[0]
        .iter()
        .zip(&col_dirs_by_side[1])
        .enumerate()
    {
        let diff = (l - r + 180.0).rem_euclid(360.0) - 180.0;
        assert!(
            diff.abs() < 20.0,
            "view {k}: +col axis left {l} deg, right {r} deg"
        );
    }
}

#[test]
fn dreameer_7x7_boards_found_in_at_least_90_percent_of_views_that_show_one() {
    let Some(root) = data_dir() else { return };
    for set in ["dreameer_data2_7x7", "dreameer_data3_7x7"] {
        for side in ["left", "right"] {
            let results = run_folder(&root.join(set).join(side), &spec(7, 7));
            let mut with_board = 0;
            let mut found = 0;
            for (name, outcome) in &results {
                let is_found = matches!(outcome, DetectOutcome::Found(_));
                // The README: left01/right01 show no board.
                if set == "dreameer_data2_7x7" && name.ends_with("01.jpg") {
                    assert!(
                        !is_found,
                        "{set}/{side}/{name} has no board but one was found"
                    );
                    continue;
                }
                with_board += 1;
                if is_found {
                    found += 1;
                } else {
                    eprintln!("  {set}/{side}/{name}: {outcome:?}");
                }
            }
            assert!(
                found as f64 >= 0.9 * with_board as f64,
                "{set}/{side}: found {found}/{with_board}"
            );
        }
    }
}

#[test]
fn dreameer_8x5_counts() {
    let Some(root) = data_dir() else { return };
    for side in ["left", "right"] {
        let results = run_folder(&root.join("dreameer_data1_8x5").join(side), &spec(8, 5));
        for (name, outcome) in &results {
            if let DetectOutcome::NotFound { seen_grid } = outcome {
                eprintln!("  {side}/{name}: not found, seen {seen_grid:?}");
            }
        }
    }
}

#[test]
fn wrong_board_size_is_not_found_and_names_the_grid_seen() {
    let Some(root) = data_dir() else { return };
    let dir = root.join("ximea_stereo_barry/left");
    let cfg = DetectConfig::default();
    for name in ["left01.jpg", "left07.jpg"] {
        let img = image::open(dir.join(name)).unwrap().to_luma8();
        // (6x9 is the same board as 9x6, labelled along the other side, so it is not wrong.)
        for wrong in [spec(8, 6), spec(9, 7), spec(5, 10)] {
            let outcome = detect_board(&img, &wrong, &cfg);
            let DetectOutcome::NotFound { seen_grid } = outcome else {
                panic!(
                    "{name}: a {}x{} board reported on a 9x6 board",
                    wrong.cols, wrong.rows
                );
            };
            let expected = if wrong.cols >= wrong.rows {
                (9, 6)
            } else {
                (6, 9)
            };
            assert_eq!(
                seen_grid,
                Some(expected),
                "{name} asked {}x{}",
                wrong.cols,
                wrong.rows
            );
        }
    }
}
