//! Seabed states on analytic clouds: a straight pipe over sand whose level under each third of
//! the pipe is set, so the embedment, the state, the gap and the span are known exactly.
use nalgebra::Point3;
use uwsld::assess::{
    assess_states, fit_pipe_profiles, PipeFitConfig, SeabedState, Segment, StateConfig,
    StraightFrame,
};

const R: f64 = 0.030; // OD 60 mm
const AXIS_Z: f64 = 0.10;
const LEN: f64 = 0.48;

/// Sand level (world z, m) under the axis at axial x: the pipe bottom plus the embedment of
/// that third, with blends `blend` m long between thirds.
fn sand_z(x: f64, e_mm: [f64; 3], blend: f64) -> f64 {
    let third = LEN / 3.0;
    let mut e = e_mm[0];
    for k in 1..3 {
        let edge = k as f64 * third;
        let w = ((x - edge + 0.5 * blend) / blend).clamp(0.0, 1.0);
        let w = w * w * (3.0 - 2.0 * w);
        e += w * (e_mm[k] - e_mm[k - 1]);
    }
    AXIS_Z - R + e * 1e-3
}

/// A scanner-like cloud: profiles every 0.5 mm along x, points every 0.5 mm across y, each on
/// the first surface seen from above (pipe top or sand), with a 0.2 mm deterministic jitter;
/// 20 mm blends between the thirds' sand levels.
fn cloud(e_mm: [f64; 3]) -> Vec<Point3<f64>> {
    cloud_blended(e_mm, 0.02)
}

fn cloud_blended(e_mm: [f64; 3], blend: f64) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    let mut k: u64 = 1;
    let mut jitter = || {
        k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((k >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.4e-3
    };
    let nx = (LEN / 0.5e-3) as usize;
    for i in 0..=nx {
        let x = i as f64 * 0.5e-3;
        for j in 0..=600 {
            let y = -0.15 + j as f64 * 0.5e-3;
            let sand = sand_z(x, e_mm, blend);
            let top = if y.abs() < R {
                AXIS_Z + (R * R - y * y).sqrt()
            } else {
                f64::NEG_INFINITY
            };
            let z = top.max(sand);
            pts.push(Point3::new(x, y, z + jitter()));
        }
    }
    pts
}

fn thirds() -> Vec<Segment> {
    let third = LEN * 1e3 / 3.0;
    (0..3)
        .map(|k| Segment {
            kind: uwsld::assess::SegmentKind::Section,
            start_mm: k as f64 * third,
            end_mm: (k + 1) as f64 * third,
            length_mm: third,
            diameter_mm: 2e3 * R,
        })
        .collect()
}

/// The pipe fitted to the cloud, each point's profile (camera frame) known.
fn fit(pts: &[Point3<f64>]) -> uwsld::assess::PipeModel {
    let frames: Vec<u32> = pts.iter().map(|p| (p.x / 0.5e-3).round() as u32).collect();
    fit_pipe_profiles(pts, &frames, &PipeFitConfig::default()).expect("pipe fit")
}

/// The pipe fitted to the cloud and the states of its thirds.
fn assess(pts: &[Point3<f64>]) -> uwsld::assess::StateAssessment {
    let model = fit(pts);
    let frame = StraightFrame::new(&model);
    assess_states(
        pts,
        &frame,
        &thirds(),
        model.diameter_mm,
        &StateConfig::default(),
    )
    .unwrap()
}

/// The pipe fitted to a cloud whose points' profiles are given, and the states of the segments
/// it found.
fn fit_and_assess(
    pts: &[Point3<f64>],
    frames: &[u32],
) -> (uwsld::assess::PipeModel, uwsld::assess::StateAssessment) {
    let model = fit_pipe_profiles(pts, frames, &PipeFitConfig::default()).expect("pipe fit");
    let frame = StraightFrame::new(&model);
    let a = assess_states(
        pts,
        &frame,
        &model.segments,
        model.diameter_mm,
        &StateConfig::default(),
    )
    .unwrap();
    (model, a)
}

/// Each third has its state and its embedment within 1 mm of the sand set under it.
fn assert_thirds(a: &uwsld::assess::StateAssessment, e: [f64; 3], states: [SeabedState; 3]) {
    for (k, s) in a.segments.iter().enumerate() {
        println!(
            "third {}: {:?} embedment {:.3} mm (truth {}) ± {:?}, gap {:?}, span {:?}",
            k + 1,
            s.state,
            s.embedment_mm.unwrap_or(f64::NAN),
            e[k],
            s.embedment_sigma_mm,
            s.gap_mm,
            s.span_length_mm
        );
    }
    let got: Vec<_> = a.segments.iter().map(|s| s.state).collect();
    assert_eq!(got, states.map(Some).to_vec());
    for (k, s) in a.segments.iter().enumerate() {
        let err = s.embedment_mm.unwrap() - e[k];
        assert!(
            err.abs() < 1.0,
            "third {}: embedment off by {err:.3} mm",
            k + 1
        );
    }
}

#[test]
fn buried_normal_and_suspended_thirds_get_their_states_and_gap() {
    let e = [40.0, 15.0, -20.0];
    let pts = cloud(e);
    let a = assess(&pts);
    assert_thirds(
        &a,
        e,
        [
            SeabedState::Buried,
            SeabedState::Normal,
            SeabedState::Suspended,
        ],
    );
    let gap = a.segments[2].gap_mm.unwrap();
    assert!((gap - 20.0).abs() < 1.0, "gap {gap}");
    // The span runs from where the blend crosses −3 mm to the pipe's end.
    let third = LEN * 1e3 / 3.0;
    let w: f64 = (-3.0 - 15.0) / (-20.0 - 15.0);
    // smoothstep(w') = w for the crossing; solve by bisection.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..60 {
        let m = 0.5 * (lo + hi);
        if m * m * (3.0 - 2.0 * m) < w {
            lo = m;
        } else {
            hi = m;
        }
    }
    let start = 2.0 * third - 10.0 + 20.0 * lo;
    let span = a.segments[2].span_length_mm.unwrap();
    let truth = LEN * 1e3 - start;
    println!(
        "span {span:.2} mm, truth {truth:.2} mm, spans {:?}",
        a.spans
    );
    assert!((span - truth).abs() < 2.0, "span {span} vs {truth}");
}

/// seabed-states-b's layout: the sand steps by 56 mm from a buried stretch to a free span and
/// back up by 36 mm, within 2 mm each. A smooth seabed surface through such terraces sloped
/// across them and let whole stretches of sand pose as the pipe (a 1.9 m "pipe" on the
/// simulated scan); the terraced seabed keeps the sand out.
#[test]
fn a_pipe_on_sand_terraces_keeps_its_diameter_and_states() {
    let e = [40.0, -16.0, 20.0];
    let pts = cloud_blended(e, 0.002);
    let model = fit(&pts);
    println!(
        "diameter {:.3} mm, axis z {:.4} m, rmse {:.3} mm, terraces {}",
        model.diameter_mm,
        model.axis.point.z,
        model.rmse_mm,
        model.seabed.terraces.is_some()
    );
    assert!(
        (model.diameter_mm - 2e3 * R).abs() < 0.2,
        "diameter {}",
        model.diameter_mm
    );
    assert!((model.axis.point.z - AXIS_Z).abs() < 0.2e-3);
    let a = assess(&pts);
    assert_thirds(
        &a,
        e,
        [
            SeabedState::Buried,
            SeabedState::Suspended,
            SeabedState::Normal,
        ],
    );
    let gap = a.segments[1].gap_mm.unwrap();
    assert!((gap - 16.0).abs() < 1.0, "gap {gap}");
}

#[test]
fn an_exposed_pipe_resting_on_the_sand_is_exposed() {
    let e = [0.5, 0.5, 0.5];
    let pts = cloud(e);
    let a = assess(&pts);
    for s in &a.segments {
        assert_eq!(s.state, Some(SeabedState::Exposed), "{s:?}");
        assert!((s.embedment_mm.unwrap() - 0.5).abs() < 1.0, "{s:?}");
        assert!(s.gap_mm.is_none() && s.span_length_mm.is_none());
    }
    assert!(a.spans.is_empty(), "{:?}", a.spans);
}

#[test]
fn without_sand_beside_it_a_segment_has_no_state_and_a_warning() {
    // Only the pipe's top arc: a cloud cropped to the pipe.
    let pts: Vec<Point3<f64>> = cloud([0.0, 0.0, 0.0])
        .into_iter()
        .filter(|p| p.y.abs() < R)
        .collect();
    let a = assess(&pts);
    assert!(a.segments.iter().all(|s| s.state.is_none()));
    assert_eq!(a.warnings.len(), 3, "{:?}", a.warnings);
}

/// A pipe resting on a flange (OD 90 over sections of OD 60, 150–170 mm along it) on flat sand
/// that touches the flange's bottom: both sections hang 15 mm clear of the sand. A free span
/// runs to where its support begins, so the spans are the sections, 150 and 310 mm long. The
/// seabed profile's 4 mm bins straddle the flange's step in radius; a span end interpolated
/// across it would lie inside the flange.
#[test]
fn a_span_ends_where_the_flange_it_rests_on_begins() {
    const R_FL: f64 = 0.045;
    let sand = AXIS_Z - R_FL;
    let (mut pts, mut frames) = (Vec::new(), Vec::new());
    let nx = (LEN / 0.5e-3) as usize;
    for i in 0..=nx {
        let x = i as f64 * 0.5e-3;
        let r = if (0.150..0.170).contains(&x) { R_FL } else { R };
        for j in 0..=600 {
            let y = -0.15 + j as f64 * 0.5e-3;
            let top = if y.abs() < r {
                AXIS_Z + (r * r - y * y).sqrt()
            } else {
                f64::NEG_INFINITY
            };
            pts.push(Point3::new(x, y, top.max(sand)));
            frames.push(i as u32);
        }
    }
    let (model, a) = fit_and_assess(&pts, &frames);
    let kinds: Vec<_> = model.segments.iter().map(|s| s.kind).collect();
    assert_eq!(
        kinds,
        [
            uwsld::assess::SegmentKind::Section,
            uwsld::assess::SegmentKind::Flange,
            uwsld::assess::SegmentKind::Section
        ],
        "{:?}",
        model.segments
    );
    let states: Vec<_> = a.segments.iter().map(|s| s.state).collect();
    assert_eq!(
        states,
        [
            Some(SeabedState::Suspended),
            Some(SeabedState::Exposed),
            Some(SeabedState::Suspended)
        ]
    );
    for (k, truth) in [(0usize, 150.0), (2, 310.0)] {
        let span = a.segments[k]
            .span_length_mm
            .expect("a suspended section has a span");
        println!("section {}: span {span:.2} mm, truth {truth} mm", k + 1);
        assert!(
            (span - truth).abs() < 1.0,
            "section {}: span {span} mm",
            k + 1
        );
    }
}

/// The seabed under a suspended pipe is never seen; it is read from the sand beside it. Over
/// the simulator's own sand (the B-spline relief of three octaves, 120, 50 and 20 mm long,
/// that every pipe scenario lies on), pipeline-b-defects' seeds 1–8 are drawn as the first
/// surface seen from above on a 0.5 × 1 mm grid, and each section's embedment is compared with
/// the truth's definition: the mean seabed height under the axis over the section's central
/// 60 % (`sim::relief::mean_seabed_under_axis`) minus the pipe bottom. The target is the
/// issue's: within 1 mm. Joining the medians of 1.5 OD bands by a line erred by up to 1.2 mm
/// on these seeds (1.57 mm over 16). The stated `embedment_sigma_mm` must describe the errors.
#[test]
fn the_seabed_under_a_suspended_pipe_is_read_within_1_mm_from_the_simulated_sand_beside_it() {
    use uwsld::sim::{self, relief, SimOptions};
    let (mut errors, mut z) = (Vec::new(), Vec::new());
    for seed in 1..=8 {
        let plan = sim::plan(&SimOptions::named("pipeline-b-defects", seed)).expect("plan");
        let scene = &plan.scene;
        let pipe = plan.spec.pipe.as_ref().expect("a pipe scene");
        let radius_at = |x: f64| {
            pipe.segments
                .iter()
                .find(|g| x >= g.start_m && x < g.start_m + g.length_m)
                .map(|g| g.radius_m)
        };
        let length: f64 = pipe.segments.iter().map(|g| g.length_m).sum();
        let (mut pts, mut frames) = (Vec::new(), Vec::new());
        let nx = (length / 0.5e-3) as usize;
        for i in 0..nx {
            let x = (i as f64 + 0.5) * 0.5e-3;
            let r = radius_at(x).expect("inside the pipe");
            let axis = scene.axis_point(x);
            for j in 0..=240 {
                let y = -0.12 + j as f64 * 1e-3;
                let p = scene.from_local(&nalgebra::Vector3::new(x, y, 0.0));
                let sand = scene.seabed_height(p.x, p.y).0;
                let top = if y.abs() < r {
                    axis.z + (r * r - y * y).sqrt()
                } else {
                    f64::NEG_INFINITY
                };
                pts.push(Point3::new(p.x, p.y, top.max(sand)));
                frames.push(i as u32);
            }
        }
        let (model, a) = fit_and_assess(&pts, &frames);
        let sections = pipe
            .segments
            .iter()
            .filter(|g| g.kind == uwsld::sim::scene::SegmentKind::Section);
        let found = model
            .segments
            .iter()
            .zip(&a.segments)
            .filter(|(g, _)| g.kind == uwsld::assess::SegmentKind::Section);
        for (truth, (_, got)) in sections.zip(found) {
            let (x0, x1) = (truth.start_m, truth.start_m + truth.length_m);
            let bottom = scene.axis_point(0.5 * (x0 + x1)).z - truth.radius_m;
            let e_true = (relief::mean_seabed_under_axis(scene, x0, x1) - bottom) * 1e3;
            let e = got.embedment_mm.expect("sand on both sides");
            let sigma = got.embedment_sigma_mm.expect("an uncertainty");
            println!(
                "seed {seed} section at {:.0} mm: embedment {e:.3} ± {sigma:.3} mm, truth {e_true:.3} mm, error {:+.3} mm",
                x0 * 1e3,
                e - e_true
            );
            errors.push(e - e_true);
            z.push((e - e_true) / sigma);
        }
    }
    assert_eq!(errors.len(), 24, "three sections per seed");
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let worst = errors.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    println!("rms {rms:.3} mm, worst {worst:.3} mm");
    assert!(worst < 1.0, "worst embedment error {worst:.3} mm");
    // The stated uncertainty is honest: errors in units of it scatter by about one, none
    // beyond three. The bins' standard error alone, as reported before, left them at 3.6
    // (median) and up to 15.7 on the rendered runs.
    let rms_z = (z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64).sqrt();
    let worst_z = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!("error / uncertainty: rms {rms_z:.2}, worst {worst_z:.2}");
    assert!(
        (0.5..1.5).contains(&rms_z),
        "rms error / uncertainty {rms_z:.2}"
    );
    assert!(worst_z < 3.0, "an error {worst_z:.2} times its uncertainty");
}
