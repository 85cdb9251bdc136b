//! The laser views of a calibration log. A log has no file names to say which frames show the
//! stripe, so a frame is a laser view when it carries a stripe on the board: the frame before
//! it shows the board at the same pose (its laser-off twin), and the difference of the two
//! holds a stripe inside the board's corner grid. Its servo reading is a robust mean of the
//! JointState stream around the pair.
use super::{stripe_pixels_on_board, LaserPlaneConfig};
use crate::calib::detect::{detect_board, BoardSpec, DetectConfig, DetectOutcome};
use crate::calib::intrinsics::ViewObservations;
use crate::calib::views::{LaserView, ServoStream, View};

/// Every default of finding laser views in a log, in one place.
#[derive(Debug, Clone)]
pub struct LogLaserConfig {
    /// The frame before a frame is its laser-off twin when the board corners found in both
    /// lie within this of their place in the other (median), px. Default 1.5 px: a board held
    /// still moves its corners by the detector's noise (a tenth of a pixel), a board moved by
    /// hand between frames by many pixels.
    pub twin_max_corner_px: f64,
    /// Readings within this of the pair's mid-time count towards the view's reading, s
    /// (camera stamp + `time_offset_camera_imu_s` is servo time). Default 0.4 s: the servo
    /// rests through the second around a calibration view, and the window keeps a margin of
    /// 0.1 s from its start and its end.
    pub reading_half_window_s: f64,
    /// Fewer finite readings than this in the window and the view has no reading (it is not
    /// used). Default 5 (a tenth of a second at 50 Hz).
    pub min_readings: usize,
    /// Readings farther than this many robust sigmas from the window's median are left out of
    /// the mean. Default 3.
    pub reading_outlier_sigma: f64,
}

impl Default for LogLaserConfig {
    fn default() -> Self {
        LogLaserConfig {
            twin_max_corner_px: 1.5,
            reading_half_window_s: 0.4,
            min_readings: 5,
            reading_outlier_sigma: 3.0,
        }
    }
}

/// What [`find_laser_views`] found.
#[derive(Debug, Clone, Default)]
pub struct LogLaserViews {
    /// Each laser-on frame with its twin and, when the log has a servo stream, its reading.
    pub views: Vec<LaserView>,
    /// Indices (into the frames) of the laser-on frames: the stripe spoils their corners, so
    /// they are no board views for the intrinsics. Twins stay board views.
    pub laser_frames: Vec<usize>,
    pub warnings: Vec<String>,
}

/// Median corner displacement between two detections of the board, px, over the corners both
/// found (the stripe spoils the corners under it, by up to ten pixels on the simulated session,
/// but they are a minority); None when they share fewer than half of the smaller set.
fn corner_shift_px(a: &ViewObservations, b: &ViewObservations) -> Option<f64> {
    let mut shifts: Vec<f64> = a
        .object
        .iter()
        .zip(&a.image)
        .filter_map(|(oa, pa)| {
            let k = b.object.iter().position(|ob| ob == oa)?;
            let pb = b.image[k];
            Some((pa[0] - pb[0]).hypot(pa[1] - pb[1]))
        })
        .collect();
    let shared = shifts.len();
    if shared < 4 || 2 * shared < a.object.len().min(b.object.len()) {
        return None;
    }
    let mid = shared / 2;
    Some(*shifts.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// The reading around `t_ns` (servo time): the mean of the finite readings within the window
/// after those beyond `reading_outlier_sigma` robust sigmas of their median are dropped, with
/// the spread (max − min) of those kept; None with fewer than `min_readings`.
fn reading_at(servo: &ServoStream, t_ns: i64, cfg: &LogLaserConfig) -> Option<(f64, f64)> {
    let half = (cfg.reading_half_window_s * 1e9) as i64;
    let mut inside: Vec<f64> = servo
        .samples
        .iter()
        .filter(|(s, _)| (s - t_ns).abs() <= half)
        .map(|&(_, r)| r)
        .collect();
    if inside.len() < cfg.min_readings.max(1) {
        return None;
    }
    let mid = inside.len() / 2;
    let median = *inside.select_nth_unstable_by(mid, f64::total_cmp).1;
    let mut dev: Vec<f64> = inside.iter().map(|r| (r - median).abs()).collect();
    let mad = *dev.select_nth_unstable_by(mid, f64::total_cmp).1;
    // An encoder at rest gives most readings on one step, so the MAD can be 0 while the
    // neighbouring steps carry the sub-step part of the angle: the limit never falls below
    // that many encoder steps (the smallest gap between distinct readings).
    let mut levels = inside.clone();
    levels.sort_by(f64::total_cmp);
    let step = levels
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    let step = if step.is_finite() { step } else { 0.0 };
    let limit = (cfg.reading_outlier_sigma * (1.4826 * mad).max(step)).max(1e-9);
    let kept: Vec<f64> = inside
        .into_iter()
        .filter(|r| (r - median).abs() <= limit)
        .collect();
    let mean = kept.iter().sum::<f64>() / kept.len() as f64;
    let spread = kept.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - kept.iter().copied().fold(f64::INFINITY, f64::min);
    Some((mean, spread))
}

/// Find the laser views among a log's frames (in log order). `boards[i]` is frame i's board
/// detection (None when not found). `time_offset_s` turns camera stamps into servo time.
pub fn find_laser_views(
    frames: &[View],
    boards: &[Option<&ViewObservations>],
    spec: &BoardSpec,
    detect_cfg: &DetectConfig,
    servo: Option<&ServoStream>,
    time_offset_s: f64,
    cfg: &LaserPlaneConfig,
) -> crate::error::Result<LogLaserViews> {
    let mut found = LogLaserViews::default();
    let mut i = 1;
    while i < frames.len() {
        let (Some(Some(off)), Some(Some(on))) = (boards.get(i - 1), boards.get(i)) else {
            i += 1;
            continue;
        };
        let same_pose = corner_shift_px(off, on).is_some_and(|d| d <= cfg.log.twin_max_corner_px);
        if !same_pose {
            i += 1;
            continue;
        }
        let DetectOutcome::Found(detection) = detect_board(&frames[i - 1].image, spec, detect_cfg)
        else {
            i += 1;
            continue;
        };
        let view = LaserView {
            stripe: frames[i].clone(),
            board: Some(frames[i - 1].clone()),
            reading_rad: None,
        };
        let stripe = stripe_pixels_on_board(&view, &detection, spec, cfg).unwrap_or_default();
        if stripe.len() < cfg.min_points_per_view {
            i += 1;
            continue;
        }
        found.laser_frames.push(i);
        found.views.push(view);
        // A laser-on frame is no twin of the next one.
        i += 2;
    }
    let Some(servo) = servo else {
        return Ok(found);
    };
    if servo.skipped > 0 {
        found.warnings.push(format!(
            "{} JointState message(s) on {} had no finite position[0] and were skipped",
            servo.skipped, servo.topic
        ));
    }
    let offset_ns = (time_offset_s * 1e9).round() as i64;
    let mut kept = Vec::with_capacity(found.views.len());
    let mut kept_frames = Vec::with_capacity(found.views.len());
    for (mut view, &frame) in std::mem::take(&mut found.views)
        .into_iter()
        .zip(&found.laser_frames)
    {
        let stamps = (
            view.board.as_ref().and_then(|b| b.stamp_ns),
            view.stripe.stamp_ns,
        );
        let mid = match stamps {
            (Some(a), Some(b)) => a + (b - a) / 2,
            (None, Some(b)) => b,
            _ => {
                found.warnings.push(format!(
                    "laser view {} has no stamp: not used",
                    view.stripe.name
                ));
                continue;
            }
        };
        match reading_at(servo, mid + offset_ns, &cfg.log) {
            Some((reading, spread)) => {
                if spread > cfg.same_reading_rad {
                    found.warnings.push(format!(
                        "laser view {}: the servo readings on {} spread over {:.2}° around it \
                         (the servo moved); their robust mean {:.4} rad is used",
                        view.stripe.name,
                        servo.topic,
                        spread.to_degrees(),
                        reading
                    ));
                }
                view.reading_rad = Some(reading);
                kept.push(view);
                kept_frames.push(frame);
            }
            None => found.warnings.push(format!(
                "laser view {} skipped: fewer than {} finite readings on {} within {} s of it",
                view.stripe.name, cfg.log.min_readings, servo.topic, cfg.log.reading_half_window_s
            )),
        }
    }
    if kept.is_empty() && !found.laser_frames.is_empty() {
        return Err(crate::error::Error::input(
            &servo.topic,
            format!(
                "none of the {} laser view(s) found in the log has {} or more finite servo                  readings within {} s of it on this JointState topic ({} message(s) read, {}                  without a finite position[0])",
                found.laser_frames.len(),
                cfg.log.min_readings,
                cfg.log.reading_half_window_s,
                servo.samples.len() + servo.skipped,
                servo.skipped
            ),
        ));
    }
    found.views = kept;
    found.laser_frames = kept_frames;
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(samples: Vec<(i64, f64)>) -> ServoStream {
        ServoStream {
            topic: "/laser/joint_states".into(),
            samples,
            skipped: 0,
        }
    }

    #[test]
    fn the_reading_is_a_robust_mean_inside_the_window() {
        // 50 Hz at 0.2 rad with an alternating ±1 mrad dither, one wild reading, and the servo
        // elsewhere outside the window.
        let mut samples: Vec<(i64, f64)> = (0..100)
            .map(|k| {
                let t = k as i64 * 20_000_000;
                let r = if (t - 1_000_000_000).abs() <= 500_000_000 {
                    0.2 + if k % 2 == 0 { 1e-3 } else { -1e-3 }
                } else {
                    0.5
                };
                (t, r)
            })
            .collect();
        samples[50].1 = 3.0;
        let cfg = LogLaserConfig::default();
        let (r, spread) = reading_at(&stream(samples.clone()), 1_000_000_000, &cfg).unwrap();
        assert!((r - 0.2).abs() < 1e-4, "reading {r}");
        assert!(spread <= 2e-3 + 1e-12, "spread {spread}");
        // Quantised at rest: 70 % on one step, the rest on the next; the mean keeps both.
        let step = std::f64::consts::TAU / 4096.0;
        let quantised: Vec<(i64, f64)> = (0..50)
            .map(|k| (k as i64 * 20_000_000, if k % 10 < 7 { 0.0 } else { step }))
            .collect();
        let (r, _) = reading_at(&stream(quantised), 500_000_000, &cfg).unwrap();
        assert!((r - 0.3 * step).abs() < 0.05 * step, "reading {r}");
        // Too few readings in the window: no reading.
        let sparse: Vec<(i64, f64)> = samples.into_iter().step_by(20).collect();
        assert!(reading_at(&stream(sparse), 1_000_000_000, &cfg).is_none());
    }

    #[test]
    fn corner_shift_needs_shared_corners() {
        let obs = |dx: f64, n: usize| ViewObservations {
            name: "v".into(),
            object: (0..n).map(|k| [k as f64 * 0.02, 0.0, 0.0]).collect(),
            image: (0..n)
                .map(|k| [100.0 + 20.0 * k as f64 + dx, 50.0])
                .collect(),
        };
        let shift = corner_shift_px(&obs(0.0, 10), &obs(0.3, 10)).unwrap();
        assert!((shift - 0.3).abs() < 1e-12);
        // Corners spoiled by the stripe (a minority) do not count.
        let mut spoiled = obs(0.3, 10);
        spoiled.image[4][1] += 9.0;
        spoiled.image[5][1] -= 6.0;
        let shift = corner_shift_px(&obs(0.0, 10), &spoiled).unwrap();
        assert!((shift - 0.3).abs() < 1e-12);
        assert!(corner_shift_px(&obs(0.0, 10), &obs(0.0, 3)).is_none());
    }
}
