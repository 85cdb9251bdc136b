//! Pose fusion throughput (`cargo bench --bench fusion`): IMU samples fused per second on one
//! thread for DR, EKF and AEKF (with and without bias states), on 120 s of pipeline A's
//! simulated IMU (200 Hz) and DVL (5 Hz), and with 30 fps visual displacements chained to a
//! keyframe every 10 frames. Prints markdown.
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use std::hint::black_box;
use std::time::Instant;
use uwsld::log::Message;
use uwsld::nav::fusion::{fuse, FusionConfig, FusionInputs, Method};
use uwsld::nav::sync::{dvl_from_messages, imu_from_messages};
use uwsld::nav::VisualDisplacement;
use uwsld::sim::{plan, sensors, SimOptions};

fn main() {
    let seconds = 120.0;
    let p = plan(&SimOptions::named("pipeline-a", 1)).expect("plan");
    let (imu, _) = sensors::imu_samples(&p.cfg.imu, &p.traj, 0.0, seconds, 1);
    let (dvl, _) = sensors::dvl_samples(
        &p.cfg.dvl,
        &p.traj,
        &p.scene,
        &p.t_base_dvl,
        p.cfg.motion.speed_m_s,
        0.0,
        seconds,
        1,
    );
    let imu: Vec<Message> = imu.into_iter().map(Message::Imu).collect();
    let dvl: Vec<Message> = dvl.into_iter().map(Message::Dvl).collect();
    let (imu, _) = imu_from_messages(&imu, "/imu");
    let (dvl, _) = dvl_from_messages(&dvl, "/dvl");
    let t_bc = uwsld::sim::render::t_base_camera(&p.cfg);
    let cam = |t: f64| p.traj.pose(t) * t_bc;
    let mut visual = Vec::new();
    let mut key = 0.1;
    for i in 1..((seconds - 0.2) * 30.0) as usize {
        let t = 0.1 + i as f64 / 30.0;
        let rel = cam(key).inverse() * cam(t);
        visual.push(VisualDisplacement {
            tilt_jacobian: nalgebra::Matrix3x2::zeros(),
            from_ns: sensors::stamp_ns(key),
            to_ns: sensors::stamp_ns(t),
            translation_m: rel.translation.vector,
            rotation: rel.rotation * UnitQuaternion::identity(),
            translation_cov: Matrix3::identity() * 1e-8,
            rotation_sigma_rad: Vector3::repeat(2e-4),
            inliers: 50,
        });
        if i % 10 == 0 {
            key = t;
        }
    }
    println!("| method | bias states | visual | IMU samples/s | run (ms) |");
    println!("|---|---|---|---|---|");
    for (method, bias, with_visual) in [
        (Method::Dr, false, false),
        (Method::Ekf, false, false),
        (Method::Ekf, true, false),
        (Method::Aekf, true, false),
        (Method::Ekf, true, true),
        (Method::Aekf, true, true),
    ] {
        let inputs = FusionInputs {
            imu: &imu,
            dvl: &dvl,
            visual: if with_visual { &visual } else { &[] },
            t_imu_dvl: p.t_base_dvl,
            t_imu_camera: t_bc,
            time_offset_camera_imu_s: 0.0,
        };
        let cfg = FusionConfig {
            method,
            bias_states: bias,
            ..FusionConfig::default()
        };
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            let start = Instant::now();
            let out = fuse(black_box(&inputs), &cfg).expect("fuse");
            black_box(out.track.poses.len());
            best = best.min(start.elapsed().as_secs_f64());
        }
        println!(
            "| {} | {} | {} | {:.0} | {:.1} |",
            method.as_str(),
            if bias { "on" } else { "off" },
            if with_visual { "30 fps" } else { "none" },
            imu.len() as f64 / best,
            best * 1e3
        );
    }
}
