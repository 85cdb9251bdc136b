//! Reconstructs a log and writes `report.html` beside the other outputs, for a look in a
//! browser or `scripts/check-report-html.sh`:
//!
//!     cargo run --example report_html -- LOG CALIB OUT_DIR [--speed M_S] [--demo-surface]
//!
//! `--demo-surface` adds a made-up unrolled height map with two defects and a pipe profile with
//! seabed states (the assess stage does not produce them yet), labelled as such in the warnings,
//! so the page's plots can be checked before that stage exists.
#[path = "../tests/support/trajectory_csv.rs"]
mod trajectory_csv;

use std::path::PathBuf;
use uwsld::pipeline::{reconstruct, ReconstructConfig};
use uwsld::report::{DefectOutline, HeightMap, HtmlInput, ProfileSeries, Supplied};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let positional: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let [log, calib, out, ..] = positional[..] else {
        return Err("usage: report_html LOG CALIB OUT_DIR [--speed M_S] [--demo-surface]".into());
    };
    let speed = args
        .iter()
        .position(|a| a == "--speed")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse::<f64>())
        .transpose()?;
    let demo = args.iter().any(|a| a == "--demo-surface");
    let cfg = ReconstructConfig {
        calib: Some(PathBuf::from(calib)),
        out_dir: PathBuf::from(out),
        speed_m_s: speed,
        ..ReconstructConfig::default()
    };
    let mut outcome = reconstruct(log.as_ref(), &cfg, &mut |_| {})?;
    let trajectory = trajectory_csv::read_trajectory_csv(&outcome.trajectory_path);
    let (map, outlines, profile) = demo_surface();
    let mut input = HtmlInput::new(&outcome.report, &trajectory);
    let report_with_note;
    if demo {
        let mut r = outcome.report.clone();
        r.warnings
            .push("DEMO: the height map and the pipe profile on this page are made up".into());
        report_with_note = r;
        input = HtmlInput {
            report: &report_with_note,
            height_map: Supplied::Data(&map),
            defect_outlines: &outlines,
            profile: Supplied::Data(&profile),
            ..input
        };
    }
    let path = PathBuf::from(out).join("report.html");
    uwsld::report::write_html(&path, &input)?;
    outcome.report_path = path;
    println!("{}", outcome.report_path.display());
    Ok(())
}

/// A 600 mm pipe of 200 mm OD with a 3 mm dent and a 2 mm growth on a 0.1 mm ripple, and a free
/// span in the profile.
fn demo_surface() -> (HeightMap, Vec<DefectOutline>, ProfileSeries) {
    let axial_mm: Vec<f64> = (0..600).map(|i| i as f64 + 0.5).collect();
    let clock_deg: Vec<f64> = (0..180).map(|j| 2.0 * j as f64 + 1.0).collect();
    let mut deviation_mm = Vec::with_capacity(axial_mm.len() * clock_deg.len());
    for &c in &clock_deg {
        for &a in &axial_mm {
            let ripple = 0.1 * (a / 9.0).sin() * (c.to_radians() * 3.0).cos();
            let dent = if (200.0..230.0).contains(&a) && (80.0..110.0).contains(&c) {
                -3.0
            } else {
                0.0
            };
            let growth = if (400.0..420.0).contains(&a) && (300.0..330.0).contains(&c) {
                2.0
            } else {
                0.0
            };
            let hidden = c > 200.0 && c < 250.0 && a > 100.0;
            deviation_mm.push(if hidden {
                f32::NAN
            } else {
                (ripple + dent + growth) as f32
            });
        }
    }
    let outlines = vec![
        DefectOutline {
            id: "D1".into(),
            kind: "depression".into(),
            axial_mm: [200.0, 230.0],
            clock_deg: [80.0, 110.0],
        },
        DefectOutline {
            id: "A1".into(),
            kind: "attachment".into(),
            axial_mm: [400.0, 420.0],
            clock_deg: [300.0, 330.0],
        },
    ];
    let xs: Vec<f64> = (0..=600).step_by(5).map(|a| a as f64).collect();
    let seabed: Vec<f64> = xs
        .iter()
        .map(|&a| {
            if (300.0..450.0).contains(&a) {
                -40.0
            } else {
                20.0
            }
        })
        .collect();
    let profile = ProfileSeries {
        pipe_top_mm: xs.iter().map(|_| 200.0).collect(),
        pipe_bottom_mm: xs.iter().map(|_| 0.0).collect(),
        seabed_mm: seabed,
        axial_mm: xs,
        states: vec![
            (0.0, 300.0, "buried".into()),
            (300.0, 450.0, "suspended".into()),
            (450.0, 600.0, "buried".into()),
        ],
    };
    (
        HeightMap {
            axial_mm,
            clock_deg,
            deviation_mm,
        },
        outlines,
        profile,
    )
}
