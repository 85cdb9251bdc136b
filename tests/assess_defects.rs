//! Defect segmentation, classification and measurement against the simulator's exact surface.
//!
//! Clouds are cast from `sim::scene::Scene` the way a downward-looking laser scanner sees the
//! pipe: one sheet profile every `profile_step` along world x, each a fan of rays from a point
//! 0.3 m above the axis aimed at evenly spaced offsets across the track, every ray intersected
//! with the scene (`Scene::intersect`: pipe sections, flanges, defects, seabed). Pipe hits
//! further round than `seen_deg` from the top are dropped (the scanner's field of view), noise
//! is Gaussian along the ray (triangulation depth), and a few profiles lose runs of columns.
//! An opening (today's simulator has none) is cut into the cloud from its footprint on the
//! true surface: the rays through it go on to the pipe's inner wall.
//!
//! Truth: length / width at half the peak displacement are found numerically on
//! `Scene::pipe_radius` by bisection along the axis and around the pipe through the defect's
//! centre, so the tests hold for any defect profile the simulator has (only `truth_of` needs
//! to know where the peak is). The pipe model comes from `fit_pipe`, so the whole chain is
//! tested: robust cylinder → frame → unroll → defects.
use std::sync::OnceLock;

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use rayon::prelude::*;
use uwsld::assess::{
    find_defects, fit_pipe, refit_axis_about_round_sections, section_ovality, significant_curves,
    unroll, Defect, DefectConfig, DefectFindings, DefectKind, OvalSurfaceFrame, OvalityConfig,
    PipeFitConfig, PipeModel, SegmentKind, StraightFrame, UnrollConfig, UnrolledSurface,
};
use uwsld::sim::config::ScenarioConfig;
use uwsld::sim::scene::{
    self, material, DefectSpec, OvalitySpec, PipeSpec, Scene, SceneSpec, SeabedSpec, SegmentSpec,
};

/// An opening cut into the cloud: an ellipse on the outer surface (axial length × arc width),
/// through a wall of the given thickness.
#[derive(Clone)]
struct Hole {
    axial_m: f64,
    clock_deg: f64,
    length_m: f64,
    width_m: f64,
    wall_m: f64,
}

#[derive(Clone)]
struct Scan {
    /// (kind, length m, radius m) from the pipe start.
    segments: Vec<(scene::SegmentKind, f64, f64)>,
    defects: Vec<DefectSpec>,
    holes: Vec<Hole>,
    profile_step_m: f64,
    /// Ray spacing across the track at the pipe axis height.
    across_step_m: f64,
    noise_m: f64,
    seen_deg: f64,
    /// Yaw of the pipe axis from world x.
    yaw_deg: f64,
    dropouts: bool,
    /// Sigma of an offset along the rays common to all the points of one profile (each
    /// frame's pose and laser plane are a little off; 0: none).
    profile_jitter_m: f64,
    seed: u64,
    /// Out-of-roundness of each segment by index (missing: round).
    ovality: Vec<Option<OvalitySpec>>,
}

const SENSOR_HEIGHT: f64 = 0.3;

fn section(len: f64, r: f64) -> (scene::SegmentKind, f64, f64) {
    (scene::SegmentKind::Section, len, r)
}
fn flange(len: f64, r: f64) -> (scene::SegmentKind, f64, f64) {
    (scene::SegmentKind::Flange, len, r)
}

fn depression(id: &str, axial: f64, clock: f64, l: f64, w: f64, a: f64) -> DefectSpec {
    DefectSpec {
        id: id.into(),
        kind: scene::DefectKind::Depression,
        axial_m: axial,
        clock_deg: clock,
        length_m: l,
        width_m: w,
        amplitude_m: a,
        profile_exponent: 2.0,
        rim_m: None,
    }
}
fn attachment(id: &str, axial: f64, clock: f64, l: f64, w: f64, a: f64) -> DefectSpec {
    DefectSpec {
        kind: scene::DefectKind::Attachment,
        ..depression(id, axial, clock, l, w, a)
    }
}

impl Scan {
    fn base(segments: Vec<(scene::SegmentKind, f64, f64)>) -> Scan {
        Scan {
            segments,
            defects: Vec::new(),
            holes: Vec::new(),
            profile_step_m: 0.2e-3,
            across_step_m: 0.2e-3,
            noise_m: 0.15e-3,
            seen_deg: 65.0,
            yaw_deg: 2.0,
            dropouts: true,
            profile_jitter_m: 0.0,
            seed: 1,
            ovality: Vec::new(),
        }
    }

    fn max_radius(&self) -> f64 {
        self.segments.iter().map(|s| s.2).fold(0.0, f64::max)
    }

    fn scene(&self) -> Scene {
        let mut start = 0.0;
        let segments = self
            .segments
            .iter()
            .enumerate()
            .map(|(i, &(kind, len, r))| {
                let s = SegmentSpec {
                    kind,
                    start_m: start,
                    length_m: len,
                    radius_m: r,
                    wall_m: None,
                    ovality: self.ovality.get(i).copied().flatten(),
                };
                start += len;
                s
            })
            .collect();
        let length = start;
        let yaw = self.yaw_deg.to_radians();
        let z_axis = self.max_radius() + 0.004;
        let spec = SceneSpec {
            pipe: Some(PipeSpec {
                start: [-0.5 * length * yaw.cos(), -0.5 * length * yaw.sin(), z_axis],
                direction: [yaw.cos(), yaw.sin(), 0.0],
                segments,
                bend: None,
            }),
            block: None,
            defects: self.defects.clone(),
            seabed: SeabedSpec {
                seed: 11,
                octaves: vec![[0.12, 1.6e-3], [0.05, 0.8e-3]],
                grid_m: 0.01,
                x_range: [-0.5 * length - 0.1, 0.5 * length + 0.1],
                y_range: [-0.2, 0.2],
                relief: None,
            },
            texture_seed: 3,
        };
        Scene::new(&spec)
    }

    /// The scanned cloud (world = sim world, metres, z up).
    fn cloud(&self, scene: &Scene) -> Vec<Point3<f64>> {
        self.cloud_seen_from(scene)
            .into_iter()
            .map(|(p, _)| p)
            .collect()
    }

    /// The scanned cloud less the points `hidden` picks by their pipe-local axial position (m)
    /// and clock angle (rad): surface a real scanner would not have seen.
    fn cloud_without(&self, scene: &Scene, hidden: impl Fn(f64, f64) -> bool) -> Vec<Point3<f64>> {
        self.cloud(scene)
            .into_iter()
            .filter(|p| {
                let l = scene.to_local(p);
                !hidden(l.x, Scene::clock_angle(l.y, l.z))
            })
            .collect()
    }

    /// The scanned cloud with the point each ray came from (the scanner of its profile).
    fn cloud_seen_from(&self, scene: &Scene) -> Vec<(Point3<f64>, Point3<f64>)> {
        let spec = scene.spec().pipe.as_ref().expect("pipe scene");
        let dir = Vector3::from(spec.direction);
        let start = Point3::from(spec.start);
        let length = scene.pipe_length();
        let x0 = start.x - 0.02;
        let x1 = (start + dir * length).x + 0.02;
        let profiles = ((x1 - x0) / self.profile_step_m) as usize;
        let r_max = self.max_radius();
        let half_pipe = r_max * 1.0;
        let across: Vec<f64> = {
            let mut v = Vec::new();
            let n = (half_pipe / self.across_step_m).ceil() as i64;
            for k in -n..=n {
                v.push(k as f64 * self.across_step_m);
            }
            v
        };
        let sand: Vec<f64> = (0..=60)
            .map(|k| -0.12 + k as f64 * 0.004)
            .filter(|y| y.abs() > half_pipe)
            .collect();
        (0..profiles)
            .into_par_iter()
            .flat_map_iter(|k| {
                let mut rng = ChaCha8Rng::seed_from_u64(self.seed * 1_000_003 + k as u64);
                let gauss = Normal::new(0.0, self.noise_m.max(1e-12)).expect("sigma");
                // Drawn only when asked for, so that every other scan keeps its noise.
                let jitter = if self.profile_jitter_m > 0.0 {
                    Normal::new(0.0, self.profile_jitter_m)
                        .expect("sigma")
                        .sample(&mut rng)
                } else {
                    0.0
                };
                let x = x0 + k as f64 * self.profile_step_m;
                let origin = scanner_above(scene, x);
                // A few profiles lose a run of columns (glare, a dropped stripe segment).
                let mut lost = 0..0;
                if self.dropouts && Uniform::new(0.0, 1.0).expect("u").sample(&mut rng) < 0.03 {
                    let a = Uniform::new(0, across.len()).expect("u").sample(&mut rng);
                    lost = a..a + 6;
                }
                let mut out = Vec::new();
                let targets = across
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| !lost.contains(i))
                    .map(|(_, y)| *y)
                    .chain(if k % 10 == 0 {
                        sand.clone()
                    } else {
                        Vec::new()
                    });
                for y in targets {
                    let target = Point3::new(x, origin.y + y, origin.z - SENSOR_HEIGHT);
                    let ray = (target - origin).normalize();
                    let Some(hit) = scene.intersect(&origin, &ray, 2.0) else {
                        continue;
                    };
                    let mut p = hit.point;
                    if hit.material != material::SAND {
                        let l = scene.to_local(&p);
                        let clock = Scene::clock_angle(l.y, l.z).to_degrees();
                        if clock.abs() > self.seen_deg {
                            continue;
                        }
                        if let Some(h) = self.holes.iter().find(|h| in_hole(h, &l, clock)) {
                            // Through the opening onto the far inner wall.
                            match inner_wall(
                                scene,
                                &origin,
                                &ray,
                                r_max.min(l.yz().norm()) - h.wall_m,
                            ) {
                                Some(q) => p = q,
                                None => continue,
                            }
                        }
                    }
                    out.push((p + ray * (gauss.sample(&mut rng) + jitter), origin));
                }
                out
            })
            .collect()
    }
}

/// The scanner of the profile at world x: `SENSOR_HEIGHT` above the pipe axis there.
fn scanner_above(scene: &Scene, x: f64) -> Point3<f64> {
    let spec = scene.spec().pipe.as_ref().expect("pipe scene");
    let (start, dir) = (Point3::from(spec.start), Vector3::from(spec.direction));
    let axis = start + dir * ((x - start.x) / dir.x);
    Point3::new(x, axis.y, axis.z + SENSOR_HEIGHT)
}

fn in_hole(h: &Hole, local: &Vector3<f64>, clock_deg: f64) -> bool {
    let r = local.yz().norm();
    let u = (local.x - h.axial_m) / (0.5 * h.length_m);
    let d = (clock_deg - h.clock_deg + 540.0).rem_euclid(360.0) - 180.0;
    let w = r * d.to_radians() / (0.5 * h.width_m);
    u * u + w * w < 1.0
}

/// The ray's exit through a cylinder of radius `r_in` about the pipe axis (the far wall seen
/// from inside).
fn inner_wall(scene: &Scene, o: &Point3<f64>, d: &Vector3<f64>, r_in: f64) -> Option<Point3<f64>> {
    let lo = scene.to_local(o);
    let ld = scene.to_local(&(o + d)) - lo;
    let a = ld.y * ld.y + ld.z * ld.z;
    let b = lo.y * ld.y + lo.z * ld.z;
    let c = lo.y * lo.y + lo.z * lo.z - r_in * r_in;
    let disc = b * b - a * c;
    if disc < 0.0 || a <= 0.0 {
        return None;
    }
    let t = (-b + disc.sqrt()) / a;
    Some(o + d * t)
}

/// Half-maximum truth of a defect (mm): centre, length, width, peak displacement (signed).
struct Truth {
    id: String,
    kind: DefectKind,
    axial_mm: f64,
    clock_deg: f64,
    length_mm: f64,
    width_mm: f64,
    peak_mm: f64,
}

fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    // f(a) > 0 ≥ f(b)
    for _ in 0..80 {
        let m = 0.5 * (a + b);
        if f(m) > 0.0 {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

fn truth_of(scene: &Scene, d: &DefectSpec, nominal: f64) -> Truth {
    let th = d.clock_deg.to_radians();
    let x = d.axial_m;
    let peak = scene.pipe_radius(x, th) - nominal;
    let excess = |x: f64, t: f64| (scene.pipe_radius(x, t) - nominal).abs() - 0.5 * peak.abs();
    let xl = bisect(|v| excess(v, th), x, x - d.length_m);
    let xr = bisect(|v| excess(v, th), x, x + d.length_m);
    let dt = d.width_m / nominal;
    let tl = bisect(|v| excess(x, v), th, th - dt);
    let tr = bisect(|v| excess(x, v), th, th + dt);
    Truth {
        id: d.id.clone(),
        kind: match d.kind {
            scene::DefectKind::Depression => DefectKind::Depression,
            scene::DefectKind::Attachment => DefectKind::Attachment,
            scene::DefectKind::Leakage => DefectKind::Leakage,
        },
        axial_mm: 1e3 * 0.5 * (xl + xr),
        clock_deg: (0.5 * (tl + tr)).to_degrees().rem_euclid(360.0),
        length_mm: 1e3 * (xr - xl),
        width_mm: 1e3 * nominal * (tr - tl),
        peak_mm: 1e3 * peak,
    }
}

fn hole_truth(h: &Hole, id: &str) -> Truth {
    Truth {
        id: id.into(),
        kind: DefectKind::Leakage,
        axial_mm: 1e3 * h.axial_m,
        clock_deg: h.clock_deg.rem_euclid(360.0),
        length_mm: 1e3 * h.length_m,
        width_mm: 1e3 * h.width_m,
        peak_mm: f64::NAN,
    }
}

struct Run {
    model: PipeModel,
    surface: UnrolledSurface,
    findings: DefectFindings,
}

fn assess(points: &[Point3<f64>]) -> Run {
    assess_seen_from(points, None)
}

/// [`assess`], the defect stage told where each point was seen from when `sight` is given.
fn assess_seen_from(points: &[Point3<f64>], sight: Option<&[Point3<f64>]>) -> Run {
    assess_seen_lit(points, sight, None)
}

/// As [`assess_seen_from`], with each point's stripe brightness.
fn assess_seen_lit(
    points: &[Point3<f64>],
    sight: Option<&[Point3<f64>]>,
    brightness: Option<&[f32]>,
) -> Run {
    assess_configured(points, sight, brightness, &DefectConfig::default())
}

/// As [`assess_seen_lit`], with the defect stage's configuration.
fn assess_configured(
    points: &[Point3<f64>],
    sight: Option<&[Point3<f64>]>,
    brightness: Option<&[f32]>,
    cfg: &DefectConfig,
) -> Run {
    let model = fit_pipe(points, &PipeFitConfig::default()).expect("pipe fit");
    let frame = StraightFrame::new(&model);
    let surface = unroll(points, &frame, &UnrollConfig::default()).expect("unroll");
    let findings = find_defects(points, sight, brightness, &frame, &surface, cfg).expect("defects");
    Run {
        model,
        surface,
        findings,
    }
}

fn clock_diff(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

/// The found defect matching a truth (same kind, centre within 5 mm axially and 15° round).
fn matching<'a>(found: &'a [Defect], t: &Truth) -> Option<&'a Defect> {
    found
        .iter()
        .filter(|d| {
            d.kind == t.kind
                && (d.axial_mm - t.axial_mm).abs() < 5.0
                && clock_diff(d.clock_deg, t.clock_deg).abs() < 15.0
        })
        .min_by(|a, b| {
            (a.axial_mm - t.axial_mm)
                .abs()
                .total_cmp(&(b.axial_mm - t.axial_mm).abs())
        })
}

/// Errors of one matched defect: (Δlength, Δwidth, relative Δpeak), printed for the record.
fn report(t: &Truth, d: &Defect, pipe_start_offset_mm: f64) -> (f64, f64, f64) {
    let peak = d.depth_mm.or(d.height_mm).unwrap_or(f64::NAN);
    let dl = d.length_mm - t.length_mm;
    let dw = d.width_mm - t.width_mm;
    let rel = (peak - t.peak_mm.abs()) / t.peak_mm.abs();
    eprintln!(
        "{} {:?}: axial {:.2} (truth {:.2}, Δ {:+.2}) clock {:.1}° (truth {:.1}°) \
         length {:.3} (truth {:.3}, Δ {:+.3} ± {:.3}) width {:.3} (truth {:.3}, Δ {:+.3} ± {:.3}) \
         peak {:.3} (truth {:.3}, {:+.2} % ± {:.3}) cut_off {} points {}",
        t.id,
        d.kind,
        d.axial_mm,
        t.axial_mm,
        d.axial_mm + pipe_start_offset_mm - t.axial_mm,
        d.clock_deg,
        t.clock_deg,
        d.length_mm,
        t.length_mm,
        dl,
        d.uncertainty_mm.length,
        d.width_mm,
        t.width_mm,
        dw,
        d.uncertainty_mm.width,
        peak,
        t.peak_mm.abs(),
        100.0 * rel,
        d.uncertainty_mm.depth_or_height,
        d.cut_off,
        d.points
    );
    (dl, dw, rel)
}

const R50: f64 = 0.025;

/// Pipeline-A-like: three 50 mm OD sections and two 80 mm OD flanges, table 15's pipeline A
/// defects (footprints; their half-maximum sizes come from the surface).
fn pipeline_a_scan() -> Scan {
    let mut s = Scan::base(vec![
        section(0.1, R50),
        flange(0.01, 0.04),
        section(0.1, R50),
        flange(0.01, 0.04),
        section(0.1, R50),
    ]);
    s.defects = vec![
        depression("A1", 0.030, 20.0, 0.012, 0.011, 2.0e-3),
        depression("A2", 0.070, -25.0, 0.016, 0.017, 2.5e-3),
        depression("A3", 0.150, 10.0, 0.023, 0.021, 3.0e-3),
        attachment("A4", 0.245, -15.0, 0.030, 0.035, 5.0e-3),
        depression("A5", 0.290, 30.0, 0.027, 0.021, 3.5e-3),
    ];
    s
}

struct Shared {
    scan: Scan,
    scene: Scene,
    run: Run,
    points: Vec<Point3<f64>>,
}

fn pipeline_a() -> &'static Shared {
    static CELL: OnceLock<Shared> = OnceLock::new();
    CELL.get_or_init(|| {
        let scan = pipeline_a_scan();
        let scene = scan.scene();
        let points = scan.cloud(&scene);
        let run = assess(&points);
        Shared {
            scan,
            scene,
            run,
            points,
        }
    })
}

/// The fitted pipe start relative to the true one along the axis, mm (axial positions are
/// measured from the fitted start, so a true position reads `offset` less).
fn start_offset_mm(scene: &Scene, model: &PipeModel) -> f64 {
    let spec = scene.spec().pipe.as_ref().expect("pipe");
    let d = Vector3::from(spec.direction);
    (model.axis.point - Point3::from(spec.start)).dot(&d) * 1e3
}

/// Radius error (mm) and axis offset (mm, the larger at the two ends) of a fitted model.
fn model_errors(scene: &Scene, model: &PipeModel, true_radius: f64) -> (f64, f64) {
    let spec = scene.spec().pipe.as_ref().expect("pipe");
    let d = Vector3::from(spec.direction);
    let o = Point3::from(spec.start);
    let off = |p: Point3<f64>| {
        let w = p - o;
        (w - d * w.dot(&d)).norm() * 1e3
    };
    let a = model.axis.point;
    let b = a + model.axis.direction * (model.length_mm * 1e-3);
    (
        0.5 * model.diameter_mm - true_radius * 1e3,
        off(a).max(off(b)),
    )
}

#[test]
fn every_pipeline_a_defect_is_found_classified_and_measured() {
    let sh = pipeline_a();
    let f = &sh.run.findings;
    assert!(f.refused.is_none(), "refused: {:?}", f.refused);
    let offset = start_offset_mm(&sh.scene, &sh.run.model);
    eprintln!(
        "points {}, noise estimate {:.3} mm (applied {:.3} along the ray), fitted start offset {:+.3} mm",
        sh.points.len(),
        sh.run.surface.noise_mm,
        sh.scan.noise_m * 1e3,
        offset
    );
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for spec in &sh.scan.defects {
        let t = truth_of(&sh.scene, spec, R50);
        let Some(d) = matching(&f.defects, &t) else {
            panic!("{} not found; found {:#?}", t.id, f.defects);
        };
        let (dl, dw, rel) = report(&t, d, offset);
        assert!(!d.cut_off, "{} flagged cut off", t.id);
        assert!(
            (d.axial_mm + offset - t.axial_mm).abs() < 0.5,
            "{} axial {:.2} vs {:.2}",
            t.id,
            d.axial_mm + offset,
            t.axial_mm
        );
        assert!(clock_diff(d.clock_deg, t.clock_deg).abs() < 2.0);
        assert!(dl.abs() <= 0.3, "{} length error {dl:.3} mm", t.id);
        assert!(dw.abs() <= 0.3, "{} width error {dw:.3} mm", t.id);
        if t.peak_mm.abs() >= 3.5 {
            assert!(
                rel.abs() <= 0.05,
                "{} depth/height error {:.1} %",
                t.id,
                100.0 * rel
            );
        }
        let pct = d
            .depth_pct_od
            .map(|p| p - 100.0 * t.peak_mm.abs() / (2e3 * R50));
        if let Some(e) = pct {
            assert!(e.abs() < 0.5, "{} depth % OD off by {e:.2}", t.id);
        }
        worst = (
            worst.0.max(dl.abs()),
            worst.1.max(dw.abs()),
            worst.2.max(rel.abs()),
        );
    }
    eprintln!(
        "worst: length {:.3} mm, width {:.3} mm, depth/height {:.2} %",
        worst.0,
        worst.1,
        100.0 * worst.2
    );
    assert_eq!(
        f.defects.len(),
        sh.scan.defects.len(),
        "false alarms among {:#?}",
        f.defects
    );
}

#[test]
fn flanges_are_marked_and_the_noise_is_estimated() {
    let sh = pipeline_a();
    let s = &sh.run.surface;
    let flange_mm = s.flange.iter().filter(|f| **f).count() as f64 * s.axial_step_mm;
    eprintln!(
        "flange columns {:.1} mm (truth 20), noise {:.3} mm, section radius {:.3}",
        flange_mm, s.noise_mm, s.section_radius_mm
    );
    assert!((flange_mm - 20.0).abs() <= 2.0);
    // Noise along the ray is 0.15 mm; radially it is 0.15 · cos(clock) and the flanks carry
    // fewer points, so the estimate lies between 0.5 and 1.0 of it.
    assert!(s.noise_mm > 0.075 && s.noise_mm < 0.16, "{}", s.noise_mm);
}

/// Three 120 mm sections of OD 50 between two 10 mm flanges of OD 80.
fn three_sections_between_flanges() -> Scan {
    Scan::base(vec![
        section(0.12, R50),
        flange(0.01, 0.04),
        section(0.12, R50),
        flange(0.01, 0.04),
        section(0.12, R50),
    ])
}

/// [`three_sections_between_flanges`] with its segments ovalised as given, cast with `seed`:
/// the scene and its cloud.
fn ovalised_scan(ovality: Vec<Option<OvalitySpec>>, seed: u64) -> (Scene, Vec<Point3<f64>>) {
    let mut s = three_sections_between_flanges();
    s.ovality = ovality;
    s.seed = seed;
    let scene = s.scene();
    let points = s.cloud(&scene);
    (scene, points)
}

/// An out-of-roundness of `mm` (D_max − D_min) with its major axis at `axis_deg`.
fn oval(mm: f64, axis_deg: f64) -> Option<OvalitySpec> {
    Some(OvalitySpec {
        out_of_roundness_m: mm * 1e-3,
        major_axis_clock_deg: axis_deg,
    })
}

/// Out-of-roundness (D_max − D_min) measured per section on a pipe whose sections the
/// simulator ovalises (r + ¼·oor·cos 2(θ − φ), exact D_max − D_min), seen over ±65° from
/// above: every section within 0.1 mm (0.2 % of OD 50) of its truth, the oval ones' major axes
/// within 5°, and the ovality poses as no defect.
#[test]
fn each_sections_out_of_roundness_is_measured_and_ovality_is_no_defect() {
    let (_, points) = ovalised_scan(vec![None, None, oval(1.0, 0.0), None, oval(0.6, 45.0)], 7);
    let run = assess(&points);
    let found = section_ovality(
        &points,
        &StraightFrame::new(&run.model),
        &run.surface,
        &run.model.segments,
        &[],
        &OvalityConfig::default(),
    )
    .expect("ovality");
    assert_eq!(found.len(), run.model.segments.len());
    let sections: Vec<_> = run
        .model
        .segments
        .iter()
        .zip(&found)
        .filter(|(seg, _)| seg.kind == SegmentKind::Section)
        .map(|(_, o)| o.expect("a section seen over ±65° has an ovality"))
        .collect();
    assert_eq!(sections.len(), 3);
    for (o, truth) in sections
        .iter()
        .zip([(0.0, None), (1.0, Some(0.0)), (0.6, Some(45.0))])
    {
        eprintln!(
            "out-of-roundness {:.3} ± {:.3} mm (truth {:.1}), ovality {:.2} %, major axis {:.1}° \
             (truth {truth:?}), arc {:.0}°",
            o.out_of_roundness_mm,
            o.out_of_roundness_sigma_mm,
            truth.0,
            o.ovality_pct,
            o.major_axis_clock_deg,
            o.arc_deg
        );
        assert!((o.out_of_roundness_mm - truth.0).abs() <= 0.1, "{o:?}");
        if let Some(axis) = truth.1 {
            let d = (o.major_axis_clock_deg - axis + 90.0).rem_euclid(180.0) - 90.0;
            assert!(d.abs() <= 5.0, "major axis off by {d:.1}°");
        }
    }
    assert!(
        run.findings.defects.is_empty(),
        "ovality taken for defects: {:#?}",
        run.findings.defects
    );
}

/// Out-of-round sections do not pull the axis off the round one: ovality-a's pipe (section 1
/// round, 2 flattened by 1 mm, 3 out of round by 0.5 mm at 30°) seen over ±65° from above.
/// About the axis of all three, the round section reads too large; about the round section's
/// own, its diameter is within 0.05 mm and the axis within 0.05 mm of the truth.
#[test]
fn out_of_round_sections_do_not_pull_the_axis_off_the_round_ones() {
    let (scene, points) =
        ovalised_scan(vec![None, None, oval(1.0, 90.0), None, oval(0.5, 30.0)], 9);
    let cfg = PipeFitConfig::default();
    let first = fit_pipe(&points, &cfg).expect("fit");
    let (refit, out_of_round) = refit_axis_about_round_sections(
        &points,
        None,
        &first,
        &cfg,
        &UnrollConfig::default(),
        &OvalityConfig::default(),
    )
    .expect("refit")
    .expect("two sections are out of round and one is round");
    assert_eq!(out_of_round, vec![2, 4], "segments found out of round");
    let round_diameter = |m: &PipeModel| m.segments[0].diameter_mm;
    let (dr0, off0) = model_errors(&scene, &first, R50);
    let (dr, off) = model_errors(&scene, &refit, R50);
    eprintln!(
        "about all sections: section 1 diameter {:.3} mm, cylinder radius error {dr0:+.3} mm, \
         axis off by {off0:.3} mm; about the round one: {:.3} mm, {dr:+.3} mm, {off:.3} mm",
        round_diameter(&first),
        round_diameter(&refit)
    );
    assert!((round_diameter(&refit) - 2e3 * R50).abs() <= 0.05);
    assert!(dr.abs() <= 0.05 && off <= 0.05);
    assert!(refit.warnings.iter().any(|w| w.contains("out of round")));
}

#[test]
fn defects_do_not_bias_the_pipe_model() {
    let sh = pipeline_a();
    let (dr, off) = model_errors(&sh.scene, &sh.run.model, R50);
    // The same pipe without its defects, for comparison.
    let mut clean = pipeline_a_scan();
    clean.defects.clear();
    let scene = clean.scene();
    let model = fit_pipe(&clean.cloud(&scene), &PipeFitConfig::default()).expect("fit");
    let (dr0, off0) = model_errors(&scene, &model, R50);
    eprintln!(
        "with defects: radius error {dr:+.4} mm, axis offset {off:.4} mm; \
         without: {dr0:+.4} mm, {off0:.4} mm"
    );
    assert!(dr.abs() < 0.05 && off < 0.05);
    assert!((dr - dr0).abs() < 0.05);
}

#[test]
fn a_defect_free_pipe_with_noise_and_seabed_has_no_defect() {
    let mut s = Scan::base(vec![
        section(0.12, R50),
        flange(0.01, 0.04),
        section(0.12, R50),
    ]);
    s.noise_m = 0.2e-3;
    s.seed = 5;
    let scene = s.scene();
    let points = s.cloud(&scene);
    let run = assess(&points);
    eprintln!(
        "defect-free: {} points, noise {:.3} mm, {} defects",
        points.len(),
        run.surface.noise_mm,
        run.findings.defects.len()
    );
    assert!(run.findings.refused.is_none());
    assert!(
        run.findings.defects.is_empty(),
        "false alarms: {:#?}",
        run.findings.defects
    );
}

#[test]
fn an_opening_is_found_as_leakage_beside_a_depression() {
    // leakage-a-like: OD 110 mm, 6 mm wall; an opening 15 × 13 mm and a dent.
    let r = 0.055;
    let mut s = Scan::base(vec![section(0.16, r)]);
    s.across_step_m = 0.3e-3;
    s.holes = vec![Hole {
        axial_m: 0.055,
        clock_deg: 15.0,
        length_m: 0.015,
        width_m: 0.013,
        wall_m: 0.006,
    }];
    s.defects = vec![depression("L2", 0.110, -20.0, 0.021, 0.012, 3.0e-3)];
    let scene = s.scene();
    let points = s.cloud(&scene);
    let run = assess(&points);
    let f = &run.findings;
    assert!(f.refused.is_none(), "{:?}", f.refused);
    let offset = start_offset_mm(&scene, &run.model);
    // The opening and what is seen through it (the far inner wall, 6 mm inside) must not pull
    // the cylinder either.
    let (dr, off) = model_errors(&scene, &run.model, r);
    eprintln!("opening: radius error {dr:+.4} mm, axis offset {off:.4} mm");
    assert!(dr.abs() < 0.05 && off < 0.05);
    let hole = hole_truth(&s.holes[0], "L1");
    let Some(d) = matching(&f.defects, &hole) else {
        panic!("opening not found: {:#?}", f.defects);
    };
    let (dl, dw, _) = report(&hole, d, offset);
    assert!(d.depth_mm.is_none() && d.height_mm.is_none());
    assert!(
        dl.abs() <= 0.3 && dw.abs() <= 0.3,
        "opening {dl:.3} × {dw:.3}"
    );
    let dent = truth_of(&scene, &s.defects[0], r);
    let Some(d) = matching(&f.defects, &dent) else {
        panic!("dent not found: {:#?}", f.defects);
    };
    let (dl, dw, _) = report(&dent, d, offset);
    assert!(dl.abs() <= 0.3 && dw.abs() <= 0.3);
    assert_eq!(f.defects.len(), 2, "{:#?}", f.defects);
}

#[test]
fn a_defect_beyond_the_seen_flank_is_flagged_cut_off() {
    let mut s = Scan::base(vec![section(0.12, R50)]);
    s.defects = vec![
        // Footprint reaches 55° + 0.6 rad ≈ 89°; the scanner sees 65°.
        depression("C1", 0.040, 55.0, 0.020, 0.030, 3.5e-3),
        depression("C2", 0.085, 0.0, 0.016, 0.016, 3.5e-3),
    ];
    let scene = s.scene();
    let points = s.cloud(&scene);
    let run = assess(&points);
    let f = &run.findings;
    let offset = start_offset_mm(&scene, &run.model);
    let t1 = truth_of(&scene, &s.defects[0], R50);
    let t2 = truth_of(&scene, &s.defects[1], R50);
    let cut = f
        .defects
        .iter()
        .find(|d| (d.axial_mm + offset - t1.axial_mm).abs() < 5.0)
        .unwrap_or_else(|| panic!("cut defect not found: {:#?}", f.defects));
    eprintln!(
        "cut-off C1: length {:.2} width {:.2} (truth {:.2} × {:.2}) clock {:.1}° cut_off {}",
        cut.length_mm, cut.width_mm, t1.length_mm, t1.width_mm, cut.clock_deg, cut.cut_off
    );
    assert!(cut.cut_off);
    assert!(f
        .warnings
        .iter()
        .any(|w| w.contains("edge of the seen surface")));
    let whole = matching(&f.defects, &t2).expect("C2");
    report(&t2, whole, offset);
    assert!(!whole.cut_off);
}

#[test]
fn a_sparse_cloud_is_refused() {
    let mut s = Scan::base(vec![section(0.12, R50)]);
    s.profile_step_m = 1.0e-3;
    s.across_step_m = 1.0e-3;
    s.defects = vec![depression("S1", 0.06, 0.0, 0.02, 0.02, 3.0e-3)];
    let scene = s.scene();
    let points = s.cloud(&scene);
    let run = assess(&points);
    eprintln!("sparse: {:?}", run.findings.refused);
    let why = run.findings.refused.expect("refused");
    assert!(why.contains("too sparse"));
    assert!(run.findings.defects.is_empty());
}

#[test]
fn defects_serialise_with_the_report_field_names() {
    let sh = pipeline_a();
    let v = serde_json::to_value(&sh.run.findings.defects).expect("json");
    let first = &v[0];
    for key in [
        "id",
        "kind",
        "axial_mm",
        "clock_deg",
        "length_mm",
        "width_mm",
        "uncertainty_mm",
        "cut_off",
        "points",
        "outline_axial_mm",
        "outline_clock_deg",
    ] {
        assert!(first.get(key).is_some(), "missing {key}: {first}");
    }
    let att = v
        .as_array()
        .expect("array")
        .iter()
        .find(|d| d["kind"] == "attachment")
        .expect("attachment");
    assert!(att.get("height_mm").is_some() && att.get("depth_mm").is_none());
    assert!(att.get("depth_pct_od").is_none());
}

#[test]
fn flat_topped_defects_with_steep_rims_are_measured() {
    // The simulator's profile (1 − q^m)² flattens the top and steepens the rim as m grows;
    // m = 8 has the half maximum at q = 0.86 with a slope 3.4× that of m = 2 there, m = 4 at
    // q = 0.74.
    let mut s = Scan::base(vec![section(0.14, R50)]);
    let mut dent = depression("F1", 0.045, 15.0, 0.027, 0.021, 3.5e-3);
    dent.profile_exponent = 8.0;
    // A steep growth's outer rim faces away from a scanner above unless it is near the top
    // (seen further round, its far flank is hidden behind it and it is reported cut off).
    let mut growth = attachment("F2", 0.100, 0.0, 0.030, 0.025, 5.0e-3);
    growth.profile_exponent = 4.0;
    s.defects = vec![dent, growth];
    s.seed = 9;
    let scene = s.scene();
    let points = s.cloud(&scene);
    let run = assess(&points);
    assert_all_within_targets(&scene, &s.defects, &run);
}

#[test]
fn profiles_wider_apart_than_a_cell_still_give_whole_defects() {
    // 5 fps at 3 mm/s: profiles 0.6 mm apart, wider than the 0.5 mm cell.
    let mut s = Scan::base(vec![section(0.14, R50)]);
    s.profile_step_m = 0.6e-3;
    s.defects = vec![
        depression("P1", 0.040, 10.0, 0.023, 0.021, 3.0e-3),
        attachment("P2", 0.095, -15.0, 0.030, 0.035, 5.0e-3),
    ];
    s.seed = 4;
    let scene = s.scene();
    let points = s.cloud(&scene);
    let run = assess(&points);
    eprintln!(
        "0.6 mm profiles: axial cell {:.3} mm",
        run.surface.axial_step_mm
    );
    assert_all_within_targets(&scene, &s.defects, &run);
}

/// Every truth defect found with its kind, length and width within 0.3 mm and depth/height
/// within 5 %, and nothing else found.
fn assert_all_within_targets(scene: &Scene, specs: &[DefectSpec], run: &Run) {
    assert_all_within_targets_on(scene, specs, run, R50);
}

fn assert_all_within_targets_on(scene: &Scene, specs: &[DefectSpec], run: &Run, radius: f64) {
    let f = &run.findings;
    assert!(f.refused.is_none(), "{:?}", f.refused);
    let offset = start_offset_mm(scene, &run.model);
    for spec in specs {
        let t = truth_of(scene, spec, radius);
        let d = matching(&f.defects, &t).unwrap_or_else(|| panic!("{} not found", t.id));
        let (dl, dw, rel) = report(&t, d, offset);
        assert!(
            dl.abs() <= 0.3 && dw.abs() <= 0.3,
            "{}: {dl:.3} × {dw:.3}",
            t.id
        );
        assert!(rel.abs() <= 0.05, "{}: {:.2} %", t.id, 100.0 * rel);
    }
    assert_eq!(f.defects.len(), specs.len(), "{:#?}", f.defects);
}

#[test]
fn defects_whose_steep_rims_are_hidden_stay_whole() {
    // Real scans lose a steep rim to the laser's shadow or the camera's line of sight: the
    // cloud then has a ring without data around a dent's floor and a growth's top. The ring
    // once passed for an enclosed opening (and suppressed the dent) and cut the regions into
    // fragments flagged as cut off. Here every point on the walls (true displacement between
    // 10 % and 90 % of the peak, from the scene's own surface) is removed.
    let mut s = Scan::base(vec![section(0.14, R50)]);
    let dent = DefectSpec::flat(
        "H1",
        scene::DefectKind::Depression,
        0.045,
        10.0,
        0.023,
        0.021,
        3.0e-3,
        1.2e-3,
    );
    let growth = DefectSpec::flat(
        "H2",
        scene::DefectKind::Attachment,
        0.100,
        -5.0,
        0.030,
        0.025,
        5.0e-3,
        1.2e-3,
    );
    s.defects = vec![dent, growth];
    s.seed = 5;
    let scene = s.scene();
    // (axial centre, reach, peak) of each defect, m.
    let walls: Vec<(f64, f64, f64)> = s
        .defects
        .iter()
        .map(|d| {
            let peak = truth_of(&scene, d, R50).peak_mm.abs() * 1e-3;
            (d.axial_m, d.length_m, peak)
        })
        .collect();
    let points = s.cloud_without(&scene, |x_local, theta| {
        let dev = (scene.pipe_radius(x_local, theta) - R50).abs();
        walls
            .iter()
            .any(|&(x, reach, a)| (x_local - x).abs() < reach && dev > 0.1 * a && dev < 0.9 * a)
    });
    let run = assess(&points);
    let f = &run.findings;
    assert!(f.refused.is_none(), "{:?}", f.refused);
    let kinds: Vec<DefectKind> = f.defects.iter().map(|d| d.kind).collect();
    assert_eq!(
        kinds,
        vec![DefectKind::Depression, DefectKind::Attachment],
        "{:#?}",
        f.defects
    );
    let offset = start_offset_mm(&scene, &run.model);
    let dent = truth_of(&scene, &s.defects[0], R50);
    let d = matching(&f.defects, &dent).expect("H1 found");
    let (dl, dw, rel) = report(&dent, d, offset);
    assert!(!d.cut_off, "{d:#?}");
    assert!(dl.abs() <= 0.3 && dw.abs() <= 0.3, "H1: {dl:.3} × {dw:.3}");
    assert!(rel.abs() <= 0.05, "H1: {:.2} %", 100.0 * rel);
    // The growth's far foot also lies in its own shadow (rays from above, 5 mm tall at ~30°
    // round the pipe): the surface beyond is hidden further than the measuring window, so it
    // is reported cut off there with the seen width; the axial extent and the height are
    // whole.
    let growth = truth_of(&scene, &s.defects[1], R50);
    let g = matching(&f.defects, &growth).expect("H2 found");
    let (gl, gw, grel) = report(&growth, g, offset);
    assert!(gl.abs() <= 0.3, "H2 length {gl:.3}");
    assert!(grel.abs() <= 0.05, "H2: {:.2} %", 100.0 * grel);
    eprintln!(
        "H1 ΔL {dl:+.3} ΔW {dw:+.3} Δdepth {:+.2} %; H2 ΔL {gl:+.3} ΔW {gw:+.3} Δheight {:+.2} % \
         cut_off {}",
        100.0 * rel,
        100.0 * grel,
        g.cut_off
    );
}

#[test]
fn a_dent_wall_dark_over_its_centre_is_placed_from_the_outline_seen_beside_it() {
    // Pipeline-b-defects' B4: a smooth dent 15 × 12 × 4 mm at 25° on OD 60. In the rendered
    // runs the laser, ahead of the camera, leaves the +axial wall dark where it faces away
    // from the emitter, together with the floor it shadows; only where the rim turns, from
    // about half the half-width round the pipe on one side, is the wall lit. Here the points
    // on the +axial side in a lip's shadow cast 1.5 mm along the axis are removed over the
    // strips short of half the half-width on the far side. The gap's middle then lies short of
    // the wall, and the crossings seen beside the dark part place it.
    let r = 0.030;
    let mut s = Scan::base(vec![section(0.12, r)]);
    let b4 = ScenarioConfig::pipeline_b_defects()
        .scene
        .defects
        .into_iter()
        .find(|d| d.id == "B4")
        .expect("pipeline-b-defects has B4");
    s.defects = vec![DefectSpec {
        axial_m: 0.060,
        ..b4
    }];
    s.seed = 9;
    let scene = s.scene();
    let t = truth_of(&scene, &s.defects[0], r);
    let peak = t.peak_mm.abs() * 1e-3;
    let centre = s.defects[0].axial_m;
    let half_width_rad = 0.5 * t.width_mm * 1e-3 / r;
    let depth = |x: f64, theta: f64| (scene.pipe_radius(x, theta) - r).abs() / peak;
    let points = s.cloud_without(&scene, |x, theta| {
        let u = clock_diff(theta.to_degrees(), t.clock_deg).to_radians() / half_width_rad;
        // Below the lip, where the surface 1.5 mm further on has already risen off the floor:
        // the wall itself and the floor it shadows.
        x > centre && u < 0.5 && depth(x, theta) > 0.05 && depth(x + 1.5e-3, theta) < 0.95
    });
    let gap_only = DefectConfig {
        outline_max_offset: 0.0,
        ..DefectConfig::default()
    };
    let errors = |cfg: &DefectConfig| {
        let run = assess_configured(&points, None, None, cfg);
        let d = matching(&run.findings.defects, &t).expect("B4 found");
        report(&t, d, start_offset_mm(&scene, &run.model))
    };
    let (gap_dl, _, _) = errors(&gap_only);
    assert!(
        gap_dl < -0.3,
        "the dark wall no longer misplaces the gap's middle enough to test the rule: length \
         {gap_dl:+.3} mm"
    );
    let (dl, dw, rel) = errors(&DefectConfig::default());
    assert!(
        dl.abs() <= 0.3 && dw.abs() <= 0.3,
        "B4: {dl:+.3} × {dw:+.3} mm"
    );
    assert!(rel.abs() <= 0.05, "B4: {:+.2} %", 100.0 * rel);
}

/// Points placed on the pipe's local grid (axial × clock, 0.2 mm × 0.25 mm of arc) over the
/// given ranges, at the radius `radius(axial m, clock deg)` (m), in the world frame: what a
/// reconstruction puts where the true surface is not (strays above a steep edge).
fn strays(
    scene: &Scene,
    axial_m: [f64; 2],
    clock_deg: [f64; 2],
    radius: impl Fn(f64, f64) -> f64,
) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let mut x = axial_m[0];
    while x <= axial_m[1] {
        let mut c = clock_deg[0];
        while c <= clock_deg[1] {
            let r = radius(x, c);
            let t = c.to_radians();
            out.push(scene.from_local(&Vector3::new(x, -r * t.sin(), r * t.cos())));
            c += (0.25e-3 / r).to_degrees();
        }
        x += 0.2e-3;
    }
    out
}

#[test]
fn what_is_seen_at_an_openings_edge_stays_part_of_the_opening() {
    // leakage-a (OD 110, an opening 20 × 16 mm at 5°): the reconstruction placed the cut face
    // and the bore seen at the opening's back edge up to 27 mm above the surface, falling to
    // the surface over the last 3 mm of the opening and 0.7 mm beyond; it read as a 22.6 mm
    // "attachment" there. The same streak is added to a cast cloud over the opening's central
    // 70 % of arc.
    let r = 0.055;
    let mut s = Scan::base(vec![section(0.16, r)]);
    s.across_step_m = 0.3e-3;
    let hole = Hole {
        axial_m: 0.070,
        clock_deg: 5.0,
        length_m: 0.020,
        width_m: 0.016,
        wall_m: 0.006,
    };
    s.holes = vec![hole.clone()];
    let scene = s.scene();
    let mut points = s.cloud(&scene);
    let back = hole.axial_m + 0.5 * hole.length_m;
    let half_arc_deg = (0.35 * hole.width_m / r).to_degrees();
    points.extend(strays(
        &scene,
        [back - 3.0e-3, back + 0.7e-3],
        [hole.clock_deg - half_arc_deg, hole.clock_deg + half_arc_deg],
        |x, _| r + 0.027 * ((back + 0.7e-3 - x) / 3.7e-3).clamp(0.0, 1.0),
    ));
    let run = assess(&points);
    let f = &run.findings;
    assert!(f.refused.is_none(), "{:?}", f.refused);
    let t = hole_truth(&hole, "L1");
    let d = matching(&f.defects, &t).unwrap_or_else(|| panic!("opening not found: {f:#?}"));
    // The streak fills the opening's last 3 mm with data, so the gap, and the opening's
    // length counted from it, come out short (printed; the real leakage-a streak did not
    // shorten L1). What this test holds is that the streak is no defect of its own.
    let (_dl, dw, _) = report(&t, d, start_offset_mm(&scene, &run.model));
    assert!(dw.abs() <= 0.3, "opening width {dw:.3}");
    assert_eq!(f.defects.len(), 1, "{:#?}", f.defects);
}

/// Attachment-a's T2: a flat-topped growth 40 × 30 × 4 mm with a 1.2 mm rim at 20°, 60 mm
/// along the pipe.
fn attachment_a_t2(id: &str) -> DefectSpec {
    DefectSpec::flat(
        id,
        scene::DefectKind::Attachment,
        0.060,
        20.0,
        0.040,
        0.030,
        4.0e-3,
        1.2e-3,
    )
}

#[test]
fn strays_above_a_growths_edge_do_not_take_its_peak() {
    // attachment-a's T2 (40 × 30 × 4 mm, flat top, 1.2 mm rim, at 20° on OD 110): a patch of
    // points 2.5 mm above the top just inside its back edge was taken for the peak (+62 %),
    // and the extents, measured through it, came out 3 mm short and 9.5 mm narrow. The same
    // patch (1.5 mm × 2 mm) is added to a cast cloud. On this seed (one of four in eight) the
    // patch filled 20 of the 25 cells of a fixed 5 × 5 neighbourhood and took the peak again.
    let r = 0.055;
    let mut s = Scan::base(vec![section(0.12, r)]);
    s.seed = 2;
    s.across_step_m = 0.3e-3;
    s.defects = vec![attachment_a_t2("T2")];
    let scene = s.scene();
    let (mut points, mut origins): (Vec<Point3<f64>>, Vec<Point3<f64>>) =
        s.cloud_seen_from(&scene).into_iter().unzip();
    let patch = strays(
        &scene,
        [0.060 + 0.016, 0.060 + 0.0175],
        [9.0, 11.0],
        |_, _| r + 6.5e-3,
    );
    origins.extend(patch.iter().map(|p| scanner_above(&scene, p.x)));
    points.extend(patch);
    let run = assess_seen_from(&points, Some(&origins));
    let f = &run.findings;
    assert!(f.refused.is_none(), "{:?}", f.refused);
    let offset = start_offset_mm(&scene, &run.model);
    let t = truth_of(&scene, &s.defects[0], r);
    let d = matching(&f.defects, &t).unwrap_or_else(|| panic!("T2 not found: {f:#?}"));
    let (dl, dw, rel) = report(&t, d, offset);
    assert!(dl.abs() <= 0.3, "T2 length {dl:.3}");
    assert!(rel.abs() <= 0.05, "T2 {:.2} %", 100.0 * rel);
    // Its far foot lies in its own shadow from the scanner; the lines of sight place it.
    assert!(!d.cut_off && dw.abs() <= 0.3, "T2 width {dw:.3}");
    assert_eq!(f.defects.len(), 1, "{:#?}", f.defects);
}

const R110: f64 = 0.055;

/// Attachment-a's T2 (as S1) on OD 110, scanned at 0.25 mm across the track and 0.3 mm between
/// profiles, seed 7, with the given per-profile jitter.
fn attachment_a_t2_scan(profile_jitter_m: f64) -> Scan {
    let mut s = Scan::base(vec![section(0.12, R110)]);
    s.defects = vec![attachment_a_t2("S1")];
    s.across_step_m = 0.25e-3;
    s.profile_step_m = 0.3e-3;
    s.seed = 7;
    s.profile_jitter_m = profile_jitter_m;
    s
}

#[test]
fn a_growths_far_flank_hidden_from_the_scanner_is_placed_from_the_line_of_sight() {
    // Attachment-a's T2: a flat-topped growth 40 × 30 × 4 mm at 20° on OD 110, seen from
    // 0.3 m above the axis. Its far flank (35.6° round) faces away: the growth hides the
    // surface beyond it for ~4.5 mm, and the middle of that gap put the edge 1.3 mm out in the
    // simulated run. The scanner of each ray is passed, so the gap is read from what hid it.
    let s = attachment_a_t2_scan(0.0);
    let scene = s.scene();
    let (points, origins): (Vec<Point3<f64>>, Vec<Point3<f64>>) =
        s.cloud_seen_from(&scene).into_iter().unzip();
    let t = truth_of(&scene, &s.defects[0], R110);
    let blind = assess(&points);
    let d = matching(&blind.findings.defects, &t).expect("found without lines of sight");
    let (_, blind_dw, _) = report(&t, d, start_offset_mm(&scene, &blind.model));
    assert!(
        blind_dw > 0.5,
        "the far flank no longer hides enough to test the rule: width {blind_dw:+.3} mm"
    );
    let seen = assess_seen_from(&points, Some(&origins));
    assert_all_within_targets_on(&scene, &s.defects, &seen, R110);
}

/// The same growth on another noise realization (seed 7's stream with one more draw per
/// profile, the 1e-12 m jitter moving nothing): the last top point before the far gap is the
/// corner that hid it, and the line of sight from the first point beyond reaches the top's
/// level 0.4 µm before it. That was taken as the line not passing over the gap, and the gap's
/// middle put the width +1.43 mm out; within the point's noise the corner is the point.
#[test]
fn a_line_of_sight_grazing_the_last_top_point_places_the_corner_there() {
    let s = attachment_a_t2_scan(1e-12);
    let scene = s.scene();
    let (points, origins): (Vec<Point3<f64>>, Vec<Point3<f64>>) =
        s.cloud_seen_from(&scene).into_iter().unzip();
    let seen = assess_seen_from(&points, Some(&origins));
    assert_all_within_targets_on(&scene, &s.defects, &seen, R110);
}

/// Pipeline-a-defects' A4 on the top: a flat-topped growth 30 × 35 × 5 mm with a 1.2 mm rim at
/// clock 0 on OD 50 (80° of arc), seen from 0.3 m above the axis. Both clock walls face away
/// from the scanner and the growth hides the surface beyond them; a top point a little under
/// the plateau beside one gap passed for a wall point, and the crossing was interpolated
/// across the whole gap. No wall of a defect is wider than the narrowest room any of its
/// crossings leaves, so the clock crossings are bounded by the axial ones.
#[test]
fn a_growth_on_the_top_with_both_clock_walls_hidden_keeps_its_width() {
    let mut s = Scan::base(vec![section(0.12, R50)]);
    s.defects = vec![DefectSpec::flat(
        "A4",
        scene::DefectKind::Attachment,
        0.060,
        0.0,
        0.030,
        0.035,
        5.0e-3,
        1.2e-3,
    )];
    s.across_step_m = 0.25e-3;
    s.profile_step_m = 0.3e-3;
    s.seed = 5;
    let scene = s.scene();
    let (points, origins): (Vec<Point3<f64>>, Vec<Point3<f64>>) =
        s.cloud_seen_from(&scene).into_iter().unzip();
    let run = assess_seen_from(&points, Some(&origins));
    assert_all_within_targets_on(&scene, &s.defects, &run, R50);
}

/// B3 of pipeline B (33 × 31 × 5 mm at −10° on OD 60) with every wall lost: the clock walls
/// under the overhang, the axial ones removed (in the rendered runs the tilted sheet's shadow
/// and straddled profiles lose them), so each of its four rooms is a hidden gap, wider than the
/// wall. Taking the narrowest gap for the wall put the width 0.75 mm out; a gap only bounds
/// the wall, and half of it is expected. Each profile is also a little off along its rays
/// (0.08 mm), so the top scatters more than the pipe's cells do, and the fan of rays across
/// the track falls in step with the unrolled rows: a row seen in every column stood between
/// rows seen in few, and the seen band grown from it alone held nothing (the growth went
/// unreported).
#[test]
fn a_growth_whose_walls_are_all_hidden_keeps_its_width_on_a_scattered_top() {
    let mut s = Scan::base(vec![section(0.12, 0.030)]);
    s.defects = vec![DefectSpec::flat(
        "B3",
        scene::DefectKind::Attachment,
        0.060,
        -10.0,
        0.033,
        0.031,
        5.0e-3,
        1.2e-3,
    )];
    s.across_step_m = 0.46e-3;
    s.profile_step_m = 0.3e-3;
    s.noise_m = 0.05e-3;
    s.profile_jitter_m = 0.08e-3;
    s.seed = 7;
    let scene = s.scene();
    let peak = 5.0e-3;
    // The axial walls are lost as well (the tilted sheet's shadow and straddled profiles in
    // the rendered runs): every point between 10 % and 90 % of the peak goes.
    let (points, origins): (Vec<Point3<f64>>, Vec<Point3<f64>>) = s
        .cloud_seen_from(&scene)
        .into_iter()
        .filter(|(p, _)| {
            let l = scene.to_local(p);
            let dev = scene.pipe_radius(l.x, Scene::clock_angle(l.y, l.z)) - 0.030;
            (l.x - 0.060).abs() > 0.033 || dev < 0.1 * peak || dev > 0.9 * peak
        })
        .unzip();
    let run = assess_seen_from(&points, Some(&origins));
    assert_all_within_targets_on(&scene, &s.defects, &run, 0.030);
}

/// A section flattened by 1 mm (2 % of OD 50, major axis across) between two round ones,
/// which set the pipe's cylinder: against it the flattened section's flanks stand up to
/// 0.5 mm proud of its top (on the rendered `ovality-a` run the round search reported a
/// growth at the seen arc's edge there). Unrolled about the section's fitted cross-section
/// (`OvalSurfaceFrame`) the section is flat to within 0.1 mm over the seen arc, and no defect
/// is found.
#[test]
fn a_flattened_sections_flanks_are_no_growth_about_its_fitted_cross_section() {
    let (_, points) = ovalised_scan(vec![None, None, oval(1.0, 90.0), None, None], 3);
    let run = assess(&points);
    let round = StraightFrame::new(&run.model);
    let cfg = OvalityConfig::default();
    let ovality = section_ovality(
        &points,
        &round,
        &run.surface,
        &run.model.segments,
        &[],
        &cfg,
    )
    .expect("ovality");
    let o = ovality[2].expect("a section seen over ±65°");
    eprintln!(
        "out-of-roundness {:.3} ± {:.3} mm (truth 1.0), major axis {:.1}°; round search: {} defects",
        o.out_of_roundness_mm,
        o.out_of_roundness_sigma_mm,
        o.major_axis_clock_deg,
        run.findings.defects.len()
    );
    assert!(o.is_significant(&cfg));
    let oval = OvalSurfaceFrame::new(&round, significant_curves(&ovality, &cfg));
    let surface = unroll(&points, &oval, &UnrollConfig::default()).expect("unroll");
    let found = find_defects(
        &points,
        None,
        None,
        &oval,
        &surface,
        &DefectConfig::default(),
    )
    .expect("defects");
    assert!(found.defects.is_empty(), "{:#?}", found.defects);
    // Range over clock rows of the rows' medians over the flattened section's middle.
    let seg = &run.model.segments[2];
    let row_range = |u: &UnrolledSurface| {
        let cols: Vec<usize> = (0..u.cols())
            .filter(|&c| u.axial_mm[c] > seg.start_mm + 5.0 && u.axial_mm[c] < seg.end_mm - 5.0)
            .collect();
        let medians: Vec<f64> = (0..u.rows())
            .filter_map(|r| {
                let mut v: Vec<f64> = cols
                    .iter()
                    .map(|&c| u.deviation_mm[r * u.cols() + c])
                    .filter(|d| d.is_finite())
                    .collect();
                (2 * v.len() >= cols.len()).then(|| {
                    v.sort_by(f64::total_cmp);
                    v[v.len() / 2]
                })
            })
            .collect();
        let hi = medians.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = medians.iter().copied().fold(f64::INFINITY, f64::min);
        hi - lo
    };
    let (before, after) = (row_range(&run.surface), row_range(&surface));
    eprintln!(
        "range of the rows' medians: {before:.3} mm round, {after:.3} mm about the cross-section"
    );
    assert!(after < 0.1, "{after:.3} mm");
}

/// One section `len` m long of radius `r` with `hole` in it, profiles and columns 0.3 mm apart
/// (the rendered runs' spacing).
fn opening_scan(len: f64, r: f64, noise_m: f64, hole: &Hole) -> Scan {
    let mut s = Scan::base(vec![section(len, r)]);
    s.across_step_m = 0.3e-3;
    s.profile_step_m = 0.3e-3;
    s.noise_m = noise_m;
    s.holes = vec![hole.clone()];
    s
}

/// The cast cloud of `s` through `scene` (pipe radius `r`) with (points, their scanner), each
/// point as `read(p, over_hole, below)` has it read, or lost (None). Both look at where the
/// point's ray met the pipe's outer surface (through `hole` it went on): `over_hole(dx)` whether
/// that hit moved `dx` m along the axis lies over the hole, `below(mm)` the hit sunk `mm`
/// radially.
fn read_near_opening(
    s: &Scan,
    scene: &Scene,
    hole: &Hole,
    r: f64,
    read: impl Fn(Point3<f64>, &dyn Fn(f64) -> bool, &dyn Fn(f64) -> Point3<f64>) -> Option<Point3<f64>>,
) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let mut points = Vec::new();
    let mut origins = Vec::new();
    for (p, o) in s.cloud_seen_from(scene) {
        let (lp, lo) = (scene.to_local(&p), scene.to_local(&o));
        let d = lp - lo;
        let (a, b, c) = (
            d.yz().norm_squared(),
            2.0 * lo.yz().dot(&d.yz()),
            lo.yz().norm_squared() - r * r,
        );
        let t = (-b - (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a);
        let hit = lo + d * t;
        let clock = Scene::clock_angle(hit.y, hit.z).to_degrees();
        let over_hole = |dx: f64| in_hole(hole, &(hit + Vector3::new(dx, 0.0, 0.0)), clock);
        let radial = Vector3::new(0.0, hit.y, hit.z).normalize();
        let below = |mm: f64| scene.from_local(&(hit - radial * mm * 1e-3));
        if let Some(q) = read(p, &over_hole, &below) {
            points.push(q);
            origins.push(o);
        }
    }
    (points, origins)
}

/// B1's −axial edge on the rendered pipeline-b-defects: the profile whose sheet straddled the
/// opening's edge from the surface side is missing there (the part of the sheet that fell into
/// the hole made a second peak in each column, which the stripe rejects as a reflection), and
/// the next one, just inside, read 1.0–1.35 mm deep (its tail lit the edge). Counting points
/// took the missing profile for hole: the edge came out 0.35 mm outward. A cast B1 (OD 60,
/// 5 mm wall, 15 × 13 mm at −15°, profiles 0.3 mm apart) gets the same at both axial edges,
/// with a sheet 0.3 mm thick: columns on the surface within that of the edge along the axis
/// are lost, those over the hole within it read 1.2 mm deep. A lost profile lay on the surface
/// or over the hole alike; taking it for hole makes the opening up to two spacings too long.
#[test]
fn a_profile_lost_where_the_sheet_straddles_an_openings_edge_is_not_taken_for_hole() {
    const SHEET_M: f64 = 0.3e-3;
    let r = 0.030;
    let hole = Hole {
        axial_m: 0.080,
        clock_deg: -15.0,
        length_m: 0.015,
        width_m: 0.013,
        wall_m: 0.005,
    };
    let s = opening_scan(0.16, r, 0.05e-3, &hole);
    let scene = s.scene();
    let (points, origins) = read_near_opening(&s, &scene, &hole, r, |p, at, below| {
        let near_edge = at(-SHEET_M) != at(0.0) || at(SHEET_M) != at(0.0);
        match (near_edge, at(0.0)) {
            (true, false) => None,
            (true, true) => Some(below(1.2)),
            _ => Some(p),
        }
    });
    let run = assess_seen_from(&points, Some(&origins));
    let f = &run.findings;
    let t = hole_truth(&hole, "B1");
    let d = matching(&f.defects, &t).unwrap_or_else(|| panic!("opening not found: {f:#?}"));
    let (dl, dw, _) = report(&t, d, start_offset_mm(&scene, &run.model));
    assert!(
        dl.abs() <= 0.2 && dw.abs() <= 0.3,
        "opening {dl:.3} × {dw:.3}"
    );
    assert_eq!(f.defects.len(), 1, "{:#?}", f.defects);
}

/// An opening's edges round the pipe fall between the camera's columns, which a rig moving
/// straight puts at the same places in every profile (0.29 mm apart on the rendered
/// pipeline-b-defects), so averaging profiles does not place them finer than that. The column
/// at the edge is lit over the part of its footprint on the surface: on the rendered B1 the
/// first column read 0.44–0.61 of the plateau's brightness. A cast B1 (OD 60, 15 × 13 mm at
/// −15°, profiles and columns 0.3 mm apart) gives each point the share of its column's
/// footprint that meets the surface, as brightness; a column lit below a quarter is not
/// detected (the stripe's threshold), and one whose centre lies over the hole but that is lit
/// enough reads the surface's height at its centre's ray. With the brightness the width comes
/// out within 0.1 mm; the same cloud without it is printed beside.
#[test]
fn an_openings_edge_round_the_pipe_is_placed_from_how_brightly_its_column_was_lit() {
    const STEP_M: f64 = 0.3e-3;
    const SUBSAMPLES: usize = 16;
    const DETECTED_FROM: f64 = 0.25;
    let r = 0.030;
    let mut s = Scan::base(vec![section(0.16, r)]);
    s.noise_m = 0.05e-3;
    let hole = Hole {
        axial_m: 0.080,
        clock_deg: -15.0,
        length_m: 0.015,
        width_m: 0.013,
        wall_m: 0.005,
    };
    let scene = s.scene();
    let spec = scene.spec().pipe.as_ref().expect("pipe scene");
    let (x0, x1) = (spec.start[0] + 0.005, spec.start[0] + 0.155);
    let profiles = ((x1 - x0) / STEP_M) as usize;
    let columns = (0.9 * r / STEP_M).ceil() as i64;
    let cloud: Vec<(Point3<f64>, Point3<f64>, f32)> = (0..profiles)
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(7_000_003 + k as u64);
            let gauss = Normal::new(0.0, s.noise_m).expect("sigma");
            let x = x0 + k as f64 * STEP_M;
            let origin = scanner_above(&scene, x);
            let hit_at = |y: f64| {
                let target = Point3::new(x, origin.y + y, origin.z - SENSOR_HEIGHT);
                let ray = (target - origin).normalize();
                let hit = scene.intersect(&origin, &ray, 2.0)?;
                let l = scene.to_local(&hit.point);
                let clock = Scene::clock_angle(l.y, l.z).to_degrees();
                (clock.abs() <= s.seen_deg).then_some((hit.point, ray, in_hole(&hole, &l, clock)))
            };
            let mut out = Vec::new();
            for j in -columns..=columns {
                let y = j as f64 * STEP_M;
                let Some((p, ray, _)) = hit_at(y) else {
                    continue;
                };
                let on_surface = (0..SUBSAMPLES)
                    .filter(|&i| {
                        let dy = ((i as f64 + 0.5) / SUBSAMPLES as f64 - 0.5) * STEP_M;
                        hit_at(y + dy).is_some_and(|h| !h.2)
                    })
                    .count() as f64
                    / SUBSAMPLES as f64;
                if on_surface < DETECTED_FROM {
                    continue;
                }
                let brightness = (100.0 * on_surface) as f32;
                out.push((p + ray * gauss.sample(&mut rng), origin, brightness));
            }
            out
        })
        .collect();
    let points: Vec<Point3<f64>> = cloud.iter().map(|c| c.0).collect();
    let origins: Vec<Point3<f64>> = cloud.iter().map(|c| c.1).collect();
    let brightness: Vec<f32> = cloud.iter().map(|c| c.2).collect();
    let t = hole_truth(&hole, "B1");
    let measure = |lit: Option<&[f32]>| {
        let run = assess_seen_lit(&points, Some(&origins), lit);
        let d = matching(&run.findings.defects, &t)
            .unwrap_or_else(|| panic!("opening not found: {:#?}", run.findings));
        report(&t, d, start_offset_mm(&scene, &run.model))
    };
    let (_, dw_dark, _) = measure(None);
    let (dl, dw, _) = measure(Some(&brightness));
    eprintln!("width error {dw:+.3} mm from the brightness, {dw_dark:+.3} mm without it");
    assert!(dw.abs() <= 0.1, "width {dw:.3} mm");
    assert!(dl.abs() <= 0.2, "length {dl:.3} mm");
}

/// The sheet straddling an opening's axial edge reads off the surface on both sides of it:
/// on the rendered leakage-a, L1's two profiles nearest each axial edge read 0.3 and 0.9–1.4 mm
/// off, from 0.2–0.3 mm before the edge to 0.1 mm past it, over three noise seeds. A cast L1
/// (OD 110, 20 × 16 mm, profiles 0.3 mm apart) reads its columns within 0.25 mm of an axial
/// edge on the surface 0.3 mm deep and those within 0.15 mm past it 1.0 mm deep. Counting
/// surface points would take the straddled profiles for hole; the edge is taken in the middle
/// of the straddled zone, and the length comes out within 0.15 mm.
#[test]
fn an_openings_axial_edge_lies_in_the_middle_of_the_profiles_the_sheet_straddled() {
    let r = 0.055;
    let hole = Hole {
        axial_m: 0.110,
        clock_deg: 5.0,
        length_m: 0.020,
        width_m: 0.016,
        wall_m: 0.005,
    };
    let s = opening_scan(0.22, r, 0.03e-3, &hole);
    let scene = s.scene();
    let (points, origins) = read_near_opening(&s, &scene, &hole, r, |p, at, below| {
        Some(match at(0.0) {
            false if at(-0.25e-3) || at(0.25e-3) => below(0.3),
            true if !at(-0.15e-3) || !at(0.15e-3) => below(1.0),
            _ => p,
        })
    });
    let run = assess_seen_from(&points, Some(&origins));
    let t = hole_truth(&hole, "L1");
    let d = matching(&run.findings.defects, &t)
        .unwrap_or_else(|| panic!("opening not found: {:#?}", run.findings));
    let (dl, dw, _) = report(&t, d, start_offset_mm(&scene, &run.model));
    assert!(dl.abs() <= 0.15, "length {dl:.3} mm");
    assert!(dw.abs() <= 0.3, "width {dw:.3} mm");
    assert_eq!(run.findings.defects.len(), 1, "{:#?}", run.findings.defects);
}

/// seabed-states-a (rendered): one frame read 0.3–0.5 mm deep over a 12 mm arc, a 0.22 mm
/// long "dent" that no second profile saw. A defect stands beyond the threshold in at least
/// two frames' points (`DefectConfig::min_frames`). A cast plain pipe with one profile sunk
/// 1.2 mm over 12 mm of arc (deeper than on the rendered run: a 0.5 mm cell holds one or two
/// profiles, and the streak must clear the cell medians' threshold) reports nothing, and the
/// same cloud with the rule off (1) reports dents along that profile.
#[test]
fn one_frame_read_deep_is_no_dent() {
    let mut s = Scan::base(vec![section(0.12, R50)]);
    s.noise_m = 0.05e-3;
    s.profile_step_m = 0.3e-3;
    s.across_step_m = 0.25e-3;
    let scene = s.scene();
    let seen = s.cloud_seen_from(&scene);
    // The profile nearest the middle of the pipe, over ±6 mm of arc round the top.
    let middle = seen
        .iter()
        .min_by(|a, b| {
            let da = (scene.to_local(&a.0).x - 0.06).abs();
            let db = (scene.to_local(&b.0).x - 0.06).abs();
            da.total_cmp(&db)
        })
        .map(|(_, o)| *o)
        .expect("points");
    let (points, origins): (Vec<Point3<f64>>, Vec<Point3<f64>>) = seen
        .into_iter()
        .map(|(p, o)| {
            let l = scene.to_local(&p);
            let clock = Scene::clock_angle(l.y, l.z);
            if o == middle && (clock * R50).abs() <= 6.0e-3 {
                let radial = Vector3::new(0.0, l.y, l.z).normalize();
                (scene.from_local(&(l - radial * 1.2e-3)), o)
            } else {
                (p, o)
            }
        })
        .unzip();
    let model = fit_pipe(&points, &PipeFitConfig::default()).expect("pipe fit");
    let frame = StraightFrame::new(&model);
    let surface = unroll(&points, &frame, &UnrollConfig::default()).expect("unroll");
    let found = |min_frames: usize| {
        let cfg = DefectConfig {
            min_frames,
            ..DefectConfig::default()
        };
        find_defects(&points, Some(&origins), None, &frame, &surface, &cfg)
            .expect("defects")
            .defects
    };
    let kept = found(DefectConfig::default().min_frames);
    assert!(kept.is_empty(), "{kept:#?}");
    let one = found(1);
    assert!(
        !one.is_empty() && one.iter().all(|d| d.kind == DefectKind::Depression),
        "{one:#?}"
    );
}
