//! Calibration in water on the simulator's `checkerboard-water` views, judged against the
//! simulator's exact corner projections and its true camera (`truth_calib.json`), which the
//! calibration never reads.
use std::path::Path;
use uwsld::calib::run::{calibrate, CalibrateConfig};
use uwsld::calib::{detect_board, CalibrationFile, DetectConfig, DetectOutcome};
use uwsld::sim::board::{CalibTruth, ViewKind};
use uwsld::sim::{simulate, SimOptions};

fn simulate_views(dir: &Path) {
    let opts = SimOptions::named("checkerboard-water", 3);
    simulate(&opts, dir, &mut |_, _| {}).expect("simulate checkerboard-water");
}

#[test]
fn water_views_give_corners_and_intrinsics_within_the_targets() {
    let tmp = tempfile::tempdir().unwrap();
    simulate_views(tmp.path());
    let views = tmp.path().join("calib");
    let truth = CalibTruth::load(&views.join("corners_truth.json")).unwrap();
    let true_calib = CalibrationFile::load(&tmp.path().join("truth_calib.json")).unwrap();

    // Corners against the exact projections. The detector labels a 9x6 board up to a half
    // turn (it cannot tell the board's ends apart, as OpenCV cannot), so each view is compared
    // under whichever of the two labellings fits.
    let spec = uwsld::calib::BoardSpec {
        cols: truth.board.cols as usize,
        rows: truth.board.rows as usize,
        square_m: truth.board.square_m,
    };
    let (mut sum_sq, mut n, mut whole, mut whole_found) = (0.0, 0usize, 0, 0);
    for v in &truth.views {
        let img = image::open(views.join(&v.name)).unwrap().to_luma8();
        let outcome = detect_board(&img, &spec, &DetectConfig::default());
        if v.kind == ViewKind::Board {
            whole += 1;
        }
        let DetectOutcome::Found(d) = outcome else {
            eprintln!("{}: {:?}, no board found", v.name, v.kind);
            continue;
        };
        assert_ne!(
            v.kind,
            ViewKind::Empty,
            "{}: a board found in empty water",
            v.name
        );
        if v.kind == ViewKind::Board {
            whole_found += 1;
        }
        let err_sq = |flip: bool| -> (f64, usize) {
            let mut s = 0.0;
            let mut k = 0;
            for c in &d.corners {
                let (col, row) = if flip {
                    (spec.cols - 1 - c.col, spec.rows - 1 - c.row)
                } else {
                    (c.col, c.row)
                };
                let t = v
                    .corners
                    .iter()
                    .find(|t| t.col as usize == col && t.row as usize == row)
                    .and_then(|t| t.pixel);
                if let Some(p) = t {
                    s += (c.px[0] - p[0]).powi(2) + (c.px[1] - p[1]).powi(2);
                    k += 1;
                }
            }
            (s, k)
        };
        let (a, b) = (err_sq(false), err_sq(true));
        let (s, k) = if a.0 / a.1.max(1) as f64 <= b.0 / b.1.max(1) as f64 {
            a
        } else {
            b
        };
        eprintln!(
            "{}: {:?}, {} corners, RMS {:.4} px against the exact projections",
            v.name,
            v.kind,
            k,
            (s / k.max(1) as f64).sqrt()
        );
        sum_sq += s;
        n += k;
    }
    let corner_rms = (sum_sq / n as f64).sqrt();
    eprintln!(
        "corner RMS over {n} corners: {corner_rms:.4} px; whole boards found {whole_found}/{whole}"
    );
    assert_eq!(
        whole_found, whole,
        "a board is found in every view that shows it whole"
    );
    assert!(corner_rms <= 0.05, "corner RMS {corner_rms:.4} px");

    // Intrinsics behind the flat port (port.json in the folder) against the truth.
    let outcome = calibrate(&views, &CalibrateConfig::default(), &mut |_| {}).unwrap();
    let r = &outcome.report;
    eprintln!(
        "{}: {} of {} views used, RMS {:.4} px, reliable {}",
        r.model, r.views_used, r.views_total, r.rms_px, r.reliable
    );
    for w in &r.warnings {
        eprintln!("  warning: {w}");
    }
    assert_eq!(r.model, "flat-port");
    assert!(r.reliable);
    let errors = uwsld::eval::calib::compare(&outcome.calibration, &true_calib);
    eprintln!("{errors:?}");
    for (name, pct) in [
        ("fx", errors.fx_pct),
        ("fy", errors.fy_pct),
        ("cx", errors.cx_pct),
        ("cy", errors.cy_pct),
    ] {
        assert!(pct.abs() <= 0.2, "{name} off by {pct:.4} %");
    }
    // The light plane from the stripe views, reported (its targets belong to the
    // rotating-laser issue) and held to what the reconstruction needs.
    let angle = errors.plane_normal_deg.expect("a light plane");
    let offset = errors.plane_offset_mm.expect("a light plane");
    eprintln!("light plane: normal {angle:.4}°, offset {offset:.4} mm from truth");
    assert!(
        angle <= 0.1 && offset <= 0.2,
        "light plane {angle}° / {offset} mm"
    );
}
