//! The simulator's defects, leakage openings and seabed relief against analytic geometry and
//! the contract's definitions (fast: scene queries only, no rendering of whole runs).
use nalgebra::{Point3, Vector3};
use uwsld::sim::config::ScenarioConfig;
use uwsld::sim::render::Renderer;
use uwsld::sim::scene::{material, DefectKind, DefectSpec, SegmentKind};
use uwsld::sim::{plan, scene_spec, truth, Plan, Scene, SceneSpec, SimOptions};

fn scene_of(name: &str) -> (SceneSpec, Scene) {
    let cfg = ScenarioConfig::by_name(name).unwrap();
    let spec = scene_spec(&cfg, 1);
    let scene = Scene::new(&spec);
    (spec, scene)
}

/// Unit outward direction of clock angle θ (0 = top, positive toward pipe-local −y).
fn radial(theta: f64) -> Vector3<f64> {
    Vector3::new(0.0, -theta.sin(), theta.cos())
}

/// A ray in pipe-local coordinates, cast in the sim world; the hit in pipe-local coordinates.
fn cast_local(scene: &Scene, o: Vector3<f64>, d: Vector3<f64>) -> Option<(Vector3<f64>, u8)> {
    let ow = scene.from_local(&o);
    let dw = (scene.from_local(&(o + d)) - ow).normalize();
    scene
        .intersect(&ow, &dw, 1.0)
        .map(|h| (scene.to_local(&h.point), h.material))
}

/// Section radius under a defect's centre.
fn section_radius(spec: &SceneSpec, d: &DefectSpec) -> f64 {
    spec.pipe
        .as_ref()
        .unwrap()
        .segments
        .iter()
        .find(|s| {
            s.kind == SegmentKind::Section
                && d.axial_m >= s.start_m
                && d.axial_m < s.start_m + s.length_m
        })
        .unwrap()
        .radius_m
}

/// f(q) of a defect with a rim, written from its definition: flat to q₁, cosine ramp to 1.
fn flat_profile(q: f64, q1: f64) -> f64 {
    if q <= q1 {
        1.0
    } else if q >= 1.0 {
        0.0
    } else {
        0.5 * (1.0 + (std::f64::consts::PI * (q - q1) / (1.0 - q1)).cos())
    }
}

const SEABED_SCENARIOS: [&str; 2] = ["seabed-states-a", "seabed-states-b"];

const DEFECT_SCENARIOS: [&str; 4] = [
    "pipeline-a-defects",
    "pipeline-b-defects",
    "leakage-a",
    "attachment-a",
];

#[test]
fn rays_from_above_meet_the_analytic_defect_surface() {
    let mut checked = 0;
    for name in DEFECT_SCENARIOS {
        let (spec, scene) = scene_of(name);
        for d in spec
            .defects
            .iter()
            .filter(|d| d.kind != DefectKind::Leakage)
        {
            let r = section_radius(&spec, d);
            let rim = d.rim_m.expect("table defects have definite edges");
            let q1 = 1.0 - rim / (0.5 * d.length_m.min(d.width_m));
            let sign = if d.kind == DefectKind::Depression {
                -1.0
            } else {
                1.0
            };
            let theta = d.clock_deg.to_radians();
            // Along the axis through the centre: flat bottom/top, the rim, and beyond.
            for q in [
                0.0,
                0.5 * q1,
                q1 + 0.25 * (1.0 - q1),
                0.5 * (1.0 + q1),
                0.9,
                1.05,
            ] {
                let x = d.axial_m + q * 0.5 * d.length_m;
                let o = Vector3::new(x, 0.0, 0.0) + radial(theta) * (r + 0.05);
                let (p, _) = cast_local(&scene, o, -radial(theta)).unwrap();
                let rho = p.y.hypot(p.z);
                let expected = r + sign * d.amplitude_m * flat_profile(q, q1);
                assert!(
                    (rho - expected).abs() < 1e-8,
                    "{name} {} q {q}: hit at radius {rho}, expected {expected}",
                    d.id
                );
                assert!((p.x - x).abs() < 1e-9);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 6 * (5 + 3 + 1 + 3));
}

/// Half-maximum crossing of |δ(s)| between s_in (inside, |δ| = peak) and s_out (outside).
fn half_crossing(delta: &dyn Fn(f64) -> f64, peak: f64, mut s_in: f64, mut s_out: f64) -> f64 {
    for _ in 0..80 {
        let mid = 0.5 * (s_in + s_out);
        if delta(mid).abs() >= 0.5 * peak {
            s_in = mid;
        } else {
            s_out = mid;
        }
    }
    0.5 * (s_in + s_out)
}

#[test]
fn truth_length_and_width_are_the_half_maximum_extents_of_the_surface() {
    let mut measured = Vec::new();
    for name in DEFECT_SCENARIOS.iter().copied().chain(["tiny"]) {
        let (spec, scene) = scene_of(name);
        let truths = truth::defect_truths(&spec);
        assert_eq!(truths.len(), spec.defects.len(), "{name}");
        for t in &truths {
            eprintln!("{name}: {}", serde_json::to_string(t).unwrap());
        }
        for (d, t) in spec.defects.iter().zip(&truths) {
            assert_eq!(d.id, t.id);
            assert!((t.axial_mm - d.axial_m * 1e3).abs() < 1e-9);
            assert!((0.0..360.0).contains(&t.clock_deg));
            assert!(((t.clock_deg - d.clock_deg).rem_euclid(360.0)).abs() < 1e-9);
            let r = section_radius(&spec, d);
            let theta = d.clock_deg.to_radians();
            if d.kind == DefectKind::Leakage {
                // The opening at the outer surface: where the ray stops meeting it.
                assert_eq!(t.kind, "leakage");
                let open_x = |x: f64| scene.in_opening(x, theta);
                let open_t = |th: f64| scene.in_opening(d.axial_m, th);
                let edge = |open: &dyn Fn(f64) -> bool, mut a: f64, mut b: f64| {
                    for _ in 0..80 {
                        let m = 0.5 * (a + b);
                        if open(m) {
                            a = m;
                        } else {
                            b = m;
                        }
                    }
                    0.5 * (a + b)
                };
                let reach = d.length_m;
                let len = edge(&open_x, d.axial_m, d.axial_m + reach)
                    - edge(&open_x, d.axial_m, d.axial_m - reach);
                let span = d.width_m / r;
                let wid =
                    r * (edge(&open_t, theta, theta + span) - edge(&open_t, theta, theta - span));
                assert!((len * 1e3 - t.length_mm).abs() < 1e-6, "{name} {}", d.id);
                assert!((wid * 1e3 - t.width_mm).abs() < 1e-6, "{name} {}", d.id);
                assert!(t.depth_mm.is_none() && t.height_mm.is_none());
                continue;
            }
            let peak = d.amplitude_m;
            let along = |x: f64| scene.pipe_radius(x, theta) - r;
            let around = |th: f64| scene.pipe_radius(d.axial_m, th) - r;
            assert!((along(d.axial_m).abs() - peak).abs() < 1e-12);
            let reach = 0.5 * d.length_m + 1e-3;
            let len = half_crossing(&along, peak, d.axial_m, d.axial_m + reach)
                - half_crossing(&along, peak, d.axial_m, d.axial_m - reach);
            let reach_t = (0.5 * d.width_m + 1e-3) / r;
            let wid = r
                * (half_crossing(&around, peak, theta, theta + reach_t)
                    - half_crossing(&around, peak, theta, theta - reach_t));
            for (what, scanned, truth) in [("length", len, t.length_mm), ("width", wid, t.width_mm)]
            {
                assert!(
                    (scanned * 1e3 - truth).abs() < 1e-6,
                    "{name} {}: scanned {what} {} mm, truth {truth}",
                    d.id,
                    scanned * 1e3
                );
            }
            let peak_mm = peak * 1e3;
            match d.kind {
                DefectKind::Depression => {
                    assert_eq!(t.kind, "depression");
                    assert_eq!(t.depth_mm, Some(peak_mm));
                    let pct = t.depth_pct_od.unwrap();
                    assert!((pct - 100.0 * peak / (2.0 * r)).abs() < 1e-9);
                }
                _ => {
                    assert_eq!(t.kind, "attachment");
                    assert_eq!(t.height_mm, Some(peak_mm));
                    assert!(t.depth_mm.is_none() && t.depth_pct_od.is_none());
                }
            }
            measured.push((name, t.id.clone(), len * 1e3, wid * 1e3));
        }
    }
    // Table 15's pipeline-A numbers (length × width at half maximum, mm).
    let table = [
        ("A1", 12.0, 11.0),
        ("A2", 16.0, 17.0),
        ("A3", 23.0, 21.0),
        ("A4", 30.0, 35.0),
        ("A5", 27.0, 21.0),
    ];
    for (id, l, w) in table {
        let m = measured
            .iter()
            .find(|m| m.0 == "pipeline-a-defects" && m.1 == id)
            .unwrap();
        assert!((m.2 - l).abs() < 1e-6 && (m.3 - w).abs() < 1e-6, "{m:?}");
    }
}

#[test]
fn a_ray_into_a_leakage_opening_passes_the_outer_surface() {
    for (name, id) in [("pipeline-b-defects", "B1"), ("leakage-a", "L1")] {
        let (spec, scene) = scene_of(name);
        let d = spec.defects.iter().find(|d| d.id == id).unwrap();
        assert_eq!(d.kind, DefectKind::Leakage);
        let r = section_radius(&spec, d);
        let bore = scene.bore_radius().unwrap();
        let wall = spec.pipe.as_ref().unwrap().segments[0].wall_m.unwrap();
        assert!((r - bore - wall).abs() < 1e-12);
        let theta = d.clock_deg.to_radians();
        let n = radial(theta);
        let centre = Vector3::new(d.axial_m, 0.0, 0.0);
        // Straight down through the centre: through the wall, across the bore, onto its far
        // wall from inside.
        let (p, m) = cast_local(&scene, centre + n * (r + 0.05), -n).unwrap();
        assert_eq!(m, material::BORE, "{name}");
        assert!((p.y.hypot(p.z) - bore).abs() < 1e-9, "{name}: {p:?}");
        assert!(
            p.dot(&n) < -0.9 * bore,
            "{name}: not on the far side: {p:?}"
        );
        // Just beside the opening: the outer surface.
        let beside = centre + Vector3::new(0.5 * d.length_m + 0.5e-3, 0.0, 0.0);
        let (p, m) = cast_local(&scene, beside + n * (r + 0.05), -n).unwrap();
        assert_eq!(m, material::SECTION);
        assert!((p.y.hypot(p.z) - r).abs() < 1e-9);
        // Into the opening 0.5 mm from its far axial edge, tilted 40° towards it: the ray
        // meets the cut face inside the wall.
        let entry = centre + Vector3::new(0.5 * d.length_m - 0.5e-3, 0.0, 0.0) + n * r;
        let dir =
            (-n * 40f64.to_radians().cos() + Vector3::x() * 40f64.to_radians().sin()).normalize();
        let (p, m) = cast_local(&scene, entry - dir * 0.05, dir).unwrap();
        let rho = p.y.hypot(p.z);
        assert_eq!(m, material::BORE);
        assert!(rho > bore && rho < r, "{name}: cut face at radius {rho}");
        assert!(
            (p.x - (d.axial_m + 0.5 * d.length_m)).abs() < 1e-7,
            "{name}: cut face at x {}",
            p.x
        );
        // The laser reaches the bore floor under the opening, not the floor elsewhere.
        let above = scene.from_local(&(centre + n * (r + 0.2)));
        let floor = scene.from_local(&(centre - n * (bore - 1e-5)));
        assert!(!scene.occluded(&floor, &above), "{name}");
        let elsewhere = scene.from_local(&(centre + Vector3::x() * 0.05 - n * (bore - 1e-5)));
        let above_elsewhere = scene.from_local(&(centre + Vector3::x() * 0.05 + n * (r + 0.2)));
        assert!(scene.occluded(&elsewhere, &above_elsewhere), "{name}");
    }
}

/// The contract's classes, written out here independently of the simulator's copy.
fn contract_state(e_mm: f64, od_mm: f64) -> &'static str {
    if e_mm < -3.0 {
        "suspended"
    } else if e_mm < 0.15 * od_mm {
        "exposed"
    } else if e_mm < 0.5 * od_mm {
        "normal"
    } else {
        "buried"
    }
}

#[test]
fn seabed_states_follow_the_sand_under_each_section() {
    for (name, sections, designed, flanges) in [
        (
            "seabed-states-a",
            ["buried", "normal", "exposed"],
            [40.0, 20.0, 1.0],
            [47.0, 25.0],
        ),
        (
            "seabed-states-b",
            ["buried", "suspended", "normal"],
            [40.0, -16.0, 20.0],
            [27.0, 18.0],
        ),
    ] {
        for seed in 1..=8 {
            let cfg = ScenarioConfig::by_name(name).unwrap();
            let spec = scene_spec(&cfg, seed);
            let scene = Scene::new(&spec);
            let pipe = spec.pipe.as_ref().unwrap();
            let axis_z = pipe.start[2];
            let truths = truth::segment_truths(&scene);
            assert_eq!(truths.len(), pipe.segments.len());
            let mut section = 0;
            for (s, t) in pipe.segments.iter().zip(&truths) {
                // Sand under the axis, sampled independently (1000 points over the central 60 %).
                let (a, b) = (s.start_m + 0.2 * s.length_m, s.start_m + 0.8 * s.length_m);
                let n = 1000;
                let e_mm = (0..n)
                    .map(|k| {
                        let x = a + (b - a) * (k as f64 + 0.5) / n as f64;
                        scene.seabed_height(x, 0.0).0 - (axis_z - s.radius_m)
                    })
                    .sum::<f64>()
                    / n as f64
                    * 1e3;
                let od = 2e3 * s.radius_m;
                assert!(
                    (e_mm - t.embedment_mm).abs() < 0.05,
                    "{name} segment at {} mm: sand says {e_mm} mm, truth {}",
                    t.start_mm,
                    t.embedment_mm
                );
                assert_eq!(
                    t.state,
                    contract_state(e_mm, od),
                    "{name} at {}",
                    t.start_mm
                );
                let margin = [-3.0, 0.15 * od, 0.5 * od]
                    .iter()
                    .map(|th| (e_mm - th).abs())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    margin >= 3.0f64.max(0.05 * od),
                    "{name} {} at {} mm: e = {e_mm} mm only {margin} mm from a class threshold",
                    t.kind,
                    t.start_mm
                );
                eprintln!(
                "{name} seed {seed} {} {} mm: e = {:.4} mm ({}), margin {margin:.2} mm, gap {:?}, span {:?}",
                t.kind, t.start_mm, t.embedment_mm, t.state, t.gap_mm, t.span_length_mm
            );
                if s.kind == SegmentKind::Section {
                    assert_eq!(t.state, sections[section], "{name} section {section}");
                    assert!((t.embedment_mm - designed[section]).abs() < 1e-6);
                    section += 1;
                } else {
                    assert!((t.embedment_mm - flanges[section - 1]).abs() < 1e-6);
                }
                match t.state.as_str() {
                    "suspended" => {
                        assert_eq!(t.gap_mm, Some(-t.embedment_mm));
                        let gap = t.gap_mm.unwrap();
                        assert!((15.0..=25.0).contains(&gap), "{name}: gap {gap}");
                        assert_eq!(t.span_length_mm, Some(160.0));
                    }
                    _ => assert!(t.gap_mm.is_none() && t.span_length_mm.is_none()),
                }
            }
            // The relief is flat across ±3 OD of the axis and gone beyond its lateral blend.
            let mut bare = spec.clone();
            bare.seabed.relief = None;
            let base = Scene::new(&bare);
            let relief = |x: f64, y: f64| scene.seabed_height(x, y).0 - base.seabed_height(x, y).0;
            let zones = &spec.seabed.relief.as_ref().unwrap().zones;
            for (x, zone) in [0.08, 0.25, 0.42].into_iter().zip(zones) {
                let at_axis = relief(x, 0.0);
                assert!(
                    (at_axis - zone.level_m).abs() < 1e-12,
                    "{name}: relief at {x}"
                );
                for y in [-0.15, -0.07, 0.07, 0.15] {
                    assert!((relief(x, y) - at_axis).abs() < 1e-12, "{name} ({x}, {y})");
                }
                for y in [-0.26, 0.26, 0.3] {
                    assert!(relief(x, y).abs() < 1e-12, "{name} ({x}, {y})");
                }
            }
            // Camera-like rays over the steps (the steepest sand) all meet a true surface.
            for x in [-0.03, 0.1, 0.165, 0.25, 0.335, 0.53] {
                for k in 0..21 {
                    let y = -0.2 + 0.02 * k as f64;
                    let eye = Point3::new(x - 0.02, y * 0.5, 0.37);
                    let dir = (Point3::new(x, y, 0.0) - eye).normalize();
                    let hit = scene
                        .intersect(&eye, &dir, 2.0)
                        .unwrap_or_else(|| panic!("{name}: the ray to ({x}, {y}) met nothing"));
                    let dist = scene.surface_distance(hit.point);
                    assert!(dist < 2e-6, "{name} ({x}, {y}): {dist} off a surface");
                }
            }
            // The pipe itself stays where it rests on the base seabed.
            let plain = scene_spec(&ScenarioConfig::pipeline_a(), seed);
            assert_eq!(plain.pipe.as_ref().unwrap().start, pipe.start);
        }
    }
}

#[test]
fn the_plain_pipes_lie_exposed_5_mm_deep() {
    for name in ["leakage-a", "attachment-a"] {
        let (_, scene) = scene_of(name);
        let segments = truth::segment_truths(&scene);
        assert_eq!(segments.len(), 1);
        assert_eq!(segments[0].state, "exposed", "{name}");
        assert!((segments[0].embedment_mm - 5.0).abs() < 1e-6, "{name}");
    }
}

#[test]
fn pipeline_a_is_defect_free_and_tiny_keeps_its_two_smooth_defects() {
    let (spec, _) = scene_of("pipeline-a");
    assert!(spec.defects.is_empty());
    assert!(spec.seabed.relief.is_none());
    let (spec, _) = scene_of("tiny");
    let ids: Vec<_> = spec.defects.iter().map(|d| d.id.as_str()).collect();
    assert_eq!(ids, ["D1", "A1"]);
    assert!(spec.defects.iter().all(|d| d.rim_m.is_none()));
    assert_eq!(
        (spec.defects[0].length_m, spec.defects[0].amplitude_m),
        (0.020, 0.003)
    );
    // A scene spec written before the rim existed still loads (serde default).
    let text = serde_json::to_string(&spec).unwrap();
    assert!(!text.contains("rim_m") && !text.contains("wall_m") && !text.contains("relief"));
    let back: SceneSpec = serde_json::from_str(&text).unwrap();
    assert_eq!(back, spec);
    for name in DEFECT_SCENARIOS.iter().chain(&SEABED_SCENARIOS) {
        assert!(uwsld::sim::scenario_names().contains(name), "{name}");
    }
}

/// Base pose time at which the laser sheet passes through `target` (sim world).
fn time_for_sheet_through(p: &Plan, r: &Renderer, target: &Point3<f64>) -> f64 {
    let mut t = p.t_first;
    for _ in 0..20 {
        let cam = p.traj.pose(t) * r.t_base_cam();
        let e = cam * r.sheet().emitter;
        let n = cam.rotation * r.sheet().normal;
        t += n.dot(&(target - e)) / (n.x * p.cfg.motion.speed_m_s);
    }
    t
}

/// Stripe row in one column: the brightest row refined by a parabola through it and its
/// neighbours.
fn stripe_row(img: &[f32], w: usize, h: usize, col: usize) -> f64 {
    let at = |y: usize| img[y * w + col] as f64;
    let peak = (1..h - 1).max_by(|&a, &b| at(a).total_cmp(&at(b))).unwrap();
    let (a, b, c) = (at(peak - 1), at(peak), at(peak + 1));
    peak as f64 + 0.5 * (a - c) / (a - 2.0 * b + c)
}

/// One 320×240 frame of pipeline-a-defects with the stripe over the attachment A4 and over
/// the depression A5: in the column of each defect's centre the stripe lies where the sheet
/// meets the defect's flat top or bottom (R ± amplitude), not where it meets the nominal pipe.
#[test]
fn the_rendered_stripe_rises_over_an_attachment_and_dips_into_a_depression() {
    let opts = SimOptions {
        width: Some(320),
        height: Some(240),
        ..SimOptions::named("pipeline-a-defects", 3)
    };
    let p = plan(&opts).unwrap();
    let r = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
    let (w, h) = (p.cam.width as usize, p.cam.height as usize);
    for (id, sign) in [("A4", 1.0), ("A5", -1.0)] {
        let d = p.spec.defects.iter().find(|d| d.id == id).unwrap();
        let theta = d.clock_deg.to_radians();
        let on_radius = |rho: f64| {
            p.scene
                .from_local(&(Vector3::new(d.axial_m, 0.0, 0.0) + radial(theta) * rho))
        };
        let r0 = 0.025;
        let top = on_radius(r0 + sign * d.amplitude_m);
        let pose = p.traj.pose(time_for_sheet_through(&p, &r, &top));
        let cam = pose * r.t_base_cam();
        let img = r.render_radiance(&pose, None);
        let (u, v_defect) = p.cam.project(&(cam.inverse() * top)).unwrap();
        // Where the same sheet meets the nominal surface along the same clock line.
        let e = cam * r.sheet().emitter;
        let n = cam.rotation * r.sheet().normal;
        let nominal_at = |x: f64| {
            p.scene
                .from_local(&(Vector3::new(x, 0.0, 0.0) + radial(theta) * r0))
        };
        let (a, b) = (nominal_at(d.axial_m - 0.02), nominal_at(d.axial_m + 0.02));
        let s = n.dot(&(e - a)) / n.dot(&(b - a));
        let nominal = a + (b - a) * s;
        let (_, v_nominal) = p.cam.project(&(cam.inverse() * nominal)).unwrap();
        let found = stripe_row(&img, w, h, u.round() as usize);
        eprintln!(
            "{id}: stripe row {found:.2}, defect surface {v_defect:.2}, nominal {v_nominal:.2} (col {u:.1})"
        );
        assert!(
            (v_defect - v_nominal).abs() > 1.0,
            "{id}: the defect moves the stripe < 1 px"
        );
        assert!(
            (found - v_defect).abs() < 0.3,
            "{id}: stripe at row {found}, defect surface projects to {v_defect}"
        );
    }
}

/// Rays from a camera-like point above the pipe over each leakage opening: every hit lies on a
/// true surface (the bore and the cut faces included), and some see the bore.
#[test]
fn points_seen_through_an_opening_lie_on_the_bore_or_its_cut_faces() {
    for (name, id) in [("pipeline-b-defects", "B1"), ("leakage-a", "L1")] {
        let (spec, scene) = scene_of(name);
        let d = spec.defects.iter().find(|d| d.id == id).unwrap();
        let r0 = section_radius(&spec, d);
        let eye = scene.from_local(&Vector3::new(d.axial_m - 0.03, 0.01, r0 + 0.3));
        let mut bore_hits = 0;
        let n = 41;
        for i in 0..n {
            for j in 0..n {
                let x = d.axial_m + d.length_m * (i as f64 / (n - 1) as f64 - 0.5) * 1.4;
                let theta = d.clock_deg.to_radians()
                    + d.width_m / r0 * (j as f64 / (n - 1) as f64 - 0.5) * 1.4;
                let target = scene.from_local(&(Vector3::new(x, 0.0, 0.0) + radial(theta) * r0));
                let dir = (target - eye).normalize();
                let Some(hit) = scene.intersect(&eye, &dir, 2.0) else {
                    panic!("{name}: a ray towards the pipe top met nothing");
                };
                if hit.material == material::BORE {
                    bore_hits += 1;
                }
                let dist = scene.surface_distance(hit.point);
                assert!(
                    dist < 2e-6,
                    "{name}: material {} off the surface by {dist}",
                    hit.material
                );
            }
        }
        eprintln!(
            "{name}: {bore_hits} of {} rays see the bore or a cut face",
            n * n
        );
        assert!(bore_hits > n * n / 4, "{name}: {bore_hits}");
    }
}

/// ovality-a's sections against the definition r(θ) = r + ¼·oor·cos 2(θ − φ): rays aimed at
/// the axis from every 2.5° of clock meet that radius, the diameters D(θ) = r(θ) + r(θ + 180°)
/// span exactly the out-of-roundness, and the truth carries the values.
#[test]
fn rays_meet_an_out_of_round_section_where_its_definition_puts_it() {
    let (spec, scene) = scene_of("ovality-a");
    let cfg = ScenarioConfig::by_name("ovality-a").unwrap();
    let truths = truth::segment_truths(&scene);
    let sections: Vec<_> = spec
        .pipe
        .as_ref()
        .unwrap()
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Section)
        .collect();
    assert_eq!(sections.len(), 3);
    for (k, s) in sections.iter().enumerate() {
        let want = cfg.scene.section_ovality[k];
        assert_eq!(s.ovality, want);
        let (oor, phi) = want.map_or((0.0, 0.0), |o| {
            (o.out_of_roundness_m, o.major_axis_clock_deg.to_radians())
        });
        let x = s.start_m + 0.5 * s.length_m;
        // Rays from outside toward the axis; the hit's distance from the axis.
        let radius_at = |theta: f64| {
            let n = radial(theta);
            let (p, m) = cast_local(
                &scene,
                Vector3::new(x, 0.0, 0.0) + n * (s.radius_m + 0.05),
                -n,
            )
            .expect("hit");
            assert_eq!(m, material::SECTION);
            p.y.hypot(p.z)
        };
        let (mut d_max, mut d_min) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..72 {
            let theta = (i as f64 * 2.5).to_radians();
            let r = radius_at(theta);
            let defined = s.radius_m + 0.25 * oor * (2.0 * (theta - phi)).cos();
            assert!(
                (r - defined).abs() < 1e-9,
                "section {k} at {i}: {r} vs {defined}"
            );
            let d = r + radius_at(theta + std::f64::consts::PI);
            d_max = d_max.max(d);
            d_min = d_min.min(d);
        }
        assert!((d_max - d_min - oor).abs() < 1e-8, "section {k}");
        let seg_truth = truths
            .iter()
            .filter(|g| g.kind == "section")
            .nth(k)
            .unwrap();
        assert!((seg_truth.out_of_roundness_mm.unwrap() - oor * 1e3).abs() < 1e-9);
        assert_eq!(
            seg_truth.major_axis_clock_deg,
            want.map(|o| o.major_axis_clock_deg)
        );
    }
}
