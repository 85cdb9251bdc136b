//! Compare an estimated calibration with the simulator's truth:
//! `cargo run --release --example calib_error -- calib.json truth_calib.json`
use std::path::Path;
use uwsld::calib::CalibrationFile;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        return Err("usage: calib_error ESTIMATED.json TRUTH.json".into());
    }
    let est = CalibrationFile::load(Path::new(&args[1]))?;
    let truth = CalibrationFile::load(Path::new(&args[2]))?;
    let e = uwsld::eval::calib::compare(&est, &truth);
    println!("{}", serde_json::to_string_pretty(&e)?);
    Ok(())
}
