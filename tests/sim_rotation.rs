//! The simulator's rotating laser and block scenes (issue 5): servo readings against the true
//! sheet angle, the stripe against the analytic sheet–block intersection, exact ray–block
//! hits, the multi-angle calibration session (angles.csv, laser_session.mcap), the geometry of
//! the block scenarios and determinism.
use nalgebra::{Isometry3, Point3, Vector3};
use std::path::Path;
use uwsld::log::msg::Message;
use uwsld::log::LogReader;
use uwsld::sim::block::{BlockSpec, TierSpec};
use uwsld::sim::board::CalibTruth;
use uwsld::sim::render::{LaserSheet, Renderer};
use uwsld::sim::{plan, simulate, SimOptions, Truth};

fn small(scenario: &str, seed: u64, w: u32, h: u32, fps: f64) -> SimOptions {
    SimOptions {
        width: Some(w),
        height: Some(h),
        fps: Some(fps),
        ..SimOptions::named(scenario, seed)
    }
}

/// Where the sheet at angle φ meets the horizontal line {y = y0, z = z0} of the sim world, for
/// the camera at `cam_world`: the sim x of the stripe there.
fn stripe_x(
    cfg: &uwsld::sim::ScenarioConfig,
    cam_world: &Isometry3<f64>,
    phi: f64,
    y0: f64,
    z0: f64,
) -> f64 {
    let sheet = LaserSheet::from_config(cfg, phi);
    let e = cam_world * sheet.emitter;
    let n = cam_world.rotation * sheet.normal;
    e.x - (n.y * (y0 - e.y) + n.z * (z0 - e.z)) / n.x
}

fn table9_block(yaw: f64) -> BlockSpec {
    let tier = |u0: f64, u1: f64, top: f64| TierSpec {
        u: [u0, u1],
        v: [-0.03, 0.03],
        top_m: top,
    };
    BlockSpec {
        origin: [0.05, -0.02],
        yaw_rad: yaw,
        tiers: vec![
            tier(0.0, 0.2, 0.025),
            tier(0.0375, 0.1625, 0.05),
            tier(0.075, 0.125, 0.075),
        ],
    }
}

#[test]
fn rays_meet_the_block_where_the_analytic_faces_are() {
    for yaw in [0.0, 0.3f64] {
        let b = table9_block(yaw);
        // Straight down onto each tier's exposed top.
        for (u, v, top) in [(0.02, 0.0, 0.025), (0.05, 0.02, 0.05), (0.1, -0.01, 0.075)] {
            let p = b.to_sim(&Vector3::new(u, v, 0.4));
            let h = b.intersect(&p, &-Vector3::z(), 0.0, 10.0).unwrap();
            assert!(
                (h.t - (0.4 - top)).abs() < 1e-12,
                "t {} vs {}",
                h.t,
                0.4 - top
            );
            assert!(h.top && (h.normal - Vector3::z()).norm() < 1e-12);
            assert!((h.uv.0 - u).abs() < 1e-12 && (h.uv.1 - v).abs() < 1e-12);
        }
        // Oblique, onto tier 2's front face (u = 37.5 mm) from the front: enters at z = 40 mm.
        let target = b.to_sim(&Vector3::new(0.0375, 0.01, 0.04));
        let d_block = Vector3::new(1.0, 0.0, -0.5).normalize();
        let (s, c) = yaw.sin_cos();
        let d = Vector3::new(
            c * d_block.x - s * d_block.y,
            s * d_block.x + c * d_block.y,
            d_block.z,
        );
        let o = target - d * 0.3;
        let h = b.intersect(&o, &d, 0.0, 10.0).unwrap();
        assert!((h.t - 0.3).abs() < 1e-12, "t {}", h.t);
        assert!((h.point - target).norm() < 1e-12);
        assert!(!h.top && h.tier == 1);
        let n_expect = Vector3::new(-c, -s, 0.0);
        assert!((h.normal - n_expect).norm() < 1e-12, "{:?}", h.normal);
        // Beside the block: no hit; the floor is the scene's, not the block's.
        let beside = b.to_sim(&Vector3::new(0.1, 0.05, 0.4));
        assert!(b.intersect(&beside, &-Vector3::z(), 0.0, 10.0).is_none());
        // Shadow test and distances.
        assert!(b.blocks(
            &b.to_sim(&Vector3::new(-0.05, 0.0, 0.01)),
            &b.to_sim(&Vector3::new(0.25, 0.0, 0.01))
        ));
        assert!(!b.blocks(
            &b.to_sim(&Vector3::new(-0.05, 0.0, 0.09)),
            &b.to_sim(&Vector3::new(0.25, 0.0, 0.09))
        ));
        let above = b.to_sim(&Vector3::new(0.1, 0.0, 0.085));
        assert!((b.surface_distance(&above) - 0.01).abs() < 1e-12);
        let below_top = b.to_sim(&Vector3::new(0.01, 0.0, 0.024));
        assert!((b.surface_distance(&below_top) - 0.001).abs() < 1e-12);
        let off_side = b.to_sim(&Vector3::new(0.1, 0.033, 0.01));
        assert!((b.surface_distance(&off_side) - 0.003).abs() < 1e-12);
    }
}

#[test]
fn block_rotation_reaches_the_whole_block_inside_the_view() {
    let p = plan(&SimOptions::named("block-rotation", 1)).unwrap();
    let cfg = &p.cfg;
    let block = p.scene.block().unwrap().clone();
    let renderer_t = uwsld::sim::render::t_base_camera(cfg);
    let t_mid = 0.5 * (p.t_first + p.t_end);
    let cam_world = p.traj.pose(t_mid) * renderer_t;
    let [from, to] = p.servo.range();
    let centre = block.to_sim(&Vector3::new(0.1, 0.0, 0.0));
    // Block-frame u of the stripe on the floor along the centre line at both sweep ends.
    let u_at = |phi: f64, z: f64| {
        let x = stripe_x(cfg, &cam_world, phi, centre.y, z);
        block.to_block(&Point3::new(x, centre.y, z)).x
    };
    let (u_a, u_b) = (u_at(from, 0.0), u_at(to, 0.0));
    let (u_lo, u_hi) = (u_a.min(u_b), u_a.max(u_b));
    eprintln!("floor reach u {:.1} .. {:.1} mm", u_lo * 1e3, u_hi * 1e3);
    assert!(
        u_lo <= -0.010 && u_hi >= 0.210,
        "floor reach {u_lo} .. {u_hi}"
    );
    // Every floor point of the reach and every tier top's ends are in the image.
    let inv = cam_world.inverse();
    let cam = &p.cam;
    let inside = |pt: Point3<f64>| {
        cam.project(&(inv * pt)).is_some_and(|(u, v)| {
            (0.0..=cam.width as f64 - 1.0).contains(&u)
                && (0.0..=cam.height as f64 - 1.0).contains(&v)
        })
    };
    for u in [u_lo, u_hi] {
        assert!(
            inside(block.to_sim(&Vector3::new(u, 0.0, 0.0))),
            "floor at u {u}"
        );
    }
    for t in &block.tiers {
        for u in t.u {
            for v in t.v {
                assert!(
                    inside(block.to_sim(&Vector3::new(u, v, t.top_m))),
                    "tier top corner {u} {v}"
                );
            }
        }
    }
    // Profiles ≤ 0.5 mm apart on the floor (the farthest surface, where the stripe moves
    // fastest): the angle step of one frame anywhere on the sweep.
    let step = cfg.servo.sweep.as_ref().unwrap().rate_deg_s.to_radians() / cfg.camera.fps;
    let mut worst: f64 = 0.0;
    let n = 200;
    for k in 0..n {
        let phi = from + (to - from) * k as f64 / n as f64;
        worst = worst.max((u_at(phi + step, 0.0) - u_at(phi, 0.0)).abs());
    }
    eprintln!("largest profile spacing on the floor {:.3} mm", worst * 1e3);
    assert!(worst <= 0.5e-3, "profile spacing {worst}");
}

/// The visible surface point of the block where the sheet at φ crosses the block-frame line
/// v = `v` (the highest tier whose top the stripe lands on there), with its tier.
fn stripe_on_block(
    cfg: &uwsld::sim::ScenarioConfig,
    cam_world: &Isometry3<f64>,
    block: &BlockSpec,
    phi: f64,
    v: f64,
) -> Option<Point3<f64>> {
    let mut tiers: Vec<&TierSpec> = block.tiers.iter().collect();
    tiers.sort_by(|a, b| b.top_m.total_cmp(&a.top_m));
    for t in tiers {
        // The sheet meets the plane z = top in a line; walk along it to block-frame v.
        let p0 = block.to_sim(&Vector3::new(0.0, v, t.top_m));
        let sheet = LaserSheet::from_config(cfg, phi);
        let e = cam_world * sheet.emitter;
        let n = cam_world.rotation * sheet.normal;
        let eu = block.to_sim(&Vector3::new(1.0, v, t.top_m)) - p0;
        let s = n.dot(&(e - p0)) / n.dot(&eu);
        let p = p0 + eu * s;
        let b = block.to_block(&p);
        if (t.u[0]..=t.u[1]).contains(&b.x) && (t.v[0]..=t.v[1]).contains(&b.y) {
            return Some(p);
        }
    }
    None
}

#[test]
fn the_stripe_lies_where_the_sheet_at_the_exposure_meets_the_block() {
    let p = plan(&small("block-rotation", 2, 320, 240, 30.0)).unwrap();
    let cfg = &p.cfg;
    let block = p.scene.block().unwrap().clone();
    let r = Renderer::new(cfg, p.cam.clone(), &p.scene);
    let (w, h) = (p.cam.width as usize, p.cam.height as usize);
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for frac in [0.2, 0.45, 0.7] {
        let t = p.t_first + frac * (p.t_end - p.t_first);
        let phi = p.servo.angle(t);
        let pose = p.traj.pose(t);
        let cam_world = pose * r.t_base_cam();
        let img = r.render_radiance_at(&pose, phi, None);
        for v in [-0.02, -0.005, 0.01, 0.022] {
            let Some(pt) = stripe_on_block(cfg, &cam_world, &block, phi, v) else {
                continue;
            };
            let (u_px, v_px) = p.cam.project(&(cam_world.inverse() * pt)).unwrap();
            let col = u_px.round() as usize;
            // Brightest row near the prediction, refined by a parabola through its neighbours.
            let rows =
                (v_px.round() as i64 - 6).max(1) as usize..=(v_px.round() as usize + 6).min(h - 2);
            let at = |row: usize| img[row * w + col] as f64;
            let peak = rows.max_by(|&a, &b| at(a).total_cmp(&at(b))).unwrap();
            let (a, b, c) = (at(peak - 1), at(peak), at(peak + 1));
            let sub = peak as f64 + 0.5 * (a - c) / (a - 2.0 * b + c);
            // The column is not exactly at u_px: the stripe's slope in the image moves its row.
            let (u2, v2) = p
                .cam
                .project(
                    &(cam_world.inverse()
                        * stripe_on_block(cfg, &cam_world, &block, phi, v + 1e-4).unwrap()),
                )
                .unwrap();
            let slope = (v2 - v_px) / (u2 - u_px);
            let expect = v_px + slope * (col as f64 - u_px);
            eprintln!(
                "t {t:.2} s φ {:.3}° v {:+.0} mm: stripe row {sub:.3}, sheet ∩ block {expect:.3}",
                phi.to_degrees(),
                v * 1e3
            );
            worst = worst.max((sub - expect).abs());
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} stripe points on the block");
    assert!(
        worst < 0.25,
        "stripe off the sheet–block intersection by {worst} px"
    );
}

#[test]
fn servo_readings_are_the_lagged_sheet_angle_minus_the_zero_with_encoder_noise() {
    let p = plan(&small("block-translation-rotation", 4, 48, 36, 1.0)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.mcap");
    let truth = uwsld::sim::write_log(&p, &log, &mut |_, _| {}).unwrap();
    assert_eq!(truth.mode.as_deref(), Some("translation-rotation"));
    let servo = truth.servo.clone().unwrap();
    assert!((servo.zero_offset_rad - 1.3f64.to_radians()).abs() < 1e-15);
    let reader = LogReader::open(&log).unwrap();
    let mut residuals = Vec::new();
    let mut moving = 0;
    for item in reader.messages(&["/laser/joint_states"]) {
        let item = item.unwrap();
        let Message::JointState(js) = item.msg else {
            panic!("not a JointState");
        };
        assert_eq!(js.name, vec!["laser_servo".to_string()]);
        let t = (item.stamp_ns - truth.epoch_ns) as f64 * 1e-9;
        let reading = js.position[0];
        let steps = reading / servo.step_rad;
        assert!(
            (steps - steps.round()).abs() < 1e-6,
            "reading {reading} off the encoder grid"
        );
        let expect = servo.sweep.angle(t - servo.latency_s) - servo.zero_offset_rad;
        residuals.push(reading - expect);
        if servo.sweep.rate(t - servo.latency_s) != 0.0 {
            moving += 1;
        }
    }
    let n = residuals.len() as f64;
    assert!(n > 5000.0, "{n} readings");
    assert!(
        moving as f64 > 0.8 * n,
        "the servo moved in {moving} of {n} readings"
    );
    let mean = residuals.iter().sum::<f64>() / n;
    let sd = (residuals.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    // Gaussian noise plus uniform quantisation error.
    let expect_sd = (servo.noise_rad.powi(2) + servo.step_rad.powi(2) / 12.0).sqrt();
    eprintln!(
        "{n} readings: residual mean {:.5}°, σ {:.5}° (expected {:.5}°)",
        mean.to_degrees(),
        sd.to_degrees(),
        expect_sd.to_degrees()
    );
    assert!(
        mean.abs() < 3.0 * expect_sd / n.sqrt(),
        "mean residual {mean}"
    );
    assert!((sd / expect_sd - 1.0).abs() < 0.05, "σ {sd} vs {expect_sd}");
    // Without the latency the residuals of a moving servo grow by rate × latency.
    let rate = p.cfg.servo.sweep.as_ref().unwrap().rate_deg_s.to_radians();
    assert!(rate * servo.latency_s > 0.1 * expect_sd);
}

#[test]
fn block_truth_has_table9_dimensions_and_no_pipe() {
    let p = plan(&small("block-rotation", 1, 48, 36, 2.0)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let truth = uwsld::sim::write_log(&p, &dir.path().join("log.mcap"), &mut |_, _| {}).unwrap();
    assert!(truth.pipe.is_none());
    assert_eq!(truth.mode.as_deref(), Some("rotation"));
    let dims: Vec<(String, f64)> = truth
        .dimensions
        .iter()
        .map(|d| (d.name.clone(), d.truth_mm))
        .collect();
    let expect = [
        ("X1", 60.0),
        ("X2", 60.0),
        ("X3", 60.0),
        ("Y1", 200.0),
        ("Y2", 200.0),
        ("Y3", 50.0),
        ("Z1", 25.0),
        ("Z2", 25.0),
        ("Z3", 25.0),
    ];
    assert_eq!(dims.len(), expect.len());
    for ((name, mm), (en, em)) in dims.iter().zip(expect) {
        assert_eq!(name, en);
        assert!((mm - em).abs() < 1e-9, "{name} {mm} vs {em}");
    }
    // A stationary platform: every ground-truth pose is the same.
    let a = truth.base_pose_at(truth.first_camera_stamp_ns);
    let b = truth.base_pose_at(truth.first_camera_stamp_ns + (truth.duration_s * 0.9e9) as i64);
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
    // The whole sweep, once: the run lasts the pass.
    let sweep = &truth.servo.as_ref().unwrap().sweep;
    assert_eq!(sweep.passes, Some(1));
    assert!((truth.duration_s - (sweep.end_s().unwrap() + 0.2)).abs() < 1.0 / 2.0 + 1e-9);
    // Saved and loaded, the file keeps the new fields and no pipe.
    let path = dir.path().join("truth.json");
    truth.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(!text.contains("\"pipe\""));
    let loaded = Truth::load(&path).unwrap();
    assert!(loaded.pipe.is_none() && loaded.scene.pipe.is_none() && loaded.scene.block.is_some());
    assert_eq!(loaded.mode, truth.mode);
    assert_eq!(loaded.dimensions, truth.dimensions);
}

#[test]
fn every_block_scenario_plans_and_names_its_mode() {
    for (name, mode) in [
        ("block-rotation", "rotation"),
        ("block-translation", "translation"),
        ("block-translation-rotation", "translation-rotation"),
        (
            "block-translation-rotation-variable",
            "translation-rotation",
        ),
        ("pipeline-a-tr", "translation-rotation"),
    ] {
        assert!(uwsld::sim::scenario_names().contains(&name));
        let p = plan(&SimOptions::named(name, 1)).unwrap();
        assert_eq!(uwsld::sim::imaging_mode(&p), mode, "{name}");
        eprintln!("{name}: {} frames, {:.1} s", p.frames, p.t_end);
    }
    // The fixed sheet of block-translation reads inside the calibrated angles.
    let c = uwsld::sim::ScenarioConfig::block_translation();
    let lo = c
        .calib
        .laser_angles_deg
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let hi = c
        .calib
        .laser_angles_deg
        .iter()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(c.laser.servo_angle_deg > lo && c.laser.servo_angle_deg < hi);
    assert!(c.laser.servo_angle_deg - c.servo.zero_offset_deg != 0.0);
}

#[test]
fn the_block_calibration_session_shows_the_stripe_at_seven_angles() {
    let cfg = uwsld::sim::ScenarioConfig::block_rotation();
    let cam = uwsld::sim::camera_model(&cfg);
    let plan = uwsld::sim::board::plan_calibration(&cfg, &cam, 5).unwrap();
    let mut angles: Vec<f64> = plan.laser_views.iter().map(|l| l.sheet_angle_rad).collect();
    assert_eq!(angles.len(), 21);
    angles.dedup();
    assert_eq!(angles.len(), 7);
    let (from, to) = uwsld::sim::config::BLOCK_SWEEP_DEG;
    assert!(angles[0].to_degrees() < from && angles[6].to_degrees() > to);
    let board = uwsld::sim::board::BoardSpec::from_config(&cfg.calib);
    let [x0, x1, _, _] = board.squares_rect();
    for l in &plan.laser_views {
        let [a, b] = l.stripe_board_m;
        assert!(
            (a[0] - b[0]).hypot(a[1] - b[1]) >= 0.5 * (x1 - x0),
            "{}",
            l.name
        );
    }
}

#[test]
fn angles_csv_and_the_session_log_match_the_views() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lrc");
    let s = simulate(
        &small("laser-rotation-calib", 6, 320, 240, 30.0),
        &out,
        &mut |_, _| {},
    )
    .unwrap();
    assert_eq!(s.laser_views, 48);
    let calib = out.join("calib");
    let truth = CalibTruth::load(&calib.join("corners_truth.json")).unwrap();
    let cfg = uwsld::sim::ScenarioConfig::laser_rotation_calib();
    let zero = cfg.servo.zero_offset_deg.to_radians();
    let csv = std::fs::read_to_string(calib.join("angles.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("file,angle_rad"));
    let rows: Vec<(String, f64)> = lines
        .map(|l| {
            let (f, a) = l.split_once(',').unwrap();
            (f.to_string(), a.parse().unwrap())
        })
        .collect();
    assert_eq!(rows.len(), truth.laser_views.len());
    let step = std::f64::consts::TAU / 4096.0;
    for ((file, reading), v) in rows.iter().zip(&truth.laser_views) {
        assert_eq!(file, &v.name);
        assert!((reading - v.servo_reading_rad.unwrap()).abs() < 1e-15);
        // A 1 s mean of 50 readings: the encoder noise averages to 0.05°/√50 and the dither
        // of that noise keeps the quantisation unbiased to well under a step.
        let err = reading - (v.servo_angle_rad - zero);
        assert!(
            err.abs() < 0.25 * step,
            "{file}: reading off by {}°",
            err.to_degrees()
        );
        // (JSON numbers parse back to within an ulp.)
        let plane = LaserSheet::from_config(&cfg, v.servo_angle_rad).plane();
        assert!((0..4).all(|i| (v.laser_plane[i] - plane[i]).abs() < 1e-15));
    }
    // truth_calib's laser turns the sheet at a reading to the view's true plane.
    let tc = uwsld::calib::CalibrationFile::load(&out.join("truth_calib.json")).unwrap();
    let laser = tc.laser.unwrap();
    for v in &truth.laser_views {
        let p = laser.plane_at(v.servo_angle_rad - zero);
        let q = v.laser_plane;
        let s = if p[3] * q[3] < 0.0 { -1.0 } else { 1.0 };
        assert!(
            (0..4).all(|i| (p[i] - s * q[i]).abs() < 1e-12),
            "{p:?} vs {q:?}"
        );
    }

    let reader = LogReader::open(calib.join("laser_session.mcap")).unwrap();
    let mut images = Vec::new();
    let mut joints = Vec::new();
    for item in reader.messages(&[]) {
        let item = item.unwrap();
        match (&item.topic[..], item.msg) {
            ("/camera/image_raw", Message::Image(m)) => images.push((item.stamp_ns, m)),
            ("/laser/joint_states", Message::JointState(m)) => {
                joints.push((item.stamp_ns, m.position[0]))
            }
            (t, _) => panic!("unexpected topic {t}"),
        }
    }
    assert_eq!(images.len(), 2 * truth.laser_views.len());
    let epoch = uwsld::sim::sensors::EPOCH_NS;
    let offset = cfg.camera.time_offset_camera_imu_s;
    for (k, v) in truth.laser_views.iter().enumerate() {
        let (off, on) = (&images[2 * k], &images[2 * k + 1]);
        let t_off = 1.0 + 2.0 * k as f64;
        assert_eq!(off.0, epoch + ((t_off - offset) * 1e9).round() as i64);
        assert_eq!(on.0, epoch + ((t_off + 0.5 - offset) * 1e9).round() as i64);
        // The frames are the PNGs' pixels: laser-off = laser_NN_board.png, laser-on = laser_NN.png.
        let png = |name: &str| image::open(calib.join(name)).unwrap().to_luma8().into_raw();
        assert_eq!(off.1.data, png(&v.board_image), "{}", v.board_image);
        assert_eq!(on.1.data, png(&v.name), "{}", v.name);
        // The servo rests through the second around the two frames, at the csv reading.
        let around: Vec<f64> = joints
            .iter()
            .filter(|(s, _)| ((*s - epoch) as f64 * 1e-9 - (t_off + 0.25)).abs() <= 0.5 + 1e-9)
            .map(|j| j.1)
            .collect();
        assert_eq!(around.len(), 50);
        let mean = around.iter().sum::<f64>() / around.len() as f64;
        assert!((mean - v.servo_reading_rad.unwrap()).abs() < 1e-15);
        assert!(around
            .iter()
            .all(|a| (a - (v.servo_angle_rad - zero)).abs() < 5.0 * 0.05f64.to_radians() + step));
    }
    // JointState at 50 Hz throughout.
    let gaps: Vec<i64> = joints.windows(2).map(|w| w[1].0 - w[0].0).collect();
    assert!(
        gaps.iter().all(|&g| g == 20_000_000),
        "JointState not at 50 Hz"
    );
}

fn files_equal(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

#[test]
fn same_seed_same_bytes_for_the_rotating_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["block-rotation", "pipeline-a-tr"] {
        let opts = SimOptions {
            speed_m_s: (name == "pipeline-a-tr").then_some(0.05),
            ..small(name, 9, 40, 30, 3.0)
        };
        let p = plan(&opts).unwrap();
        let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
        let ta = uwsld::sim::write_log(&p, &a, &mut |_, _| {}).unwrap();
        let tb = uwsld::sim::write_log(&plan(&opts).unwrap(), &b, &mut |_, _| {}).unwrap();
        files_equal(&a, &b);
        assert_eq!(ta, tb);
        let other = plan(&SimOptions { seed: 10, ..opts }).unwrap();
        let c = dir.path().join("c.mcap");
        uwsld::sim::write_log(&other, &c, &mut |_, _| {}).unwrap();
        assert_ne!(
            std::fs::read(&a).unwrap(),
            std::fs::read(&c).unwrap(),
            "{name}: seeds 9 and 10 gave the same log"
        );
    }
}

/// `simulate --scenario tiny --seed 7` still writes `testdata/tiny` byte for byte: the rotating
/// laser's new noise streams and truth fields leave the fixed-laser scenarios alone.
#[test]
fn tiny_is_byte_identical_to_the_committed_testdata() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tiny");
    simulate(&SimOptions::named("tiny", 7), &out, &mut |_, _| {}).unwrap();
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/tiny");
    for f in ["log.mcap", "truth.json", "truth_calib.json"] {
        files_equal(&out.join(f), &committed.join(f));
    }
    let mut names: Vec<_> = std::fs::read_dir(committed.join("calib"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    let mut ours: Vec<_> = std::fs::read_dir(out.join("calib"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    ours.sort();
    assert_eq!(names, ours);
    for n in names {
        files_equal(
            &out.join("calib").join(&n),
            &committed.join("calib").join(&n),
        );
    }
}
