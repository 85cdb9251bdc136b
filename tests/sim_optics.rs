//! The simulator's camera physics: Snell's law at both port faces, the analytic flat-port
//! geometry, and the Brown–Conrady inverse.
use nalgebra::{Point3, Vector3};
use uwsld::sim::optics::{refract, BrownConrady, FlatPort};
use uwsld::sim::{camera_model, scenario_config, SimOptions};

fn port(normal: Vector3<f64>) -> FlatPort {
    FlatPort {
        normal: normal.normalize(),
        d0: 0.545e-3,
        thickness: 5e-3,
        n_glass: 1.458,
        n_water: 1.333,
    }
}

fn sin_to_normal(v: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    v.normalize().cross(n).norm()
}

#[test]
fn snell_holds_at_both_faces_and_rays_stay_coplanar() {
    for normal in [Vector3::z(), Vector3::new(0.03, -0.02, 1.0)] {
        let p = port(normal);
        let n = p.normal;
        for &(x, y) in &[
            (0.0, 0.0),
            (0.1, 0.0),
            (-0.3, 0.2),
            (0.4, -0.35),
            (0.05, 0.45),
        ] {
            let a = Vector3::new(x, y, 1.0).normalize();
            let t = p.trace(&a).expect("ray through the port");
            let (sa, sg, sw) = (
                sin_to_normal(&t.air_dir, &n),
                sin_to_normal(&t.glass_dir, &n),
                sin_to_normal(&t.water_dir, &n),
            );
            assert!((1.0 * sa - p.n_glass * sg).abs() < 1e-12, "air→glass");
            assert!(
                (p.n_glass * sg - p.n_water * sw).abs() < 1e-12,
                "glass→water"
            );
            // Incident ray, normal and refracted rays lie in one plane.
            let plane = a.cross(&n);
            if plane.norm() > 1e-9 {
                assert!(plane.dot(&t.glass_dir).abs() < 1e-12);
                assert!(plane.dot(&t.water_dir).abs() < 1e-12);
            }
            // Both crossing points lie on their faces.
            assert!((t.inner_point.coords.dot(&n) - p.d0).abs() < 1e-15);
            assert!((t.outer_point.coords.dot(&n) - p.d0 - p.thickness).abs() < 1e-15);
        }
    }
}

#[test]
fn untilted_port_bends_as_the_analytic_formula_says() {
    let p = port(Vector3::z());
    for deg in [0.0f64, 5.0, 12.0, 20.0, 28.0] {
        let th_a = deg.to_radians();
        let a = Vector3::new(th_a.sin(), 0.0, th_a.cos());
        let t = p.trace(&a).unwrap();
        let th_g = (th_a.sin() / p.n_glass).asin();
        let th_w = (th_a.sin() / p.n_water).asin();
        // Lateral offsets at each face: d0·tanθa, then + t·tanθg.
        let r_in = p.d0 * th_a.tan();
        let r_out = r_in + p.thickness * th_g.tan();
        assert!((t.inner_point.x - r_in).abs() < 1e-15);
        assert!((t.outer_point.x - r_out).abs() < 1e-15);
        assert!((t.water_dir.x.atan2(t.water_dir.z) - th_w).abs() < 1e-12);
        // A point 0.3 m beyond the port: the forward solve finds the same air ray.
        let z = 0.3;
        let pw = t.outer_point + t.water_dir * ((z - t.outer_point.z) / t.water_dir.z);
        let back = p.air_direction_to(&pw).unwrap();
        assert!((back - a).norm() < 1e-10, "{deg}°: {back:?} vs {a:?}");
    }
}

#[test]
fn refract_reports_total_internal_reflection() {
    let n = Vector3::z();
    let i = Vector3::new(0.9, 0.0, 0.2).normalize();
    assert!(refract(&i, &n, 1.458).is_none());
    assert!(refract(&i, &n, 1.0 / 1.458).is_some());
}

#[test]
fn distortion_inverse_round_trips() {
    let d = BrownConrady::from_array([-0.12, 0.08, 5e-4, -3e-4, 0.0]);
    for i in -10..=10 {
        for j in -8..=8 {
            let (x, y) = (i as f64 * 0.045, j as f64 * 0.045);
            let (xd, yd) = d.distort(x, y);
            let (ux, uy) = d.undistort(xd, yd).expect("invertible inside the image");
            assert!(
                (ux - x).abs() < 1e-12 && (uy - y).abs() < 1e-12,
                "({x}, {y})"
            );
        }
    }
    // Analytic Jacobian agrees with finite differences.
    let (x, y, h) = (0.3, -0.2, 1e-7);
    let j = d.jacobian(x, y);
    let (a, b) = d.distort(x + h, y);
    let (c, e) = d.distort(x - h, y);
    assert!((j[0][0] - (a - c) / (2.0 * h)).abs() < 1e-7);
    assert!((j[1][0] - (b - e) / (2.0 * h)).abs() < 1e-7);
}

#[test]
fn pixel_ray_and_projection_are_inverse() {
    let opts = SimOptions {
        scenario: "tiny".into(),
        width: Some(320),
        height: Some(240),
        ..Default::default()
    };
    let cfg = scenario_config(&opts).unwrap();
    let cam = camera_model(&cfg);
    for &(u, v) in &[
        (0.0, 0.0),
        (160.0, 120.0),
        (319.0, 239.0),
        (12.3, 200.7),
        (300.2, 15.5),
    ] {
        let r = cam.pixel_ray(u, v).unwrap();
        for s in [0.1, 0.35, 0.6] {
            let p: Point3<f64> = r.origin + r.dir * s;
            let (pu, pv) = cam.project(&p).unwrap();
            assert!(
                (pu - u).abs() < 1e-7 && (pv - v).abs() < 1e-7,
                "({u}, {v}) at {s}: ({pu}, {pv})"
            );
        }
    }
}
