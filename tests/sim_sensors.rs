//! Sensor noise statistics match the configured (design-table) densities.
use uwsld::sim::config::ScenarioConfig;
use uwsld::sim::motion::Trajectory;
use uwsld::sim::sensors::{dvl_samples, imu_samples, servo_samples};
use uwsld::sim::{scene_spec, t_base_dvl, Scene};

fn still(speed: f64) -> Trajectory {
    Trajectory {
        start: [0.0, 0.0, 0.4],
        velocity: [speed, 0.0, 0.0],
        heading_rad: 0.0,
        sway_amp_rad: [0.0; 3],
        sway_period_s: [1.0; 3],
        sway_phase_rad: [0.0; 3],
        wobble_amp_m: [0.0; 3],
        wobble_period_s: [1.0; 3],
        wobble_phase_rad: [0.0; 3],
        speed_profile: None,
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
    (m, s)
}

/// White-noise σ from first differences (a slowly wandering bias cancels out).
fn diff_std(v: &[f64]) -> f64 {
    let d: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    mean_std(&d).1 / 2f64.sqrt()
}

#[test]
fn imu_white_noise_gravity_and_turn_on_bias() {
    let cfg = ScenarioConfig::pipeline_a().imu;
    let (msgs, truth) = imu_samples(&cfg, &still(0.0), 0.0, 100.0, 3);
    assert_eq!(msgs.len(), 20_001);
    let dt: f64 = 1.0 / cfg.rate_hz;
    for axis in 0..3 {
        let g: Vec<f64> = msgs.iter().map(|m| m.angular_velocity[axis]).collect();
        let a: Vec<f64> = msgs.iter().map(|m| m.linear_acceleration[axis]).collect();
        let sg = diff_std(&g);
        let sa = diff_std(&a);
        let eg = cfg.gyro_noise_density / dt.sqrt();
        let ea = cfg.accel_noise_density / dt.sqrt();
        assert!((sg / eg - 1.0).abs() < 0.03, "gyro σ {sg} vs {eg}");
        assert!((sa / ea - 1.0).abs() < 0.03, "accel σ {sa} vs {ea}");
        // The mean is the bias (initial plus its walk), and gravity on z at rest, level.
        let (ma, _) = mean_std(&a);
        let expect = if axis == 2 { cfg.gravity_m_s2 } else { 0.0 };
        let b0 = truth.accel_bias_initial_m_s2[axis];
        let b1 = truth.accel_bias_final_m_s2[axis];
        assert!(
            (ma - expect - 0.5 * (b0 + b1)).abs() < 0.02,
            "accel mean {ma}"
        );
    }
    // Bias random walk: the bias wanders by σ_rw·√T over T seconds (checked over many seeds).
    let runs = 200;
    let t = 10.0;
    let mut walks = Vec::new();
    let mut turn_on = Vec::new();
    for seed in 0..runs {
        let (_, tr) = imu_samples(&cfg, &still(0.0), 0.0, t, 1000 + seed);
        walks.push(tr.gyro_bias_final_rad_s[0] - tr.gyro_bias_initial_rad_s[0]);
        turn_on.push(tr.gyro_bias_initial_rad_s[1]);
    }
    let (_, sw) = mean_std(&walks);
    let ew = cfg.gyro_random_walk * t.sqrt();
    assert!((sw / ew - 1.0).abs() < 0.2, "gyro random walk {sw} vs {ew}");
    let (_, sb) = mean_std(&turn_on);
    let eb = cfg.gyro_turn_on_bias_deg_s.to_radians();
    assert!((sb / eb - 1.0).abs() < 0.2, "turn-on bias {sb} vs {eb}");
}

#[test]
fn dvl_noise_bias_and_dropouts() {
    let sc = ScenarioConfig::pipeline_a();
    let cfg = sc.dvl.clone();
    let scene = Scene::new(&scene_spec(&sc, 1));
    let mount = t_base_dvl(&sc);
    for speed in [0.0, 0.2] {
        let (msgs, truth) = dvl_samples(&cfg, &still(speed), &scene, &mount, speed, 0.0, 4000.0, 5);
        assert_eq!(truth.pings, msgs.len());
        let valid: Vec<_> = msgs
            .iter()
            .filter(|m| m.velocity_covariance[0] >= 0.0)
            .collect();
        let drop_rate = 1.0 - valid.len() as f64 / msgs.len() as f64;
        assert!(
            (drop_rate - cfg.dropout_prob).abs() < 0.006,
            "dropouts {drop_rate}"
        );
        assert!(msgs
            .iter()
            .filter(|m| m.velocity_covariance[0] < 0.0)
            .all(|m| m.velocity[0].is_nan()));
        // True DVL-frame velocity for a level, non-rotating base: R_base_dvl^T v.
        let v_true = mount.rotation.inverse() * nalgebra::Vector3::new(speed, 0.0, 0.0);
        let sigma = cfg.noise_const_m_s + cfg.noise_prop * speed;
        for axis in 0..3 {
            let e: Vec<f64> = valid
                .iter()
                .map(|m| m.velocity[axis] - v_true[axis])
                .collect();
            let (m, s) = mean_std(&e);
            assert!(
                (s / sigma - 1.0).abs() < 0.05,
                "speed {speed} axis {axis}: σ {s} vs {sigma}"
            );
            assert!((m - truth.bias_m_s[axis]).abs() < 4.0 * sigma / (e.len() as f64).sqrt());
            assert!(truth.bias_m_s[axis].abs() <= cfg.bias_prop_max * speed + 1e-15);
        }
        // Altitude noise: the beams see the seabed ~0.4 m below, σ 3 mm per beam.
        let alt: Vec<f64> = valid.iter().map(|m| m.altitude).collect();
        let (ma, _) = mean_std(&alt);
        assert!(ma > 0.3 && ma < 0.5, "altitude {ma}");
    }
}

#[test]
fn servo_is_quantised_noisy_and_late() {
    let cfg = ScenarioConfig::pipeline_a().servo;
    let step = std::f64::consts::TAU / 4096.0;
    let msgs = servo_samples(&cfg, |_| 0.0, 0.0, 400.0, 9);
    assert_eq!(msgs.len(), 20_001);
    let pos: Vec<f64> = msgs.iter().map(|m| m.position[0]).collect();
    assert!(pos
        .iter()
        .all(|p| ((p / step) - (p / step).round()).abs() < 1e-9));
    // σ of quantised N(0, 0.05°) with a 0.088° step.
    let (m, s) = mean_std(&pos);
    assert!(m.abs() < 2e-4);
    let expect = (cfg.noise_deg.to_radians().powi(2) + step * step / 12.0).sqrt();
    assert!((s / expect - 1.0).abs() < 0.1, "{s} vs {expect}");
    // Latency: a ramp reads what it was 8 ms earlier.
    let rate = 0.1; // rad/s
    let ramp = servo_samples(&cfg, |t| rate * t, 10.0, 110.0, 1);
    let lags: Vec<f64> = ramp
        .iter()
        .map(|m| uwsld::sim::sensors::sim_time(m.header.stamp_ns) - m.position[0] / rate)
        .collect();
    let (lag, _) = mean_std(&lags);
    assert!((lag - cfg.latency_s).abs() < 0.5e-3, "lag {lag}");
}

#[test]
fn body_rate_and_specific_force_follow_the_sway() {
    let mut tr = still(0.0);
    tr.sway_amp_rad = [0.0, 0.0, 0.01];
    tr.sway_period_s = [1.0, 1.0, 5.0];
    tr.sway_phase_rad = [0.0, 0.0, 0.3];
    let w = std::f64::consts::TAU / 5.0;
    for t in [0.0, 1.3, 2.7] {
        let rate = tr.angular_velocity_body(t);
        let expect = 0.01 * w * (w * t + 0.3).cos();
        assert!(
            (rate.z - expect).abs() < 1e-9 && rate.xy().norm() < 1e-9,
            "{rate:?} vs {expect}"
        );
    }
    // Level with a constant pitch: gravity appears on body x and z as a tilted accelerometer sees it.
    let mut tilt = still(0.0);
    tilt.sway_amp_rad = [0.0, 0.1, 0.0];
    tilt.sway_period_s = [1.0, 1e9, 1.0];
    tilt.sway_phase_rad = [0.0, std::f64::consts::FRAC_PI_2, 0.0];
    let mut cfg = ScenarioConfig::pipeline_a().imu;
    cfg.accel_noise_density = 0.0;
    cfg.accel_random_walk = 0.0;
    cfg.accel_turn_on_bias_m_s2 = 0.0;
    let (msgs, _) = imu_samples(&cfg, &tilt, 0.0, 0.01, 1);
    let f = msgs[0].linear_acceleration;
    let p = 0.1f64;
    assert!((f[0] + cfg.gravity_m_s2 * p.sin()).abs() < 1e-9, "{f:?}");
    assert!((f[2] - cfg.gravity_m_s2 * p.cos()).abs() < 1e-9, "{f:?}");
}
