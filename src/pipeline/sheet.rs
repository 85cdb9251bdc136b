//! Which light plane each frame is triangulated with, and which imaging mode the log calls for
//! (paper section 6): a fixed sheet, or the servo's sheet at the frame's reading (eqs. 13–14
//! through `LaserCalib::plane_at`).
use super::Mode;
use crate::calib::LaserCalib;
use crate::error::{Error, Result};
use crate::scan::ServoTrack;
use std::path::Path;

/// The sheet of every frame.
pub(crate) enum SheetSource<'a> {
    /// A fixed laser (or a servo that never moved and no axis to turn by).
    Fixed([f64; 4]),
    /// The calibrated sheet turned to the servo reading at the frame's stamp.
    Servo {
        laser: &'a LaserCalib,
        track: &'a ServoTrack,
        /// Camera stamp + this = servo (IMU) clock.
        offset_ns: i64,
        /// Readings outside this interval are not triangulated (calibrated range widened by
        /// the margin); None when the calibration does not state its range.
        accepted_rad: Option<[f64; 2]>,
    },
}

/// Why a frame got no sheet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum NoSheet {
    /// No servo readings around the frame's stamp (before or after the stream, or in a gap).
    NoReading,
    /// The reading lies outside the calibrated range by more than the margin.
    OutOfRange(f64),
}

impl SheetSource<'_> {
    /// The light plane (camera frame) at a camera stamp.
    pub fn plane_at(&self, camera_stamp_ns: i64) -> std::result::Result<[f64; 4], NoSheet> {
        match self {
            SheetSource::Fixed(p) => Ok(*p),
            SheetSource::Servo {
                laser,
                track,
                offset_ns,
                accepted_rad,
            } => {
                let r = track
                    .reading_at(camera_stamp_ns + offset_ns)
                    .ok_or(NoSheet::NoReading)?;
                if let Some([lo, hi]) = accepted_rad {
                    if r < *lo || r > *hi {
                        return Err(NoSheet::OutOfRange(r));
                    }
                }
                Ok(laser.plane_at(r))
            }
        }
    }

    /// Whether the sheet follows the servo.
    pub fn is_servo(&self) -> bool {
        matches!(self, SheetSource::Servo { .. })
    }
}

/// What `--mode auto` saw and what it chose.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeChoice {
    /// Never `Mode::Auto`.
    pub mode: Mode,
    pub reason: String,
}

/// The evidence the mode is chosen from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ModeEvidence {
    /// Highest minus lowest servo reading over the log; None without servo data.
    pub servo_span_rad: Option<f64>,
    /// How far the platform moved over the log (the image-free fusion), m; None when a known
    /// speed is given (the platform moves by definition) or there is no navigation.
    pub displacement_m: Option<f64>,
    pub speed_given: bool,
}

/// Picks the imaging mode. `requested` other than Auto is kept, but checked against the data:
/// a rotating mode without servo data is an input error naming the log.
pub(crate) fn choose_mode(
    requested: Mode,
    e: ModeEvidence,
    servo_moving_rad: f64,
    platform_moving_m: f64,
    log: &Path,
) -> Result<ModeChoice> {
    let servo_moves = e.servo_span_rad.is_some_and(|s| s > servo_moving_rad);
    let servo_text = match e.servo_span_rad {
        None => "the log has no servo (JointState) stream".to_string(),
        Some(s) => format!(
            "the servo readings span {:.2}° ({} the {:.2}° that counts as moving)",
            s.to_degrees(),
            if servo_moves { "above" } else { "within" },
            servo_moving_rad.to_degrees()
        ),
    };
    let platform_moves = e.speed_given || e.displacement_m.is_some_and(|d| d > platform_moving_m);
    let platform_text = match (e.speed_given, e.displacement_m) {
        (true, _) => "a uniform speed is given".to_string(),
        (false, Some(d)) => format!(
            "the image-free fusion moves the platform {:.1} mm ({} the {:.1} mm that counts as \
             moving)",
            d * 1e3,
            if platform_moves { "above" } else { "within" },
            platform_moving_m * 1e3
        ),
        (false, None) => "no navigation data: the platform is taken as stationary".to_string(),
    };
    let needs_servo = |mode: Mode| -> Result<()> {
        if e.servo_span_rad.is_none() {
            return Err(Error::input(
                log,
                format!(
                    "--mode {} needs the servo's angle feedback (sensor_msgs/msg/JointState, \
                     e.g. /laser/joint_states; name it with --topic-servo): {servo_text}",
                    mode.name()
                ),
            ));
        }
        Ok(())
    };
    match requested {
        Mode::Auto => {
            let mode = match (servo_moves, platform_moves) {
                (true, true) => Mode::TranslationRotation,
                (true, false) => Mode::Rotation,
                (false, _) => Mode::Translation,
            };
            Ok(ModeChoice {
                mode,
                reason: format!("auto: {servo_text}; {platform_text}"),
            })
        }
        Mode::Rotation | Mode::TranslationRotation => {
            needs_servo(requested)?;
            Ok(ModeChoice {
                mode: requested,
                reason: format!("requested; {servo_text}; {platform_text}"),
            })
        }
        Mode::Translation => Ok(ModeChoice {
            mode: requested,
            reason: format!("requested; {servo_text}; {platform_text}"),
        }),
    }
}

/// The sheet source for a chosen mode: the servo-turned sheet whenever the calibration has an
/// axis (a fixed reading in translation mode is still the sheet at that reading), the fixed
/// plane otherwise. Errors name `laser.axis` when a rotating mode meets a calibration without
/// one, and the servo topic when an axis meets a log without servo data.
pub(crate) fn sheet_source<'a>(
    mode: Mode,
    laser: &'a LaserCalib,
    servo: Option<&'a ServoTrack>,
    offset_ns: i64,
    range_margin_rad: f64,
    calib_path: &Path,
    log: &Path,
) -> Result<SheetSource<'a>> {
    let rotating = matches!(mode, Mode::Rotation | Mode::TranslationRotation);
    match (&laser.axis, servo) {
        (None, _) if rotating => Err(Error::input(
            calib_path,
            format!(
                "field `laser.axis`: missing, but {} mode turns the sheet about the servo axis; \
                 calibrate the laser at several servo angles (angles.csv or a JointState \
                 calibration log)",
                mode.name()
            ),
        )),
        (None, _) => Ok(SheetSource::Fixed(laser.plane)),
        (Some(_), None) => Err(Error::input(
            log,
            "the calibration's laser has a rotation axis (`laser.axis`) but the log has no \
             servo stream (sensor_msgs/msg/JointState): the sheet's angle is unknown; name the \
             topic with --topic-servo",
        )),
        (Some(_), Some(track)) => Ok(SheetSource::Servo {
            laser,
            track,
            offset_ns,
            accepted_rad: laser
                .calibrated_range_rad
                .map(|[lo, hi]| [lo - range_margin_rad, hi + range_margin_rad]),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::Axis;
    use crate::scan::ServoConfig;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    fn evidence(span_deg: Option<f64>, moved_mm: Option<f64>, speed: bool) -> ModeEvidence {
        ModeEvidence {
            servo_span_rad: span_deg.map(|d| d * DEG),
            displacement_m: moved_mm.map(|d| d * 1e-3),
            speed_given: speed,
        }
    }

    fn auto(e: ModeEvidence) -> Mode {
        choose_mode(Mode::Auto, e, DEG, 0.02, Path::new("log.mcap"))
            .unwrap()
            .mode
    }

    #[test]
    fn auto_picks_the_mode_from_what_moves() {
        assert_eq!(auto(evidence(Some(40.0), Some(1.0), false)), Mode::Rotation);
        assert_eq!(
            auto(evidence(Some(40.0), Some(250.0), false)),
            Mode::TranslationRotation
        );
        assert_eq!(
            auto(evidence(Some(40.0), None, true)),
            Mode::TranslationRotation
        );
        assert_eq!(
            auto(evidence(Some(0.3), Some(250.0), false)),
            Mode::Translation
        );
        assert_eq!(auto(evidence(None, Some(250.0), false)), Mode::Translation);
        assert_eq!(auto(evidence(None, None, true)), Mode::Translation);
    }

    #[test]
    fn the_reason_names_the_evidence() {
        let c = choose_mode(
            Mode::Auto,
            evidence(Some(40.0), Some(1.0), false),
            DEG,
            0.02,
            Path::new("x"),
        )
        .unwrap();
        assert!(c.reason.contains("40.00°"), "{}", c.reason);
        assert!(c.reason.contains("1.0 mm"), "{}", c.reason);
    }

    #[test]
    fn rotating_modes_without_servo_data_are_input_errors() {
        for m in [Mode::Rotation, Mode::TranslationRotation] {
            let e = choose_mode(
                m,
                evidence(None, None, false),
                DEG,
                0.02,
                Path::new("a.mcap"),
            )
            .unwrap_err();
            assert!(matches!(e, Error::Input { .. }), "{e}");
            assert!(e.to_string().contains("JointState"), "{e}");
        }
    }

    fn laser(axis: bool) -> LaserCalib {
        LaserCalib {
            plane: [0.0, -0.5f64.sin(), 0.5f64.cos(), -0.3],
            axis: axis.then_some(Axis {
                point: [0.0, 0.1, 0.0],
                direction: [1.0, 0.0, 0.0],
            }),
            angle_offset_rad: 0.0,
            calibrated_range_rad: Some([-0.2, 0.2]),
        }
    }

    #[test]
    fn a_rotating_mode_without_an_axis_names_laser_axis() {
        let l = laser(false);
        let e = sheet_source(
            Mode::Rotation,
            &l,
            None,
            0,
            0.01,
            Path::new("calib.json"),
            Path::new("log"),
        )
        .err()
        .expect("error");
        assert!(e.to_string().contains("laser.axis"), "{e}");
    }

    #[test]
    fn frames_get_the_sheet_at_their_reading_or_a_reason() {
        let l = laser(true);
        // A sweep at 0.1 rad/s from −0.3 rad, stamped from 1 s on the servo clock.
        let samples: Vec<(i64, f64)> = (0..300)
            .map(|k| (1_000_000_000 + k * 20_000_000, -0.3 + 0.1 * k as f64 * 0.02))
            .collect();
        // No latency: this checks the lookup; the latency shift has its own test in scan::servo.
        let cfg = ServoConfig {
            latency_s: 0.0,
            ..ServoConfig::default()
        };
        let track = ServoTrack::new(samples, "/s", &cfg).unwrap();
        let src = sheet_source(
            Mode::Rotation,
            &l,
            Some(&track),
            500_000_000,
            0.01,
            Path::new("c"),
            Path::new("l"),
        )
        .unwrap();
        // Camera 2.5 s + 0.5 s offset = servo 3.0 s: reading −0.3 + 0.2 = −0.1.
        let p = src.plane_at(2_500_000_000).unwrap();
        let want = l.plane_at(-0.1);
        assert!(
            p.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
            "{p:?}"
        );
        // Servo 1.6 s: reading −0.24, outside [−0.2, 0.2] by more than the 0.01 margin.
        match src.plane_at(1_100_000_000) {
            Err(NoSheet::OutOfRange(r)) => assert!((r + 0.24).abs() < 1e-9, "{r}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(src.plane_at(9_000_000_000), Err(NoSheet::NoReading));
    }
}
