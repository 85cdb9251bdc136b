//! Runs `--target auto`'s two candidate measurements (the pipe fit and the block test) on a
//! reconstruction's cloud and prints what each says, to see why auto picks one
//! (`cargo run --release --example target_check -- OUT_DIR...`).
use nalgebra::Point3;
use uwsld::assess::{fit_pipe_profiles, measure_block, BlockConfig, PipeFitConfig};
use uwsld::report::read_ply;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for dir in std::env::args().skip(1) {
        let cloud = read_ply(&std::path::Path::new(&dir).join("cloud.ply"))?;
        let world: Vec<Point3<f64>> = cloud
            .iter()
            .map(|c| Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
            .collect();
        let frames: Vec<u32> = cloud.iter().map(|c| c.frame).collect();
        println!("{dir}: {} points", world.len());
        match fit_pipe_profiles(&world, &frames, &PipeFitConfig::default()) {
            Ok(m) => println!(
                "  pipe: diameter {:.2} mm, length {:.1} mm, rmse {:.3} mm, sigma {:.3} mm, inliers {} of {} pipe pts of {}, segments {}",
                m.diameter_mm,
                m.length_mm,
                m.rmse_mm,
                m.sigma_mm,
                m.inliers,
                m.pipe_points,
                world.len(),
                m.segments.len()
            ),
            Err(e) => println!("  pipe: {e}"),
        }
        if let Ok(m) = fit_pipe_profiles(&world, &frames, &PipeFitConfig::default()) {
            match uwsld::assess::fit_centreline(
                &world,
                Some(&frames),
                &m,
                &uwsld::assess::CentrelineConfig::default(),
            ) {
                Ok(Some(c)) => println!(
                    "  centreline: diameter {:.2} mm, length {:.2} mm, deviation {:.2} mm, sigma {:.3} mm, slices {}, min bend radius {:.3} m, start {:.5?} end {:.5?}",
                    c.diameter_mm, c.length_mm, c.max_deviation_from_chord_mm, c.sigma_mm, c.slices, c.min_bend_radius_m, c.start.coords.as_slice(), c.end.coords.as_slice()
                ),
                Ok(None) => println!("  centreline: straight"),
                Err(e) => println!("  centreline: {e}"),
            }
            if let Some(t) = &m.seabed.terraces {
                let lv: Vec<String> = t
                    .levels_m
                    .iter()
                    .step_by(4)
                    .map(|l| format!("{:.0}", l * 1e3))
                    .collect();
                println!(
                    "  terraces along ({:.3}, {:.3}) from {:.3} m every {:.0} mm (every 4th, mm): {}",
                    t.direction[0],
                    t.direction[1],
                    t.start_m,
                    t.slice_m * 4e3,
                    lv.join(" ")
                );
            }
            // Candidates off the cylinder, by axial position: where the seabed let sand through.
            let a = &m.axis;
            let d = a.direction;
            let p0 = a.point.coords;
            let r = 0.5 * m.diameter_mm * 1e-3;
            let mut bins = std::collections::BTreeMap::<i64, (usize, usize)>::new();
            for p in &world {
                let v = p.coords - p0;
                let s = v.dot(&d);
                let radial = (v - d * s).norm();
                let above = p.z - m.seabed.height_at(p.x, p.y) > m.clearance_mm * 1e-3;
                if above {
                    let e = bins.entry((s * 1e3 / 25.0).floor() as i64).or_default();
                    if (radial - r).abs() < 3e-3 {
                        e.0 += 1;
                    } else {
                        e.1 += 1;
                    }
                }
            }
            let line: Vec<String> = bins
                .iter()
                .map(|(k, (on, off))| format!("{}:{on}/{off}", k * 25))
                .collect();
            println!(
                "  candidates on/off the cylinder per 25 mm: {}",
                line.join(" ")
            );
        }
        match measure_block(&world, &frames, &BlockConfig::default()) {
            Ok(b) => println!("  block: {} dimensions", b.dimensions.len()),
            Err(e) => println!("  block: {e}"),
        }
    }
    Ok(())
}
