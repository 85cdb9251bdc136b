//! Image-aided odometry against the simulator's ground truth: frames rendered by the
//! simulator's own renderer (the images `simulate` writes into log.mcap, without the
//! calibration session it also renders), the true camera pose from the analytic trajectory, the
//! true calibration for the camera model and light plane.
use nalgebra::{Isometry3, Vector3};
use std::sync::OnceLock;
use uwsld::calib::CalibrationFile;
use uwsld::camera::CameraModel;
use uwsld::log::GrayFrame;
use uwsld::nav::visual::{needs_keyframe, track, Keyframe, VisualConfig, VisualFailure};
use uwsld::nav::VisualDisplacement;
use uwsld::scan::{extract_stripe, StripeConfig, StripePoint};
use uwsld::sim::render::{t_base_camera, Renderer};
use uwsld::sim::{plan, sensors, true_calibration, SimOptions};

/// Every `STEP`-th frame of a whole pass of pipeline A at 640×480, 10 fps, 10 mm/s (1 mm and
/// ≈ 2.7 px per frame), plus the frame after each of the first `NEXT` of them.
const STEP: usize = 5;
const NEXT: usize = 12;

struct Shot {
    frame: GrayFrame,
    stripe: Vec<StripePoint>,
    /// True T_sim_camera at the exposure.
    pose: Isometry3<f64>,
}

struct Run {
    camera: CameraModel,
    plane: [f64; 4],
    shots: Vec<Shot>,
    /// The frame right after shots[k], for k < NEXT.
    next: Vec<Shot>,
}

fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let opts = SimOptions {
            width: Some(640),
            height: Some(480),
            fps: Some(10.0),
            speed_m_s: Some(0.01),
            ..SimOptions::default()
        };
        let p = plan(&opts).expect("plan");
        let calib: CalibrationFile = true_calibration(&p);
        let camera = CameraModel::from_calib(&calib.camera);
        let plane = calib.laser.as_ref().expect("laser").plane;
        let mut r = Renderer::new(&p.cfg, p.cam.clone(), &p.scene);
        let xa = p.traj.position(0.0).x;
        let xb = p.traj.position(p.t_end).x;
        let y = p.cfg.motion.lateral_offset_m;
        r.cache_sand(
            [xa.min(xb) - 0.2, xa.max(xb) + 0.2],
            [y - 0.2, y + 0.2],
            p.cfg.motion.camera_height_m,
        );
        let times = sensors::camera_times(&p.cfg.camera, p.t_first, p.frames, p.seed);
        let t_bc = t_base_camera(&p.cfg);
        use rayon::prelude::*;
        let idx: Vec<usize> = (0..times.len()).step_by(STEP).collect();
        let next_idx: Vec<usize> = idx.iter().take(NEXT).map(|i| i + 1).collect();
        let all: Vec<usize> = idx.iter().chain(&next_idx).copied().collect();
        let mut shots: Vec<Shot> = all
            .par_iter()
            .map(|&i| {
                let (t, stamp) = times[i];
                let pose_base = p.traj.pose(t);
                let data = r.render(&pose_base, p.seed, i as u64);
                let frame = GrayFrame {
                    stamp_ns: stamp,
                    width: p.cam.width,
                    height: p.cam.height,
                    pixels: data.iter().map(|&v| v as f32).collect(),
                    saturation: 255.0,
                };
                let (stripe, _) = extract_stripe(&frame, &StripeConfig::default());
                Shot {
                    frame,
                    stripe,
                    pose: pose_base * t_bc,
                }
            })
            .collect();
        let next = shots.split_off(idx.len());
        Run {
            camera,
            plane,
            shots,
            next,
        }
    })
}

fn truth(a: &Shot, b: &Shot) -> Isometry3<f64> {
    a.pose.inverse() * b.pose
}

#[derive(Default)]
struct Stats {
    n: usize,
    err2_along: f64,
    err2_lateral: f64,
    nees: f64,
    disp: f64,
    worst_pct: f64,
}

fn measure(d: &VisualDisplacement, t: &Isometry3<f64>, s: &mut Stats) {
    let e: Vector3<f64> = d.translation_m - t.translation.vector;
    // Travel is along camera −y, lateral is camera x.
    s.n += 1;
    s.err2_along += e.y * e.y;
    s.err2_lateral += e.x * e.x;
    let nees = e.transpose() * d.translation_cov.try_inverse().unwrap() * e;
    s.nees += nees[0] / 3.0;
    let len = t.translation.vector.norm();
    s.disp += len;
    s.worst_pct = s.worst_pct.max(100.0 * e.xy().norm() / len);
}

/// A prior as a DVL/IMU prediction would give it: the true rotation, the translation 10 % long
/// and 0.3 mm off sideways.
fn rough_prior(t: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        (t.translation.vector * 1.1 + Vector3::new(3e-4, 0.0, 0.0)).into(),
        t.rotation,
    )
}

/// Tracks shots[k] → later for each k in `keys`, returns the statistics and failure count.
fn evaluate(pairs: &[(&Shot, &Shot)], with_prior: bool, cfg: &VisualConfig) -> (Stats, usize) {
    let r = run();
    let mut s = Stats::default();
    let mut failures = 0;
    for (a, b) in pairs {
        let key = Keyframe::new(&a.frame, &a.stripe, &r.camera, &r.plane, cfg).expect("keyframe");
        let t = truth(a, b);
        let prior = rough_prior(&t);
        match track(
            &key,
            &b.frame,
            &b.stripe,
            &r.camera,
            with_prior.then_some(&prior),
            cfg,
        ) {
            Ok(d) => measure(&d, &t, &mut s),
            Err(_) => failures += 1,
        }
    }
    (s, failures)
}

fn report(label: &str, s: &Stats, failures: usize) -> (f64, f64, f64, f64) {
    let n = s.n.max(1) as f64;
    let (along, lateral) = ((s.err2_along / n).sqrt(), (s.err2_lateral / n).sqrt());
    let disp = s.disp / n;
    let nees = s.nees / n;
    eprintln!(
        "{label}: {} pairs ({failures} failed), mean displacement {:.2} mm; RMS error along-track \
         {:.4} mm ({:.3} %), lateral {:.4} mm ({:.3} %); worst {:.3} %; NEES/3 {:.2}",
        s.n,
        disp * 1e3,
        along * 1e3,
        100.0 * along / disp,
        lateral * 1e3,
        100.0 * lateral / disp,
        s.worst_pct,
        nees
    );
    (along, lateral, disp, nees)
}

#[test]
fn displacement_with_a_prior_matches_truth_consecutive_and_far_apart() {
    let r = run();
    let cfg = VisualConfig::default();
    let consecutive: Vec<(&Shot, &Shot)> = r.shots.iter().zip(&r.next).collect();
    let ten: Vec<(&Shot, &Shot)> = (0..r.shots.len() - 2)
        .step_by(3)
        .map(|k| (&r.shots[k], &r.shots[k + 2]))
        .collect();
    let thirty: Vec<(&Shot, &Shot)> = (0..r.shots.len() - 6)
        .step_by(3)
        .map(|k| (&r.shots[k], &r.shots[k + 6]))
        .collect();
    for (label, pairs, max_along_m) in [
        ("consecutive (1 frame)", &consecutive, 15e-6),
        ("10 frames", &ten, 20e-6),
        ("30 frames", &thirty, 25e-6),
    ] {
        let (s, failures) = evaluate(pairs, true, &cfg);
        let (along, lateral, _, nees) = report(label, &s, failures);
        assert_eq!(failures, 0, "{label}: every pair tracks");
        assert!(along < max_along_m, "{label}: along-track RMS {along} m");
        assert!(lateral < max_along_m, "{label}: lateral RMS {lateral} m");
        // (error/σ)² per axis ≈ 1: neither overconfident nor hiding behind a large σ.
        assert!((0.3..3.0).contains(&nees), "{label}: NEES/3 {nees}");
    }
}

#[test]
fn without_a_prior_the_covariance_covers_the_unknown_tilt() {
    let r = run();
    let cfg = VisualConfig::default();
    let pairs: Vec<(&Shot, &Shot)> = (0..r.shots.len() - 2)
        .step_by(3)
        .map(|k| (&r.shots[k], &r.shots[k + 2]))
        .collect();
    let (s, failures) = evaluate(&pairs, false, &cfg);
    let (along, lateral, _, nees) = report("10 frames, no prior", &s, failures);
    assert_eq!(failures, 0);
    assert!(along < 0.2e-3 && lateral < 0.2e-3, "{along} {lateral}");
    assert!(nees < 3.0, "NEES/3 {nees}: covariance hides the tilt");
}

#[test]
fn chained_keyframes_give_the_pass_length() {
    let r = run();
    let cfg = VisualConfig::default();
    // A keyframe every 30 frames, as `keyframe_every` recommends, each tracked against the
    // previous one; the chain composes them.
    let every = cfg.keyframe_every / STEP;
    assert!(needs_keyframe(cfg.keyframe_every, 0.0, &cfg));
    let keys: Vec<&Shot> = r.shots.iter().step_by(every).collect();
    let mut chain = Isometry3::identity();
    let mut links = 0;
    for w in keys.windows(2) {
        let (a, b) = (w[0], w[1]);
        let key = Keyframe::new(&a.frame, &a.stripe, &r.camera, &r.plane, &cfg).expect("key");
        let prior = rough_prior(&truth(a, b));
        let d = track(&key, &b.frame, &b.stripe, &r.camera, Some(&prior), &cfg).expect("link");
        chain *= Isometry3::from_parts(d.translation_m.into(), d.rotation);
        links += 1;
    }
    let t = truth(keys[0], keys[keys.len() - 1]);
    let (measured, true_len) = (-chain.translation.vector.y, -t.translation.vector.y);
    let err_pct = 100.0 * (measured - true_len) / true_len;
    eprintln!(
        "chain of {links} keyframe links: along-track {:.3} mm measured, {:.3} mm true, error \
         {:.4} mm ({err_pct:.4} %)",
        measured * 1e3,
        true_len * 1e3,
        (measured - true_len) * 1e3
    );
    assert!(err_pct.abs() < 0.1, "along-track error {err_pct} %");
}

#[test]
fn a_textureless_scene_is_reported_as_such() {
    let r = run();
    let s = &r.shots[r.shots.len() / 3];
    let mut flat = s.frame.clone();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for p in flat.pixels.iter_mut() {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let u = (state >> 11) as f64 / (1u64 << 53) as f64;
        // Keep the stripe (bright), flatten everything else to 60 DN with σ 2 DN noise.
        if *p < 150.0 {
            *p = 60.0 + ((u - 0.5) * 6.9) as f32;
        }
    }
    let (stripe, _) = extract_stripe(&flat, &StripeConfig::default());
    assert!(stripe.len() > 100, "the stripe is still there");
    let k = Keyframe::new(
        &flat,
        &stripe,
        &r.camera,
        &r.plane,
        &VisualConfig::default(),
    );
    assert!(
        matches!(k, Err(VisualFailure::Textureless { .. })),
        "{:?}",
        k.map(|k| k.patch_count())
    );
}

#[test]
fn without_a_stripe_there_is_no_depth() {
    let r = run();
    let s = &r.shots[r.shots.len() / 3];
    let k = Keyframe::new(&s.frame, &[], &r.camera, &r.plane, &VisualConfig::default());
    assert!(matches!(k, Err(VisualFailure::NoDepth { .. })));
}

#[test]
fn a_motion_beyond_the_search_range_is_an_error_not_a_wrong_answer() {
    let r = run();
    let cfg = VisualConfig::default();
    // 60 frames ≈ 160 px of image motion without a prior: far beyond `search_px`.
    let mut outcomes = std::collections::BTreeMap::new();
    for k in (0..r.shots.len() - 12).step_by(6) {
        let (a, b) = (&r.shots[k], &r.shots[k + 12]);
        let key = Keyframe::new(&a.frame, &a.stripe, &r.camera, &r.plane, &cfg).expect("key");
        match track(&key, &b.frame, &b.stripe, &r.camera, None, &cfg) {
            Ok(d) => {
                let e = (d.translation_m - truth(a, b).translation.vector).norm();
                panic!("answered {:?} with error {e} m", d.translation_m)
            }
            Err(e) => *outcomes.entry(e.kind()).or_insert(0) += 1,
        }
    }
    eprintln!("60 frames without prior: {outcomes:?}");
}

#[test]
fn a_blurred_frame_fails_or_stays_honest() {
    let r = run();
    let cfg = VisualConfig::default();
    let (a, b) = (&r.shots[10], &r.shots[12]);
    let mut blurred = b.frame.clone();
    let (w, h) = (b.frame.width as usize, b.frame.height as usize);
    uwsld::sim::render::blur(&mut blurred.pixels, w, h, 4.0);
    let key = Keyframe::new(&a.frame, &a.stripe, &r.camera, &r.plane, &cfg).expect("key");
    let t = truth(a, b);
    match track(
        &key,
        &blurred,
        &b.stripe,
        &r.camera,
        Some(&rough_prior(&t)),
        &cfg,
    ) {
        Err(e) => eprintln!("blurred: {e}"),
        Ok(d) => {
            let e = d.translation_m - t.translation.vector;
            let nees = (e.transpose() * d.translation_cov.try_inverse().unwrap() * e)[0];
            eprintln!("blurred: error {:.4} mm, NEES {nees:.2}", e.norm() * 1e3);
            assert!(
                nees < 16.0,
                "blurred frame answered with an overconfident σ"
            );
        }
    }
}
