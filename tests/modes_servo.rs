//! The servo track's angle at a frame stamp against the simulator's true sheet angle: the
//! encoder model of `sim::sensors::servo_samples` (12-bit quantisation, σ 0.05° noise, 8 ms
//! latency) read back by `scan::ServoTrack`.
use uwsld::log::Message;
use uwsld::scan::{ServoConfig, ServoTrack};
use uwsld::sim::config::ScenarioConfig;
use uwsld::sim::sensors::{servo_samples, stamp_ns};

/// A triangle wave between ±amplitude at `rate` rad/s, starting at −amplitude.
fn triangle(amplitude: f64, rate: f64) -> impl Fn(f64) -> f64 {
    let period = 4.0 * amplitude / rate;
    move |t: f64| {
        let phase = (t / period).rem_euclid(1.0) * period;
        let rise = rate * phase - amplitude;
        if phase <= 0.5 * period {
            rise
        } else {
            amplitude - rate * (phase - 0.5 * period)
        }
    }
}

/// RMS and max error (degrees) of the track over frame stamps at 10 Hz from 1 s to `t_end` − 1 s.
fn errors(track: &ServoTrack, truth: &dyn Fn(f64) -> f64, t_end: f64) -> (f64, f64) {
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    let mut n = 0;
    let mut t = 1.0 + 0.0137;
    while t < t_end - 1.0 {
        let r = track
            .reading_at(stamp_ns(t))
            .expect("a reading inside the stream");
        let e = (r - truth(t)).to_degrees();
        sum += e * e;
        max = max.max(e.abs());
        n += 1;
        t += 0.1;
    }
    ((sum / n as f64).sqrt(), max)
}

/// The raw readings linearly interpolated to the stamp: what the local fit must beat.
fn interpolation_errors(samples: &[(i64, f64)], truth: &dyn Fn(f64) -> f64, t_end: f64) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    let mut t = 1.0 + 0.0137;
    while t < t_end - 1.0 {
        let s = stamp_ns(t);
        let i = samples.partition_point(|p| p.0 <= s);
        let (a, b) = (samples[i - 1], samples[i]);
        let f = (s - a.0) as f64 / (b.0 - a.0) as f64;
        let e = (a.1 + f * (b.1 - a.1) - truth(t)).to_degrees();
        sum += e * e;
        n += 1;
        t += 0.1;
    }
    (sum / n as f64).sqrt()
}

#[test]
fn the_local_fit_beats_interpolating_raw_readings_against_the_true_angle() {
    let servo = ScenarioConfig::pipeline_a().servo;
    let t_end = 60.0;
    let mut table = String::new();
    for rate_deg_s in [1.0f64, 4.0] {
        let truth = triangle(15f64.to_radians(), rate_deg_s.to_radians());
        let msgs = servo_samples(&servo, &truth, 0.0, t_end, 5);
        let samples: Vec<(i64, f64)> = msgs
            .iter()
            .map(|m| (m.header.stamp_ns, m.position[0]))
            .collect();
        let messages: Vec<Message> = msgs.into_iter().map(Message::JointState).collect();
        let raw = interpolation_errors(&samples, &truth, t_end);
        table += &format!("rate {rate_deg_s}°/s: raw interpolation RMS {raw:.4}°\n");
        let mut short_rms = f64::NAN;
        for (degree, turns) in [(1, false), (1, true), (2, false)] {
            for half_window_s in [0.05, 0.1, 0.2, 0.4] {
                // The short window alone (no straight-line extension).
                let cfg = ServoConfig {
                    half_window_s,
                    straight_half_window_s: half_window_s,
                    degree,
                    turns,
                    latency_s: servo.latency_s,
                };
                let track = ServoTrack::from_messages(&messages, "/laser/joint_states", &cfg)
                    .expect("track");
                let (rms, max) = errors(&track, &truth, t_end);
                table += &format!(
                    "  degree {degree} turns {turns} ±{half_window_s:.2} s: RMS {rms:.4}°, max {max:.4}°\n"
                );
                if (degree, turns, half_window_s) == (1, true, 0.4) {
                    short_rms = rms;
                }
            }
        }
        // The defaults (the short hinged fit where the sweep turns, ±1 s lines elsewhere) at
        // the simulator's latency, which is the default's.
        assert_eq!(ServoConfig::default().latency_s, servo.latency_s);
        let track = ServoTrack::from_messages(&messages, "/s", &ServoConfig::default()).unwrap();
        let (default_rms, default_max) = errors(&track, &truth, t_end);
        table += &format!("  default: RMS {default_rms:.4}°, max {default_max:.4}°\n");
        // Without the latency the whole sweep lags by rate × 8 ms.
        let lagging = ServoTrack::from_messages(
            &messages,
            "/s",
            &ServoConfig {
                latency_s: 0.0,
                ..ServoConfig::default()
            },
        )
        .unwrap();
        let (lag_rms, _) = errors(&lagging, &truth, t_end);
        table += &format!("  default without latency: RMS {lag_rms:.4}°\n");
        assert!(
            default_rms <= 0.5 * raw
                && default_rms <= 0.9 * short_rms
                && default_rms < lag_rms
                && default_max <= 0.08,
            "rate {rate_deg_s}°/s: default fit RMS {default_rms:.4}°, max {default_max:.4}° vs \
             raw RMS {raw:.4}°, short window alone {short_rms:.4}°, no latency {lag_rms:.4}°\n{table}"
        );
    }
    eprintln!("{table}");
}
