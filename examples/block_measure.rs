//! Measures the table-9 block in a reconstruction's cloud.ply and prints the dimensions or why
//! it could not: `cargo run --example block_measure -- OUT_DIR`.
use nalgebra::Point3;
use uwsld::assess::{measure_block, BlockConfig};
use uwsld::report::read_ply;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .ok_or("usage: block_measure OUT_DIR")?;
    let cloud = read_ply(&std::path::Path::new(&dir).join("cloud.ply"))?;
    let points: Vec<Point3<f64>> = cloud
        .iter()
        .map(|c| Point3::new(c.p[0] as f64, c.p[1] as f64, c.p[2] as f64))
        .collect();
    let frames: Vec<u32> = cloud.iter().map(|c| c.frame).collect();
    let m = measure_block(&points, &frames, &BlockConfig::default())?;
    println!(
        "heading {:.3}°, floor sigma {:.3} mm, level points {:?}",
        m.yaw_deg, m.floor_sigma_mm, m.level_points
    );
    for d in &m.dimensions {
        println!(
            "{} {:.3} ± {:.3} mm",
            d.name, d.measured_mm, d.uncertainty_mm
        );
    }
    Ok(())
}
