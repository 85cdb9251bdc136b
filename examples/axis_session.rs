//! The rotating laser's calibration on a `laser-rotation-calib` session whose laser views are
//! set from the environment, judged against the simulator's truth: how the sweep, the
//! readings and the boards per reading decide whether the sheet's lean towards the servo axis
//! is observable (docs/LASER-CALIBRATION.md, "Making the lean observable").
//!
//! `ANGLES=-14,-13,-12,3,4,19,20,21 B=6 FHI=0.75 cargo run --release --example axis_session`
//! Variables: ANGLES (sheet angles, degrees) or LO, HI, N (N angles evenly over [LO, HI]); B
//! board poses per angle; FLO, FHI board fill; FILLS per-angle fills `lo:hi,lo:hi,...` (angles
//! beyond the list take FLO, FHI); TLO, THI board tilt (degrees); SEED; CONE =
//! free | fixed (default: decided by the lean's sd); WEIGHT = depth | none (the joint
//! refinement's weights, default none); DIR keeps the rendered session there and reuses it;
//! CAMERA = truth, or a list of the parts of the simulator's true camera (`f` fx and fy, `pp`
//! the principal point, `skew`, `dist`) that replace the estimated ones in the light-plane
//! stage (the intrinsics are still estimated and reported; the laser fit is then redone from
//! the same views with that camera), to see which intrinsic error the sheets inherit.
//! VIEWS, IFLO, IFHI, ITILT: the checkerboard views for the intrinsics (count, fill, tilt).
use uwsld::calib::run::{calibrate, CalibrateConfig};
use uwsld::sim::config::ScenarioConfig;

fn env(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(d)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = ScenarioConfig::laser_rotation_calib();
    let n = env("N", 7.0) as usize;
    let (lo, hi) = (env("LO", -5.3), env("HI", 19.1));
    cfg.calib.laser_angles_deg = match std::env::var("ANGLES") {
        Ok(list) => list.split(',').filter_map(|v| v.parse().ok()).collect(),
        Err(_) => uwsld::sim::config::spread_deg(lo, hi, n, 0.0),
    };
    cfg.calib.laser_views = env("B", 3.0) as usize;
    cfg.calib.laser_fill = [env("FLO", 0.15), env("FHI", 0.45)];
    if let Ok(list) = std::env::var("FILLS") {
        cfg.calib.laser_fill_by_angle = list
            .split(',')
            .filter_map(|f| {
                let (lo, hi) = f.split_once(':')?;
                Some([lo.parse().ok()?, hi.parse().ok()?])
            })
            .collect();
    }
    cfg.calib.laser_tilt_deg = [env("TLO", 10.0), env("THI", 40.0)];
    // The checkerboard views the intrinsics come from.
    cfg.calib.views = env("VIEWS", cfg.calib.views as f64) as usize;
    cfg.calib.fill = [
        env("IFLO", cfg.calib.fill[0]),
        env("IFHI", cfg.calib.fill[1]),
    ];
    cfg.calib.max_tilt_deg = env("ITILT", cfg.calib.max_tilt_deg);
    let seed = env("SEED", 3.0) as u64;
    let tmp = tempfile::tempdir()?;
    let dir = std::env::var("DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| tmp.path().join("calib"));
    let cam = uwsld::sim::camera_model(&cfg);
    let t0 = std::time::Instant::now();
    if !dir.join("angles.csv").exists() {
        uwsld::sim::board::write_calibration_set(&cfg, &cam, seed, &dir, &mut |_, _| {})?;
    }
    let truth = uwsld::sim::calibration_of(&cfg, &cam);
    eprintln!("rendered in {:.1} s", t0.elapsed().as_secs_f64());
    let mut cc = CalibrateConfig::default();
    cc.laser.cone = match std::env::var("CONE").as_deref() {
        Ok("free") => Some(true),
        Ok("fixed") => Some(false),
        _ => None,
    };
    cc.laser.weight_by_depth = std::env::var("WEIGHT").as_deref() == Ok("depth");
    let t1 = std::time::Instant::now();
    let out = calibrate(&dir, &cc, &mut |_| {})?;
    eprintln!("calibrated in {:.1} s", t1.elapsed().as_secs_f64());
    let est = &out.calibration.camera;
    let tc = &truth.camera;
    eprintln!(
        "estimated intrinsics vs truth: fx {:+.4} % fy {:+.4} % cx {:+.3} px cy {:+.3} px dist {:?}",
        (est.k[0] / tc.k[0] - 1.0) * 100.0,
        (est.k[1] / tc.k[1] - 1.0) * 100.0,
        est.k[2] - tc.k[2],
        est.k[3] - tc.k[3],
        est.dist
            .iter()
            .zip(&tc.dist)
            .map(|(a, b)| a - b)
            .collect::<Vec<_>>()
    );
    let refit;
    let fit = match std::env::var("CAMERA") {
        Ok(parts) => {
            let parts: Vec<&str> = if parts == "truth" {
                vec!["f", "pp", "skew", "dist"]
            } else {
                parts.split(',').collect()
            };
            let mut camera = est.clone();
            for part in &parts {
                match *part {
                    "f" => camera.k[..2].copy_from_slice(&tc.k[..2]),
                    "pp" => camera.k[2..4].copy_from_slice(&tc.k[2..4]),
                    "skew" => camera.k[4] = tc.k[4],
                    "dist" => camera.dist = tc.dist,
                    other => return Err(format!("CAMERA part {other}: f, pp, skew or dist").into()),
                }
            }
            camera.port = tc.port.clone();
            eprintln!("light plane refitted with the true {parts:?}");
            let set = uwsld::calib::views::load_views(&dir, &Default::default())?;
            let board: uwsld::calib::BoardSpec =
                serde_json::from_str(&std::fs::read_to_string(dir.join("board.json"))?)?;
            let port = camera.port.clone().ok_or("no port")?;
            let rays = uwsld::calib::run::FlatPortRays { port };
            let model = uwsld::camera::CameraModel::from_calib(&camera);
            let cam = uwsld::calib::laser::EstimatedCamera {
                model: &model,
                k: camera.k,
                dist: camera.dist,
                rays: &rays,
            };
            refit = uwsld::calib::laser::fit_laser_plane(
                &set.laser,
                &cam,
                &board,
                &cc.detect,
                &cc.laser,
                "angles.csv",
            )?;
            &refit
        }
        Err(_) => out.report.laser.as_ref().ok_or("no fit")?,
    };
    let laser = fit.laser.clone();
    let rot = fit.rotation.as_ref().ok_or("no rotation")?;
    let readings: Vec<f64> = rot.angles.iter().map(|a| a.reading_rad).collect();
    let e = uwsld::eval::calib::compare_laser(&laser, truth.laser.as_ref().unwrap(), &readings);
    let worst_depths = e
        .sheets
        .iter()
        .map(|s| s.offset_over_depths_mm)
        .fold(0.0, f64::max);
    let used = fit.views.iter().filter(|v| v.skipped.is_none()).count();
    println!(
        "angles {:?} B {} fill {:?} tilt {:?} seed {seed}: views {used}, planes {}, worst normal {:.4}° offset {:.4} mm (depths {:.4}), axis {:.4}°, line {:.3} mm, lean {:+.4}° ± {:.4}° free {}",
        cfg.calib.laser_angles_deg,
        cfg.calib.laser_views,
        cfg.calib.laser_fill,
        cfg.calib.laser_tilt_deg,
        rot.angles.iter().filter(|a| a.plane.is_some()).count(),
        e.worst_normal_deg,
        e.worst_offset_mm,
        worst_depths,
        e.axis_direction_deg.unwrap_or(f64::NAN),
        e.axis_line_mm.unwrap_or(f64::NAN),
        rot.sheet_lean_deg,
        rot.cone_sd_deg,
        rot.cone_free
    );
    let tl = truth.laser.as_ref().unwrap();
    for (a, se) in rot.angles.iter().zip(&e.sheets) {
        let own = a.plane.map(|pl| {
            let t = tl.plane_at(a.reading_rad);
            let n = nalgebra::Vector3::new(pl[0], pl[1], pl[2]);
            let m = nalgebra::Vector3::new(t[0], t[1], t[2]);
            uwsld::calib::laser::axis::direction_angle_deg(&n, &m)
        });
        eprintln!(
            "  reading {:+7.3}° views {} pts {} own-plane normal {:?} model normal {:.4}° off {:.4} mm rms {:.4}",
            a.reading_rad.to_degrees(),
            a.views.len(),
            a.points,
            own.map(|v| (v * 1e4).round() / 1e4),
            se.normal_deg,
            se.offset_mm,
            a.model_rms_mm
        );
    }
    // Normals only: the cone through the own planes' normals (centred scatter's smallest
    // eigenvector), jackknifed.
    let normals: Vec<nalgebra::Vector3<f64>> = rot
        .angles
        .iter()
        .filter_map(|a| a.plane)
        .map(|p| nalgebra::Vector3::new(p[0], p[1], p[2]))
        .collect();
    let cone = |ns: &[nalgebra::Vector3<f64>]| {
        let m = ns.iter().fold(nalgebra::Vector3::zeros(), |a, n| a + n) / ns.len() as f64;
        let mut c = nalgebra::Matrix3::zeros();
        for n in ns {
            c += (n - m) * (n - m).transpose();
        }
        let e = c.symmetric_eigen();
        let k = (0..3)
            .min_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]))
            .unwrap();
        let mut a: nalgebra::Vector3<f64> = e.eigenvectors.column(k).into_owned();
        if a.x < 0.0 {
            a = -a;
        }
        (a, m.dot(&a).asin().to_degrees())
    };
    let ta = nalgebra::Vector3::from(tl.axis.as_ref().unwrap().direction);
    let tn = tl.plane_at(0.0);
    eprintln!(
        "true lean {:+.4}°",
        nalgebra::Vector3::new(tn[0], tn[1], tn[2])
            .normalize()
            .dot(&ta.normalize())
            .asin()
            .to_degrees()
    );
    let (a, lean) = cone(&normals);
    let jack: Vec<f64> = (0..normals.len())
        .map(|i| {
            let rest: Vec<_> = normals
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, n)| *n)
                .collect();
            cone(&rest).1
        })
        .collect();
    let jm = jack.iter().sum::<f64>() / jack.len() as f64;
    let jsd = ((jack.len() as f64 - 1.0) / jack.len() as f64
        * jack.iter().map(|j| (j - jm).powi(2)).sum::<f64>())
    .sqrt();
    eprintln!(
        "normals-only cone: axis {:.4}° from truth, lean {:+.4}° ± {:.4}° (jackknife)",
        uwsld::calib::laser::axis::direction_angle_deg(&a, &ta),
        lean,
        jsd
    );
    for (a, se) in rot.angles.iter().zip(&e.sheets) {
        if let Some(pl) = a.plane {
            let one = |p: [f64; 4]| uwsld::calib::LaserCalib {
                plane: p,
                axis: None,
                angle_offset_rad: 0.0,
                calibrated_range_rad: None,
            };
            let oe = uwsld::eval::calib::compare_laser(
                &one(pl),
                &one(tl.plane_at(a.reading_rad)),
                &[0.0],
            );
            eprintln!(
                "  reading {:+7.3}° own plane offset {:.4} mm (model {:.4})",
                a.reading_rad.to_degrees(),
                oe.worst_offset_mm,
                se.offset_mm
            );
        }
    }
    let [rlo, rhi] = laser.calibrated_range_rad.unwrap_or([0.0, 0.0]);
    let between: Vec<f64> = (0..=16)
        .map(|i| rlo + (rhi - rlo) * i as f64 / 16.0)
        .collect();
    let eb = uwsld::eval::calib::compare_laser(&laser, tl, &between);
    eprintln!(
        "between the calibration readings (17 over the range): worst normal {:.4}° offset {:.4} mm",
        eb.worst_normal_deg, eb.worst_offset_mm
    );
    for w in &out.report.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}
