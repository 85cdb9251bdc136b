//! Intrinsics calibration against synthetic boards projected by the exact forward model
//! (`camera::PinholeBrown`, and a flat refractive port written here), with known truth.
use nalgebra::{Rotation3, Vector2, Vector3};
use std::time::Instant;
use uwsld::calib::{
    calibrate_intrinsics, estimate_board_pose, IntrinsicsConfig, Pinhole, RayModel,
    ViewObservations,
};
use uwsld::camera::PinholeBrown;
use uwsld::Error;

const W: u32 = 1280;
const H: u32 = 960;

fn truth() -> PinholeBrown {
    PinholeBrown {
        fx: 1100.0,
        fy: 1098.0,
        cx: 645.0,
        cy: 478.0,
        skew: 0.0,
        k1: -0.12,
        k2: 0.08,
        p1: 5e-4,
        p2: -3e-4,
        k3: 0.0,
    }
}

/// SplitMix64: deterministic test randomness without depending on a crate's API.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let u1 = self.uniform(1e-300, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Board → camera rotation and translation.
type BoardPose = (Rotation3<f64>, Vector3<f64>);

/// 9×6 inner corners, 40 mm squares, origin at the first corner.
fn board() -> Vec<[f64; 3]> {
    (0..6)
        .flat_map(|r| (0..9).map(move |c| [0.04 * c as f64, 0.04 * r as f64, 0.0]))
        .collect()
}
const BOARD_CENTRE: [f64; 2] = [0.16, 0.10];

/// A board pose with its centre on a random line of sight, tilted by up to `max_tilt_deg`
/// about a random in-plane axis.
fn random_pose(rng: &mut Rng, max_tilt_deg: f64) -> (Rotation3<f64>, Vector3<f64>) {
    let tilt = rng.uniform(0.0, max_tilt_deg).to_radians();
    let axis_angle = rng.uniform(0.0, std::f64::consts::TAU);
    let spin = rng.uniform(-0.3, 0.3);
    let r = Rotation3::new(Vector3::new(axis_angle.cos(), axis_angle.sin(), 0.0) * tilt)
        * Rotation3::new(Vector3::z() * spin);
    let z = rng.uniform(0.55, 1.1);
    let c = Vector3::new(rng.uniform(-0.3, 0.3) * z, rng.uniform(-0.25, 0.25) * z, z);
    let t = c - r * Vector3::new(BOARD_CENTRE[0], BOARD_CENTRE[1], 0.0);
    (r, t)
}

/// Views whose every corner lands inside the image (with a margin), projected by `project`.
fn views_with(
    seed: u64,
    n: usize,
    max_tilt_deg: f64,
    noise_px: f64,
    project: &dyn Fn(&Vector3<f64>) -> Option<Vector2<f64>>,
) -> (Vec<ViewObservations>, Vec<BoardPose>) {
    let mut rng = Rng(seed);
    let object = board();
    let mut views = Vec::new();
    let mut poses = Vec::new();
    while views.len() < n {
        let (r, t) = random_pose(&mut rng, max_tilt_deg);
        let image: Option<Vec<[f64; 2]>> = object
            .iter()
            .map(|x| {
                let px = project(&(r * Vector3::new(x[0], x[1], x[2]) + t))?;
                let inside =
                    px.x > 10.0 && px.y > 10.0 && px.x < W as f64 - 10.0 && px.y < H as f64 - 10.0;
                inside.then_some([px.x, px.y])
            })
            .collect();
        let Some(mut image) = image else { continue };
        for u in &mut image {
            u[0] += noise_px * rng.gauss();
            u[1] += noise_px * rng.gauss();
        }
        views.push(ViewObservations {
            name: format!("view{:02}", views.len()),
            object: object.clone(),
            image,
        });
        poses.push((r, t));
    }
    (views, poses)
}

fn pinhole_views(seed: u64, n: usize, noise_px: f64) -> (Vec<ViewObservations>, Vec<BoardPose>) {
    let cam = truth();
    views_with(seed, n, 45.0, noise_px, &|p| {
        cam.project(&nalgebra::Point3::from(*p))
    })
}

/// Rotation difference (radians, ≈ Frobenius distance / √2; stable at tiny angles where
/// acos of the trace is not).
fn rot_err(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    (a.matrix() - b.matrix()).norm() / std::f64::consts::SQRT_2
}

fn k_truth(cam: &PinholeBrown) -> [f64; 4] {
    [cam.fx, cam.fy, cam.cx, cam.cy]
}

fn max_rel_err(k: &[f64; 5], cam: &PinholeBrown) -> f64 {
    k_truth(cam)
        .iter()
        .zip(k)
        .map(|(t, e)| ((e - t) / t).abs())
        .fold(0.0, f64::max)
}

#[test]
fn exact_views_recover_the_camera_exactly() {
    let (views, poses) = pinhole_views(1, 18, 0.0);
    let res = calibrate_intrinsics(&views, W, H, &Pinhole, &IntrinsicsConfig::default()).unwrap();
    let cam = truth();
    let rel = max_rel_err(&res.k, &cam);
    eprintln!(
        "exact: K {:?} dist {:?} max rel err {rel:.3e}, rms {:.3e} px, {} iterations",
        res.k, res.dist, res.rms_px, res.iterations
    );
    assert!(rel < 1e-6, "K {:?}", res.k);
    let dist_truth = [cam.k1, cam.k2, cam.p1, cam.p2, cam.k3];
    for (e, t) in res.dist.iter().zip(dist_truth) {
        assert!((e - t).abs() < 1e-6, "dist {:?}", res.dist);
    }
    assert!(res.rms_px < 1e-6, "rms {}", res.rms_px);
    assert!(res.converged && res.reliable, "{:?}", res.warnings);
    assert_eq!(res.outliers_dropped, 0);
    for (v, (r, t)) in res.views.iter().zip(&poses) {
        assert!(rot_err(&v.rotation, r) < 1e-7);
        assert!((v.translation - t).norm() < 1e-7);
        assert_eq!(v.corners_used, 54);
    }
}

#[test]
fn noisy_views_agree_with_truth_within_their_standard_deviations() {
    let cam = truth();
    let (views, _) = pinhole_views(2, 18, 0.05);
    let res = calibrate_intrinsics(&views, W, H, &Pinhole, &IntrinsicsConfig::default()).unwrap();
    eprintln!(
        "noise 0.05: K {:?} ± {:?}, rms {:.4} px, {:?}",
        res.k, res.std_dev_k, res.rms_px, res.diagnostics
    );
    assert!(res.reliable, "{:?}", res.warnings);
    for (i, t) in k_truth(&cam).iter().enumerate() {
        let err = res.k[i] - t;
        assert!((err / t).abs() < 2e-3, "K[{i}] {} vs {t}", res.k[i]);
        assert!(
            err.abs() < 4.0 * res.std_dev_k[i],
            "K[{i}] error {err} vs σ {}",
            res.std_dev_k[i]
        );
        // A standard deviation that dwarfs the error would make the 4σ test vacuous.
        assert!(
            res.std_dev_k[i] < 1e-3 * t,
            "σ(K[{i}]) {}",
            res.std_dev_k[i]
        );
    }
    assert!((res.diagnostics.sigma_px / 0.05 - 1.0).abs() < 0.1);
    assert_eq!(res.outliers_dropped, 0);
    assert_eq!(res.std_dev_k[4], 0.0, "skew is fixed");
}

#[test]
fn gross_outliers_are_dropped_and_counted() {
    let cam = truth();
    let (mut views, _) = pinhole_views(3, 18, 0.05);
    let planted = [(0usize, 5usize), (3, 20), (7, 53), (7, 0), (12, 30)];
    for (k, &(v, c)) in planted.iter().enumerate() {
        let a = 1.3 * k as f64;
        views[v].image[c][0] += 10.0 * a.cos();
        views[v].image[c][1] += 10.0 * a.sin();
    }
    let res = calibrate_intrinsics(&views, W, H, &Pinhole, &IntrinsicsConfig::default()).unwrap();
    eprintln!(
        "outliers: dropped {}, K {:?}, rel err {:.3e}, rms {:.4}",
        res.outliers_dropped,
        res.k,
        max_rel_err(&res.k, &cam),
        res.rms_px
    );
    assert_eq!(res.outliers_dropped, planted.len());
    for &(v, c) in &planted {
        assert!(!res.views[v].inlier[c], "view {v} corner {c} kept");
        let r = res.views[v].residuals[c];
        assert!((r[0].hypot(r[1]) - 10.0).abs() < 0.5, "residual {r:?}");
    }
    assert!(max_rel_err(&res.k, &cam) < 2e-3);
    // RMS of the residual norm (OpenCV's figure): √2 σ for isotropic noise σ.
    assert!((res.rms_px / (0.05 * std::f64::consts::SQRT_2) - 1.0).abs() < 0.1);
    assert!(res.reliable, "{:?}", res.warnings);
}

/// `n` views of one board pose jittered by ±0.3° and ±5 mm, with 0.05 px corner noise.
fn jittered_views(
    cam: &PinholeBrown,
    object: &[[f64; 3]],
    base: BoardPose,
    n: usize,
    seed: u64,
) -> Vec<ViewObservations> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|i| {
            let jitter = Rotation3::new(
                Vector3::new(
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                ) * 0.3f64.to_radians(),
            );
            let r = jitter * base.0;
            let t = base.1
                + Vector3::new(
                    rng.uniform(-0.005, 0.005),
                    rng.uniform(-0.005, 0.005),
                    rng.uniform(-0.005, 0.005),
                );
            let image = object
                .iter()
                .map(|x| {
                    let p = cam
                        .project(&nalgebra::Point3::from(r * Vector3::from(*x) + t))
                        .unwrap();
                    [p.x + 0.05 * rng.gauss(), p.y + 0.05 * rng.gauss()]
                })
                .collect();
            ViewObservations {
                name: format!("same{i}"),
                object: object.to_vec(),
                image,
            }
        })
        .collect()
}

fn assert_flagged_degenerate(views: &[ViewObservations], w: u32, h: u32) {
    let res = calibrate_intrinsics(views, w, h, &Pinhole, &IntrinsicsConfig::default()).unwrap();
    eprintln!(
        "degenerate {w}x{h}: K {:?}, rms {:.4}, diagnostics {:?}",
        res.k, res.rms_px, res.diagnostics
    );
    for warning in &res.warnings {
        eprintln!("  {warning}");
    }
    assert!(!res.reliable);
    assert!(res.warnings.iter().any(|w| w.contains("nearly parallel")));
    assert!(res.warnings.iter().any(|w| w.contains("poorly determined")));
}

#[test]
fn parallel_boards_are_reported_unreliable() {
    let base = (
        Rotation3::new(Vector3::new(0.05, -0.04, 0.1)),
        Vector3::new(-0.16, -0.1, 0.8),
    );
    assert_flagged_degenerate(&jittered_views(&truth(), &board(), base, 15, 4), W, H);
}

#[test]
fn parallel_boards_on_a_small_camera_are_reported_unreliable() {
    // Shaped like the real dreameer data1 set: 320×240, an 8×5 board, 14 near-identical views.
    let cam = PinholeBrown {
        fx: 196.0,
        fy: 252.0,
        cx: 160.0,
        cy: 119.0,
        skew: 0.0,
        k1: -0.05,
        k2: 0.02,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
    };
    let object: Vec<[f64; 3]> = (0..5)
        .flat_map(|r| (0..8).map(move |c| [0.025 * c as f64, 0.025 * r as f64, 0.0]))
        .collect();
    let base = (
        Rotation3::new(Vector3::new(0.1, 0.05, 0.02)),
        Vector3::new(-0.09, -0.05, 0.45),
    );
    assert_flagged_degenerate(&jittered_views(&cam, &object, base, 14, 11), 320, 240);
}

/// A flat interface at z = d between air (camera side) and water of index n, no glass: the
/// exact air-side direction of the ray that reaches a point, by Newton on the air-side
/// tangent s of the ray: d·s + (z − d)·tan θ_w(s) = ρ, with tan θ_w = s / √(n² + (n²−1)s²).
struct FlatInterface {
    d: f64,
    n: f64,
}

impl RayModel for FlatInterface {
    fn normalized(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z <= self.d {
            return None;
        }
        let rho = p.x.hypot(p.y);
        if rho == 0.0 {
            return Some(Vector2::zeros());
        }
        let n2 = self.n * self.n;
        let mut s = rho / (self.d + (p.z - self.d) / self.n);
        for _ in 0..50 {
            let q = n2 + (n2 - 1.0) * s * s;
            let f = self.d * s + (p.z - self.d) * s / q.sqrt() - rho;
            let df = self.d + (p.z - self.d) * n2 / (q * q.sqrt());
            let step = f / df;
            s -= step;
            if step.abs() < 1e-16 * s.abs().max(1.0) {
                break;
            }
        }
        Some(Vector2::new(p.x / rho * s, p.y / rho * s))
    }
    fn paraxial_magnification(&self) -> f64 {
        self.n
    }
}

#[test]
fn flat_port_model_converges_from_the_paraxial_start() {
    let port = FlatInterface { d: 0.02, n: 1.333 };
    // In water the lens sees a narrower field: a shorter focal length keeps the boards in view.
    let cam = PinholeBrown {
        fx: 800.0,
        fy: 798.0,
        ..truth()
    };
    let (views, poses) = views_with(5, 16, 45.0, 0.0, &|p| {
        Some(cam.distorted_to_pixel(cam.distort(port.normalized(p)?)))
    });
    // The forward model really is refractive: a pinhole would misplace these corners.
    let p = poses[0].0 * Vector3::new(0.0, 0.0, 0.0) + poses[0].1;
    assert!((port.normalized(&p).unwrap() - Vector2::new(p.x / p.z, p.y / p.z)).norm() > 1e-2);
    let res = calibrate_intrinsics(&views, W, H, &port, &IntrinsicsConfig::default()).unwrap();
    let rel = max_rel_err(&res.k, &cam);
    eprintln!(
        "flat port: K {:?} dist {:?} rel err {rel:.3e}, rms {:.3e}, {} iterations",
        res.k, res.dist, res.rms_px, res.iterations
    );
    assert!(rel < 1e-6);
    assert!(res.rms_px < 1e-6);
    assert!(res.reliable, "{:?}", res.warnings);
    for (v, (r, t)) in res.views.iter().zip(&poses) {
        assert!(rot_err(&v.rotation, r) < 1e-6);
        assert!((v.translation - t).norm() < 1e-6);
    }
    // And the pose-only solver agrees for fixed intrinsics.
    let (r, t, rms) = estimate_board_pose(&res.k, &res.dist, &port, &views[3]).unwrap();
    assert!(rot_err(&r, &poses[3].0) < 1e-6 && (t - poses[3].1).norm() < 1e-6 && rms < 1e-6);
}

#[test]
fn board_pose_for_known_intrinsics() {
    let cam = truth();
    let (views, poses) = pinhole_views(6, 6, 0.0);
    let k = [cam.fx, cam.fy, cam.cx, cam.cy, 0.0];
    let dist = [cam.k1, cam.k2, cam.p1, cam.p2, cam.k3];
    for (v, (r, t)) in views.iter().zip(&poses) {
        let (re, te, rms) = estimate_board_pose(&k, &dist, &Pinhole, v).unwrap();
        assert!(rot_err(&re, r) < 1e-9, "{}", rot_err(&re, r));
        assert!((te - t).norm() < 1e-9);
        assert!(rms < 1e-8);
    }
}

#[test]
fn fixed_parameters_stay_fixed() {
    let cam = PinholeBrown {
        fy: 1100.0,
        p1: 0.0,
        p2: 0.0,
        ..truth()
    };
    let (views, _) = views_with(7, 12, 45.0, 0.0, &|p| {
        cam.project(&nalgebra::Point3::from(*p))
    });
    let cfg = IntrinsicsConfig {
        fix_aspect_ratio: true,
        fix_k3: true,
        fix_tangential: true,
        ..Default::default()
    };
    let res = calibrate_intrinsics(&views, W, H, &Pinhole, &cfg).unwrap();
    assert_eq!(res.k[0], res.k[1]);
    assert_eq!(res.dist[2..], [0.0, 0.0, 0.0]);
    assert_eq!(res.std_dev_dist[2..], [0.0, 0.0, 0.0]);
    assert!(max_rel_err(&res.k, &cam) < 1e-6, "{:?}", res.k);
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let (views, _) = pinhole_views(8, 4, 0.0);
    let cfg = IntrinsicsConfig::default();
    let is_input = |r: uwsld::Result<_>| matches!(r, Err(Error::Input { .. }));
    assert!(is_input(calibrate_intrinsics(
        &views[..2],
        W,
        H,
        &Pinhole,
        &cfg
    )));
    let mut short = views.clone();
    short[1].image.pop();
    assert!(is_input(calibrate_intrinsics(&short, W, H, &Pinhole, &cfg)));
    let mut nan = views.clone();
    nan[2].image[7][1] = f64::NAN;
    assert!(is_input(calibrate_intrinsics(&nan, W, H, &Pinhole, &cfg)));
    let mut lifted = views.clone();
    lifted[0].object[3][2] = 0.01;
    assert!(is_input(calibrate_intrinsics(
        &lifted, W, H, &Pinhole, &cfg
    )));
    // Two views made unusable (collinear corners, too few corners) leave only two.
    let mut thin = views[..4].to_vec();
    thin[0].object.truncate(3);
    thin[0].image.truncate(3);
    thin[1].object.truncate(9);
    thin[1].image.truncate(9);
    let err = calibrate_intrinsics(&thin, W, H, &Pinhole, &cfg).unwrap_err();
    assert!(err.to_string().contains("2 usable view"), "{err}");
    assert!(matches!(
        estimate_board_pose(
            &[1.0, 1.0, 0.0, 0.0, f64::NAN],
            &[0.0; 5],
            &Pinhole,
            &views[0]
        ),
        Err(Error::Input { .. })
    ));
}

#[test]
fn twenty_five_views_calibrate_quickly() {
    let (views, _) = pinhole_views(9, 25, 0.05);
    let start = Instant::now();
    let res = calibrate_intrinsics(&views, W, H, &Pinhole, &IntrinsicsConfig::default()).unwrap();
    let elapsed = start.elapsed().as_secs_f64();
    eprintln!(
        "25 views × 54 corners: {elapsed:.3} s, {} iterations, rel err {:.3e}",
        res.iterations,
        max_rel_err(&res.k, &truth())
    );
    assert!(res.reliable && max_rel_err(&res.k, &truth()) < 2e-3);
    assert!(elapsed < 1.0, "{elapsed} s");
}

#[test]
fn meaningless_corners_do_not_panic_and_are_not_called_reliable() {
    let mut rng = Rng(10);
    let object = board();
    let views: Vec<ViewObservations> = (0..6)
        .map(|i| ViewObservations {
            name: format!("junk{i}"),
            object: object.clone(),
            image: object
                .iter()
                .map(|_| [rng.uniform(0.0, 320.0), rng.uniform(0.0, 240.0)])
                .collect(),
        })
        .collect();
    match calibrate_intrinsics(&views, 320, 240, &Pinhole, &IntrinsicsConfig::default()) {
        Ok(res) => {
            eprintln!("junk: K {:?}, warnings {:?}", res.k, res.warnings);
            assert!(!res.reliable);
            assert!(res.warnings.iter().any(|w| w.starts_with("UNRELIABLE")));
        }
        Err(e) => {
            eprintln!("junk: {e}");
            assert!(matches!(e, Error::Input { .. }), "{e}")
        }
    }
}

#[test]
fn standard_deviations_match_the_scatter_over_many_noise_draws() {
    // Over independent noise draws, (error / σ)² averages 1 when the standard deviations are
    // right; 24 draws × 4 parameters put the mean within about ±0.3 of it.
    let cam = truth();
    let mut sum = 0.0;
    let mut n = 0;
    for seed in 100..124 {
        let (views, _) = pinhole_views(seed, 10, 0.1);
        let res =
            calibrate_intrinsics(&views, W, H, &Pinhole, &IntrinsicsConfig::default()).unwrap();
        for (i, t) in k_truth(&cam).iter().enumerate() {
            sum += ((res.k[i] - t) / res.std_dev_k[i]).powi(2);
            n += 1;
        }
    }
    let mean = sum / n as f64;
    eprintln!("mean (error/σ)² over {n}: {mean:.3}");
    assert!((0.6..1.5).contains(&mean), "{mean}");
}

#[test]
fn a_modest_but_sound_set_is_not_called_unreliable() {
    // 10 views tilted by at most 25°, 0.1 px noise: a plain hand-held session. The checks must
    // not cry wolf on it.
    let cam = truth();
    let (views, _) = views_with(12, 10, 25.0, 0.1, &|p| {
        cam.project(&nalgebra::Point3::from(*p))
    });
    let res = calibrate_intrinsics(&views, W, H, &Pinhole, &IntrinsicsConfig::default()).unwrap();
    eprintln!(
        "modest: K {:?} ± {:?}, rel err {:.3e}, {:?}",
        res.k,
        res.std_dev_k,
        max_rel_err(&res.k, &cam),
        res.diagnostics
    );
    assert!(res.reliable, "{:?}", res.warnings);
    assert!(max_rel_err(&res.k, &cam) < 5e-3);
}
