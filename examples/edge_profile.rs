//! Reconstructed points near each flange edge in true pipe-axis coordinates: axial offset from
//! the true edge (positive = outside the flange, over the section) against radius
//! (`cargo run --release --example edge_profile -- OUT_DIR truth.json`).
use nalgebra::Point3;
use uwsld::report::read_ply;
use uwsld::sim::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: edge_profile OUT_DIR truth.json");
        std::process::exit(2);
    }
    let cloud = read_ply(&std::path::Path::new(&args[1]).join("cloud.ply"))?;
    let truth = Truth::load(std::path::Path::new(&args[2]))?;
    let truth_pipe = truth.pipe.as_ref().ok_or("the truth has no pipe")?;
    let scene = truth.scene();
    let t = truth.t_sim_world();
    let pts: Vec<(f64, f64, f64, u32)> = cloud
        .iter()
        .map(|c| {
            let p = t * Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64);
            let l = scene.to_local(&p);
            (
                l.x * 1e3,
                l.y.hypot(l.z) * 1e3,
                uwsld::sim::scene::Scene::clock_angle(l.y, l.z).to_degrees(),
                c.frame,
            )
        })
        .collect();
    let segs = &truth_pipe.segments;
    let rs = 0.5 * truth_pipe.diameter_mm;
    let rf = 0.5 * truth_pipe.flange_diameter_mm;
    let bin = 0.25;
    for s in segs.iter().filter(|s| s.kind == "flange") {
        for (edge, dir) in [(s.start_mm, -1.0), (s.start_mm + s.length_mm, 1.0)] {
            println!("\nflange edge at {edge:.3} mm (outside = {dir:+})");
            println!("  off_mm   top(|r-rf|<1)  face(rs+1..rf-1)  section(|r-rs|<1)  frames(top)");
            let nb = 32;
            let mut rows = vec![(0usize, 0usize, 0usize, Vec::<u32>::new()); nb];
            for p in &pts {
                if p.2.abs() > 110.0 {
                    continue;
                }
                let off = (p.0 - edge) * dir;
                let i = ((off + 4.0) / bin).floor();
                if i < 0.0 || i >= nb as f64 {
                    continue;
                }
                let r = &mut rows[i as usize];
                if (p.1 - rf).abs() < 1.0 {
                    r.0 += 1;
                    if !r.3.contains(&p.3) {
                        r.3.push(p.3);
                    }
                } else if p.1 > rs + 1.0 && p.1 < rf - 1.0 {
                    r.1 += 1;
                } else if (p.1 - rs).abs() < 1.0 {
                    r.2 += 1;
                }
            }
            for (i, r) in rows.iter().enumerate() {
                let mut fr = r.3.clone();
                fr.sort();
                let fr: Vec<String> = fr.iter().take(8).map(|f| f.to_string()).collect();
                println!(
                    "  {:+6.2} {:>10} {:>14} {:>16}   {}",
                    -4.0 + (i as f64 + 0.5) * bin,
                    r.0,
                    r.1,
                    r.2,
                    fr.join(",")
                );
            }
        }
    }
    Ok(())
}
