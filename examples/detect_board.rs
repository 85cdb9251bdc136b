//! Detect a checkerboard in one image and print its corners, the finder's raw corners beside
//! them, and the time taken (`cargo run --example detect_board -- IMAGE COLSxROWS`).
use std::time::Instant;
use uwsld::calib::detect::detect_board_unrefined;
use uwsld::calib::{detect_board, BoardSpec, DetectConfig, DetectOutcome};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: detect_board IMAGE COLSxROWS");
        std::process::exit(2);
    }
    let (cols, rows) = args[2]
        .split_once(['x', 'X'])
        .ok_or("board size must look like 9x6")?;
    let spec = BoardSpec {
        cols: cols.parse()?,
        rows: rows.parse()?,
        square_m: 1.0,
    };
    let img = image::open(&args[1])?.to_luma8();
    let cfg = DetectConfig::default();
    let start = Instant::now();
    let outcome = detect_board(&img, &spec, &cfg);
    let elapsed = start.elapsed();
    match outcome {
        DetectOutcome::Found(det) => {
            let raw = detect_board_unrefined(&img, &spec, &cfg).unwrap_or_default();
            println!(
                "found {} corners (complete: {}), cell {:.2} px, {:.1} ms",
                det.corners.len(),
                det.complete,
                det.cell_px,
                elapsed.as_secs_f64() * 1e3
            );
            for r in &raw {
                if !det.corners.iter().any(|c| c.col == r.col && c.row == r.row) {
                    let params = uwsld::calib::subpix::RefineParams {
                        half_window: cfg.refine_window_fraction * det.cell_px,
                        max_iterations: cfg.refine_max_iterations,
                        epsilon_px: cfg.refine_epsilon_px,
                        max_shift_px: cfg.refine_max_shift_fraction * det.cell_px,
                        min_eigen_ratio: cfg.refine_min_eigen_ratio,
                        gradient_sigma: cfg.refine_gradient_sigma,
                    };
                    let why = uwsld::calib::subpix::refine_corner(
                        &img,
                        r.px,
                        &params,
                        &mut Default::default(),
                    );
                    println!("not refined: {} {} at {:?}: {why:?}", r.col, r.row, r.px);
                }
            }
            for c in &det.corners {
                let r = raw.iter().find(|r| r.col == c.col && r.row == c.row);
                match r {
                    Some(r) => println!(
                        "{:2} {:2}  {:9.3} {:9.3}   raw {:9.3} {:9.3}",
                        c.col, c.row, c.px[0], c.px[1], r.px[0], r.px[1]
                    ),
                    None => println!("{:2} {:2}  {:9.3} {:9.3}", c.col, c.row, c.px[0], c.px[1]),
                }
            }
        }
        DetectOutcome::NotFound { seen_grid } => println!(
            "no {}x{} board (seen grid: {:?}), {:.1} ms",
            spec.cols,
            spec.rows,
            seen_grid,
            elapsed.as_secs_f64() * 1e3
        ),
    }
    Ok(())
}
