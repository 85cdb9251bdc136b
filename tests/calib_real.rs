//! Calibration on real photographs no one here made (`../shared/data/checkerboards`, in air).
//! The reference figures come from a mainstream calibrator run on the same images (the data
//! set's README). Without the data the tests say they skipped.
use std::path::PathBuf;
use uwsld::calib::run::{calibrate, CalibrateConfig, CalibrateOutcome, PortSource};
use uwsld::calib::BoardSpec;

fn data(dir: &str) -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/checkerboards");
    let p = root.join(dir);
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!(
            "skipped: {} is not on this machine (the real checkerboard photographs)",
            p.display()
        );
        None
    }
}

fn run(dir: &std::path::Path, cols: usize, rows: usize) -> CalibrateOutcome {
    let cfg = CalibrateConfig {
        // The squares' size is not known; it scales only the poses, never the intrinsics.
        board: Some(BoardSpec {
            cols,
            rows,
            square_m: 0.025,
        }),
        port: PortSource::None,
        ..CalibrateConfig::default()
    };
    calibrate(dir, &cfg, &mut |_| {}).unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
}

fn summary(name: &str, o: &CalibrateOutcome) {
    let r = &o.report;
    eprintln!(
        "{name}: board in {} of {} views, {} used, RMS {:.4} px, fx {:.2} fy {:.2} cx {:.2} cy {:.2}, reliable {}, \
         outliers {}",
        r.views_found,
        r.views_total,
        r.views_used,
        r.rms_px,
        r.k[0],
        r.k[1],
        r.k[2],
        r.k[3],
        r.reliable,
        r.outliers_dropped
    );
    for w in &r.warnings {
        eprintln!("  warning: {w}");
    }
}

#[test]
fn ximea_stereo_left_and_right_match_a_mainstream_calibrator() {
    let Some(root) = data("ximea_stereo_barry") else {
        return;
    };
    // Reference RMS: 0.153 px (left), 0.265 px (right); targets 0.16 and 0.28.
    for (side, limit) in [("left", 0.16), ("right", 0.28)] {
        let o = run(&root.join(side), 9, 6);
        summary(side, &o);
        assert_eq!(o.report.views_total, 25);
        assert_eq!(o.report.views_used, 25, "{side}: every board is found");
        assert!(o.report.reliable, "{side}: {:?}", o.report.warnings);
        assert!(
            o.report.rms_px <= limit,
            "{side}: RMS {} > {limit}",
            o.report.rms_px
        );
    }
}

/// The folder's name and README say 8x5 inner corners, but its board has 8x6 squares: 7x5 inner
/// corners (counted by eye on right09 and found so by the detector in every view). Asked for
/// 8x5, calibrate must say what it saw; asked for 7x5 it must flag the set as degenerate.
#[test]
fn dreameer_data1_is_flagged_degenerate() {
    let Some(root) = data("dreameer_data1_8x5") else {
        return;
    };
    let cfg = CalibrateConfig {
        board: Some(BoardSpec {
            cols: 8,
            rows: 5,
            square_m: 0.025,
        }),
        port: PortSource::None,
        ..CalibrateConfig::default()
    };
    let err = calibrate(&root.join("left"), &cfg, &mut |_| {})
        .err()
        .expect("no 8x5 board on these images")
        .to_string();
    eprintln!("8x5: {err}");
    assert!(err.contains("no 8x5 board") && err.contains("7x5"), "{err}");
    for side in ["left", "right"] {
        let o = run(&root.join(side), 7, 5);
        summary(side, &o);
        assert!(
            !o.report.reliable,
            "{side}: almost one pose repeated cannot constrain the intrinsics"
        );
        assert!(o.report.warnings.iter().any(|w| w.contains("UNRELIABLE")));
    }
}

#[test]
fn dreameer_symmetric_boards_are_found_in_nine_views_of_ten() {
    for set in ["dreameer_data2_7x7", "dreameer_data3_7x7"] {
        let Some(root) = data(set) else {
            return;
        };
        for side in ["left", "right"] {
            let o = run(&root.join(side), 7, 7);
            summary(&format!("{set}/{side}"), &o);
            // View 01 of each side shows no board (the data set's README).
            let with_board = o.report.views_total - 1;
            // Counted as found only when the solve kept the view: a wrongly labelled grid is
            // found by nobody's standard, even if the detector returned it.
            let found = o.report.views_used;
            assert!(
                found as f64 >= 0.9 * with_board as f64,
                "{set}/{side}: board found in {found} of {with_board} views"
            );
            assert_eq!(
                o.report.views_found, found,
                "{set}/{side}: a detection the solve dropped"
            );
        }
    }
}
