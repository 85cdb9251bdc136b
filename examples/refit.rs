//! Re-runs the pipe model on a reconstruction's cloud and prints every segment edge in true
//! pipe coordinates (`cargo run --release --example refit -- OUT_DIR truth.json [BAND_MM]`).
use nalgebra::Point3;
use uwsld::assess::{fit_pipe, PipeFitConfig};
use uwsld::report::read_ply;
use uwsld::sim::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let cloud = read_ply(&std::path::Path::new(&args[1]).join("cloud.ply"))?;
    let truth = Truth::load(std::path::Path::new(&args[2]))?;
    let truth_pipe = truth.pipe.as_ref().ok_or("the truth has no pipe")?;
    let mut cfg = PipeFitConfig::default();
    if let Some(b) = args.get(3) {
        cfg.surface_band_mm = b.parse()?;
    }
    let scene = truth.scene();
    let t = truth.t_sim_world();
    let pts: Vec<Point3<f64>> = cloud
        .iter()
        .map(|c| Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
        .collect();
    let m = fit_pipe(&pts, &cfg)?;
    let true_x = |mm: f64| {
        let p = m.axis.point + m.axis.direction * (mm * 1e-3);
        scene.to_local(&(t * p)).x * 1e3
    };
    let segs = &truth_pipe.segments;
    for (s, ts) in m.segments.iter().zip(segs) {
        println!(
            "{:?} L {:8.3} (err {:+.3})  start {:9.3} (err {:+.3})  end {:9.3} (err {:+.3})",
            s.kind,
            s.length_mm,
            s.length_mm - ts.length_mm,
            true_x(s.start_mm),
            true_x(s.start_mm) - ts.start_mm,
            true_x(s.end_mm),
            true_x(s.end_mm) - ts.start_mm - ts.length_mm
        );
    }
    println!("sigma {:.3} mm, warnings {:?}", m.sigma_mm, m.warnings);
    Ok(())
}
