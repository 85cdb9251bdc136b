//! Position error of a fused trajectory against the log's ground truth over time, as CSV on
//! stdout (t_s, level-frame error x/y/z, aligned error x/y/z, in mm), for plots and diagnosis.
//! Usage: cargo run --release --example fusion_errors -- LOG [CALIB] [--image-aid off]
use std::path::PathBuf;
use uwsld::fuse_run::{read_nav_streams, run, FuseRunConfig};
use uwsld::log::LogReader;
use uwsld::nav::metrics::compare_series;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let log = PathBuf::from(args.first().ok_or("usage: fusion_errors LOG [CALIB]")?);
    let calib = args
        .get(1)
        .filter(|a| !a.starts_with("--"))
        .map(PathBuf::from);
    let out = tempfile::tempdir()?;
    let cfg = FuseRunConfig {
        calib,
        out_dir: out.path().to_path_buf(),
        image_aid: !args.iter().any(|a| a == "off"),
        ..FuseRunConfig::default()
    };
    let fused = run(&log, &cfg)?;
    let streams = read_nav_streams(&LogReader::open(&log)?, None, None, false)?;
    let (_, series) = compare_series(&fused.track, &streams.truth)?;
    let t0 = series.first().map(|s| s.0).unwrap_or(0);
    println!("t_s,ex_mm,ey_mm,ez_mm,ax_mm,ay_mm,az_mm");
    for (s, e, a) in series.iter().step_by(50) {
        println!(
            "{:.2},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
            (s - t0) as f64 * 1e-9,
            e.x * 1e3,
            e.y * 1e3,
            e.z * 1e3,
            a.x * 1e3,
            a.y * 1e3,
            a.z * 1e3
        );
    }
    Ok(())
}
