//! Undistortion benchmark (`cargo bench --bench undistort`): every pixel of a 1280×960 image
//! inverted by the paper's FDC, Newton and the FDC-then-Newton hybrid, on the simulator's mild
//! lens and the paper's Camera_D, each timed on one thread and given as a ratio to Newton run
//! in the same process; then the remap table's build and its throughput. Prints markdown.
use nalgebra::Vector2;
use std::hint::black_box;
use std::time::Instant;
use uwsld::camera::undistort::{
    FdcConfig, FdcDirection, HybridConfig, NewtonConfig, UndistortMap, UndistortMethod, Undistorted,
};
use uwsld::camera::PinholeBrown;

const W: u32 = 1280;
const H: u32 = 960;

fn lens(fx: f64, d: [f64; 5]) -> PinholeBrown {
    PinholeBrown {
        fx,
        fy: fx,
        cx: 639.5,
        cy: 479.5,
        skew: 0.0,
        k1: d[0],
        k2: d[1],
        p1: d[2],
        p2: d[3],
        k3: d[4],
    }
}

struct Run {
    seconds: f64,
    worst_px: f64,
    over_target: usize,
    mean_iterations: f64,
    max_iterations: u32,
    /// Distance from the principal point of the nearest pixel over the target, px.
    nearest_failure_px: f64,
}

/// One single-threaded pass over every pixel, its time in seconds.
fn time_once(
    l: &PinholeBrown,
    observed: &[Vector2<f64>],
    method: &UndistortMethod,
    out: &mut Vec<Undistorted>,
) -> f64 {
    out.clear();
    let t = Instant::now();
    for p in observed {
        out.push(method.apply(l, black_box(*p)));
    }
    let s = t.elapsed().as_secs_f64();
    black_box(&out);
    s
}

/// Round trip of one pass's results, with its best time.
fn accuracy(l: &PinholeBrown, observed: &[Vector2<f64>], out: &[Undistorted], best: f64) -> Run {
    let mut r = Run {
        seconds: best,
        worst_px: 0.0,
        over_target: 0,
        mean_iterations: 0.0,
        max_iterations: 0,
        nearest_failure_px: f64::INFINITY,
    };
    for (p, u) in observed.iter().zip(out) {
        let back = l.distorted_to_pixel(l.distort(u.point));
        let e = (back - l.distorted_to_pixel(*p)).norm();
        let e = if e.is_finite() { e } else { f64::INFINITY };
        r.worst_px = r.worst_px.max(e);
        if e > 1e-4 {
            r.over_target += 1;
            let px = l.distorted_to_pixel(*p) - Vector2::new(l.cx, l.cy);
            r.nearest_failure_px = r.nearest_failure_px.min(px.norm());
        }
        r.mean_iterations += u.iterations as f64 / observed.len() as f64;
        r.max_iterations = r.max_iterations.max(u.iterations);
    }
    r
}

fn main() {
    let lenses = [
        (
            "mild (fx 1100)",
            lens(1100.0, [-0.12, 0.08, 5e-4, -3e-4, 0.0]),
        ),
        (
            "Camera_D (fx 1000)",
            lens(1000.0, [0.2196, 0.2110, 0.0066, -0.0095, 0.9013]),
        ),
    ];
    // Algorithm 1 steps along the radial line, exact only without tangential terms: give it
    // those lenses too, so its convergence is seen apart from that floor.
    let radial_only = [
        (
            "mild, p1 = p2 = 0",
            lens(1100.0, [-0.12, 0.08, 0.0, 0.0, 0.0]),
        ),
        (
            "Camera_D, p1 = p2 = 0",
            lens(1000.0, [0.2196, 0.2110, 0.0, 0.0, 0.9013]),
        ),
    ];
    let methods: Vec<(&str, UndistortMethod)> = vec![
        (
            "Newton (default, tol 1e-12)",
            UndistortMethod::Newton(NewtonConfig::default()),
        ),
        (
            "Newton, tol 1e-8 (≈1e-5 px)",
            UndistortMethod::Newton(NewtonConfig {
                tolerance: 1e-8,
                ..NewtonConfig::default()
            }),
        ),
        (
            "FDC radial (paper as written)",
            UndistortMethod::Fdc(FdcConfig::default()),
        ),
        (
            "FDC per-step direction",
            UndistortMethod::Fdc(FdcConfig {
                direction: FdcDirection::PerStep,
                ..FdcConfig::default()
            }),
        ),
        (
            "FDC per-step, tol 1e-8",
            UndistortMethod::Fdc(FdcConfig {
                direction: FdcDirection::PerStep,
                tolerance: 1e-8,
                ..FdcConfig::default()
            }),
        ),
        (
            "hybrid: 2 FDC + Newton",
            UndistortMethod::Hybrid(HybridConfig::default()),
        ),
        (
            "hybrid: 1 FDC + Newton",
            UndistortMethod::Hybrid(HybridConfig {
                fdc_steps: 1,
                ..HybridConfig::default()
            }),
        ),
    ];
    println!(
        "## Point undistortion, every pixel of 1280×960 ({} points), 1 thread\n",
        W * H
    );
    println!("| lens | method | Mpoints/s | vs Newton | worst round trip (px) | pixels > 1e-4 px (nearest to centre) | mean / max iterations |");
    println!("|---|---|---|---|---|---|---|");
    for (i, (name, l)) in lenses.iter().chain(&radial_only).enumerate() {
        let methods = if i < lenses.len() {
            &methods[..]
        } else {
            &[methods[0], methods[2]][..]
        };
        let observed: Vec<Vector2<f64>> = (0..H)
            .flat_map(|v| (0..W).map(move |u| (u, v)))
            .map(|(u, v)| l.pixel_to_distorted(u as f64, v as f64))
            .collect();
        // Round robin, best of 4 each: the machine is shared, so load drifts during the run and
        // interleaving keeps the ratios fair.
        let mut best = vec![f64::INFINITY; methods.len()];
        let mut outs = vec![Vec::with_capacity(observed.len()); methods.len()];
        for _ in 0..4 {
            for (k, (_, m)) in methods.iter().enumerate() {
                best[k] = best[k].min(time_once(l, &observed, m, &mut outs[k]));
            }
        }
        let base = observed.len() as f64 / best[0];
        for (k, (label, _)) in methods.iter().enumerate() {
            let r = accuracy(l, &observed, &outs[k], best[k]);
            let rate = observed.len() as f64 / r.seconds;
            let where_ = if r.over_target > 0 {
                format!(" (r ≥ {:.0} px)", r.nearest_failure_px)
            } else {
                String::new()
            };
            println!(
                "| {name} | {label} | {:.2} | {:.2} | {:.2e} | {}{where_} | {:.2} / {} |",
                rate * 1e-6,
                rate / base,
                r.worst_px,
                r.over_target,
                r.mean_iterations,
                r.max_iterations
            );
        }
    }

    let (_, camera_d) = lenses[1];
    let src = image::GrayImage::from_fn(W, H, |u, v| image::Luma([((u * 7 + v * 13) % 251) as u8]));
    println!("\n## Remap table at 1280×960 (Camera_D)\n");
    println!(
        "| threads | table build (ms) | build vs Newton on every pixel | remap (ms) | Mpixel/s |"
    );
    println!("|---|---|---|---|---|");
    let newton_all = {
        let observed: Vec<Vector2<f64>> = (0..H)
            .flat_map(|v| (0..W).map(move |u| (u, v)))
            .map(|(u, v)| camera_d.pixel_to_distorted(u as f64, v as f64))
            .collect();
        let mut out = Vec::with_capacity(observed.len());
        (0..3)
            .map(|_| time_once(&camera_d, &observed, &UndistortMethod::default(), &mut out))
            .fold(f64::INFINITY, f64::min)
    };
    for threads in [1, 2] {
        let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(threads).build() else {
            continue;
        };
        pool.install(|| {
            let mut build = f64::INFINITY;
            let mut map = None;
            for _ in 0..3 {
                let t = Instant::now();
                map = Some(black_box(UndistortMap::new(&camera_d, W, H, None)));
                build = build.min(t.elapsed().as_secs_f64());
            }
            let Some(map) = map else { return };
            let mut remap = f64::INFINITY;
            for _ in 0..10 {
                let t = Instant::now();
                black_box(map.remap_gray(black_box(&src)));
                remap = remap.min(t.elapsed().as_secs_f64());
            }
            println!(
                "| {threads} | {:.1} | {:.2}× the time | {:.2} | {:.0} |",
                build * 1e3,
                build / newton_all,
                remap * 1e3,
                (W * H) as f64 / remap * 1e-6
            );
        });
    }
}
