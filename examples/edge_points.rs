//! Per-frame reconstructed points near one flange edge in true pipe coordinates
//! (`cargo run --release --example edge_points -- OUT_DIR truth.json EDGE_MM`).
use nalgebra::Point3;
use std::collections::BTreeMap;
use uwsld::report::read_ply;
use uwsld::sim::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let cloud = read_ply(&std::path::Path::new(&args[1]).join("cloud.ply"))?;
    let truth = Truth::load(std::path::Path::new(&args[2]))?;
    let truth_pipe = truth.pipe.as_ref().ok_or("the truth has no pipe")?;
    let edge: f64 = args[3].parse()?;
    let scene = truth.scene();
    let t = truth.t_sim_world();
    let rf = match args.get(4) {
        Some(r) => r.parse()?,
        None => 0.5 * truth_pipe.flange_diameter_mm,
    };
    // frame -> (n, sum off, min off, max off, sum dr, sum intensity, n_face)
    let mut by: BTreeMap<u32, Vec<(f64, f64, f64)>> = BTreeMap::new();
    for c in &cloud {
        let p = t * Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64);
        let l = scene.to_local(&p);
        let x = l.x * 1e3 - edge;
        let rho = l.y.hypot(l.z) * 1e3;
        if x.abs() < 6.0 && rho > 0.5 * rf && rho < rf + 4.0 {
            by.entry(c.frame)
                .or_default()
                .push((x, rho - rf, c.intensity as f64));
        }
    }
    println!("frame   n   off_med  off_min  off_max   dr_med  dr_min dr_max  I_med  n(|dr|<1)");
    for (f, v) in &by {
        let med = |k: usize| {
            let mut a: Vec<f64> = v.iter().map(|x| [x.0, x.1, x.2][k]).collect();
            a.sort_by(f64::total_cmp);
            (a[a.len() / 2], a[0], a[a.len() - 1])
        };
        let (o, o0, o1) = med(0);
        let (d, d0, d1) = med(1);
        let (i, _, _) = med(2);
        let nb = v.iter().filter(|x| x.1.abs() < 1.0).count();
        println!(
            "{f:5} {:4} {o:+8.3} {o0:+8.3} {o1:+8.3} {d:+8.3} {d0:+7.2} {d1:+6.2} {i:6.1} {nb:5}",
            v.len()
        );
    }

    println!(
        "fine: off bin (0.1 mm) | counts by dr: <-0.6, -0.6..-0.3, -0.3..0.3, 0.3..0.6, 0.6..1, >1"
    );
    let mut h = vec![[0usize; 6]; 30];
    for v in by.values() {
        for p in v {
            let i = ((p.0 + 2.5) / 0.1).floor();
            if !(0.0..30.0).contains(&i) {
                continue;
            }
            let k = if p.1 < -0.6 {
                0
            } else if p.1 < -0.3 {
                1
            } else if p.1 < 0.3 {
                2
            } else if p.1 < 0.6 {
                3
            } else if p.1 < 1.0 {
                4
            } else {
                5
            };
            if p.1 < -3.0 || p.1 > 3.0 {
                continue;
            }
            h[i as usize][k] += 1;
        }
    }
    for (i, r) in h.iter().enumerate() {
        println!("{:+6.2} {:?}", -2.5 + (i as f64 + 0.5) * 0.1, r);
    }
    Ok(())
}
