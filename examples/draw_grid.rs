//! Draw the board finder's labelled grids on an image (2x enlarged) for debugging:
//! `cargo run --example draw_grid -- IMAGE OUT.png [UPSCALE]`. Labelled corners are drawn as
//! white (u even) or black (u odd) squares, every ChESS candidate as a grey dot.
use calib_targets_chessboard::{
    detect_corners, ChessboardDetector, ChessboardParams, GrayImageView,
};
use chess_corners::{DetectorConfig, UpscaleConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: draw_grid IMAGE OUT.png [UPSCALE]");
        std::process::exit(2);
    }
    let img = image::open(&args[1])?.to_luma8();
    let factor: u32 = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let upscale = if factor > 1 {
        UpscaleConfig::Fixed(factor)
    } else {
        UpscaleConfig::Disabled
    };
    let cfg = DetectorConfig::chess()
        .with_threshold(15.0)
        .with_upscale(upscale);
    let view = GrayImageView {
        width: img.width() as usize,
        height: img.height() as usize,
        data: img.as_raw(),
    };
    let corners = detect_corners(&view, &cfg);
    let mut params = ChessboardParams::default();
    params.min_corner_strength = 10.0;
    let comps = ChessboardDetector::new(params)?.detect_all(&corners);
    let mut out = image::imageops::resize(
        &img,
        img.width() * 2,
        img.height() * 2,
        image::imageops::FilterType::Nearest,
    );
    let mut put = |x: f32, y: f32, r: i32, v: u8| {
        for dy in -r..=r {
            for dx in -r..=r {
                let (px, py) = ((2.0 * x) as i32 + dx, (2.0 * y) as i32 + dy);
                if px >= 0 && py >= 0 && (px as u32) < out.width() && (py as u32) < out.height() {
                    out.put_pixel(px as u32, py as u32, image::Luma([v]));
                }
            }
        }
    };
    for c in &corners {
        put(c.position.x, c.position.y, 0, 128);
    }
    for (k, comp) in comps.iter().enumerate() {
        let (umin, umax) = comp.corners.iter().fold((i32::MAX, i32::MIN), |a, c| {
            (a.0.min(c.grid.u), a.1.max(c.grid.u))
        });
        let (vmin, vmax) = comp.corners.iter().fold((i32::MAX, i32::MIN), |a, c| {
            (a.0.min(c.grid.v), a.1.max(c.grid.v))
        });
        println!(
            "component {k}: {} corners, u {umin}..={umax}, v {vmin}..={vmax}",
            comp.corners.len()
        );
        for c in &comp.corners {
            put(
                c.position.x,
                c.position.y,
                2,
                if c.grid.u % 2 == 0 { 255 } else { 0 },
            );
        }
    }
    println!("{} ChESS candidates", corners.len());
    out.save(&args[2])?;
    Ok(())
}
