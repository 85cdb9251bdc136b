//! Where a reconstruction departs from the truth: the worst points and a histogram of
//! cloud-to-surface distance (`cargo run --release --example residuals -- OUT_DIR truth.json`).
use nalgebra::Point3;
use uwsld::report::read_ply;
use uwsld::sim::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: residuals OUT_DIR truth.json");
        std::process::exit(2);
    }
    let cloud = read_ply(&std::path::Path::new(&args[1]).join("cloud.ply"))?;
    let truth = Truth::load(std::path::Path::new(&args[2]))?;
    let scene = truth.scene();
    let t = truth.t_sim_world();
    let mut rows: Vec<(f64, f64, Point3<f64>, u32)> = cloud
        .iter()
        .map(|c| {
            let p = t * Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64);
            (
                scene.surface_distance(p) * 1e3,
                scene.pipe_surface_distance(p) * 1e3,
                p,
                c.frame,
            )
        })
        .collect();
    rows.sort_by(|a, b| b.0.total_cmp(&a.0));
    for edge in [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 20.0] {
        let n = rows.iter().filter(|r| r.0 > edge).count();
        println!(
            "> {edge:>5} mm: {n} points ({:.3} %)",
            100.0 * n as f64 / rows.len() as f64
        );
    }
    // Signed residuals: radial on the pipe (by clock angle band), vertical on the seabed.
    let mut bands = [(0.0f64, 0.0f64, 0usize); 8];
    let (mut sb, mut sb2, mut nsb) = (0.0, 0.0, 0usize);
    for r in &rows {
        if r.0 > 2.0 {
            continue;
        }
        let l = scene.to_local(&r.2);
        let rho = l.y.hypot(l.z);
        let theta = uwsld::sim::scene::Scene::clock_angle(l.y, l.z);
        let rad = scene.pipe_radius(l.x, theta);
        if r.1 <= r.0 + 1e-9 && rad > 0.0 && (rho - rad).abs() < 2e-3 {
            let b = (((theta.to_degrees() + 90.0) / 22.5).floor() as isize).clamp(0, 7) as usize;
            let e = (rho - rad) * 1e3;
            bands[b].0 += e;
            bands[b].1 += e * e;
            bands[b].2 += 1;
        } else {
            let (h, _, _) = scene.seabed_height(r.2.x, r.2.y);
            let e = (r.2.z - h) * 1e3;
            sb += e;
            sb2 += e * e;
            nsb += 1;
        }
    }
    for (i, b) in bands.iter().enumerate() {
        if b.2 > 0 {
            let m = b.0 / b.2 as f64;
            println!(
                "pipe clock {:>6.1}..{:>6.1} deg: {:>7} pts, radial mean {:+.3} mm, sd {:.3} mm",
                -90.0 + 22.5 * i as f64,
                -67.5 + 22.5 * i as f64,
                b.2,
                m,
                (b.1 / b.2 as f64 - m * m).max(0.0).sqrt()
            );
        }
    }
    // Seabed residuals by lateral position (image column direction).
    let mut lat = [(0.0f64, 0.0f64, 0usize); 12];
    for r in &rows {
        if r.0 > 5.0 || r.1 <= r.0 + 1e-9 {
            continue;
        }
        let (h, _, _) = scene.seabed_height(r.2.x, r.2.y);
        let e = (r.2.z - h) * 1e3;
        let b = (((r.2.y + 0.12) / 0.02).floor() as isize).clamp(0, 11) as usize;
        lat[b].0 += e;
        lat[b].1 += e * e;
        lat[b].2 += 1;
    }
    for (i, b) in lat.iter().enumerate() {
        if b.2 > 0 {
            let m = b.0 / b.2 as f64;
            println!(
                "seabed y {:+.2}..{:+.2} m: {:>7} pts, mean {:+.3} mm, sd {:.3} mm",
                -0.12 + 0.02 * i as f64,
                -0.10 + 0.02 * i as f64,
                b.2,
                m,
                (b.1 / b.2 as f64 - m * m).max(0.0).sqrt()
            );
        }
    }
    if nsb > 0 {
        let m = sb / nsb as f64;
        println!(
            "seabed: {nsb} pts, vertical mean {m:+.3} mm, sd {:.3} mm",
            (sb2 / nsb as f64 - m * m).max(0.0).sqrt()
        );
    }
    for r in rows.iter().take(15) {
        println!(
            "d {:8.3} mm (pipe {:8.3})  sim ({:.4}, {:.4}, {:.4})  frame {}",
            r.0, r.1, r.2.x, r.2.y, r.2.z, r.3
        );
    }
    Ok(())
}
