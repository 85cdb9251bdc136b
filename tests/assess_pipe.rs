//! Pipe model against an analytic scene scanned the way a laser-stripe scanner scans it.
//!
//! Scene (pipe frame: axis along x', origin at the pipe start): sections of OD 50 mm and flanges
//! of OD 80 mm, 160 + 10 + 160 + 10 + 160 = 500 mm, closed ends; a 3 mm dent and a 4 mm growth;
//! the pipe rests on its flanges (sections suspended ≈ 15 mm) over an undulating sand bed
//! (±3.5 mm), yawed 3° and tilted 1° from world +x. The scanner (camera at the origin of the
//! scanner, laser 100 mm ahead, both 0.4 m above the sand) moves along world +x; its sheet
//! is tilted forward so it meets the sand under the camera and turned 5° about z. Every ray
//! of the sheet is cast into the scene; a hit is kept only when the camera sees it (normal
//! facing the camera, no other solid on the way), so flange shadows and the visible arc come
//! from the geometry, not from a rule. Noise is isotropic Gaussian (also along the axis, the
//! harder case for edges).
use nalgebra::{Point3, Rotation3, Vector3};
use uwsld::assess::{fit_pipe, fit_pipe_profiles, PipeFitConfig, PipeModel, SegmentKind};

struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

const R_SEC: f64 = 0.025;
const R_FL: f64 = 0.040;
/// (start, end, radius) in the pipe frame, metres.
const SOLIDS: [(f64, f64, f64); 5] = [
    (0.000, 0.160, R_SEC),
    (0.160, 0.170, R_FL),
    (0.170, 0.330, R_SEC),
    (0.330, 0.340, R_FL),
    (0.340, 0.500, R_SEC),
];
const SAND_Z: f64 = -0.4;

struct Defect {
    t: f64,
    clock: f64,
    length: f64,
    width: f64,
    /// Radial offset at the centre (negative: dent).
    height: f64,
}
const DEFECTS: [Defect; 2] = [
    Defect {
        t: 0.080,
        clock: 0.35,
        length: 0.015,
        width: 0.012,
        height: -0.003,
    },
    Defect {
        t: 0.420,
        clock: -0.25,
        length: 0.012,
        width: 0.010,
        height: 0.004,
    },
];

struct Scene {
    rot: Rotation3<f64>,
    origin: Point3<f64>,
}

fn sand(x: f64, y: f64) -> f64 {
    use std::f64::consts::TAU;
    SAND_Z
        + 0.002 * (TAU * x / 0.17).sin() * (TAU * y / 0.23).cos()
        + 0.0015 * (TAU * (x + y) / 0.09 + 1.0).sin()
}

impl Scene {
    fn new(yaw_deg: f64, tilt_deg: f64) -> Self {
        // Tilt raises the far end (rotation about the pipe-frame y' by −tilt), then yaw.
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::y_axis(), -tilt_deg.to_radians());
        let dir = rot * Vector3::x();
        // The first flange's bottom sits on the mean sand level (+1 mm).
        let t_rest = 0.165;
        let y0 = -0.25 * dir.y / dir.x;
        let z_rest = SAND_Z + R_FL + 0.001;
        let origin = Point3::new(-0.0, y0, z_rest - t_rest * dir.z);
        Scene { rot, origin }
    }
    fn axis_dir(&self) -> Vector3<f64> {
        self.rot * Vector3::x()
    }
    /// First hit of a world ray with the pipe: (s, local hit, solid index, on the side surface).
    fn hit_pipe(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
    ) -> Option<(f64, Point3<f64>, usize, bool)> {
        let lo = self.rot.inverse() * (o - self.origin);
        let ld = self.rot.inverse() * d;
        let mut best: Option<(f64, Point3<f64>, usize, bool)> = None;
        for (k, &(a, b, r)) in SOLIDS.iter().enumerate() {
            if let Some((s_in, s_out, side)) = solid_interval(&lo, &ld, a, b, r) {
                if s_in > 1e-9 && s_in <= s_out && best.is_none_or(|h| s_in < h.0) {
                    best = Some((s_in, Point3::from(lo + ld * s_in), k, side));
                }
            }
        }
        best
    }
    /// Does the world segment p→q pass through any solid other than `skip`?
    fn occluded(&self, p: &Point3<f64>, q: &Point3<f64>, skip: usize) -> bool {
        let lo = self.rot.inverse() * (p - self.origin);
        let ld = self.rot.inverse() * (q - p);
        SOLIDS.iter().enumerate().any(|(k, &(a, b, r))| {
            k != skip
                && solid_interval(&lo, &ld, a, b, r)
                    .is_some_and(|(s0, s1, _)| s0.max(1e-9) < s1.min(1.0))
        })
    }
}

/// Parameter interval of a (local) ray inside the finite solid cylinder; `side` tells whether
/// it enters through the curved surface (else through an end disk).
fn solid_interval(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    a: f64,
    b: f64,
    r: f64,
) -> Option<(f64, f64, bool)> {
    let qa = d.y * d.y + d.z * d.z;
    let qb = 2.0 * (o.y * d.y + o.z * d.z);
    let qc = o.y * o.y + o.z * o.z - r * r;
    let (c0, c1) = if qa < 1e-18 {
        if qc > 0.0 {
            return None;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc <= 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        ((-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa))
    };
    let (x0, x1) = if d.x.abs() < 1e-18 {
        if o.x < a || o.x > b {
            return None;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let u = (a - o.x) / d.x;
        let v = (b - o.x) / d.x;
        (u.min(v), u.max(v))
    };
    let s0 = c0.max(x0);
    let s1 = c1.min(x1);
    (s0 < s1).then_some((s0, s1, c0 >= x0))
}

fn defect_offset(t: f64, clock: f64) -> f64 {
    DEFECTS
        .iter()
        .map(|df| {
            let u = (t - df.t) / (0.5 * df.length);
            let v = R_SEC * (clock - df.clock) / (0.5 * df.width);
            let rho = (u * u + v * v).sqrt();
            if rho < 1.0 {
                df.height * (0.5 * std::f64::consts::PI * rho).cos().powi(2)
            } else {
                0.0
            }
        })
        .sum()
}

struct ScanSpec {
    stripe_step: f64,
    rays: usize,
    noise: f64,
    outlier_fraction: f64,
    with_pipe: bool,
    seed: u64,
}

/// A sheet sweeping back and forth (triangle wave) about the laser's across-track axis while the
/// scanner advances: the profiles' spacing along the pipe varies stripe by stripe.
struct Sweep {
    amplitude_deg: f64,
    /// Stripes per full back-and-forth period.
    period: usize,
}

fn scan(scene: &Scene, spec: &ScanSpec) -> Vec<Point3<f64>> {
    scan_profiles(scene, spec, None).0
}

/// The scan and, per point, the index of the stripe (profile) it belongs to.
fn scan_profiles(
    scene: &Scene,
    spec: &ScanSpec,
    sweep: Option<&Sweep>,
) -> (Vec<Point3<f64>>, Vec<u32>) {
    let mut rng = Rng(spec.seed);
    let mut frames = Vec::new();
    let baseline = 0.1;
    let height = -SAND_Z;
    let alpha0 = (baseline / height).atan();
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 5f64.to_radians());
    let across = turn * Vector3::y();
    let half_fan = 15f64.to_radians();
    let mut out = Vec::new();
    let stripes = ((0.62 / spec.stripe_step) as usize) + 1;
    for k in 0..stripes {
        let sweep_angle = sweep.map_or(0.0, |s| {
            let phase = (k % s.period) as f64 / s.period as f64;
            let tri = if phase < 0.5 {
                4.0 * phase - 1.0
            } else {
                3.0 - 4.0 * phase
            };
            s.amplitude_deg.to_radians() * tri
        });
        let alpha = alpha0 + sweep_angle;
        let down = turn * Vector3::new(-alpha.sin(), 0.0, -alpha.cos());
        let xs = -0.06 + k as f64 * spec.stripe_step;
        let cam = Point3::new(xs, 0.0, 0.0);
        let laser = Point3::new(xs + baseline, 0.0, 0.0);
        for j in 0..spec.rays {
            let g = -half_fan + 2.0 * half_fan * (j as f64 + 0.5) / spec.rays as f64;
            let d = (down * g.cos() + across * g.sin()).normalize();
            let Some((hit, _)) = cast(scene, &laser, &d, &cam, spec.with_pipe) else {
                continue;
            };
            out.push(hit + Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * spec.noise);
            frames.push(k as u32);
        }
    }
    let n_out = (out.len() as f64 * spec.outlier_fraction) as usize;
    if n_out > 0 {
        let mut lo = out[0];
        let mut hi = out[0];
        for p in &out {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        for _ in 0..n_out {
            let u = Vector3::new(rng.uniform(), rng.uniform(), rng.uniform());
            out.push(lo + (hi - lo).component_mul(&u));
            frames.push((rng.uniform() * stripes as f64) as u32);
        }
    }
    (out, frames)
}

/// The point where a ray of the sheet from `laser` along `d` lights the scene, when the camera
/// at `cam` sees it, and the surface lit: the solid's index, or `usize::MAX` for the sand.
fn cast(
    scene: &Scene,
    laser: &Point3<f64>,
    d: &Vector3<f64>,
    cam: &Point3<f64>,
    with_pipe: bool,
) -> Option<(Point3<f64>, usize)> {
    let (laser, cam) = (*laser, *cam);
    // Sand: fixed-point iteration on the height field (gentle slopes converge fast).
    let mut s = (SAND_Z - laser.z) / d.z;
    for _ in 0..6 {
        let p = laser + d * s;
        s = (sand(p.x, p.y) - laser.z) / d.z;
    }
    let mut hit = laser + d * s;
    let mut surface = usize::MAX;
    if with_pipe {
        if let Some((sp, local, k_solid, side)) = scene.hit_pipe(&laser, d) {
            if sp < s {
                let mut lp = local;
                let normal_local = if side {
                    Vector3::new(0.0, lp.y, lp.z).normalize()
                } else if (lp.x - SOLIDS[k_solid].0).abs() < 1e-9 {
                    -Vector3::x()
                } else {
                    Vector3::x()
                };
                if side && SOLIDS[k_solid].2 == R_SEC {
                    let clock = lp.y.atan2(lp.z);
                    let off = defect_offset(lp.x, clock);
                    lp += normal_local * off;
                }
                let world = scene.origin + scene.rot * lp.coords;
                let n = scene.rot * normal_local;
                if n.dot(&(cam - world)) <= 0.0 || scene.occluded(&world, &cam, k_solid) {
                    return None;
                }
                hit = world;
                surface = k_solid;
            }
        }
    }
    if scene.occluded(&hit, &cam, usize::MAX) && (hit.z - sand(hit.x, hit.y)).abs() < 1e-6 {
        return None; // sand in the pipe's camera shadow
    }
    Some((hit, surface))
}

/// Truth: kinds and lengths (mm) in order.
fn truth_segments() -> Vec<(SegmentKind, f64, f64)> {
    SOLIDS
        .iter()
        .map(|&(a, b, r)| {
            let kind = if r == R_SEC {
                SegmentKind::Section
            } else {
                SegmentKind::Flange
            };
            (kind, (b - a) * 1e3, 2.0 * r * 1e3)
        })
        .collect()
}

struct Errors {
    diameter_mm: f64,
    axis_deg: f64,
    total_rel: f64,
    max_segment_mm: f64,
}

fn check(model: &PipeModel, scene: &Scene, label: &str) -> Errors {
    let truth = truth_segments();
    let kinds: Vec<SegmentKind> = model.segments.iter().map(|s| s.kind).collect();
    let want: Vec<SegmentKind> = truth.iter().map(|t| t.0).collect();
    assert_eq!(kinds, want, "{label}: segments {:#?}", model.segments);
    let dir = scene.axis_dir();
    let axis_deg = model
        .axis
        .direction
        .dot(&dir)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    let mut max_seg: f64 = 0.0;
    for (s, t) in model.segments.iter().zip(&truth) {
        max_seg = max_seg.max((s.length_mm - t.1).abs());
    }
    let e = Errors {
        diameter_mm: model.diameter_mm - 2.0 * R_SEC * 1e3,
        axis_deg,
        total_rel: (model.length_mm - 500.0) / 500.0,
        max_segment_mm: max_seg,
    };
    eprintln!(
        "{label}: points {} pipe {} inliers {} | D {:.4} mm (err {:+.4}) rmse {:.3} | axis err \
         {:.4}° | length {:.3} mm (rel {:+.4} %) | max segment err {:.3} mm",
        model.points,
        model.pipe_points,
        model.inliers,
        model.diameter_mm,
        e.diameter_mm,
        model.rmse_mm,
        e.axis_deg,
        model.length_mm,
        100.0 * e.total_rel,
        e.max_segment_mm
    );
    // Absolute edge errors: the true pipe start seen along the fitted axis.
    let t0 = (scene.origin - model.axis.point).dot(&model.axis.direction) * 1e3;
    let mut edge_err = vec![model.segments[0].start_mm - t0];
    for (s, &(_, b, _)) in model.segments.iter().zip(&SOLIDS) {
        edge_err.push(s.end_mm - (t0 + b * 1e3));
    }
    eprintln!("  edge errors (mm): {edge_err:.3?}");
    for s in &model.segments {
        eprintln!(
            "  {:?} {:8.3} .. {:8.3}  L {:8.3}  D {:7.3}",
            s.kind, s.start_mm, s.end_mm, s.length_mm, s.diameter_mm
        );
    }
    e
}

/// Targets (design / paper table 10): diameter 0.1 mm (0.2 % — tighter than the 0.5 % target;
/// with ~10⁵ surface points of σ 0.2 mm the statistical error is ~10⁻³ mm, so 0.1 mm leaves
/// room only for real bias), every segment length 0.5 mm, total length 0.1 %, axis 0.2°.
fn assert_targets(e: &Errors, label: &str) {
    assert!(
        e.diameter_mm.abs() <= 0.1,
        "{label}: diameter error {} mm",
        e.diameter_mm
    );
    assert!(e.axis_deg <= 0.2, "{label}: axis error {}°", e.axis_deg);
    assert!(
        e.total_rel.abs() <= 1e-3,
        "{label}: total length rel error {}",
        e.total_rel
    );
    assert!(
        e.max_segment_mm <= 0.5,
        "{label}: segment length error {} mm",
        e.max_segment_mm
    );
}

#[test]
fn flanged_pipe_dense_stripes() {
    let scene = Scene::new(3.0, 1.0);
    let pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.0005,
            rays: 480,
            noise: 0.0002,
            outlier_fraction: 0.0,
            with_pipe: true,
            seed: 1,
        },
    );
    let model = fit_pipe(&pts, &PipeFitConfig::default()).expect("fit");
    let e = check(&model, &scene, "dense 0.5 mm stripes");
    assert_targets(&e, "dense");
    // Axis point is on the axis at the pipe start: within a few tenths of a mm of the truth.
    let truth_start = scene.origin;
    let w = model.axis.point - truth_start;
    let off_axis = (w - scene.axis_dir() * w.dot(&scene.axis_dir())).norm();
    assert!(
        off_axis < 2e-4,
        "axis point off the true axis by {off_axis} m"
    );
    assert!(model.warnings.is_empty(), "warnings: {:?}", model.warnings);
}

/// The same cloud gives the same model to the last bit however many threads fit it. Rayon's
/// parallel reduce pairs partial sums as the threads split the work, so the cylinder's normal
/// equations differed in their last bits between runs, and through the thresholds after them
/// curved-b's reported lengths moved by 0.002 mm from one run to the next.
#[test]
fn the_pipe_model_does_not_depend_on_the_thread_count() {
    let scene = Scene::new(3.0, 1.0);
    let pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.001,
            rays: 240,
            noise: 0.0002,
            outlier_fraction: 0.01,
            with_pipe: true,
            seed: 4,
        },
    );
    let fit_with = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool")
            .install(|| fit_pipe(&pts, &PipeFitConfig::default()).expect("fit"))
    };
    let one = fit_with(1);
    for threads in [2, 3, 5] {
        let many = fit_with(threads);
        assert_eq!(
            one.diameter_mm.to_bits(),
            many.diameter_mm.to_bits(),
            "{threads} threads"
        );
        // Through JSON: empty profile bins hold NaN, which no float equals.
        assert_eq!(
            serde_json::to_string(&one).expect("json"),
            serde_json::to_string(&many).expect("json"),
            "{threads} threads"
        );
    }
}

#[test]
fn flanged_pipe_sparse_stripes_with_outliers() {
    let scene = Scene::new(3.0, 1.0);
    let pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.002,
            rays: 640,
            noise: 0.0003,
            outlier_fraction: 0.01,
            with_pipe: true,
            seed: 2,
        },
    );
    let model = fit_pipe(&pts, &PipeFitConfig::default()).expect("fit");
    let e = check(&model, &scene, "2 mm stripes, σ 0.3 mm, 1 % outliers");
    assert_targets(&e, "sparse+outliers");
}

#[test]
fn flanged_pipe_1mm_stripes_outliers_nan() {
    let scene = Scene::new(-2.0, -1.5);
    let mut pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.001,
            rays: 400,
            noise: 0.0002,
            outlier_fraction: 0.01,
            with_pipe: true,
            seed: 3,
        },
    );
    pts.push(Point3::new(f64::NAN, 0.0, 0.0));
    pts.insert(10, Point3::new(0.0, f64::INFINITY, 0.0));
    let model = fit_pipe(&pts, &PipeFitConfig::default()).expect("fit");
    let e = check(
        &model,
        &scene,
        "1 mm stripes, yaw −2°, tilt −1.5°, 1 % outliers, NaN",
    );
    assert_targets(&e, "1mm");
    assert!(model.warnings.iter().any(|w| w.contains("non-finite")));
    let json = serde_json::to_string(&model).expect("serialise");
    assert!(json.contains("\"kind\":\"flange\""));
}

/// Axial positions (pipe frame, mm) at which the profiles cross the top of the section
/// around the pipe-frame position `near`: each profile's median over its noise-free hits within
/// 5 mm of the top line. Sorted.
fn profile_positions(scene: &Scene, pts: &[Point3<f64>], frames: &[u32], near: f64) -> Vec<f64> {
    let mut by_frame: std::collections::BTreeMap<u32, Vec<f64>> = Default::default();
    for (p, &f) in pts.iter().zip(frames) {
        let l = scene.rot.inverse() * (p - scene.origin) * 1e3;
        if l.y.abs() < 5.0 && (l.z - R_SEC * 1e3).abs() < 2.0 && (l.x - near).abs() < 10.0 {
            by_frame.entry(f).or_default().push(l.x);
        }
    }
    let mut out: Vec<f64> = by_frame
        .into_values()
        .map(|mut v| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        })
        .collect();
    out.sort_by(f64::total_cmp);
    out
}

/// A sweeping sheet (±6° triangle wave, 1 mm between stripes, the sweep moving the stripe
/// 0.8 mm per stripe on the sand as on simulated `pipeline-a-tr`) spaces the profiles
/// 0.2–1.8 mm apart along the pipe. With the profiles known, each pipe end lies between the
/// outermost profile on the pipe and the next one off it: the estimate (the middle of that gap)
/// must be within half the true local gap (plus the noise) of the analytic end, however
/// uneven the spacing. The density-based ends assume even spacing and are printed for
/// comparison.
#[test]
fn sweeping_sheet_pipe_ends_from_profiles() {
    let scene = Scene::new(3.0, 1.0);
    // 0.8 mm per stripe at 0.4 m: 2.0 mrad per stripe, so ±6° takes 2 × 105 stripes.
    let sweep = Sweep {
        amplitude_deg: 6.0,
        period: 210,
    };
    let spec = ScanSpec {
        stripe_step: 0.001,
        rays: 400,
        noise: 0.0002,
        outlier_fraction: 0.005,
        with_pipe: true,
        seed: 5,
    };
    let (pts, frames) = scan_profiles(&scene, &spec, Some(&sweep));
    let cfg = PipeFitConfig::default();
    let by_density = fit_pipe(&pts, &cfg).expect("fit without profiles");
    eprintln!(
        "density-based ends on the sweep: length {:.3} mm",
        by_density.length_mm
    );
    let model = fit_pipe_profiles(&pts, &frames, &cfg).expect("fit with profiles");
    let e = check(&model, &scene, "sweeping sheet, profiles known");
    assert!(
        e.diameter_mm.abs() <= 0.1,
        "diameter error {}",
        e.diameter_mm
    );
    assert!(e.axis_deg <= 0.2, "axis error {}°", e.axis_deg);

    // The true local gap at each end, from the noise-free profile positions.
    let clean = scan_profiles(
        &scene,
        &ScanSpec {
            noise: 0.0,
            outlier_fraction: 0.0,
            ..spec
        },
        Some(&sweep),
    );
    let t0 = (scene.origin - model.axis.point).dot(&model.axis.direction) * 1e3;
    let start_err = model.segments[0].start_mm - t0;
    let end_err = model.length_mm - (t0 + 500.0);
    let start_pos = profile_positions(&scene, &clean.0, &clean.1, 0.0);
    let end_pos = profile_positions(&scene, &clean.0, &clean.1, 500.0);
    let first_on = start_pos
        .iter()
        .position(|x| *x >= 0.0)
        .expect("profiles at the start");
    let last_on = end_pos
        .iter()
        .rposition(|x| *x <= 500.0)
        .expect("profiles at the end");
    let start_gap = start_pos[first_on + 1] - start_pos[first_on];
    let end_gap = end_pos[last_on] - end_pos[last_on - 1];
    eprintln!(
        "start: error {start_err:+.3} mm, local profile gap {start_gap:.3} mm; end: error \
         {end_err:+.3} mm, gap {end_gap:.3} mm"
    );
    // A profile's position is the median of ~20 points of σ 0.2 mm (σ ≈ 0.05 mm); the
    // estimate involves two of them.
    let slack = 0.2;
    assert!(
        start_err.abs() <= 0.5 * start_gap + slack,
        "start error {start_err} mm, local gap {start_gap} mm"
    );
    assert!(
        end_err.abs() <= 0.5 * end_gap + slack,
        "end error {end_err} mm, local gap {end_gap} mm"
    );
    assert!(
        fit_pipe_profiles(&pts, &frames[1..], &cfg).is_err(),
        "mismatched frame indices must be refused"
    );
}

/// A steady pass with a sheet as thick as the profile spacing (σ 0.3 mm across the sheet, one
/// stripe per 0.3 mm, as the simulator's sheet at 3 mm/s and 10 fps). Each ray of the fan is
/// cast as a bundle across the sheet's thickness; the camera sees, per ray, the brightest lit
/// surface, and the stripe finder's centre is the Gaussian-weighted mean of where it sees the
/// bundle's hits on it, triangulated with the sheet's centre plane. Where the sheet straddles a
/// pipe end only part of the bundle lights the pipe, and the points of those profiles come out
/// off the surface and displaced along the sheet: the ends must still be placed within half a
/// spacing (and a little noise) of the truth, at the end the laser lights and at the one in its
/// shadow.
#[test]
fn thick_sheet_pipe_ends_from_a_steady_pass() {
    let scene = Scene::new(3.0, 1.0);
    let (pts, frames) = scan_thick_sheet(&scene, 0.0003, 0.0003, 0.00008, 17);
    let cfg = PipeFitConfig {
        steady_pass: true,
        ..PipeFitConfig::default()
    };
    let model = fit_pipe_profiles(&pts, &frames, &cfg).expect("fit with profiles");
    let e = check(&model, &scene, "thick sheet, steady pass");
    assert!(
        e.diameter_mm.abs() <= 0.1,
        "diameter error {}",
        e.diameter_mm
    );
    let t0 = (scene.origin - model.axis.point).dot(&model.axis.direction) * 1e3;
    let start_err = model.segments[0].start_mm - t0;
    let end_err = model.length_mm - (t0 + 500.0);
    eprintln!("thick sheet: start error {start_err:+.3} mm, end error {end_err:+.3} mm");
    let limit = 0.5 * 0.3 + 0.05;
    assert!(start_err.abs() <= limit, "start error {start_err} mm");
    assert!(end_err.abs() <= limit, "end error {end_err} mm");
}

/// The scan of [`thick_sheet_pipe_ends_from_a_steady_pass`]: stripes `step` apart, a sheet of
/// Gaussian thickness `sigma` (m) cast as a bundle of rays near the pipe ends (elsewhere the
/// surface is smooth and the bundle's centre is the centre ray's hit), noise `noise`.
fn scan_thick_sheet(
    scene: &Scene,
    step: f64,
    sigma: f64,
    noise: f64,
    seed: u64,
) -> (Vec<Point3<f64>>, Vec<u32>) {
    const RAYS: usize = 300;
    const BUNDLE: usize = 15;
    // A ray is found when the surface it lights most holds this share of the sheet's power.
    const DETECT_SHARE: f64 = 0.2;
    let mut rng = Rng(seed);
    let baseline = 0.1;
    let alpha = (baseline / -SAND_Z).atan();
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 5f64.to_radians());
    let across = turn * Vector3::y();
    let down = turn * Vector3::new(-alpha.sin(), 0.0, -alpha.cos());
    let normal = down.cross(&across).normalize();
    let half_fan = 15f64.to_radians();
    let offsets: Vec<(f64, f64)> = (0..BUNDLE)
        .map(|i| {
            let x = -3.0 + 6.0 * i as f64 / (BUNDLE - 1) as f64;
            (x * sigma, (-0.5 * x * x).exp())
        })
        .collect();
    let power: f64 = offsets.iter().map(|o| o.1).sum();
    let local_x = |p: &Point3<f64>| (scene.rot.inverse() * (p - scene.origin)).x;
    let (mut out, mut frames) = (Vec::new(), Vec::new());
    let stripes = (0.62 / step) as usize + 1;
    for k in 0..stripes {
        let xs = -0.06 + k as f64 * step;
        let cam = Point3::new(xs, 0.0, 0.0);
        let laser = Point3::new(xs + baseline, 0.0, 0.0);
        // The sheet meets the pipe top ≈ 16 mm from where it meets the sand below.
        let near_end = cast(scene, &laser, &down, &cam, false).is_some_and(|(p, _)| {
            let x = local_x(&p);
            x.abs() < 0.05 || (x - 0.5).abs() < 0.05
        });
        for j in 0..RAYS {
            let g = -half_fan + 2.0 * half_fan * (j as f64 + 0.5) / RAYS as f64;
            let d = (down * g.cos() + across * g.sin()).normalize();
            let seen = if near_end {
                // Per lit surface: power and the power-weighted sum of the sight directions.
                let mut lit: Vec<(usize, f64, Vector3<f64>)> = Vec::new();
                for &(off, w) in &offsets {
                    let Some((hit, surface)) = cast(scene, &(laser + normal * off), &d, &cam, true)
                    else {
                        continue;
                    };
                    let sight = (hit - cam).normalize();
                    match lit.iter_mut().find(|l| l.0 == surface) {
                        Some(l) => {
                            l.1 += w;
                            l.2 += sight * w;
                        }
                        None => lit.push((surface, w, sight * w)),
                    }
                }
                lit.into_iter()
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .filter(|l| l.1 >= DETECT_SHARE * power)
                    .map(|l| {
                        let v = l.2.normalize();
                        cam + v * (normal.dot(&(laser - cam)) / normal.dot(&v))
                    })
            } else {
                cast(scene, &laser, &d, &cam, true).map(|(hit, _)| hit)
            };
            if let Some(p) = seen {
                out.push(p + Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * noise);
                frames.push(k as u32);
            }
        }
    }
    (out, frames)
}

#[test]
fn seabed_only_is_a_clear_error() {
    let scene = Scene::new(3.0, 1.0);
    let pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.002,
            rays: 300,
            noise: 0.0002,
            outlier_fraction: 0.01,
            with_pipe: false,
            seed: 4,
        },
    );
    let err = fit_pipe(&pts, &PipeFitConfig::default()).expect_err("no pipe");
    let msg = err.to_string();
    assert!(msg.contains("no pipe found in the cloud"), "{msg}");
    assert_eq!(err.exit_code(), 2);

    let clean = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.002,
            rays: 300,
            noise: 0.0002,
            outlier_fraction: 0.0,
            with_pipe: false,
            seed: 5,
        },
    );
    let msg = fit_pipe(&clean, &PipeFitConfig::default())
        .expect_err("no pipe")
        .to_string();
    assert!(
        msg.contains("none above the seabed by more than 8.0 mm"),
        "{msg}"
    );
}

#[test]
fn degenerate_inputs_do_not_panic() {
    let cfg = PipeFitConfig::default();
    assert!(fit_pipe(&[], &cfg).is_err());
    assert!(fit_pipe(&[Point3::new(f64::NAN, 1.0, 2.0)], &cfg).is_err());
    assert!(fit_pipe(&[Point3::origin(); 1000], &cfg).is_err());
    let line: Vec<Point3<f64>> = (0..5000)
        .map(|i| Point3::new(i as f64 * 1e-3, 0.0, 0.0))
        .collect();
    assert!(fit_pipe(&line, &cfg).is_err());
    let mut rng = Rng(9);
    let blob: Vec<Point3<f64>> = (0..20000)
        .map(|_| Point3::new(rng.uniform(), rng.uniform(), rng.uniform()))
        .collect();
    let _ = fit_pipe(&blob, &cfg);
    let bad = PipeFitConfig {
        profile_bin_mm: 0.0,
        ..PipeFitConfig::default()
    };
    assert!(fit_pipe(&line, &bad).is_err());
}

/// A cloud already cropped to the pipe (no seabed around it): the "seabed" then rests on the
/// pipe's flanks, only the upper arc passes as pipe, and the model must still hold.
#[test]
fn pipe_only_cloud() {
    let scene = Scene::new(3.0, 1.0);
    let dir = scene.axis_dir();
    let pts: Vec<Point3<f64>> = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.001,
            rays: 400,
            noise: 0.0002,
            outlier_fraction: 0.0,
            with_pipe: true,
            seed: 7,
        },
    )
    .into_iter()
    .filter(|p| {
        let w = p - scene.origin;
        (w - dir * w.dot(&dir)).norm() < 0.045
    })
    .collect();
    let model = fit_pipe(&pts, &PipeFitConfig::default()).expect("fit");
    let e = check(&model, &scene, "pipe-only cloud");
    assert_targets(&e, "pipe-only");
}

/// The scan stops before the pipe does: the model says so instead of passing the scan's end
/// off as the pipe's.
#[test]
fn pipe_beyond_the_scan_is_flagged() {
    let scene = Scene::new(3.0, 1.0);
    let pts: Vec<Point3<f64>> = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.001,
            rays: 300,
            noise: 0.0002,
            outlier_fraction: 0.0,
            with_pipe: true,
            seed: 10,
        },
    )
    .into_iter()
    .filter(|p| p.x < 0.45)
    .collect();
    let model = fit_pipe(&pts, &PipeFitConfig::default()).expect("fit");
    assert!(
        model
            .warnings
            .iter()
            .any(|w| w.contains("may continue beyond")),
        "{:?}",
        model.warnings
    );
    assert!(model.length_mm < 460.0);
}

#[test]
fn absurd_coordinates_do_not_panic() {
    let scene = Scene::new(3.0, 1.0);
    let mut pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.002,
            rays: 300,
            noise: 0.0002,
            outlier_fraction: 0.0,
            with_pipe: true,
            seed: 8,
        },
    );
    pts.push(Point3::new(1e300, -1e300, 1e300));
    pts.push(Point3::new(-1e200, 1e250, -1e300));
    pts.push(Point3::new(5.0, 0.0, 3.0));
    // The pipe must still be found; a few absurd points are strays.
    let model = fit_pipe(&pts, &PipeFitConfig::default()).expect("fit");
    assert!(
        (model.diameter_mm - 50.0).abs() < 0.1,
        "{}",
        model.diameter_mm
    );
    let zero_min = PipeFitConfig {
        min_pipe_points: 0,
        ..PipeFitConfig::default()
    };
    let _ = fit_pipe(&pts[..50], &zero_min);
    let _ = fit_pipe(&[Point3::new(1e300, 1e300, 1e300); 300], &zero_min);
}

/// `cargo test --release --test assess_pipe -- --ignored --nocapture speed`
#[test]
#[ignore]
fn speed_1m_points() {
    let scene = Scene::new(3.0, 1.0);
    let pts = scan(
        &scene,
        &ScanSpec {
            stripe_step: 0.0005,
            rays: 800,
            noise: 0.0002,
            outlier_fraction: 0.01,
            with_pipe: true,
            seed: 6,
        },
    );
    let cfg = PipeFitConfig::default();
    let _ = fit_pipe(&pts, &cfg).expect("fit");
    let t0 = std::time::Instant::now();
    let runs = 5;
    let mut model = None;
    for _ in 0..runs {
        model = Some(fit_pipe(&pts, &cfg).expect("fit"));
    }
    let dt = t0.elapsed().as_secs_f64() / runs as f64;
    let e = check(model.as_ref().unwrap(), &scene, "speed cloud");
    eprintln!("{} points: {:.1} ms per fit", pts.len(), dt * 1e3);
    assert_targets(&e, "speed");
}

/// Accuracy over stripe spacings, poses and seeds (figures for the report):
/// `[SWEEP_NOISE_MM=0.3] cargo test --release --test assess_pipe -- --ignored --nocapture sweep`
#[test]
#[ignore]
fn sweep_accuracy() {
    for step in [0.0005, 0.001, 0.0015, 0.002] {
        let (mut d, mut ax, mut tot, mut seg): (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
        let mut fails = 0;
        let runs = 8;
        for seed in 0..runs {
            let yaw = [3.0, -3.0, 1.0, -2.0][seed as usize % 4];
            let tilt = [1.0, -1.0, 0.5, -1.5][(seed as usize / 2) % 4];
            let scene = Scene::new(yaw, tilt);
            let pts = scan(
                &scene,
                &ScanSpec {
                    stripe_step: step,
                    rays: 500,
                    noise: std::env::var("SWEEP_NOISE_MM")
                        .ok()
                        .and_then(|v| v.parse::<f64>().ok())
                        .unwrap_or(0.2)
                        * 1e-3,
                    outlier_fraction: 0.01,
                    with_pipe: true,
                    seed: 100 + seed,
                },
            );
            let Ok(model) = fit_pipe(&pts, &PipeFitConfig::default()) else {
                fails += 1;
                continue;
            };
            let kinds_ok = model.segments.len() == 5;
            if !kinds_ok {
                fails += 1;
                continue;
            }
            let e = check(
                &model,
                &scene,
                &format!("step {step} seed {seed} yaw {yaw} tilt {tilt}"),
            );
            d = d.max(e.diameter_mm.abs());
            ax = ax.max(e.axis_deg);
            tot = tot.max(e.total_rel.abs());
            seg = seg.max(e.max_segment_mm);
        }
        eprintln!(
            "SWEEP step {:.1} mm: worst |dD| {d:.4} mm, axis {ax:.4}°, total {:.4} %, segment {seg:.3} mm, failures {fails}/{runs}",
            step * 1e3,
            100.0 * tot
        );
    }
}
