//! The light plane at each servo reading by two methods, against the simulator's true sheet:
//! board poses from the estimated intrinsics with the exact flat-port camera (what
//! `uwsld calibrate` does), and the paper's cross-ratio method (Algorithm 3) with a single
//! viewpoint standing in for the port; then the joint sheet model `calibrate` writes.
//!
//! `cargo run --release --example laser_plane_methods [-- SEED [DIR]]`: simulates the
//! `laser-rotation-calib` session (seed 3 unless given) into DIR (a temporary folder unless
//! given), calibrates it, and prints a markdown table.
use std::path::PathBuf;
use uwsld::calib::laser::cross_ratio::{stripe_crossings, CrossRatioConfig, SingleViewpoint};
use uwsld::calib::laser::{fit_plane, view_stripe, EstimatedCamera, LaserPlaneConfig};
use uwsld::calib::run::{calibrate, CalibrateConfig, FlatPortRays};
use uwsld::calib::views::{load_views, LogViewOptions};
use uwsld::calib::{BoardSpec, CalibrationFile, DetectConfig, Pinhole, RayModel};
use uwsld::camera::CameraModel;
use uwsld::sim::{simulate, SimOptions};

fn errors(est: &[f64; 4], truth: &[f64; 4]) -> (f64, f64) {
    let e = uwsld::eval::calib::compare_laser(
        &uwsld::calib::LaserCalib {
            plane: *est,
            axis: None,
            angle_offset_rad: 0.0,
            calibrated_range_rad: None,
        },
        &uwsld::calib::LaserCalib {
            plane: *truth,
            axis: None,
            angle_offset_rad: 0.0,
            calibrated_range_rad: None,
        },
        &[0.0],
    );
    (e.worst_normal_deg, e.worst_offset_mm)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(3);
    let tmp = tempfile::tempdir()?;
    let dir = args
        .get(2)
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().to_path_buf());
    if !dir.join("calib").join("angles.csv").exists() {
        simulate(
            &SimOptions::named("laser-rotation-calib", seed),
            &dir,
            &mut |_, _| {},
        )?;
    }
    let folder = dir.join("calib");
    let truth = CalibrationFile::load(&dir.join("truth_calib.json"))?;
    let true_laser = truth.laser.ok_or("truth_calib.json has no laser")?;
    let outcome = calibrate(&folder, &CalibrateConfig::default(), &mut |_| {})?;
    let camera = &outcome.calibration.camera;
    let model = CameraModel::from_calib(camera);
    let rays: Box<dyn RayModel> = match &camera.port {
        Some(p) => Box::new(FlatPortRays { port: p.clone() }),
        None => Box::new(Pinhole),
    };
    let cam = EstimatedCamera {
        model: &model,
        k: camera.k,
        dist: camera.dist,
        rays: rays.as_ref(),
    };
    let set = load_views(&folder, &LogViewOptions::default())?;
    let spec = outcome.report.board;
    let spec = BoardSpec {
        cols: spec.cols,
        rows: spec.rows,
        square_m: spec.square_m,
    };
    let svp = SingleViewpoint::of(&model, camera.width, camera.height)
        .ok_or("no single viewpoint for this camera")?;
    let cfg = LaserPlaneConfig::default();
    let cr_cfg = CrossRatioConfig::default();
    // Views grouped by reading, as calibrate groups them.
    let mut views: Vec<_> = set
        .laser
        .iter()
        .filter_map(|v| v.reading_rad.map(|r| (r, v)))
        .collect();
    views.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut groups: Vec<Vec<(f64, &uwsld::calib::views::LaserView)>> = Vec::new();
    for (r, v) in views {
        match groups.last_mut() {
            Some(g) if r - g[g.len() - 1].0 <= cfg.same_reading_rad => g.push((r, v)),
            _ => groups.push(vec![(r, v)]),
        }
    }
    let estimated = outcome
        .calibration
        .laser
        .clone()
        .ok_or("calibrate wrote no laser")?;
    println!(
        "laser-rotation-calib seed {seed}: {} readings, sight point of the single viewpoint \
         [{:.2}, {:.2}, {:.2}] mm",
        groups.len(),
        svp.centre.x * 1e3,
        svp.centre.y * 1e3,
        svp.centre.z * 1e3
    );
    println!();
    println!("| reading (°) | views | board-pose plane: normal (°) / offset (mm) | cross-ratio plane: normal (°) / offset (mm) | crossings | joint model: normal (°) / offset (mm) |");
    println!("|---|---|---|---|---|---|");
    let mut worst = [0.0f64; 6];
    for g in &groups {
        let reading = g.iter().map(|(r, _)| r).sum::<f64>() / g.len() as f64;
        let mut board_points = Vec::new();
        let mut crossings = Vec::new();
        for (_, v) in g {
            let Ok(vs) = view_stripe(v, &cam, &spec, &DetectConfig::default(), &cfg) else {
                continue;
            };
            crossings.extend(stripe_crossings(&vs, &spec, &svp, &cr_cfg));
            board_points.extend(vs.points);
        }
        let true_plane = true_laser.plane_at(reading);
        let show = |p: Option<([f64; 4], f64)>, slot: usize, worst: &mut [f64; 6]| match p {
            Some((pl, _)) => {
                let (a, d) = errors(&pl, &true_plane);
                worst[slot] = worst[slot].max(a);
                worst[slot + 1] = worst[slot + 1].max(d);
                format!("{a:.4} / {d:.4}")
            }
            None => "—".to_string(),
        };
        let bp = show(fit_plane(&board_points, cfg.outlier_sigma), 0, &mut worst);
        let cr = show(fit_plane(&crossings, cfg.outlier_sigma), 2, &mut worst);
        let jm = show(Some((estimated.plane_at(reading), 0.0)), 4, &mut worst);
        println!(
            "| {:+.3} | {} | {bp} | {cr} | {} | {jm} |",
            reading.to_degrees(),
            g.len(),
            crossings.len()
        );
    }
    println!(
        "| worst | | {:.4} / {:.4} | {:.4} / {:.4} | | {:.4} / {:.4} |",
        worst[0], worst[1], worst[2], worst[3], worst[4], worst[5]
    );
    let e = uwsld::eval::calib::compare_laser(
        &estimated,
        &true_laser,
        &groups
            .iter()
            .map(|g| g.iter().map(|(r, _)| r).sum::<f64>() / g.len() as f64)
            .collect::<Vec<_>>(),
    );
    println!();
    println!(
        "axis direction {:.4}°, axis line {:.3} mm, sheet angle at a reading {:+.4}° from truth",
        e.axis_direction_deg.unwrap_or(f64::NAN),
        e.axis_line_mm.unwrap_or(f64::NAN),
        e.angle_offset_deg.unwrap_or(f64::NAN)
    );
    // The sheet's lean towards the axis both ways: fixed at 0 (what calibrate chose when the
    // sweep does not make it observable) and fitted.
    let readings: Vec<f64> = groups
        .iter()
        .map(|g| g.iter().map(|(r, _)| r).sum::<f64>() / g.len() as f64)
        .collect();
    println!();
    println!("| lean | worst normal (°) | worst offset (mm) | axis direction (°) | axis line (mm) | lean (°) ± sd |");
    println!("|---|---|---|---|---|---|");
    for cone in [false, true] {
        let mut cfg = CalibrateConfig::default();
        cfg.laser.cone = Some(cone);
        let o = calibrate(&folder, &cfg, &mut |_| {})?;
        let laser = o.calibration.laser.ok_or("calibrate wrote no laser")?;
        let rot = o
            .report
            .laser
            .and_then(|l| l.rotation)
            .ok_or("no rotation fit")?;
        let e = uwsld::eval::calib::compare_laser(&laser, &true_laser, &readings);
        println!(
            "| {} | {:.4} | {:.4} | {:.4} | {:.3} | {:+.3} ± {:.2} |",
            if cone { "fitted" } else { "fixed at 0" },
            e.worst_normal_deg,
            e.worst_offset_mm,
            e.axis_direction_deg.unwrap_or(f64::NAN),
            e.axis_line_mm.unwrap_or(f64::NAN),
            rot.sheet_lean_deg,
            rot.cone_sd_deg
        );
    }
    Ok(())
}
