//! The simulator's curved pipes (issue 6, paper table 11): ray hits against the analytic bent
//! tube (a torus section for curved-a's single bend), the end caps, the centreline's length
//! and chord, and the scenarios' track keeping the pipe in the camera's view.
use nalgebra::{Point3, Vector3};
use uwsld::sim::curved::{BendPiece, BendSpec, CurvedPipe};
use uwsld::sim::scene::material;
use uwsld::sim::{plan, Plan, SimOptions};

fn plan_of(scenario: &str) -> Plan {
    plan(&SimOptions::named(scenario, 3)).unwrap()
}

/// curved-a's centreline from first principles: one circular arc of radius R and length L from
/// the sim origin (at the axis height) to (c, 0), c = 2R sin(L / 2R), turning left, so its
/// centre is at (c/2, +√(R² − c²/4)) and the arc bulges to −y.
struct Arc {
    r_bend: f64,
    centre: [f64; 2],
    phi0: f64,
    z0: f64,
}

impl Arc {
    fn new(r_bend: f64, length: f64, z0: f64) -> Arc {
        let c = 2.0 * r_bend * (length / (2.0 * r_bend)).sin();
        let centre = [0.5 * c, (r_bend * r_bend - 0.25 * c * c).sqrt()];
        Arc {
            r_bend,
            centre,
            phi0: (-centre[1]).atan2(-centre[0]),
            z0,
        }
    }
    fn phi(&self, s: f64) -> f64 {
        self.phi0 + s / self.r_bend
    }
    fn point(&self, s: f64) -> Point3<f64> {
        let phi = self.phi(s);
        Point3::new(
            self.centre[0] + self.r_bend * phi.cos(),
            self.centre[1] + self.r_bend * phi.sin(),
            self.z0,
        )
    }
    /// Horizontal unit vector away from the bend centre at s.
    fn outward(&self, s: f64) -> Vector3<f64> {
        let phi = self.phi(s);
        Vector3::new(phi.cos(), phi.sin(), 0.0)
    }
    fn tangent(&self, s: f64) -> Vector3<f64> {
        let phi = self.phi(s);
        Vector3::new(-phi.sin(), phi.cos(), 0.0)
    }
}

fn curved_a_arc(p: &Plan) -> Arc {
    let z0 = p.spec.pipe.as_ref().unwrap().start[2];
    Arc::new(1.0, 0.490, z0)
}

#[test]
fn curved_a_centreline_is_the_analytic_arc_with_its_chord_along_x() {
    let p = plan_of("curved-a");
    let arc = curved_a_arc(&p);
    assert!((p.scene.pipe_length() - 0.490).abs() < 1e-12);
    for i in 0..=49 {
        let s = 0.01 * i as f64;
        let got = p.scene.axis_point(s);
        assert!(
            (got - arc.point(s)).norm() < 1e-12,
            "s = {s}: {got} vs {}",
            arc.point(s)
        );
    }
    let end = p.scene.axis_point(0.490);
    let chord = 2.0 * (0.245f64).sin();
    assert!((end.x - chord).abs() < 1e-12 && end.y.abs() < 1e-12);
    // Segments are measured along the centreline: 200 + 10 + 280 mm.
    let segs = &p.spec.pipe.as_ref().unwrap().segments;
    let lengths: Vec<f64> = segs.iter().map(|g| g.length_m * 1e3).collect();
    assert_eq!(lengths.len(), 3);
    for (got, want) in lengths.iter().zip([200.0, 10.0, 280.0]) {
        assert!((got - want).abs() < 1e-9, "{lengths:?}");
    }
}

#[test]
fn rays_along_surface_normals_hit_the_analytic_tube() {
    let p = plan_of("curved-a");
    let arc = curved_a_arc(&p);
    let mut n_checked = 0;
    // Sections (r 25 mm) and the flange (r 40 mm, s in [200, 210] mm), top and flanks.
    for (s, r, mat) in [
        (0.003, 0.025, material::SECTION),
        (0.100, 0.025, material::SECTION),
        (0.197, 0.025, material::SECTION),
        (0.2012, 0.040, material::FLANGE),
        (0.205, 0.040, material::FLANGE),
        (0.330, 0.025, material::SECTION),
        (0.487, 0.025, material::SECTION),
    ] {
        for k in 0..13 {
            let psi = (10.0 + 160.0 * k as f64 / 12.0).to_radians();
            let n = arc.outward(s) * psi.cos() + Vector3::z() * psi.sin();
            let on = arc.point(s) + n * r;
            let o = on + n * 0.3;
            let hit = p.scene.intersect(&o, &(-n), 20.0).expect("a hit");
            assert!(
                (hit.point - on).norm() < 1e-9,
                "s {s} ψ {psi}: hit {} vs analytic {on} (off {:.3e} m)",
                hit.point,
                (hit.point - on).norm()
            );
            assert!((hit.t - 0.3).abs() < 1e-9);
            assert!(hit.normal.dot(&n) > 1.0 - 1e-9, "normal {}", hit.normal);
            assert_eq!(hit.material, mat);
            n_checked += 1;
        }
    }
    assert_eq!(n_checked, 7 * 13);
}

#[test]
fn oblique_camera_rays_hit_the_torus_where_the_analytic_root_is() {
    // A ray from a camera 0.3 m above the sand, aimed through a point of the tube's upper
    // surface, must stop there unless the tube hides that point (then earlier, on the tube).
    let p = plan_of("curved-a");
    let arc = curved_a_arc(&p);
    let cam = Point3::new(0.245, -0.02, 0.375);
    let mut hits_at_target = 0;
    for i in 0..40 {
        let s = 0.01 + 0.18 * i as f64 / 39.0;
        for psi_deg in [40.0f64, 70.0, 90.0, 110.0, 140.0] {
            let psi = psi_deg.to_radians();
            let n = arc.outward(s) * psi.cos() + Vector3::z() * psi.sin();
            let target = arc.point(s) + n * 0.025;
            let d = (target - cam).normalize();
            let hit = p.scene.intersect(&cam, &d, 20.0).expect("a hit");
            let want_t = (target - cam).norm();
            if n.dot(&d) < -0.05 {
                // Facing the camera: convex tube, nothing else in between.
                assert!(
                    (hit.t - want_t).abs() < 1e-9,
                    "s {s} ψ {psi_deg}: t {} vs {want_t}",
                    hit.t
                );
                hits_at_target += 1;
            } else if n.dot(&d) > 0.05 {
                // The far side: the near side of the tube is hit first.
                assert!(hit.t < want_t - 1e-4);
                assert_eq!(hit.material, material::SECTION);
                let foot_dist = p.scene.pipe_surface_distance(hit.point);
                assert!(foot_dist < 1e-9, "{foot_dist}");
            }
        }
    }
    assert!(hits_at_target > 100, "{hits_at_target}");
}

#[test]
fn horizontal_rays_graze_just_above_and_cut_just_below_the_top() {
    let p = plan_of("curved-a");
    let arc = curved_a_arc(&p);
    let s = 0.3;
    let top = arc.point(s) + Vector3::z() * 0.025;
    let across = arc.outward(s);
    let o_above = top + Vector3::z() * 1e-5 - across * 0.2;
    assert!(p.scene.intersect(&o_above, &across, 1.0).is_none());
    let depth: f64 = 1e-4;
    let o_below = top - Vector3::z() * depth - across * 0.2;
    let hit = p.scene.intersect(&o_below, &across, 1.0).expect("a hit");
    let half_chord = (0.025f64.powi(2) - (0.025 - depth).powi(2)).sqrt();
    assert!(
        (hit.t - (0.2 - half_chord)).abs() < 1e-9,
        "t {} vs {}",
        hit.t,
        0.2 - half_chord
    );
}

#[test]
fn end_caps_are_flat_and_perpendicular_to_the_centreline() {
    let p = plan_of("curved-a");
    let arc = curved_a_arc(&p);
    for (s, outward_sign) in [(0.0, -1.0), (0.490, 1.0)] {
        let t_dir = arc.tangent(s) * outward_sign;
        let on = arc.point(s) + Vector3::z() * 0.01 + arc.outward(s) * 0.005;
        let o = on + t_dir * 0.1;
        let hit = p.scene.intersect(&o, &(-t_dir), 1.0).expect("a cap hit");
        assert!((hit.point - on).norm() < 1e-9, "{} vs {on}", hit.point);
        assert_eq!(hit.material, material::FACE);
        assert!(hit.normal.dot(&t_dir) > 1.0 - 1e-12);
    }
}

#[test]
fn curved_b_is_an_s_of_the_table_11_lengths() {
    let p = plan_of("curved-b");
    assert!((p.scene.pipe_length() - 0.588).abs() < 1e-12);
    let c = p.scene.curved().expect("a curved pipe");
    // Heading turns +1.25 rad/m for 248 mm, then −1.25 rad/m for 340 mm.
    let h0 = c.heading(0.0);
    assert!((c.heading(0.248) - h0 - 0.31).abs() < 1e-9);
    assert!((c.heading(0.588) - h0 - 0.31 + 0.425).abs() < 1e-9);
    // Arc length of the sampled centreline (chords of 0.1 mm) is the segments' sum.
    let n = 5880;
    let len: f64 = (0..n)
        .map(|i| {
            let (a, b) = (
                0.588 * i as f64 / n as f64,
                0.588 * (i + 1) as f64 / n as f64,
            );
            (p.scene.axis_point(b) - p.scene.axis_point(a)).norm()
        })
        .sum();
    assert!((len - 0.588).abs() < 1e-8, "{len}");
    let end = p.scene.axis_point(0.588);
    assert!(end.y.abs() < 1e-12 && end.x > 0.5);
}

#[test]
fn the_track_keeps_the_whole_curved_pipe_in_view() {
    for name in ["curved-a", "curved-b"] {
        let p = plan_of(name);
        let cfg = &p.cfg;
        let pipe = p.spec.pipe.as_ref().unwrap();
        let z_top = pipe.start[2] + 0.5 * cfg.scene.flange_diameter_m;
        // In-water half angle across track (image x) behind the flat port.
        let tan_air = 0.5 / cfg.camera.focal_per_width;
        let sin_w = (tan_air / (1.0 + tan_air * tan_air).sqrt()) / cfg.camera.n_water;
        let tan_w = sin_w / (1.0 - sin_w * sin_w).sqrt();
        let range = cfg.motion.camera_height_m - z_top;
        let half_view = tan_w * range;
        let track_y = p.traj.position(p.t_first).y;
        let mut worst: f64 = 0.0;
        for i in 0..=100 {
            let s = p.scene.pipe_length() * i as f64 / 100.0;
            let c = p.scene.axis_point(s);
            worst = worst.max((c.y - track_y).abs() + 0.5 * cfg.scene.flange_diameter_m);
        }
        // The whole flange width, with 10 mm to spare on the sand beside it.
        assert!(
            worst + 0.010 < half_view,
            "{name}: pipe reaches {worst:.3} m from the track, view ±{half_view:.3} m"
        );
        // The run starts before the pipe and ends past it along the chord.
        let x0 = p.traj.position(p.t_first).x;
        let x1 = p.traj.position(p.t_end).x;
        let [lo, hi] = p.scene.pipe_axial_extent();
        assert!(
            x0 < lo && x1 > hi,
            "{name}: track {x0}..{x1}, pipe {lo}..{hi}"
        );
        // It deviates clearly from its chord (what makes it curved).
        let mid = p.scene.axis_point(0.5 * p.scene.pipe_length());
        assert!(mid.y.abs() > 0.005, "{name}: {}", mid.y);
    }
}

/// Whether a point lies in the pipe by its tube coordinates (foot on the centreline, distance
/// from it): the definition the ray tracer's cylinders and torus sectors must reproduce.
fn inside_by_coords(c: &CurvedPipe, p: &Point3<f64>) -> bool {
    let tc = c.coords(p);
    tc.s >= 0.0 && tc.s <= c.length() && tc.rho <= c.radius_at(tc.s)
}

#[test]
fn camera_rays_stop_where_the_tube_coordinates_first_enter_the_pipe() {
    // Rays from above the pipe through points scattered around it (flanges, joints between
    // arcs, end caps): the hit must lie on the surface, and no point of the ray before it
    // (sampled every 20 µm) may lie inside; a ray reported to miss must stay outside.
    // curved-a and curved-b are arcs only; the third pipe puts a straight between two arcs
    // (cylinder sweeps).
    let b = plan_of("curved-b");
    let mut with_straight = b.spec.pipe.clone().unwrap();
    let bend = BendSpec {
        pieces: vec![
            BendPiece {
                length_m: 0.2,
                curvature_per_m: 1.5,
            },
            BendPiece {
                length_m: 0.15,
                curvature_per_m: 0.0,
            },
            BendPiece {
                length_m: 1.0,
                curvature_per_m: -1.5,
            },
        ],
    };
    with_straight.bend = Some(bend.clone());
    let pipes = [
        (
            "curved-a",
            plan_of("curved-a").scene.curved().unwrap().clone(),
        ),
        ("curved-b", b.scene.curved().unwrap().clone()),
        ("arc-straight-arc", CurvedPipe::new(&with_straight, &bend)),
    ];
    let z0 = b.spec.pipe.as_ref().unwrap().start[2];
    for (name, c) in &pipes {
        let c = &c;
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..400 {
            let s = -0.02 + (c.length() + 0.04) * uniform();
            let foot = c.axis_point(s);
            let h = c.heading(s.clamp(0.0, c.length()));
            let side = Vector3::new(-h.sin(), h.cos(), 0.0);
            let target =
                foot + side * (0.1 * uniform() - 0.05) + Vector3::z() * (0.1 * uniform() - 0.05);
            let cam = Point3::new(
                foot.x + 0.1 * uniform() - 0.05,
                foot.y + 0.2 * uniform() - 0.1,
                z0 + 0.3,
            );
            let d = (target - cam).normalize();
            let t_end = (target - cam).norm() + 0.1;
            let hit = c.intersect(&cam, &d, t_end);
            let t_stop = hit.as_ref().map_or(t_end, |h| h.t);
            let n = (t_stop / 20e-6) as usize;
            for i in 0..n {
                let q = cam + d * (i as f64 * 20e-6);
                assert!(
                    !inside_by_coords(c, &q),
                    "{name}: ray from {cam} along {d} is inside at t = {} before its hit {:?}",
                    i as f64 * 20e-6,
                    hit.map(|h| h.t)
                );
            }
            match hit {
                Some(h) => {
                    assert!(c.surface_distance(&h.point) < 1e-9, "{name}: {}", h.point);
                    let just_in = cam + d * (h.t + 1e-7);
                    let tc = c.coords(&just_in);
                    // Past the hit the ray is inside, unless it only grazed a rim.
                    if h.normal.dot(&d) < -0.01 {
                        assert!(inside_by_coords(c, &just_in), "{name}: {tc:?}");
                    }
                    hits += 1;
                }
                None => misses += 1,
            }
        }
        assert!(
            hits > 150 && misses > 20,
            "{name}: {hits} hits, {misses} misses"
        );
    }
}
