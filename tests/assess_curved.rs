//! The curved-pipe centreline fit (issue 6, paper table 11) on clouds sampled from the
//! simulator's exact surfaces: curved-a (one 1 m bend) and curved-b (an S of 0.8 m bends)
//! scanned by a laser-sheet-like fan of rays along the chord with 0.08 mm noise; lengths along
//! the centreline against the scene's truth, and a straight pipe left to the straight fit.
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use uwsld::assess::{
    find_defects, fit_centreline, fit_pipe_profiles, unroll, CentrelineConfig, DefectConfig,
    PipeFitConfig, PipeFrame, SegmentKind, StraightFrame, UnrollConfig,
};
use uwsld::sim::curved::{BendPiece, BendSpec};
use uwsld::sim::{plan, Plan, Scene, SimOptions};

fn plan_of(scenario: &str) -> Plan {
    plan(&SimOptions::named(scenario, 5)).unwrap()
}

/// Deterministic standard normals (SplitMix64 + Box–Muller), so the test needs no RNG crate.
fn gauss(seed: u64, i: u64) -> f64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    let a = mix(seed ^ mix(2 * i));
    let b = mix(seed ^ mix(2 * i + 1));
    let u1 = ((a >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (b >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A scanner moving along sim x at (y, 0.375 m): each profile is a fan of rays in the
/// vertical plane x = const, `spacing` apart; every hit (pipe or sand) plus N(0, σ²) per axis.
fn scan(
    scene: &Scene,
    y: f64,
    x_range: [f64; 2],
    spacing: f64,
    sigma: f64,
) -> (Vec<Point3<f64>>, Vec<u32>) {
    scan_inclined(scene, y, x_range, spacing, sigma, 0.0, 90.0)
}

/// As [`scan`], with the fan's plane leaning `incline_rad` about y so that its rays run
/// towards −x as they descend, as the simulated scanner's sheet does (17.35° to the
/// cross-section): it lights the far end face, which a vertical fan only grazes. Surfaces
/// turned further than `max_side_deg` from up are dropped, except the end faces (normals along
/// the pipe): a camera to one side sees only the top ±55° of the pipe.
fn scan_inclined(
    scene: &Scene,
    y: f64,
    x_range: [f64; 2],
    spacing: f64,
    sigma: f64,
    incline_rad: f64,
    max_side_deg: f64,
) -> (Vec<Point3<f64>>, Vec<u32>) {
    let min_up = max_side_deg.to_radians().cos();
    let n = ((x_range[1] - x_range[0]) / spacing).ceil() as u32;
    let rays = 300;
    let per: Vec<Vec<(Point3<f64>, u32)>> = (0..n)
        .into_par_iter()
        .map(|k| {
            let o = Point3::new(x_range[0] + k as f64 * spacing, y, 0.375);
            (0..rays)
                .filter_map(|j| {
                    let a = -0.3 + 0.6 * j as f64 / (rays - 1) as f64;
                    let d = Vector3::new(
                        -a.cos() * incline_rad.sin(),
                        a.sin(),
                        -a.cos() * incline_rad.cos(),
                    );
                    let hit = scene.intersect(&o, &d, 2.0)?;
                    if hit.normal.z.abs() < min_up - 1e-12 && hit.normal.x.abs() < 0.5 {
                        return None;
                    }
                    let id = (k as u64) * rays as u64 + j as u64;
                    let e =
                        Vector3::new(gauss(1, 3 * id), gauss(1, 3 * id + 1), gauss(1, 3 * id + 2));
                    Some((hit.point + e * sigma, k))
                })
                .collect()
        })
        .collect();
    per.into_iter().flatten().unzip()
}

struct Measured {
    length_mm: f64,
    segments: Vec<(SegmentKind, f64)>,
    straight_length_mm: f64,
    max_dev_mm: f64,
}

fn measure(p: &Plan) -> (Measured, uwsld::assess::CentrelineModel) {
    let [lo, hi] = p.scene.pipe_axial_extent();
    let y = p.traj.position(p.t_first).y;
    let (pts, frames) = scan(&p.scene, y, [lo - 0.03, hi + 0.03], 0.4e-3, 0.08e-3);
    let straight = fit_pipe_profiles(&pts, &frames, &PipeFitConfig::default()).unwrap();
    let model = fit_centreline(&pts, Some(&frames), &straight, &CentrelineConfig::default())
        .unwrap()
        .expect("the pipe is curved");
    let per_profile = CentrelineConfig {
        profile_ends: true,
        ..CentrelineConfig::default()
    };
    if let Ok(Some(m)) = fit_centreline(&pts, Some(&frames), &straight, &per_profile) {
        let lengths: Vec<f64> = m.segments.iter().map(|g| g.length_mm).collect();
        eprintln!(
            "{}: with per-profile ends {:.3} mm, segments {lengths:?}",
            p.cfg.name, m.length_mm
        );
    }
    (
        Measured {
            length_mm: model.length_mm,
            segments: model
                .segments
                .iter()
                .map(|g| (g.kind, g.length_mm))
                .collect(),
            straight_length_mm: straight.length_mm,
            max_dev_mm: model.max_deviation_from_chord_mm,
        },
        model,
    )
}

fn check_lengths(name: &str, m: &Measured, truth: &[f64]) {
    let total: f64 = truth.iter().sum();
    let err = m.length_mm - total;
    eprintln!(
        "{name}: centreline length {:.3} mm (truth {total:.3}, error {err:+.3} mm = {:+.3} %); \
         straight fit {:.3} mm ({:+.3} %); segments {:?}; chord deviation {:.2} mm",
        m.length_mm,
        100.0 * err / total,
        m.straight_length_mm,
        100.0 * (m.straight_length_mm - total) / total,
        m.segments,
        m.max_dev_mm
    );
    assert!(
        err.abs() <= 1e-3 * total,
        "{name}: length error {err:+.3} mm"
    );
    assert_eq!(m.segments.len(), truth.len(), "{name}: {:?}", m.segments);
    for ((kind, got), (i, want)) in m.segments.iter().zip(truth.iter().enumerate()) {
        let expect_kind = if i % 2 == 0 {
            SegmentKind::Section
        } else {
            SegmentKind::Flange
        };
        assert_eq!(*kind, expect_kind);
        assert!(
            (got - want).abs() <= 0.5,
            "{name}: segment {i} {got:.3} mm vs {want} mm"
        );
    }
}

#[test]
fn curved_a_lengths_along_the_centreline() {
    let p = plan_of("curved-a");
    let (m, model) = measure(&p);
    check_lengths("curved-a", &m, &[200.0, 10.0, 280.0]);
    // Sagitta of a 490 mm arc of radius 1 m: R(1 − cos(L/2R)) = 29.86 mm.
    assert!((m.max_dev_mm - 29.86).abs() < 0.3, "{}", m.max_dev_mm);
    assert!(
        (model.diameter_mm - 50.0).abs() < 0.1,
        "{}",
        model.diameter_mm
    );
    assert!(
        (model.min_bend_radius_m - 1.0).abs() < 0.05,
        "{}",
        model.min_bend_radius_m
    );

    // The frame maps true surface points to their tube coordinates.
    let c = p.scene.curved().unwrap();
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..20 {
        let s = 0.01 + 0.47 * i as f64 / 19.0;
        if (0.195..0.215).contains(&s) {
            continue;
        }
        for clock_deg in [-60.0f64, -20.0, 0.0, 30.0, 70.0] {
            let h = c.heading(s);
            let left = Vector3::new(-h.sin(), h.cos(), 0.0);
            let th = clock_deg.to_radians();
            let q = c.axis_point(s) + (Vector3::z() * th.cos() - left * th.sin()) * 0.025;
            let (axial, clock, r) = model.to_pipe(&q).expect("on the pipe");
            worst.0 = worst.0.max((axial - s * 1e3).abs());
            let dc = (clock - clock_deg + 180.0).rem_euclid(360.0) - 180.0;
            worst.1 = worst.1.max(dc.abs());
            worst.2 = worst.2.max((r - 25.0).abs());
        }
    }
    eprintln!(
        "curved-a frame: worst axial {:.3} mm, clock {:.3}°, radius {:.3} mm",
        worst.0, worst.1, worst.2
    );
    assert!(worst.0 < 0.3 && worst.1 < 0.5 && worst.2 < 0.1, "{worst:?}");
}

#[test]
fn curved_b_lengths_along_the_centreline() {
    let p = plan_of("curved-b");
    let (m, _) = measure(&p);
    check_lengths("curved-b", &m, &[243.0, 10.0, 335.0]);
}

#[test]
fn a_straight_pipe_is_left_to_the_straight_fit() {
    let p = plan_of("pipeline-a");
    let [lo, hi] = p.scene.pipe_axial_extent();
    let y = p.traj.position(p.t_first).y;
    let (pts, frames) = scan(&p.scene, y, [lo - 0.03, hi + 0.03], 0.8e-3, 0.08e-3);
    let straight = fit_pipe_profiles(&pts, &frames, &PipeFitConfig::default()).unwrap();
    let got = fit_centreline(&pts, Some(&frames), &straight, &CentrelineConfig::default()).unwrap();
    assert!(
        got.is_none(),
        "a straight pipe taken as curved: {:?}",
        got.map(|m| m.max_deviation_from_chord_mm)
    );
}

/// Pipeline A bent by a 39 m radius (sagitta 0.8 mm over its 0.5 m; the fused poses bend
/// pipeline-a-defects' cloud by about 0.6 mm). Unrolled about its chord, the surface stands off
/// by more than the defect search's 0.25 mm floor where the flanks run off the chord; the
/// default configuration takes the centreline, about which the surface stays within it, and
/// the defect-free pipe shows no defect.
#[test]
fn a_gently_bent_pipe_is_unrolled_about_its_centreline() {
    let p = plan_of("pipeline-a");
    let mut spec = p.scene.spec().clone();
    let pipe = spec.pipe.as_mut().expect("pipe");
    pipe.bend = Some(BendSpec {
        pieces: vec![BendPiece {
            length_m: 0.6,
            curvature_per_m: 8.0 * 0.8e-3 / 0.5f64.powi(2),
        }],
    });
    let scene = Scene::new(&spec);
    let [lo, hi] = scene.pipe_axial_extent();
    let y = p.traj.position(p.t_first).y;
    let (pts, frames) = scan(&scene, y, [lo - 0.03, hi + 0.03], 0.3e-3, 0.08e-3);
    let straight = fit_pipe_profiles(&pts, &frames, &PipeFitConfig::default()).unwrap();
    // The 99th percentile of the sections' cell deviations.
    let p99 = |s: &uwsld::assess::UnrolledSurface| {
        let cols = s.axial_mm.len();
        let mut v: Vec<f64> = s
            .deviation_mm
            .iter()
            .enumerate()
            .filter(|(i, d)| d.is_finite() && !s.excluded[i % cols])
            .map(|(_, d)| d.abs())
            .collect();
        v.sort_by(f64::total_cmp);
        v[(0.99 * (v.len() - 1) as f64) as usize]
    };
    let about_chord = StraightFrame::new(&straight);
    let chord_p99 = p99(&unroll(&pts, &about_chord, &UnrollConfig::default()).unwrap());
    let centreline = fit_centreline(&pts, Some(&frames), &straight, &CentrelineConfig::default())
        .unwrap()
        .expect("a pipe 0.8 mm off its chord is taken as curved");
    let surface = unroll(&pts, &centreline, &UnrollConfig::default()).unwrap();
    let found = find_defects(
        &pts,
        None,
        None,
        &centreline,
        &surface,
        &DefectConfig::default(),
    )
    .unwrap();
    eprintln!(
        "deviation from the chord {:.3} mm; 99th percentile of |cell deviation| about the \
         chord {chord_p99:.3} mm, about the centreline {:.3} mm; {} defects",
        centreline.max_deviation_from_chord_mm,
        p99(&surface),
        found.defects.len()
    );
    assert!(chord_p99 > 0.25, "the bend no longer shows about the chord");
    assert!(p99(&surface) < 0.25);
    assert!(found.refused.is_none(), "{:?}", found.refused);
    assert!(found.defects.is_empty(), "{:#?}", found.defects);
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let p = plan_of("curved-a");
    let [lo, hi] = p.scene.pipe_axial_extent();
    let y = p.traj.position(p.t_first).y;
    let (pts, frames) = scan(&p.scene, y, [lo - 0.03, hi + 0.03], 1e-3, 0.08e-3);
    let straight = fit_pipe_profiles(&pts, &frames, &PipeFitConfig::default()).unwrap();
    let cfg = CentrelineConfig::default();
    assert!(fit_centreline(&pts, Some(&frames[1..]), &straight, &cfg).is_err());
    let bad = CentrelineConfig {
        slice_mm: f64::NAN,
        ..CentrelineConfig::default()
    };
    assert!(fit_centreline(&pts, None, &straight, &bad).is_err());
    // A handful of points: no slice holds enough for a circle.
    let few: Vec<Point3<f64>> = pts.iter().step_by(2000).copied().collect();
    assert!(fit_centreline(&few, None, &straight, &cfg).is_err());
}

/// The end face lit by an inclined sheet sits in the slices that reach past the pipe's far
/// end; through those the centreline's end had tilted up 2.9° on the simulated curved-a, which
/// moved the feet of the pipe top's points 1.2 mm along and the far end 0.5 mm out.
#[test]
fn an_inclined_sheet_lighting_the_far_end_face_leaves_the_ends_in_place() {
    let p = plan_of("curved-a");
    let [lo, hi] = p.scene.pipe_axial_extent();
    let y = p.traj.position(p.t_first).y;
    let incline = 17.35f64.to_radians();
    // The fan meets the pipe ~0.33 m below the scanner, that much times tan(incline) behind.
    let lag = 0.33 * incline.tan();
    let (pts, frames) = scan_inclined(
        &p.scene,
        y,
        [lo - 0.03 + lag, hi + 0.03 + lag],
        0.4e-3,
        0.08e-3,
        incline,
        55.0,
    );
    let straight = fit_pipe_profiles(&pts, &frames, &PipeFitConfig::default()).unwrap();
    let model = fit_centreline(&pts, Some(&frames), &straight, &CentrelineConfig::default())
        .unwrap()
        .expect("the pipe is curved");
    let c = p.scene.curved().unwrap();
    // Each fitted end against the true one, along the true tangent there (+ = outward).
    let along = |fitted: &Point3<f64>, s: f64, outward: f64| {
        let h = c.heading(s);
        let t = Vector3::new(h.cos(), h.sin(), 0.0);
        (fitted - c.axis_point(s)).dot(&t) * outward * 1e3
    };
    let start = along(&model.start, 0.0, -1.0);
    let end = along(&model.end, c.length(), 1.0);
    eprintln!(
        "curved-a, inclined sheet: length {:.3} mm (truth 490), start {start:+.3} mm, end {end:+.3} mm outward",
        model.length_mm
    );
    assert!(
        start.abs() < 0.25 && end.abs() < 0.25,
        "start {start:+.3}, end {end:+.3} mm"
    );
    assert!(
        (model.length_mm - 490.0).abs() <= 0.49,
        "{}",
        model.length_mm
    );
}
