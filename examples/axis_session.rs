//! The rotating laser's calibration on a `laser-rotation-calib` session whose laser views are
//! set from the environment, judged against the simulator's truth: how the sweep, the
//! readings and the boards per reading decide whether the sheet's lean towards the servo axis
//! is observable, and which measurement the sheets' errors come from (docs/LASER-CALIBRATION.md,
//! "Making the lean observable" and "Session 8").
//!
//! `ANGLES=-14,-13,-12,3,4,19,20,21 B=6 FHI=0.75 cargo run --release --example axis_session`
//! Variables (unset ones keep the scenario's own session): ANGLES (sheet angles, degrees) or
//! LO, HI, N (N angles evenly over [LO, HI]; either drops the scenario's per-angle fills); B
//! board poses per angle; FLO, FHI board fill; FILLS per-angle fills `lo:hi,lo:hi,...` (angles
//! beyond the list take FLO, FHI); TLO, THI board tilt (degrees); SEED; CONE =
//! free | fixed (default: decided by the lean's sd); WEIGHT = depth | none (the joint
//! refinement's weights, default none); EDGE = none or the reach in px of the square-edge
//! test on stripe centres (`LaserPlaneConfig::square_edge_reach_px`); DIR keeps the rendered session there and reuses it;
//! CAMERA = truth, or a list of the parts of the simulator's true camera (`f` fx and fy, `pp`
//! the principal point, `skew`, `dist`) that replace the estimated ones in the light-plane
//! stage (the intrinsics are still estimated and reported; the laser fit is then redone from
//! the same views with that camera), to see which intrinsic error the sheets inherit.
//! VIEWS, IFLO, IFHI, ITILT: the checkerboard views for the intrinsics (count, fill, tilt).
//! POSES = truth puts each view's stripe on the board plane of the simulator's true board pose
//! (corners_truth.json) instead of the estimated one; STRIPE = exact then moves every stripe
//! point along its board onto the true sheet's line there (no stripe-centre error left), to
//! see which measurement the sheets' errors come from.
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
    // Unset variables keep the scenario's own session.
    let set = |k: &str| std::env::var(k).is_ok();
    if let Ok(list) = std::env::var("ANGLES") {
        cfg.calib.laser_angles_deg = list.split(',').filter_map(|v| v.parse().ok()).collect();
        cfg.calib.laser_fill_by_angle.clear();
    } else if set("N") || set("LO") || set("HI") {
        let n = env("N", 7.0) as usize;
        let (lo, hi) = (env("LO", -5.3), env("HI", 19.1));
        cfg.calib.laser_angles_deg = uwsld::sim::config::spread_deg(lo, hi, n, 0.0);
        cfg.calib.laser_fill_by_angle.clear();
    }
    cfg.calib.laser_views = env("B", cfg.calib.laser_views as f64) as usize;
    cfg.calib.laser_fill = [
        env("FLO", cfg.calib.laser_fill[0]),
        env("FHI", cfg.calib.laser_fill[1]),
    ];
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
    match std::env::var("EDGE").as_deref() {
        Ok("none") => cc.laser.square_edge_reach_px = None,
        Ok(px) => cc.laser.square_edge_reach_px = Some(px.parse()?),
        Err(_) => {}
    }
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
    let poses_truth = std::env::var("POSES").as_deref() == Ok("truth");
    let stripe_exact = std::env::var("STRIPE").as_deref() == Ok("exact");
    let camera_parts = std::env::var("CAMERA").ok().or_else(|| {
        // The other refits keep the estimated camera.
        (poses_truth || stripe_exact).then(String::new)
    });
    let fit = match camera_parts {
        Some(parts) => {
            let parts: Vec<&str> = if parts == "truth" {
                vec!["f", "pp", "skew", "dist"]
            } else {
                parts.split(',').filter(|p| !p.is_empty()).collect()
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
            refit = if poses_truth || stripe_exact {
                let truth_set: uwsld::sim::board::CalibTruth = serde_json::from_str(
                    &std::fs::read_to_string(dir.join("corners_truth.json"))?,
                )?;
                let mut fits = Vec::new();
                let mut used = Vec::new();
                for (index, view) in set.laser.iter().enumerate() {
                    let name = view.stripe.name.clone();
                    let skip = |reason: String| uwsld::calib::laser::LaserViewFit {
                        name: name.clone(),
                        reading_rad: view.reading_rad,
                        points: 0,
                        board_rms_px: None,
                        skipped: Some(reason),
                        note: None,
                    };
                    let vs = match uwsld::calib::laser::view_stripe(
                        view, &cam, &board, &cc.detect, &cc.laser,
                    ) {
                        Ok(vs) => vs,
                        Err(e) => {
                            fits.push(skip(e));
                            continue;
                        }
                    };
                    let tv = truth_set
                        .laser_views
                        .iter()
                        .find(|t| t.name == name)
                        .ok_or("view not in corners_truth.json")?;
                    let (r, t) = if poses_truth {
                        (
                            nalgebra::Matrix3::from_row_slice(&tv.pose.r),
                            nalgebra::Vector3::from(tv.pose.t),
                        )
                    } else {
                        (vs.rotation, vs.translation)
                    };
                    let n = r * nalgebra::Vector3::z();
                    let board_plane = [n.x, n.y, n.z, -n.dot(&t)];
                    // The true sheet's line on this board plane: through a point on both,
                    // along the planes' cross product.
                    let sn = nalgebra::Vector3::new(
                        tv.laser_plane[0],
                        tv.laser_plane[1],
                        tv.laser_plane[2],
                    );
                    let dir_line = n.cross(&sn).normalize();
                    let a = nalgebra::Matrix3::from_rows(&[
                        n.transpose(),
                        sn.transpose(),
                        dir_line.transpose(),
                    ]);
                    let line_point = a
                        .lu()
                        .solve(&nalgebra::Vector3::new(
                            -board_plane[3],
                            -tv.laser_plane[3],
                            0.0,
                        ))
                        .ok_or("sheet parallel to board")?;
                    let points: Vec<nalgebra::Point3<f64>> = vs
                        .pixels
                        .iter()
                        .filter_map(|p| cam.model.back_project(p.x, p.y))
                        .filter_map(|ray| uwsld::camera::intersect_plane(&ray, &board_plane, 0.05))
                        .map(|p| {
                            if stripe_exact {
                                let along = (p.coords - line_point).dot(&dir_line);
                                nalgebra::Point3::from(line_point + dir_line * along)
                            } else {
                                p
                            }
                        })
                        .collect();
                    if std::env::var("DIAG").is_ok() && !points.is_empty() {
                        // Stripe points' offsets from the true sheet's line in the board
                        // plane (signed, across the line), and the stripe's image slope.
                        let across = n.cross(&dir_line);
                        let raw: Vec<nalgebra::Point3<f64>> = vs
                            .pixels
                            .iter()
                            .filter_map(|p| cam.model.back_project(p.x, p.y))
                            .filter_map(|ray| {
                                uwsld::camera::intersect_plane(&ray, &board_plane, 0.05)
                            })
                            .collect();
                        let d: Vec<f64> = raw
                            .iter()
                            .map(|p| (p.coords - line_point).dot(&across) * 1e3)
                            .collect();
                        // Offsets split by where the point lies on the board: on a white or a
                        // black square, at least 1.5 mm from every square edge, or nearer one.
                        let sq = board.square_m;
                        let mut groups = [(0.0f64, 0usize); 3];
                        for (p, di) in raw.iter().zip(&d) {
                            let b = r.transpose() * (p.coords - t);
                            let (fx, fy) = ((b.x + sq) / sq, (b.y + sq) / sq);
                            let edge = (fx - fx.round()).abs().min((fy - fy.round()).abs()) * sq;
                            let black = (fx.floor() as i64 + fy.floor() as i64) % 2 == 0;
                            let g = if edge < 1.5e-3 {
                                2
                            } else if black {
                                1
                            } else {
                                0
                            };
                            groups[g].0 += di;
                            groups[g].1 += 1;
                        }
                        let gm =
                            |g: (f64, usize)| if g.1 > 0 { g.0 / g.1 as f64 } else { f64::NAN };
                        eprintln!(
                            "diag-sq {name} white {:+.4} mm ({}) black {:+.4} mm ({}) near an edge {:+.4} mm ({})",
                            gm(groups[0]), groups[0].1, gm(groups[1]), groups[1].1, gm(groups[2]), groups[2].1
                        );
                        let m = d.iter().sum::<f64>() / d.len() as f64;
                        let sd = (d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / d.len() as f64)
                            .sqrt();
                        let z = raw.iter().map(|p| p.z).sum::<f64>() / raw.len() as f64;
                        let px = &vs.pixels;
                        let (u0, v0) = (px[0], px[px.len() - 1]);
                        let slope = (v0.y - u0.y) / (v0.x - u0.x);
                        let phase =
                            px.iter().map(|p| p.y - p.y.round()).sum::<f64>() / px.len() as f64;
                        // mm per px across the stripe at this depth (fx from the model's K).
                        let mm_px = z * 1e3 / camera.k[0];
                        eprintln!(
                            "diag {name} phi {:+6.2} z {:.3} m slope {slope:+.4} phase {phase:+.3} offset {m:+.4} mm ({:+.4} px-ish) sd {sd:.4} mm n {}",
                            tv.servo_angle_rad.to_degrees(),
                            z,
                            m / mm_px,
                            d.len()
                        );
                    }
                    if points.len() < cc.laser.min_points_per_view {
                        fits.push(skip(format!("only {} stripe points", points.len())));
                        continue;
                    }
                    fits.push(uwsld::calib::laser::LaserViewFit {
                        name: name.clone(),
                        reading_rad: view.reading_rad,
                        points: points.len(),
                        board_rms_px: Some(vs.board_rms_px),
                        skipped: None,
                        note: None,
                    });
                    used.push((index, points));
                }
                eprintln!(
                    "stripe points on the {} board poses{}",
                    if poses_truth { "true" } else { "estimated" },
                    if stripe_exact {
                        ", moved onto the true sheet"
                    } else {
                        ""
                    }
                );
                uwsld::calib::laser::fit_laser_plane_to_points(
                    &set.laser,
                    fits,
                    used,
                    &cc.laser,
                    "angles.csv",
                )?
            } else {
                uwsld::calib::laser::fit_laser_plane(
                    &set.laser,
                    &cam,
                    &board,
                    &cc.detect,
                    &cc.laser,
                    "angles.csv",
                )?
            };
            &refit
        }
        None => out.report.laser.as_ref().ok_or("no fit")?,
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
