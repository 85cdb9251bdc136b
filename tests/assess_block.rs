//! `assess::measure_block` on synthetic scans of the analytic table-9 block (contract geometry:
//! three 60 mm wide tiers, 200 / 125 / 50 mm long, 25 mm steps) sampled like the scanner
//! samples it: one profile per frame across the block where the light sheet meets the top-most
//! surface, samples at a fixed spacing along the profile with a random phase, height noise,
//! stray points; the block yawed and the floor tilted in the world frame.
use nalgebra::{Point3, Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uwsld::assess::{measure_block, BlockConfig, Dimension};

/// (u range, height) of each tier, mm; all span v ∈ [−30, 30].
const TIERS: [([f64; 2], f64); 3] = [
    ([0.0, 200.0], 25.0),
    ([37.5, 162.5], 50.0),
    ([75.0, 125.0], 75.0),
];

fn surface_height(u: f64, v: f64) -> f64 {
    if v.abs() > 30.0 {
        return 0.0;
    }
    TIERS
        .iter()
        .filter(|(r, _)| u >= r[0] && u <= r[1])
        .map(|t| t.1)
        .fold(0.0, f64::max)
}

struct Scan {
    points: Vec<Point3<f64>>,
    frames: Vec<u32>,
}

/// Profiles at u_k (mm, k = 0, 1, …) whose sheet leans by `tan_lean(u_k)` (u shift per mm of
/// height): fixed for the translation mode, varying for the rotation mode. `pull_mm` models a
/// sheet straddling a tier's front or back edge: a profile whose sheet meets the top d mm
/// inside that edge is moved inward by pull·e^(−d / 0.4 mm) and up by as much (the blurred
/// stripe mixes the top with the face beside it; in the simulator's images the lift is up to
/// ~1 mm, which drops the nearest profile from the top's level: not modelled here).
fn scan(
    profiles: &[f64],
    tan_lean: impl Fn(f64) -> f64,
    sample_mm: f64,
    noise_mm: f64,
    pull_mm: f64,
    seed: u64,
) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gauss = move |rng: &mut ChaCha8Rng| {
        let (a, b): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    // The block's frame in the world: yawed 4°, off the origin, floor 0.3 m down and tilted.
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3f64.to_radians())
        * Rotation3::from_axis_angle(&Vector3::z_axis(), 4f64.to_radians());
    let origin = Vector3::new(-0.07, 0.012, -0.30);
    let mut points = Vec::new();
    let mut frames = Vec::new();
    for (k, &uk) in profiles.iter().enumerate() {
        let lean = tan_lean(uk);
        let phase = rng.random_range(0.0..sample_mm);
        let mut v = -70.0 + phase;
        while v < 70.0 {
            // The sheet meets the top-most level whose surface lies where the sheet crosses it.
            let hit = [75.0, 50.0, 25.0, 0.0]
                .into_iter()
                .map(|level| (uk + level * lean, level))
                .find(|&(u, level)| surface_height(u, v) == level);
            if let Some((u, h)) = hit {
                let (u, h) = match TIERS.iter().find(|t| t.1 == h) {
                    Some((r, _)) => {
                        let d = (u - r[0]).min(r[1] - u);
                        let pull = pull_mm * (-d / 0.4).exp();
                        let inward = if u - r[0] < r[1] - u { 1.0 } else { -1.0 };
                        (u + inward * pull, h + pull)
                    }
                    None => (u, h),
                };
                let local = Vector3::new(
                    u,
                    v + 0.05 * gauss(&mut rng),
                    h + noise_mm * gauss(&mut rng),
                );
                points.push(Point3::from(r * (local * 1e-3) + origin));
                frames.push(k as u32);
            }
            v += sample_mm;
        }
    }
    // 0.5 % strays anywhere over the block (particles in the water).
    let strays = points.len() / 200;
    for _ in 0..strays {
        let local = Vector3::new(
            rng.random_range(-30.0..230.0),
            rng.random_range(-70.0..70.0),
            rng.random_range(-10.0..120.0),
        );
        points.push(Point3::from(r * (local * 1e-3) + origin));
        frames.push(rng.random_range(0..profiles.len() as u32));
    }
    Scan { points, frames }
}

fn truth(name: &str) -> f64 {
    match name {
        "X1" | "X2" | "X3" => 60.0,
        "Y1" | "Y2" => 200.0,
        "Y3" => 50.0,
        _ => 25.0,
    }
}

fn check(dims: &[Dimension], what: &str) {
    let mut table = String::new();
    for d in dims {
        table += &format!(
            "  {} {:>8.3} ± {:.3} mm (truth {}, error {:+.3})\n",
            d.name,
            d.measured_mm,
            d.uncertainty_mm,
            truth(&d.name),
            d.measured_mm - truth(&d.name)
        );
    }
    eprintln!("{what}:\n{table}");
    let names: Vec<&str> = dims.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(
        names,
        ["X1", "X2", "X3", "Y1", "Y2", "Y3", "Z1", "Z2", "Z3"],
        "{what}"
    );
    for d in dims {
        let err = (d.measured_mm - truth(&d.name)).abs();
        // 0.1 % of the dimension, or 4 stated sigmas where the sampling allows no better.
        let tol = (1e-3 * truth(&d.name)).max(4.0 * d.uncertainty_mm);
        assert!(
            err <= tol,
            "{what}: {} off by {err:.3} mm (tolerance {tol:.3})\n{table}",
            d.name
        );
        assert!(
            d.uncertainty_mm < 0.25,
            "{what}: {} uncertainty\n{table}",
            d.name
        );
    }
}

#[test]
fn translation_scan_with_a_leaning_sheet() {
    // 0.37 mm between profiles, 0.3 mm between samples, 0.1 mm noise, sheet leaning 20°.
    let profiles: Vec<f64> = (0..760).map(|k| -40.0 + 0.37 * k as f64).collect();
    let s = scan(&profiles, |_| 20f64.to_radians().tan(), 0.3, 0.1, 0.0, 1);
    let m = measure_block(&s.points, &s.frames, &BlockConfig::default()).expect("measure");
    assert!((m.yaw_deg - 4.0).abs() < 0.05, "yaw {}", m.yaw_deg);
    check(&m.dimensions, "translation");
}

#[test]
fn rotation_scan_with_the_sheet_fanning_from_an_axis() {
    // The sheet turns about an axis 300 mm above the floor at u = 100 mm: the profiles'
    // spacing and lean change across the block (0.35 mm spacing at the centre).
    let h_axis = 300.0;
    let profiles: Vec<f64> = (0..800)
        .map(|k| {
            let angle = (-30.0 + 60.0 * k as f64 / 799.0f64).to_radians();
            100.0 + h_axis * angle.tan()
        })
        .filter(|u| (-40.0..240.0).contains(u))
        .collect();
    let s = scan(&profiles, |u| (u - 100.0) / h_axis, 0.3, 0.1, 0.0, 2);
    let m = measure_block(&s.points, &s.frames, &BlockConfig::default()).expect("measure");
    assert!((m.yaw_deg - 4.0).abs() < 0.05, "yaw {}", m.yaw_deg);
    check(&m.dimensions, "rotation");
}

#[test]
fn profiles_pulled_inward_at_a_tops_ends_do_not_shorten_the_lengths() {
    // The translation scan again, with and without the straddling pull (0.3 mm at the edge):
    // the same profiles and noise, so the lengths may differ only by what the pull leaves.
    let profiles: Vec<f64> = (0..760).map(|k| -40.0 + 0.37 * k as f64).collect();
    let lean = |_| 20f64.to_radians().tan();
    let clean = scan(&profiles, lean, 0.3, 0.1, 0.0, 3);
    let pulled = scan(&profiles, lean, 0.3, 0.1, 0.3, 3);
    let cfg = BlockConfig::default();
    let a = measure_block(&clean.points, &clean.frames, &cfg).expect("measure");
    let b = measure_block(&pulled.points, &pulled.frames, &cfg).expect("measure");
    for (da, db) in a.dimensions.iter().zip(&b.dimensions) {
        if da.name.starts_with('Y') {
            let shift = db.measured_mm - da.measured_mm;
            eprintln!("{} shift {shift:+.3} mm", da.name);
            // Taking the pulled end profiles where they were measured shortened Y1 by 0.48 mm
            // here; the sheet-centre line through the profiles inside them leaves 0.05–0.10 mm.
            assert!(
                shift.abs() < 0.15,
                "{}: {:.3} mm with the pull, {:.3} without",
                da.name,
                db.measured_mm,
                da.measured_mm
            );
        }
    }
    check(&b.dimensions, "translation, straddling profiles pulled");
}

#[test]
fn a_cloud_without_three_tiers_is_refused_with_a_reason() {
    // A flat floor only.
    let mut points = Vec::new();
    for i in 0..100 {
        for j in 0..100 {
            points.push(Point3::new(i as f64 * 1e-3, j as f64 * 1e-3, -0.3));
        }
    }
    let frames: Vec<u32> = (0..points.len() as u32).map(|i| i / 100).collect();
    let e = measure_block(&points, &frames, &BlockConfig::default()).unwrap_err();
    assert!(e.to_string().contains("three tier tops"), "{e}");
    let e = measure_block(&points, &frames[1..], &BlockConfig::default()).unwrap_err();
    assert!(matches!(e, uwsld::Error::Usage(_)), "{e}");
}

/// A scan of the simulator's exact block (`sim::block::BlockSpec`, square to the track as in
/// the block scenarios) by a Gaussian
/// light sheet seen by a pinhole camera, imaged column by column as a stripe extractor sees it:
/// along each image column the camera's rays meet the true surface (block or floor), each
/// weighted by the sheet's Gaussian irradiance at that point (distance from the sheet's central
/// plane, σ = `sigma_mm`), Lambert's cosine and the laser's shadow; the stripe's centroid row is
/// triangulated on the central plane, as the pipeline does. Near a tier top's front or back edge
/// the column sees the top and the face or level beyond it within one stripe, so the straddling
/// profiles come out pulled and lifted or lowered by the geometry itself, not by a model of it.
///
/// The head moves 0.3 mm per frame along sim x, 0.5 m above the floor, the camera 0.1 m ahead
/// of the laser; the sheet (across the track) leans by `lean(frame)` radians about the track's
/// normal, so a sweeping lean paints interleaved passes over each top.
fn sheet_scan(frames: u32, lean: impl Fn(u32) -> f64, sigma_mm: f64, seed: u64) -> Scan {
    use uwsld::sim::block::{BlockSpec, TierSpec};
    let block = BlockSpec {
        origin: [0.02, 0.01],
        yaw_rad: 0.0,
        tiers: TIERS
            .iter()
            .map(|(u, h)| TierSpec {
                u: [u[0] * 1e-3, u[1] * 1e-3],
                v: [-0.03, 0.03],
                top_m: h * 1e-3,
            })
            .collect(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gauss = move |rng: &mut ChaCha8Rng| {
        let (a, b): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let sigma = sigma_mm * 1e-3;
    let (head_z, baseline, pixel) = (0.5, 0.1, 1.0 / 768.0);
    // The world frame the cloud is reported in: the floor tilted 0.3°, the track (and block)
    // heading 4°, shifted.
    let world = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3f64.to_radians())
        * Rotation3::from_axis_angle(&Vector3::z_axis(), 4f64.to_radians());
    let shift = Vector3::new(-0.07, 0.012, -0.30);
    let surface = |from: &Point3<f64>, dir: &Vector3<f64>| {
        block
            .intersect(from, dir, 1e-9, 10.0)
            .map(|h| (h.point, h.normal))
            .or_else(|| (dir.z < 0.0).then(|| (from + dir * (-from.z / dir.z), Vector3::z())))
    };
    let (mut points, mut out_frames) = (Vec::new(), Vec::new());
    for f in 0..frames {
        let head_x = -0.16 + 0.3e-3 * f as f64;
        let laser = Point3::new(head_x, 0.0, head_z);
        let camera = Point3::new(head_x + baseline, 0.0, head_z);
        let theta = lean(f);
        let n = Vector3::new(theta.cos(), 0.0, theta.sin());
        // One image column per 1 mm across the track at the floor.
        for col in -75..=75 {
            let b = col as f64 * 1e-3 / head_z;
            // Rows where the central plane meets each level, ± 4 px around each.
            let mut rows: Vec<f64> = Vec::new();
            for (tier, level) in [0.0, 0.025, 0.05, 0.075].into_iter().enumerate() {
                let t = head_z - level;
                let a0 = (head_x - camera.x) / t + theta.tan();
                // Levels whose top the plane meets far off its footprint cannot hold the stripe.
                let at = block.to_block(&Point3::new(camera.x + a0 * t, b * t, level));
                let near_top = tier == 0
                    || block.tiers.get(tier - 1).is_some_and(|s| {
                        at.x > s.u[0] - 0.008 && at.x < s.u[1] + 0.008 && at.y.abs() < 0.038
                    });
                if near_top {
                    rows.extend((-40..=40).map(|k| a0 + k as f64 * 0.1 * pixel));
                }
            }
            rows.sort_by(f64::total_cmp);
            rows.dedup_by(|x, y| (*x - *y).abs() < 0.05 * pixel);
            let weights: Vec<f64> = rows
                .iter()
                .map(|&a| {
                    let dir = Vector3::new(a, b, -1.0).normalize();
                    let Some((x, normal)) = surface(&camera, &dir) else {
                        return 0.0;
                    };
                    let s = n.dot(&(x - laser));
                    let to_laser = (laser - x).normalize();
                    let lit = !block.blocks(&(x + normal * 1e-7), &laser);
                    let cosine = normal.dot(&to_laser).max(0.0);
                    if lit {
                        (-0.5 * (s / sigma).powi(2)).exp() * cosine
                    } else {
                        0.0
                    }
                })
                .collect();
            // The extractor takes the brightest row and the stripe around it (± 4 px).
            let Some(peak) = (0..rows.len()).max_by(|&i, &j| weights[i].total_cmp(&weights[j]))
            else {
                continue;
            };
            if weights[peak] < 0.3 {
                continue;
            }
            let near = |i: &usize| (rows[*i] - rows[peak]).abs() <= 4.0 * pixel;
            let (sw, swa) = (0..rows.len())
                .filter(near)
                .fold((0.0, 0.0), |(sw, swa), i| {
                    (sw + weights[i], swa + weights[i] * rows[i])
                });
            let a = swa / sw + 0.05 * pixel * gauss(&mut rng);
            let dir = Vector3::new(a, b, -1.0).normalize();
            let t = n.dot(&(laser - camera)) / n.dot(&dir);
            let p = camera + dir * t;
            points.push(Point3::from(world * p.coords + shift));
            out_frames.push(f);
        }
    }
    Scan {
        points,
        frames: out_frames,
    }
}

#[test]
fn a_sweeping_gaussian_sheet_over_the_exact_block_measures_every_length() {
    // Translation-rotation: the head creeps 0.3 mm per frame while the sheet sweeps ±13° in
    // 300 frames each way (≈ 0.8–1 mm between a pass's profiles at the tops), so each top is
    // crossed by interleaved passes whose profiles straddle its edges wherever they fall.
    let half = 300.0;
    let lean = |f: u32| {
        let phase = (f as f64 / half).rem_euclid(2.0);
        let tri = if phase < 1.0 { phase } else { 2.0 - phase };
        (-13.0 + 26.0 * tri).to_radians()
    };
    let s = sheet_scan(1500, lean, 0.45, 4);
    let m = measure_block(&s.points, &s.frames, &BlockConfig::default()).expect("measure");
    assert!((m.yaw_deg - 4.0).abs() < 0.05, "yaw {}", m.yaw_deg);
    // Lengths only: the 1 mm column spacing leaves the widths ±0.5 mm, the heights are
    // checked by the other tests. Measured: Y1 −0.263, Y2 −0.266, Y3 −0.219 mm (± 0.27–0.31);
    // every length within 3 of its stated sigmas, and Y3 within the 1 %.
    for d in m.dimensions.iter().filter(|d| d.name.starts_with('Y')) {
        let err = d.measured_mm - truth(&d.name);
        eprintln!(
            "{} {:.3} ± {:.3} mm (error {err:+.3})",
            d.name, d.measured_mm, d.uncertainty_mm
        );
        assert!(
            d.uncertainty_mm < 0.35,
            "{}: ± {:.3}",
            d.name,
            d.uncertainty_mm
        );
        assert!(
            err.abs() <= 3.0 * d.uncertainty_mm,
            "{}: {err:+.3} mm",
            d.name
        );
        assert!(
            err.abs() <= 0.01 * truth(&d.name),
            "{}: {err:+.3} mm",
            d.name
        );
    }
}
