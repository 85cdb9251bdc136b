//! Development check of the per-frame light plane: for every camera frame of a simulated log,
//! the sheet angle the servo track gives (reading at the frame stamp + the calibration's
//! offset) against the simulator's true φ, and the calibrated plane against the true sheet.
//!
//! `cargo run --example servo_check -- DIR [calib.json] [--latency-ms L] [--window-s W] [--straight-s S]
//! [--frames]` (`--frames`: every frame's reading and angle error)
//! (DIR from `uwsld simulate`; the latency and the fit's half-window default to
//! `ServoConfig::default()`'s).
use std::path::PathBuf;
use uwsld::calib::CalibrationFile;
use uwsld::log::{LogReader, MessageKind};
use uwsld::scan::{ServoConfig, ServoTrack};
use uwsld::sim::{self, Truth};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let all: Vec<String> = std::env::args().collect();
    let mut servo_cfg = ServoConfig::default();
    let mut args = Vec::new();
    let mut verbose = false;
    let mut it = all.into_iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--latency-ms" => {
                servo_cfg.latency_s = it.next().ok_or("--latency-ms L")?.parse::<f64>()? * 1e-3
            }
            "--window-s" => servo_cfg.half_window_s = it.next().ok_or("--window-s W")?.parse()?,
            "--frames" => verbose = true,
            "--straight-s" => {
                servo_cfg.straight_half_window_s = it.next().ok_or("--straight-s S")?.parse()?
            }
            _ => args.push(a),
        }
    }
    let dir = PathBuf::from(args.get(1).ok_or("usage: servo_check DIR [calib.json]")?);
    let calib_path = args
        .get(2)
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("calib.json"));
    let truth = Truth::load(&dir.join("truth.json"))?;
    // The options as given to simulate; a stationary scenario's recorded speed 0 is its own.
    let mut opts = truth.options.clone();
    opts.speed_m_s = opts.speed_m_s.filter(|v| *v > 0.0);
    let plan = sim::plan(&opts)?;
    let calib = CalibrationFile::load(&calib_path)?;
    let true_calib = CalibrationFile::load(&dir.join("truth_calib.json"))?;
    let laser = calib.laser.ok_or("no laser")?;
    let true_laser = true_calib.laser.ok_or("no true laser")?;
    let reader = LogReader::open(dir.join("log.mcap"))?;
    let track = ServoTrack::read(&reader, None, &servo_cfg)?.ok_or("no servo")?;
    let cam = reader
        .find_topic(MessageKind::Image, None)?
        .ok_or("no camera")?
        .topic
        .clone();
    let offset_ns = calib
        .extrinsics
        .as_ref()
        .map_or(0, |x| (x.time_offset_camera_imu_s * 1e9).round() as i64);
    let (mut sum_a, mut sum_n, mut sum_d, mut n) = (0.0, 0.0, 0.0, 0usize);
    let mut bias_a = 0.0;
    let (mut max_a, mut max_d) = (0.0f64, 0.0f64);
    for item in reader.messages(&[cam.as_str()]) {
        let item = item?;
        let stamp = item.stamp_ns + offset_ns;
        let t = uwsld::sim::sensors::sim_time(stamp);
        let Some(r) = track.reading_at(stamp) else {
            continue;
        };
        let phi_true = plan.servo.angle(t);
        let da = (r + true_laser.angle_offset_rad - phi_true).to_degrees();
        let p = laser.plane_at(r);
        let truth_plane = true_laser.plane_at(phi_true - true_laser.angle_offset_rad);
        let dn = (p[0] * truth_plane[0] + p[1] * truth_plane[1] + p[2] * truth_plane[2])
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        // Offset difference where the camera axis meets the sheet (the working range).
        let z = -truth_plane[3] / truth_plane[2];
        let dd = (p[2] * z + p[3]) * 1e3;
        if verbose {
            println!(
                "frame {n}: reading {:.5}° angle error {da:+.4}°",
                r.to_degrees()
            );
        }
        sum_a += da * da;
        bias_a += da;
        sum_n += dn * dn;
        sum_d += dd * dd;
        max_a = max_a.max(da.abs());
        max_d = max_d.max(dd.abs());
        n += 1;
    }
    let rms = |s: f64| (s / n.max(1) as f64).sqrt();
    println!(
        "{n} frames: sheet angle RMS {:.4}° (mean {:+.4}°, max {:.4}°) with the true offset; plane \
         normal RMS {:.4}°, plane distance on the optical axis RMS {:.3} mm (max {:.3} mm)",
        rms(sum_a),
        bias_a / n.max(1) as f64,
        max_a,
        rms(sum_n),
        rms(sum_d),
        max_d
    );
    Ok(())
}
