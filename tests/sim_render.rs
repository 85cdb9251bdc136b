//! Rendering and scene geometry: the stripe lands where the forward model says, surfaces are
//! where `surface_distance` says, and a run is reproducible byte for byte.
use nalgebra::{Point3, Vector3};
use uwsld::log::{LogReader, Message};
use uwsld::sim::render::Renderer;
use uwsld::sim::scene::material;
use uwsld::sim::{plan, simulate, Plan, SimOptions, Truth};

fn opts(w: u32, h: u32) -> SimOptions {
    SimOptions {
        scenario: "tiny".into(),
        seed: 11,
        width: Some(w),
        height: Some(h),
        fps: None,
        speed_m_s: None,
    }
}

/// Base pose time at which the stripe crosses the pipe top at axial x.
fn time_for_stripe_at(p: &Plan, r: &Renderer, x: f64) -> f64 {
    let mut t = p.t_first;
    for _ in 0..20 {
        let cam = p.traj.pose(t) * r.t_base_cam();
        let e = cam * r.sheet().emitter;
        let n = cam.rotation * r.sheet().normal;
        let top = Point3::new(x, 0.0, p.spec.pipe.as_ref().unwrap().start[2] + 0.025);
        // Signed distance of the target to the sheet; move the vehicle to cancel it.
        let d = n.dot(&(top - e));
        t += d / (n.x * p.cfg.motion.speed_m_s);
    }
    t
}

/// Intensity-weighted centre of the stripe in one column (background removed linearly).
fn column_centroid(img: &[f32], w: usize, h: usize, col: usize) -> f64 {
    let column: Vec<f64> = (0..h).map(|y| img[y * w + col] as f64).collect();
    let peak = (0..h)
        .max_by(|&a, &b| column[a].total_cmp(&column[b]))
        .unwrap();
    let k = 4;
    let (lo, hi) = (peak - k, peak + k);
    let (b0, b1) = (column[lo], column[hi]);
    let (mut sw, mut swy) = (0.0, 0.0);
    for (y, c) in column.iter().enumerate().take(hi + 1).skip(lo) {
        let bg = b0 + (b1 - b0) * (y - lo) as f64 / (hi - lo) as f64;
        let v = (c - bg).max(0.0);
        sw += v;
        swy += v * y as f64;
    }
    swy / sw
}

#[test]
fn stripe_is_rendered_where_the_forward_model_projects_it() {
    let p = plan(&opts(320, 240)).unwrap();
    let r = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
    for x in [0.21, 0.25, 0.29] {
        let t = time_for_stripe_at(&p, &r, x);
        let pose = p.traj.pose(t);
        let cam = pose * r.t_base_cam();
        // The true stripe point on the pipe top: on the sheet, on the surface.
        let e = cam * r.sheet().emitter;
        let n = cam.rotation * r.sheet().normal;
        let z_top = p.spec.pipe.as_ref().unwrap().start[2] + 0.025;
        let xs = e.x - (n.y * (0.0 - e.y) + n.z * (z_top - e.z)) / n.x;
        let top = Point3::new(xs, 0.0, z_top);
        assert!(p.scene.surface_distance(top) < 1e-9);
        let (u, v) = p.cam.project(&(cam.inverse() * top)).unwrap();
        let img = r.render_radiance(&pose, None);
        let (w, h) = (p.cam.width as usize, p.cam.height as usize);
        let col = u.round() as usize;
        let found = column_centroid(&img, w, h, col);
        eprintln!("pipe top x {x}: error {:.3} px", found - v);
        assert!(
            (found - v).abs() < 0.3,
            "x {x}: stripe at row {found}, projected {v} (col {u})"
        );
        let peak = img
            .iter()
            .skip(col)
            .step_by(w)
            .fold(0.0f32, |a, &b| a.max(b));
        assert!((120.0..=255.0).contains(&peak), "stripe peak {peak} DN");
    }
}

#[test]
fn stripe_on_the_seabed_matches_too() {
    let p = plan(&opts(320, 240)).unwrap();
    let r = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
    let t = time_for_stripe_at(&p, &r, 0.25);
    let pose = p.traj.pose(t);
    let cam = pose * r.t_base_cam();
    let e = cam * r.sheet().emitter;
    let n = cam.rotation * r.sheet().normal;
    let img = r.render_radiance(&pose, None);
    let (w, h) = (p.cam.width as usize, p.cam.height as usize);
    // Seabed stripe points that project exactly onto chosen columns. The sand texture under
    // the stripe shifts each column's centroid a little (as it does in real images), so the
    // check is on the spread over many columns.
    let point_at = |y: f64| {
        let mut x = e.x;
        let mut z = 0.0;
        for _ in 0..50 {
            x = e.x - (n.y * (y - e.y) + n.z * (z - e.z)) / n.x;
            z = p.scene.seabed_height(x, y).0;
        }
        Point3::new(x, y, z)
    };
    let mut errors = Vec::new();
    let mut y = 0.09;
    for col in (10..80).step_by(5).chain((245..315).step_by(5)) {
        let col = col as f64;
        for _ in 0..30 {
            let (u0, _) = p.cam.project(&(cam.inverse() * point_at(y))).unwrap();
            let (u1, _) = p
                .cam
                .project(&(cam.inverse() * point_at(y + 1e-5)))
                .unwrap();
            y += (col - u0) * 1e-5 / (u1 - u0);
        }
        let pt = point_at(y);
        assert!(p.scene.surface_distance(pt) < 1e-6);
        let (u, v) = p.cam.project(&(cam.inverse() * pt)).unwrap();
        assert!((u - col).abs() < 1e-6);
        errors.push(column_centroid(&img, w, h, col as usize) - v);
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let median = abs[abs.len() / 2];
    eprintln!("seabed: mean {mean:.3} px, median |e| {median:.3} px");
    assert!(
        mean.abs() < 0.1 && median < 0.3,
        "seabed stripe errors {errors:?}"
    );
}

#[test]
fn surface_distance_is_zero_on_rendered_surface_points() {
    let p = plan(&opts(160, 120)).unwrap();
    let r = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
    let mut seen = [0usize; 6];
    // Over the dent, the attachment and a flange.
    for x in [0.08, 0.165, 0.42] {
        let t = time_for_stripe_at(&p, &r, x);
        let cam = p.traj.pose(t) * r.t_base_cam();
        for j in (0..120).step_by(3) {
            for i in (0..160).step_by(3) {
                let ray = p.cam.pixel_ray(i as f64, j as f64).unwrap();
                let o = cam * ray.origin;
                let d = cam.rotation * ray.dir;
                let hit = p
                    .scene
                    .intersect(&o, &d, 10.0)
                    .expect("the camera sees a surface");
                seen[hit.material as usize] += 1;
                let dist = p.scene.surface_distance(hit.point);
                assert!(
                    dist < 2e-6,
                    "material {} at {:?}: {dist}",
                    hit.material,
                    hit.point
                );
                if hit.material != material::SAND {
                    assert!(p.scene.pipe_surface_distance(hit.point) < 2e-6);
                }
            }
        }
    }
    for m in [
        material::SAND,
        material::SECTION,
        material::FLANGE,
        material::GROWTH,
    ] {
        assert!(seen[m as usize] > 0, "no samples on material {m}: {seen:?}");
    }
    // Exact on the cylinder parts, and the dent is as deep as the truth says.
    let z_axis = p.spec.pipe.as_ref().unwrap().start[2];
    let above = Point3::new(0.25, 0.0, z_axis + 0.025 + 0.01);
    assert!((p.scene.pipe_surface_distance(above) - 0.01).abs() < 1e-12);
    let beside = Point3::new(0.165, -0.06, z_axis);
    assert!((p.scene.pipe_surface_distance(beside) - 0.02).abs() < 1e-12);
    let dent_bottom = Point3::new(0.08, 0.0, z_axis + 0.025 - 0.003);
    assert!(p.scene.pipe_surface_distance(dent_bottom) < 1e-12);
    let d = Vector3::new(0.0, 0.0, -1.0);
    let hit = p
        .scene
        .intersect(&Point3::new(0.08, 0.0, 0.3), &d, 1.0)
        .unwrap();
    assert!((hit.point.z - (z_axis + 0.022)).abs() < 1e-9);
    let growth_top = p
        .scene
        .intersect(
            &Point3::new(
                0.42,
                -0.3 * 20f64.to_radians().sin(),
                z_axis + 0.3 * 20f64.to_radians().cos(),
            ),
            &Vector3::new(0.0, 20f64.to_radians().sin(), -20f64.to_radians().cos()),
            1.0,
        )
        .unwrap();
    let rho = (growth_top.point.y.powi(2) + (growth_top.point.z - z_axis).powi(2)).sqrt();
    assert!((rho - 0.029).abs() < 1e-9, "growth top radius {rho}");
}

#[test]
fn same_seed_same_bytes_and_a_readable_log() {
    let dir = tempfile::tempdir().unwrap();
    let mut o = opts(64, 48);
    o.fps = Some(2.0);
    o.speed_m_s = Some(0.05);
    let a = simulate(&o, &dir.path().join("a"), &mut |_, _| {}).unwrap();
    let b = simulate(&o, &dir.path().join("b"), &mut |_, _| {}).unwrap();
    let (a_log, a_truth) = (a.log_path.clone().unwrap(), a.truth_path.clone().unwrap());
    let (b_log, b_truth) = (b.log_path.clone().unwrap(), b.truth_path.clone().unwrap());
    for (x, y) in [
        (&a_log, &b_log),
        (&a_truth, &b_truth),
        (&a.calib_path, &b.calib_path),
    ] {
        assert_eq!(
            std::fs::read(x).unwrap(),
            std::fs::read(y).unwrap(),
            "{}",
            x.display()
        );
    }
    o.seed += 1;
    let c = simulate(&o, &dir.path().join("c"), &mut |_, _| {}).unwrap();
    assert_ne!(
        std::fs::read(&a_log).unwrap(),
        std::fs::read(c.log_path.unwrap()).unwrap()
    );

    let reader = LogReader::open(&a_log).unwrap();
    let names: Vec<&str> = reader.topics().iter().map(|t| t.topic.as_str()).collect();
    for t in [
        "/camera/image_raw",
        "/camera/camera_info",
        "/imu/data",
        "/dvl/data",
        "/laser/joint_states",
        "/ground_truth/pose",
    ] {
        assert!(names.contains(&t), "{t} missing from {names:?}");
    }
    let mut images = 0;
    let mut last = i64::MIN;
    for item in reader.messages(&[]) {
        let item = item.unwrap();
        assert_eq!(
            item.log_time_ns, item.stamp_ns,
            "log time is the header stamp"
        );
        assert!(item.log_time_ns >= last, "written in stamp order");
        last = item.log_time_ns;
        if let Message::Image(m) = &item.msg {
            images += 1;
            assert_eq!((m.width, m.height, m.encoding.as_str()), (64, 48, "mono8"));
        }
    }
    assert_eq!(images, a.frames);
    let truth = Truth::load(&a_truth).unwrap();
    assert_eq!(truth.pipe.as_ref().unwrap().length_mm, 500.0);
    assert_eq!(truth.pipe.as_ref().unwrap().segments.len(), 5);
    assert!(
        (truth
            .pipe
            .as_ref()
            .unwrap()
            .segments
            .iter()
            .map(|s| s.length_mm)
            .sum::<f64>()
            - 500.0)
            .abs()
            < 1e-9
    );
    // The reconstruction's world origin is the base at the first camera stamp.
    let w = truth.t_sim_world();
    let base0 = truth.base_pose_at(truth.first_camera_stamp_ns);
    assert!((w.translation.vector - base0.translation.vector).norm() < 1e-12);
    let calib = uwsld::calib::CalibrationFile::load(&a.calib_path).unwrap();
    assert_eq!(calib.camera.model, "flat-port");
    // From the truth alone: the stripe starts before the pipe and ends past it, at every height.
    let ext = calib.extrinsics.as_ref().unwrap();
    let t_bc = uwsld::calib::rigid_from_row_major(&ext.t_imu_camera).unwrap();
    let pl = calib.laser.as_ref().unwrap().plane;
    let stripe_x = |t_s: f64, z: f64| {
        let cam = truth.motion.trajectory.pose(t_s) * t_bc;
        let n = cam.rotation * Vector3::new(pl[0], pl[1], pl[2]);
        let e = cam * Point3::from(-pl[3] * Vector3::new(pl[0], pl[1], pl[2]));
        e.x - (n.y * (0.0 - e.y) + n.z * (z - e.z)) / n.x
    };
    let first =
        uwsld::sim::sensors::sim_time(truth.first_camera_stamp_ns) + ext.time_offset_camera_imu_s;
    let last = first + (truth.frames - 1) as f64 / 2.0;
    for z in [0.0, 0.04, 0.08] {
        assert!(stripe_x(first, z) < -0.01, "start {}", stripe_x(first, z));
        assert!(stripe_x(last, z) > 0.51, "end {}", stripe_x(last, z));
    }
    assert!(
        (0.36..=0.39).contains(&truth.camera_height_m),
        "{}",
        truth.camera_height_m
    );
}

#[test]
fn unknown_scenario_is_a_usage_error_listing_the_names() {
    let mut o = opts(64, 48);
    o.scenario = "nope".into();
    match plan(&o) {
        Err(uwsld::Error::Usage(m)) => {
            for n in uwsld::sim::scenario_names() {
                assert!(m.contains(n), "{m}");
            }
        }
        other => panic!("expected a usage error, got {:?}", other.err()),
    }
}
