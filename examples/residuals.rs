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
    // Signed residuals: radial on the pipe (by clock angle band), vertical on the seabed
    // (overall and by lateral position, the image column direction).
    let mut bands = [Moments::default(); 8];
    let mut seabed = Moments::default();
    let mut lateral = [Moments::default(); 12];
    for r in &rows {
        let seabed_e = || (r.2.z - scene.seabed_height(r.2.x, r.2.y).0) * 1e3;
        if r.0 <= 5.0 && r.1 > r.0 + 1e-9 {
            let b = (((r.2.y + 0.12) / 0.02).floor() as isize).clamp(0, 11) as usize;
            lateral[b].add(seabed_e());
        }
        if r.0 > 2.0 {
            continue;
        }
        let l = scene.to_local(&r.2);
        let rho = l.y.hypot(l.z);
        let theta = uwsld::sim::scene::Scene::clock_angle(l.y, l.z);
        let rad = scene.pipe_radius(l.x, theta);
        if r.1 <= r.0 + 1e-9 && rad > 0.0 && (rho - rad).abs() < 2e-3 {
            let b = (((theta.to_degrees() + 90.0) / 22.5).floor() as isize).clamp(0, 7) as usize;
            bands[b].add((rho - rad) * 1e3);
        } else {
            seabed.add(seabed_e());
        }
    }
    for (i, b) in bands.iter().enumerate() {
        b.print(&format!(
            "pipe clock {:>6.1}..{:>6.1} deg, radial",
            -90.0 + 22.5 * i as f64,
            -67.5 + 22.5 * i as f64
        ));
    }
    for (i, b) in lateral.iter().enumerate() {
        b.print(&format!(
            "seabed y {:+.2}..{:+.2} m",
            -0.12 + 0.02 * i as f64,
            -0.10 + 0.02 * i as f64
        ));
    }
    seabed.print("seabed, vertical");
    for r in rows.iter().take(15) {
        println!(
            "d {:8.3} mm (pipe {:8.3})  sim ({:.4}, {:.4}, {:.4})  frame {}",
            r.0, r.1, r.2.x, r.2.y, r.2.z, r.3
        );
    }
    Ok(())
}

/// Count, mean and standard deviation of residuals, mm.
#[derive(Clone, Copy, Default)]
struct Moments {
    sum: f64,
    sum_sq: f64,
    n: usize,
}

impl Moments {
    fn add(&mut self, e: f64) {
        self.sum += e;
        self.sum_sq += e * e;
        self.n += 1;
    }
    fn print(&self, label: &str) {
        if self.n == 0 {
            return;
        }
        let m = self.sum / self.n as f64;
        let sd = (self.sum_sq / self.n as f64 - m * m).max(0.0).sqrt();
        println!("{label}: {:>7} pts, mean {m:+.3} mm, sd {sd:.3} mm", self.n);
    }
}
