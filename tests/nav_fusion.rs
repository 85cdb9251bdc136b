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
