//! Pose fusion against the simulator's motion and sensor models.
#[path = "support/nav.rs"]
mod nav_support;
use nav_support::run;
use uwsld::nav::fusion::{fuse, FusionConfig, Method};
use uwsld::nav::metrics::compare;

fn config(method: Method, bias_states: bool) -> FusionConfig {
    FusionConfig {
        method,
        bias_states,
        ..FusionConfig::default()
    }
}

#[test]
fn noise_free_sensors_reproduce_the_true_trajectory() {
    let r = run(3, 0.0, 35.0, true);
    for method in [Method::Dr, Method::Ekf, Method::Aekf] {
        let out = fuse(&r.inputs(&[]), &config(method, true)).unwrap();
        let e = compare(&out.track, &r.truth).unwrap();
        eprintln!(
            "{}: max {:.3e} m, final {:.3e} m over {:.3} m, {} samples",
            method.as_str(),
            e.max_error_m,
            e.final_error_m,
            e.distance_m,
            e.samples
        );
        assert!(e.samples > 3000);
        assert!(
            e.max_error_m < 1e-3,
            "{}: {}",
            method.as_str(),
            e.max_error_m
        );
        assert_eq!(out.dvl_health.rejected, 0);
    }
}

/// Realistic sensors (the design's table) with a 15 s DVL outage in a 60 s run.
fn outage_run(seed: u64) -> nav_support::Run {
    let mut r = run(seed, 0.0, 60.0, false);
    r.drop_dvl(25.0, 40.0);
    r
}

#[test]
fn bias_states_beat_no_bias_states_and_aekf_is_no_worse_than_ekf() {
    let seeds = [1u64, 2, 3, 4, 5];
    let mut wins_bias = 0;
    let mut aekf_not_worse = 0;
    for &seed in &seeds {
        let r = outage_run(seed);
        let rmse = |m: Method, b: bool| {
            let out = fuse(&r.inputs(&[]), &config(m, b)).unwrap();
            let e = compare(&out.track, &r.truth).unwrap();
            (e.position_rmse_m(), out)
        };
        let (dr, _) = rmse(Method::Dr, false);
        let (ekf9, _) = rmse(Method::Ekf, false);
        let (ekf15, out) = rmse(Method::Ekf, true);
        let (aekf15, aout) = rmse(Method::Aekf, true);
        let bg = nalgebra::Vector3::from(r.imu_truth.gyro_bias_final_rad_s);
        let ba = nalgebra::Vector3::from(r.imu_truth.accel_bias_final_m_s2);
        eprintln!(
            "seed {seed}: RMSE dr {dr:.4} ekf(9) {ekf9:.4} ekf(15) {ekf15:.4} aekf(15) {aekf15:.4} m; \
             gyro bias est {:?} true {:?}; accel bias est {:?} true {:?}; nis {:.2} / {:.2}; \
             accepted {} rejected {}",
            out.gyro_bias.as_slice(),
            bg.as_slice(),
            out.accel_bias.as_slice(),
            ba.as_slice(),
            out.stats.dvl_mean_nis,
            aout.stats.dvl_mean_nis,
            out.dvl_health.accepted,
            out.dvl_health.rejected
        );
        wins_bias += usize::from(ekf15 < ekf9);
        aekf_not_worse += usize::from(aekf15 <= ekf15 * 1.05);
    }
    assert_eq!(wins_bias, seeds.len());
    assert_eq!(aekf_not_worse, seeds.len());
}

#[test]
fn estimated_biases_approach_the_simulated_ones() {
    // Observable without images: gyro x/y (tilt shows in the DVL velocity through gravity) and
    // accelerometer z (vertical velocity). Gyro z needs the visual rotation (see below);
    // accelerometer x/y are indistinguishable from the initial tilt.
    for seed in [1u64, 2, 3] {
        let r = outage_run(seed);
        let out = fuse(&r.inputs(&[]), &config(Method::Ekf, true)).unwrap();
        let bg = nalgebra::Vector3::from(r.imu_truth.gyro_bias_final_rad_s);
        let ba = nalgebra::Vector3::from(r.imu_truth.accel_bias_final_m_s2);
        let cfg = FusionConfig::default();
        for k in 0..2 {
            let err = (out.gyro_bias[k] - bg[k]).abs();
            eprintln!(
                "seed {seed} gyro {k}: error {err:.2e} rad/s (true {:.2e})",
                bg[k]
            );
            assert!(err < 0.25 * cfg.gyro_turn_on_bias_rad_s, "{err}");
        }
        let err = (out.accel_bias.z - ba.z).abs();
        eprintln!(
            "seed {seed} accel z: error {err:.2e} m/s² (true {:.2e})",
            ba.z
        );
        assert!(err < 0.25 * cfg.accel_turn_on_bias_m_s2, "{err}");
    }
}

#[test]
fn aekf_as_written_against_the_safeguarded_rule() {
    use uwsld::nav::fusion::AdaptiveRule;
    for seed in [1u64, 2, 3] {
        let r = outage_run(seed);
        let run_rule = |rule| {
            let cfg = FusionConfig {
                adaptive_rule: rule,
                ..config(Method::Aekf, true)
            };
            let out = fuse(&r.inputs(&[]), &cfg).unwrap();
            let e = compare(&out.track, &r.truth).unwrap();
            (e.position_rmse_m(), out.stats)
        };
        let (paper, ps) = run_rule(AdaptiveRule::Paper);
        let (safe, ss) = run_rule(AdaptiveRule::Safeguarded);
        eprintln!(
            "seed {seed}: paper rule RMSE {paper:.4} m, {} indefinite of {} DVL, NIS {:.2}; \
             safeguarded {safe:.4} m, {} indefinite, NIS {:.2}",
            ps.indefinite_updates,
            r.dvl.len(),
            ps.dvl_mean_nis,
            ss.indefinite_updates,
            ss.dvl_mean_nis
        );
        assert_eq!(ss.indefinite_updates, 0);
        assert!(safe.is_finite() && paper.is_finite());
    }
}

/// Worst along-track (world x) error over sim times [a, b] s, truth in the fused world frame.
fn along_track_error(
    track: &uwsld::nav::sync::PoseTrack,
    r: &nav_support::Run,
    a: f64,
    b: f64,
) -> f64 {
    use uwsld::sim::sensors::{sim_time, stamp_ns};
    let truth = uwsld::nav::sync::PoseTrack::new(r.truth.clone());
    let (t0, _) = track.span_ns().unwrap();
    let start = truth.at(t0).unwrap();
    let (_, _, yaw) = start.orientation.euler_angles();
    let unyaw = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), -yaw);
    r.truth
        .iter()
        .filter(|p| (a..=b).contains(&sim_time(p.stamp_ns)))
        .map(|p| {
            let want = unyaw * (p.position - start.position);
            let got = track.at(p.stamp_ns).unwrap().position;
            let _ = stamp_ns;
            (got.x - want.x).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn image_aid_cuts_the_along_track_error_during_a_dvl_outage() {
    // Camera at 30 fps, a keyframe every 10 frames; σ 0.1 mm per axis on the translation and
    // 0.2 mrad on the rotation (sub-pixel tracking at 0.4 m range).
    for seed in [1u64, 2, 3] {
        let r = outage_run(seed);
        let visual = r.visual(30.0, 10, 1e-4, 2e-4, 100 + seed);
        for method in [Method::Ekf, Method::Aekf] {
            let without = fuse(&r.inputs(&[]), &config(method, true)).unwrap();
            let with = fuse(&r.inputs(&visual), &config(method, true)).unwrap();
            let e0 = along_track_error(&without.track, &r, 25.0, 40.0);
            let e1 = along_track_error(&with.track, &r, 25.0, 40.0);
            let bg = nalgebra::Vector3::from(r.imu_truth.gyro_bias_final_rad_s);
            eprintln!(
                "seed {seed} {}: max along-track error in the outage {e0:.4} m without images, \
                 {e1:.4} m with ({} used, {} rejected); gyro z bias {:.2e} vs true {:.2e}",
                method.as_str(),
                with.visual_used,
                with.visual_rejected,
                with.gyro_bias.z,
                bg.z
            );
            assert!(e1 < 0.5 * e0, "{e1} vs {e0}");
            assert!(with.visual_used > visual.len() * 9 / 10);
            // The visual rotation makes the gyro z bias observable.
            assert!(
                (with.gyro_bias.z - bg.z).abs()
                    < 0.25 * FusionConfig::default().gyro_turn_on_bias_rad_s
            );
        }
    }
}

#[test]
fn missing_streams_fall_back_with_a_warning() {
    let r = run(4, 0.0, 20.0, false);
    // No IMU: DVL-only dead reckoning.
    let mut inputs = r.inputs(&[]);
    inputs.imu = &[];
    let out = fuse(&inputs, &config(Method::Ekf, true)).unwrap();
    assert!(
        out.warnings.iter().any(|w| w.contains("DVL-only")),
        "{:?}",
        out.warnings
    );
    let e = compare(&out.track, &r.truth).unwrap();
    eprintln!(
        "DVL-only: max error {:.4} m over {:.3} m",
        e.max_error_m, e.distance_m
    );
    assert!(e.max_error_m < 0.01);
    // No DVL: IMU-only.
    let mut inputs = r.inputs(&[]);
    inputs.dvl = &[];
    let out = fuse(&inputs, &config(Method::Ekf, true)).unwrap();
    assert!(
        out.warnings.iter().any(|w| w.contains("unbounded")),
        "{:?}",
        out.warnings
    );
    assert_eq!(out.track.poses.len(), r.imu.len());
    // Every DVL ping invalid.
    let invalid: Vec<_> = r
        .dvl
        .iter()
        .map(|d| uwsld::nav::DvlSample {
            velocity: None,
            ..*d
        })
        .collect();
    let mut inputs = r.inputs(&[]);
    inputs.dvl = &invalid;
    for method in [Method::Dr, Method::Ekf] {
        let out = fuse(&inputs, &config(method, true)).unwrap();
        assert!(
            out.warnings.iter().any(|w| w.contains("every one of the")),
            "{:?}",
            out.warnings
        );
        assert_eq!(out.dvl_health.invalid, invalid.len());
        assert_eq!(out.dvl_health.accepted, 0);
        assert_eq!(out.dvl_health.outages.len(), 1);
    }
    // Neither: an error naming both.
    let mut inputs = r.inputs(&[]);
    inputs.imu = &[];
    inputs.dvl = &invalid;
    let err = fuse(&inputs, &config(Method::Ekf, true)).unwrap_err();
    assert!(
        err.to_string().contains("IMU") && err.to_string().contains("DVL"),
        "{err}"
    );
}

#[test]
fn a_slow_imu_is_named_in_a_warning() {
    let r = run(5, 0.0, 10.0, false);
    let slow: Vec<_> = r.imu.iter().step_by(10).copied().collect(); // 20 Hz
    let mut inputs = r.inputs(&[]);
    inputs.imu = &slow;
    let out = fuse(&inputs, &config(Method::Ekf, true)).unwrap();
    assert!(
        out.warnings.iter().any(|w| w.contains("IMU rate 20.0 Hz")),
        "{:?}",
        out.warnings
    );
    let out = fuse(&r.inputs(&[]), &config(Method::Ekf, true)).unwrap();
    assert!(
        !out.warnings.iter().any(|w| w.contains("IMU rate")),
        "{:?}",
        out.warnings
    );
}

#[test]
fn dvl_outage_windows_are_reported() {
    let r = outage_run(6);
    let out = fuse(&r.inputs(&[]), &config(Method::Ekf, true)).unwrap();
    let h = &out.dvl_health;
    eprintln!("outages {:?}, {:.2} s", h.outages, h.outage_s);
    // The 15 s hole (pings at 24.8 and 40.2 s on either side) plus any dropout pairs ≥ 1 s.
    let long: Vec<_> = h
        .outages
        .iter()
        .filter(|(a, b)| (b - a) > 10_000_000_000)
        .collect();
    assert_eq!(long.len(), 1);
    let (a, b) = *long[0];
    assert!((uwsld::sim::sensors::sim_time(a) - 24.8).abs() < 0.25);
    assert!((uwsld::sim::sensors::sim_time(b) - 40.2).abs() < 0.25);
    assert_eq!(h.timeline.len(), r.dvl.len());
}
