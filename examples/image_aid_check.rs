//! Image-aid measurements of a simulated log against the true camera motion: per measurement
//! the error of the translation along track / across / in depth, and the chained keyframe
//! distance against the truth. Usage:
//! cargo run --release --example image_aid_check -- SIM_DIR [CALIB]
use std::path::PathBuf;
use uwsld::calib::CalibrationFile;
use uwsld::fuse_run::{read_nav_streams, Mounting};
use uwsld::log::LogReader;
use uwsld::nav::fusion::{fuse, FusionConfig, FusionInputs};
use uwsld::sim::Truth;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(
        args.first()
            .ok_or("usage: image_aid_check SIM_DIR [CALIB]")?,
    );
    let calib_path = args
        .get(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.join("calib.json"));
    let truth = Truth::load(&dir.join("truth.json"))?;
    let calib = CalibrationFile::load(&calib_path)?;
    let ext = calib.extrinsics.clone().ok_or("no extrinsics")?;
    let m = Mounting {
        t_imu_camera: ext.imu_camera().ok_or("T_imu_camera")?,
        t_imu_dvl: ext.imu_camera().ok_or("T_imu_camera")? * ext.camera_dvl().ok_or("dvl")?,
        offset_s: ext.time_offset_camera_imu_s,
    };
    let reader = LogReader::open(dir.join("log.mcap"))?;
    let streams = read_nav_streams(&reader, None, None, false)?;
    let inputs = FusionInputs {
        imu: &streams.imu,
        dvl: &streams.dvl,
        visual: &[],
        t_imu_dvl: m.t_imu_dvl,
        t_imu_camera: m.t_imu_camera,
        time_offset_camera_imu_s: m.offset_s,
    };
    let coarse = fuse(&inputs, &FusionConfig::default())?;
    let aid =
        uwsld::pipeline::measure_image_aid(&reader, &calib_path, &calib, &coarse.track, m, None)?;
    let true_ext = truth
        .calibration
        .extrinsics
        .clone()
        .ok_or("truth extrinsics")?;
    let t_bc = true_ext.imu_camera().ok_or("truth T_imu_camera")?;
    let offset_ns = (true_ext.time_offset_camera_imu_s * 1e9).round() as i64;
    let cam = |stamp: i64| truth.base_pose_at(stamp + offset_ns) * t_bc;
    println!(
        "from_s,to_s,ex_mm,ey_mm,ez_mm,cx_mm,cy_mm,cz_mm,sx_mm,sy_mm,sz_mm,true_len_mm,yaw_err_mrad"
    );
    let t0 = aid.measurements.first().map(|v| v.from_ns).unwrap_or(0);
    let (mut chain, mut chain_true, mut last_to) = (0.0, 0.0, i64::MIN);
    for v in &aid.measurements {
        let truth_rel = cam(v.from_ns).inverse() * cam(v.to_ns);
        let e = v.translation_m - truth_rel.translation.vector;
        let s = v.translation_cov.diagonal().map(f64::sqrt);
        let delta = (v.rotation.inverse() * truth_rel.rotation).scaled_axis();
        let yaw = delta.z;
        // The translation as the fusion reads it: corrected to the true pitch and roll.
        let corrected = v.translation_m + v.tilt_jacobian * delta.fixed_rows::<2>(0);
        let ec = corrected - truth_rel.translation.vector;
        println!(
            "{:.2},{:.2},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3}",
            (v.from_ns - t0) as f64 * 1e-9,
            (v.to_ns - t0) as f64 * 1e-9,
            e.x * 1e3,
            e.y * 1e3,
            e.z * 1e3,
            ec.x * 1e3,
            ec.y * 1e3,
            ec.z * 1e3,
            s.x * 1e3,
            s.y * 1e3,
            s.z * 1e3,
            truth_rel.translation.vector.norm() * 1e3,
            yaw * 1e3
        );
        let is_link = aid.measurements.iter().any(|w| w.from_ns == v.to_ns);
        if is_link && (last_to == i64::MIN || v.from_ns == last_to) {
            chain += corrected.x;
            chain_true += truth_rel.translation.vector.x;
            last_to = v.to_ns;
        }
    }
    eprintln!(
        "{} measurements, failures {:?}; keyframe chain along camera x {:.3} mm vs true {:.3} mm ({:+.4} %)",
        aid.measurements.len(),
        aid.failures,
        chain * 1e3,
        chain_true * 1e3,
        100.0 * (chain - chain_true) / chain_true
    );
    Ok(())
}
