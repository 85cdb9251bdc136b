//! The simulator's pose-fusion scenarios: variable speed (paper 7.1), raised attitude sway,
//! DVL outages and the Twist DVL message, checked against their own analytic definitions and
//! an independent strapdown integration of the IMU.
use nalgebra::{Rotation3, Vector3};
use std::path::Path;
use uwsld::log::{LogReader, Message, MessageKind};
use uwsld::sim::config::{DvlMessageType, DvlOutageMode};
use uwsld::sim::motion::Trajectory;
use uwsld::sim::sensors::{dvl_samples, imu_samples, sim_time, stamp_ns};
use uwsld::sim::{plan, Plan, SimOptions, Truth};

fn plan_of(scenario: &str, seed: u64) -> Plan {
    plan(&SimOptions::named(scenario, seed)).expect("plan")
}

/// Fourth-order central difference.
fn derivative(f: impl Fn(f64) -> f64, t: f64, h: f64) -> f64 {
    (f(t - 2.0 * h) - 8.0 * f(t - h) + 8.0 * f(t + h) - f(t + 2.0 * h)) / (12.0 * h)
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
    (m, s)
}

#[test]
fn variable_speed_is_analytic_bounded_and_fluctuating() {
    for seed in 1..=5 {
        let p = plan_of("pipeline-a-variable", seed);
        let traj = &p.traj;
        let v0 = p.cfg.motion.speed_m_s;
        assert!(traj.speed_profile.is_some());
        let n = 4000;
        let (mut worst_v, mut worst_a, mut max_a) = (0.0f64, 0.0f64, 0.0f64);
        let mut speeds = Vec::with_capacity(n + 1);
        let mut min_factor = f64::MAX;
        let fl = &p.cfg.motion.speed_fluctuation;
        let joins = [fl.hold_s, fl.hold_s + fl.fade_s];
        let h = 1e-3;
        for k in 0..=n {
            let t = p.t_end * k as f64 / n as f64;
            let v = traj.velocity(t);
            let a = traj.acceleration(t);
            // The fade's third derivative jumps at its ends (acceleration is only C¹ there),
            // which a stencil straddling a join would report as an error of order h²;
            // continuity across the joins is checked below.
            if joins.iter().any(|j| (t - j).abs() <= 2.5 * h) {
                continue;
            }
            for axis in 0..3 {
                let dv = derivative(|s| traj.position(s)[axis], t, h);
                let da = derivative(|s| traj.velocity(s)[axis], t, h);
                worst_v = worst_v.max((dv - v[axis]).abs());
                worst_a = worst_a.max((da - a[axis]).abs());
            }
            max_a = max_a.max(a.norm());
            speeds.push(v.norm());
            min_factor = min_factor.min(traj.speed_factor(t));
        }
        // Relative to the start speed and to the largest acceleration of the run.
        assert!(
            worst_v / v0 < 1e-9,
            "seed {seed}: velocity vs d/dt position {worst_v:e}"
        );
        assert!(
            worst_a / max_a < 1e-9,
            "seed {seed}: acceleration vs d/dt velocity {worst_a:e} (max {max_a:e})"
        );
        for j in joins {
            // A smooth change over ±0.1 ns is below 1e-10 of either scale; a missing fade
            // term would jump by a sizeable fraction of them.
            let e = 1e-10;
            let dv = (traj.velocity(j + e) - traj.velocity(j - e)).norm();
            let da = (traj.acceleration(j + e) - traj.acceleration(j - e)).norm();
            assert!(
                dv < 1e-9 * v0,
                "seed {seed}: velocity jumps {dv:e} at {j} s"
            );
            assert!(
                da < 1e-6 * max_a,
                "seed {seed}: acceleration jumps {da:e} at {j} s"
            );
        }
        // Held at the start speed, then fluctuating, never slower than 0.3 v0.
        assert_eq!(traj.speed_factor(0.0), 1.0);
        assert_eq!(
            traj.speed_factor(p.cfg.motion.speed_fluctuation.hold_s),
            1.0
        );
        let (mean, sd) = mean_std(&speeds);
        let min = speeds.iter().cloned().fold(f64::MAX, f64::min);
        let max = speeds.iter().cloned().fold(0.0, f64::max);
        assert!(min >= 0.3 * v0, "seed {seed}: speed down to {min}");
        assert!(
            min_factor >= 0.3,
            "seed {seed}: speed factor down to {min_factor}"
        );
        assert!(sd > 0.1 * v0, "seed {seed}: speed σ {sd} only");
        eprintln!(
            "seed {seed}: speed mean {:.3} σ {:.3} min {:.3} max {:.3} (× v0), {:.1} s; \
             |v − dx/dt| {:.1e} v0, |a − dv/dt| {:.1e} max|a|",
            mean / v0,
            sd / v0,
            min / v0,
            max / v0,
            p.t_end,
            worst_v / v0,
            worst_a / max_a
        );
    }
}

/// The plan's duration solves x(t) = x_end: the variable run covers the same track as the
/// uniform one on the same scene, to within one frame's travel.
#[test]
fn variable_speed_run_covers_the_uniform_track() {
    for seed in [1, 4] {
        let mut uniform =
            uwsld::sim::scenario_config(&SimOptions::named("pipeline-a-variable", seed))
                .expect("scenario");
        uniform.motion.speed_fluctuation.enabled = false;
        let uni = uwsld::sim::plan_for(uniform, seed).expect("plan");
        let var = plan_of("pipeline-a-variable", seed);
        let v0 = uni.cfg.motion.speed_m_s;
        let fps = uni.cfg.camera.fps;
        // The uniform track D satisfies v0 (frames − 2)/fps < D ≤ v0 (frames − 1)/fps.
        let d_lo = v0 * (uni.frames as f64 - 2.0) / fps;
        let d_hi = v0 * (uni.frames as f64 - 1.0) / fps;
        let last = var.t_first + (var.frames as f64 - 1.0) / fps;
        let along = |t: f64| v0 * (var.traj.progress(t) - var.traj.progress(var.t_first));
        assert!(along(last) > d_lo, "seed {seed}: {} < {d_lo}", along(last));
        assert!(
            along(last - 1.0 / fps) <= d_hi,
            "seed {seed}: {} > {d_hi}",
            along(last - 1.0 / fps)
        );
        // Both start the stripe at the same place.
        let dx = (var.traj.position(var.t_first) - uni.traj.position(uni.t_first)).norm();
        assert!(dx < 1e-12, "seed {seed}: first-frame base {dx}");
        eprintln!(
            "seed {seed}: uniform {} frames, variable {} frames",
            uni.frames, var.frames
        );
    }
}

/// Noise-free IMU samples integrated by a strapdown mechanisation written here (midpoint
/// attitude, trapezoidal velocity, quadratic position) follow the true trajectory: the specific
/// force is the exact acceleration plus gravity in the body frame, and the gyro the body rate.
#[test]
fn noise_free_imu_strapdown_reproduces_the_variable_motion() {
    let p = plan_of("pipeline-a-variable", 3);
    let traj: &Trajectory = &p.traj;
    let mut cfg = p.cfg.imu.clone();
    cfg.gyro_noise_density = 0.0;
    cfg.gyro_random_walk = 0.0;
    cfg.accel_noise_density = 0.0;
    cfg.accel_random_walk = 0.0;
    cfg.gyro_turn_on_bias_deg_s = 0.0;
    cfg.accel_turn_on_bias_m_s2 = 0.0;
    // From the end of the hold through the fade into full fluctuation.
    let (t0, t1) = (4.0, 24.0);
    let (msgs, _) = imu_samples(&cfg, traj, t0, t1, 3);
    assert_eq!(msgs.len(), 4001);
    let g = Vector3::new(0.0, 0.0, -cfg.gravity_m_s2);
    let t_of = |k: usize| sim_time(msgs[k].header.stamp_ns);
    assert!((t_of(0) - t0).abs() < 1e-9);
    let mut r: Rotation3<f64> = traj.rotation(t0);
    let mut v = traj.velocity(t0);
    let mut x = traj.position(t0).coords;
    let mut worst = 0.0f64;
    let mut worst_att = 0.0f64;
    for k in 0..msgs.len() - 1 {
        let dt = t_of(k + 1) - t_of(k);
        let w0 = Vector3::from(msgs[k].angular_velocity);
        let w1 = Vector3::from(msgs[k + 1].angular_velocity);
        let a0 = r * Vector3::from(msgs[k].linear_acceleration) + g;
        let r1 = r * Rotation3::new(0.5 * (w0 + w1) * dt);
        let a1 = r1 * Vector3::from(msgs[k + 1].linear_acceleration) + g;
        x += v * dt + (2.0 * a0 + a1) * (dt * dt / 6.0);
        v += 0.5 * (a0 + a1) * dt;
        r = r1;
        let t = t_of(k + 1);
        worst = worst.max((x - traj.position(t).coords).norm());
        let e = r.transpose() * traj.rotation(t);
        worst_att = worst_att.max(e.angle());
    }
    // The speed did fluctuate inside the window, and the attitude swayed.
    let f: Vec<f64> = (0..200)
        .map(|i| traj.speed_factor(t0 + (t1 - t0) * i as f64 / 199.0))
        .collect();
    let spread = f.iter().cloned().fold(f64::MIN, f64::max) - f.iter().cloned().fold(1.0, f64::min);
    assert!(spread > 0.1, "speed factor spread {spread}");
    let sway = (traj.rotation(t0).transpose() * traj.rotation(t1)).angle();
    eprintln!(
        "strapdown over {} s: max position error {worst:.2e} m, attitude {worst_att:.2e} rad \
         (speed factor spread {spread:.2}, attitude change {sway:.2e} rad)",
        t1 - t0
    );
    assert!(sway > 1e-4, "attitude hardly moved: {sway}");
    assert!(worst < 1e-4, "strapdown position error {worst} m");
}

#[test]
fn outage_windows_hold_no_valid_ping_and_are_recorded() {
    for seed in 1..=10 {
        let p = plan_of("dvl-outage", seed);
        for mode in [DvlOutageMode::Invalid, DvlOutageMode::Absent] {
            let mut cfg = p.cfg.dvl.clone();
            cfg.outage_mode = mode;
            let v0 = p.cfg.motion.speed_m_s;
            let (msgs, truth) = dvl_samples(
                &cfg,
                &p.traj,
                &p.scene,
                &p.t_base_dvl,
                v0,
                0.0,
                p.t_end,
                seed,
            );
            assert_eq!(truth.outages.len(), 1);
            let w = &truth.outages[0];
            let len = w.end_s - w.start_s;
            assert!((20.0..=40.0).contains(&len), "seed {seed}: outage {len} s");
            assert!(w.start_s >= 0.1 * p.t_end && w.end_s <= 0.9 * p.t_end);
            assert_eq!(w.start_stamp_ns, stamp_ns(w.start_s));
            assert_eq!(w.end_stamp_ns, stamp_ns(w.end_s));
            let inside = |s: i64| (w.start_stamp_ns..=w.end_stamp_ns).contains(&s);
            let invalid = |m: &uwsld::log::DvlMsg| {
                m.velocity.iter().any(|v| v.is_nan()) && m.velocity_covariance[0] < 0.0
            };
            let (mut in_sent, mut out_invalid, mut out_valid) = (0, 0, 0);
            for m in &msgs {
                if inside(m.header.stamp_ns) {
                    in_sent += 1;
                    assert!(invalid(m), "seed {seed}: valid ping inside the outage");
                } else if invalid(m) {
                    out_invalid += 1;
                } else {
                    out_valid += 1;
                }
            }
            // Outside the window the only invalid pings are the recorded dropouts.
            assert_eq!(out_invalid, truth.dropouts, "seed {seed}");
            assert_eq!(truth.pings, msgs.len());
            let expected_inside =
                ((w.end_s * cfg.rate_hz).floor() - (w.start_s * cfg.rate_hz).ceil()) as usize + 1;
            assert_eq!(w.pings, expected_inside, "seed {seed}");
            match mode {
                DvlOutageMode::Invalid => {
                    assert_eq!(w.mode, "invalid");
                    assert_eq!(in_sent, w.pings);
                }
                DvlOutageMode::Absent => {
                    assert_eq!(w.mode, "absent");
                    assert_eq!(in_sent, 0);
                }
            }
            assert!(out_valid as f64 > 0.9 * (msgs.len() - in_sent) as f64);
        }
    }
}

/// The scenarios that existed before outages and variable speed have neither.
#[test]
fn older_scenarios_keep_constant_speed_and_a_steady_dvl() {
    for name in ["pipeline-a", "demo", "tiny"] {
        let p = plan_of(name, 2);
        assert!(p.traj.speed_profile.is_none(), "{name}");
        assert_eq!(p.cfg.dvl.outages, 0, "{name}");
        assert_eq!(p.cfg.dvl.message, DvlMessageType::MarineAcoustic, "{name}");
    }
    let var = uwsld::sim::config::ScenarioConfig::pipeline_a_variable();
    assert!(var.motion.sway_deg.iter().all(|&a| (a - 0.1).abs() < 1e-12));
}

fn write_log(p: &Plan, path: &Path) -> Truth {
    uwsld::sim::write_log(p, path, &mut |_, _| {}).unwrap()
}

fn tiny_outage(seed: u64) -> SimOptions {
    SimOptions {
        width: Some(32),
        height: Some(24),
        ..SimOptions::named("dvl-outage", seed)
    }
}

#[test]
fn twist_dvl_round_trips_through_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = plan(&tiny_outage(5)).unwrap();
    let (reference, _) = dvl_samples(
        &p.cfg.dvl,
        &p.traj,
        &p.scene,
        &p.t_base_dvl,
        p.cfg.motion.speed_m_s,
        0.0,
        p.t_end,
        p.seed,
    );
    p.cfg.dvl.message = DvlMessageType::Twist;
    let path = dir.path().join("log.mcap");
    let truth = write_log(&p, &path);
    let w = &truth.sensors.dvl.outages[0];

    let log = LogReader::open(&path).unwrap();
    let topic = log
        .topics()
        .iter()
        .find(|t| t.topic == "/dvl/data")
        .unwrap();
    assert_eq!(topic.kind, Some(MessageKind::TwistWithCovarianceStamped));
    assert_eq!(
        topic.type_name,
        "geometry_msgs/msg/TwistWithCovarianceStamped"
    );
    let twists: Vec<_> = log
        .messages(&["/dvl/data"])
        .map(|m| match m.unwrap().msg {
            Message::TwistCov(t) => t,
            other => panic!("not a twist: {:?}", other.kind()),
        })
        .collect();
    assert_eq!(twists.len(), reference.len());
    let (mut invalid_inside, mut invalid_outside) = (0, 0);
    for (t, d) in twists.iter().zip(&reference) {
        assert_eq!(t.header.stamp_ns, d.header.stamp_ns);
        assert_eq!(t.header.frame_id, "dvl_link");
        let inside = (w.start_stamp_ns..=w.end_stamp_ns).contains(&t.header.stamp_ns);
        let invalid = t.linear.iter().all(|v| v.is_nan()) && t.covariance[0] == -1.0;
        if d.velocity[0].is_nan() {
            assert!(invalid, "an invalid ping reads as valid");
            if inside {
                invalid_inside += 1;
            } else {
                invalid_outside += 1;
            }
        } else {
            assert!(!inside);
            assert_eq!(t.linear, d.velocity);
            for i in 0..3 {
                assert_eq!(t.covariance[i * 7], d.velocity_covariance[i * 4]);
                assert!(t.covariance[i * 7] > 0.0);
            }
        }
    }
    assert_eq!(invalid_inside, w.pings);
    assert_eq!(invalid_outside, truth.sensors.dvl.dropouts);
    assert!(
        invalid_inside >= 100,
        "{invalid_inside} pings in a 20–40 s outage at 5 Hz"
    );
}

#[test]
fn dvl_outage_same_seed_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let mut logs = Vec::new();
    for (run, seed) in [(0, 9), (1, 9), (2, 10)] {
        let p = plan(&tiny_outage(seed)).unwrap();
        let path = dir.path().join(format!("log{run}.mcap"));
        let truth = write_log(&p, &path);
        let truth_path = dir.path().join(format!("truth{run}.json"));
        truth.save(&truth_path).unwrap();
        let loaded = Truth::load(&truth_path).unwrap();
        assert_eq!(loaded.motion.speed_m_s, None);
        assert_eq!(loaded.sensors.dvl.outages, truth.sensors.dvl.outages);
        // serde_json reads floats back to within an ulp, not always bit-exactly.
        for k in 0..=40 {
            let t = p.t_end * k as f64 / 40.0;
            let a = loaded.motion.trajectory.pose(t);
            let b = truth.motion.trajectory.pose(t);
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
        }
        logs.push((
            std::fs::read(&path).unwrap(),
            std::fs::read(&truth_path).unwrap(),
        ));
    }
    assert!(logs[0].0 == logs[1].0, "same seed, different log bytes");
    assert!(logs[0].1 == logs[1].1, "same seed, different truth bytes");
    assert!(logs[0].0 != logs[2].0, "different seeds, same log");
}
