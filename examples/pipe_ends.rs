//! Diagnostic: per camera frame, where its stripe lies on the true pipe near every segment edge
//! (`cargo run --release --example pipe_ends -- OUT_DIR truth.json [WINDOW_MM]`). For each frame
//! whose pipe-top points lie within the window of a true edge: the frame, its points on the top
//! (|across| < 10 mm), their median true axial position and their median height above the true
//! surface (the top of the section or the flange).
use std::collections::BTreeMap;
use uwsld::report::read_ply;
use uwsld::sim::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::Path::new(args.get(1).ok_or("OUT_DIR")?);
    let truth = Truth::load(std::path::Path::new(args.get(2).ok_or("truth.json")?))?;
    let window: f64 = args.get(3).map_or(Ok(4.0), |s| s.parse())?;
    let cloud = read_ply(&out.join("cloud.ply"))?;
    let pipe = truth.pipe.as_ref().ok_or("the truth has no pipe")?;
    let scene = truth.scene();
    let t = truth.t_sim_world();
    let axis_z = 0.0;
    let mut edges = vec![0.0];
    let mut acc = 0.0;
    for s in &pipe.segments {
        acc += s.length_mm;
        edges.push(acc);
    }
    let top_at = |x: f64| {
        let mut a = 0.0;
        for s in &pipe.segments {
            if x >= a && x < a + s.length_mm {
                return Some(0.5 * s.diameter_mm);
            }
            a += s.length_mm;
        }
        None
    };
    let mut frames: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
    for c in &cloud {
        let p = nalgebra::Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64);
        let l = scene.to_local(&(t * p)) * 1e3;
        let r = (l.y * l.y + (l.z - axis_z).powi(2)).sqrt();
        if l.y.abs() < 10.0 && l.z > axis_z + 15.0 {
            frames.entry(c.frame).or_default().push((l.x, r));
        }
    }
    let pts: Vec<nalgebra::Point3<f64>> = cloud
        .iter()
        .map(|c| nalgebra::Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
        .collect();
    let fr: Vec<u32> = cloud.iter().map(|c| c.frame).collect();
    let cfg = uwsld::assess::PipeFitConfig::default();
    for (label, m) in [
        ("density", uwsld::assess::fit_pipe(&pts, &cfg)?),
        (
            "profiles",
            uwsld::assess::fit_pipe_profiles(&pts, &fr, &cfg)?,
        ),
    ] {
        let true_x = |mm: f64| {
            let p = m.axis.point + m.axis.direction * (mm * 1e-3);
            scene.to_local(&(t * p)).x * 1e3
        };
        let mut errs = vec![true_x(0.0) - edges[0]];
        for (s, e) in m.segments.iter().zip(&edges[1..]) {
            errs.push(true_x(s.end_mm) - e);
        }
        println!(
            "{label}: length {:.3} ({:+.3} %), edge errors {errs:.3?}, lengths {:?}",
            m.length_mm,
            (m.length_mm / edges[edges.len() - 1] - 1.0) * 100.0,
            m.segments
                .iter()
                .map(|s| (s.length_mm * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        );
    }
    if std::env::var_os("PIPE_ENDS_FRAMES").is_none() {
        return Ok(());
    }
    for e in &edges {
        println!("edge {e:.1}");
        for (f, v) in &frames {
            let mut xs: Vec<f64> = v.iter().map(|p| p.0).collect();
            xs.sort_by(f64::total_cmp);
            let x = xs[xs.len() / 2];
            if (x - e).abs() > window {
                continue;
            }
            let mut dr: Vec<f64> = v
                .iter()
                .map(|p| p.1 - top_at(x).unwrap_or(f64::NAN))
                .collect();
            dr.sort_by(f64::total_cmp);
            println!(
                "  frame {f:4} n {:4} x {:8.3} [{:8.3} {:8.3}] dr {:+.3}",
                v.len(),
                x,
                xs[0],
                xs[xs.len() - 1],
                dr[dr.len() / 2]
            );
        }
    }
    Ok(())
}
