//! The servo's angle feedback (`sensor_msgs/msg/JointState`) as a track that gives the reading
//! at any stamp: the light plane of a rotating laser is chosen per camera frame from it.
//!
//! The encoder's readings are quantised (12 bits: 0.088°) and noisy (σ ≈ 0.05°), so the value
//! at a frame stamp comes from a least-squares polynomial fitted to the readings around it, not
//! from the two nearest readings: at 50 Hz a ±0.2 s linear fit averages ~21 readings and cuts
//! the per-reading error (≈ 0.056° with quantisation) about 4.5-fold, while a constant-rate
//! sweep, the servo's usual motion, is fitted without bias.
use crate::error::{Error, Result};
use crate::log::{LogReader, Message, MessageKind};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// The joint name the simulator and the vehicle's driver give the laser servo.
pub const SERVO_JOINT: &str = "laser_servo";

/// How the reading at a stamp is estimated from the readings around it.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoConfig {
    /// Readings within this many seconds either side of a stamp enter its fit where the sweep
    /// turns or rests inside [`Self::straight_half_window_s`]. Default 0.4 s:
    /// `tests/modes_servo.rs` measured the error against the simulator's true angle on
    /// triangle sweeps at 1 and 4°/s for 0.05–0.4 s; with turns on, 0.4 s gave the lowest RMS
    /// (0.010° and 0.011°; raw interpolation: 0.044° and 0.054°).
    pub half_window_s: f64,
    /// The longest half-window of a straight-line fit: windows of 2, 4, 8… × `half_window_s`
    /// up to this one are tried, and the longest whose readings still lie on one line (no
    /// turn or rest the hinge test can see) gives the reading; the longer average cuts the
    /// encoder's noise and quantisation by √(window ratio). Default 3.2 s: on block-rotation
    /// (1.2°/s, one pass, 8 ms latency, `examples/servo_check.rs`) the frames' sheet-angle
    /// error was 0.0091° RMS with the short window alone, 0.0079° up to 0.8 s, 0.0069° up to
    /// 1.6 s, 0.0063° up to 3.2 s and 0.0062° beyond (the rest is the frames near the pass's
    /// start and end, which fall back to the short hinged fit). Set it to `half_window_s` to
    /// fit in the short window only.
    pub straight_half_window_s: f64,
    /// Degree of the local polynomial: 1 (line) or 2 (parabola). Default 1: a sweep at constant
    /// rate is a line, and a line's value at the window centre carries the least noise; 2 only
    /// pays where the sweep turns.
    pub degree: usize,
    /// With degree 1: let the fit turn (a hinge at one reading) where the sweep reverses inside
    /// the window. Default true: a triangle sweep's turnaround otherwise biases the frames
    /// within a window of it by up to a quarter of the window's sweep.
    pub turns: bool,
    /// The encoder reports the angle this long after it held, s: a frame at stamp t uses the
    /// reading at t + latency. A datasheet figure of the servo (`calib.json` does not carry it;
    /// `uwsld reconstruct --servo-latency-ms`). Default 8 ms, the design's servo (DESIGN.md
    /// sensor table). Ignoring it lags every frame's sheet by rate × latency: 0.0096° at
    /// 1.2°/s, which the ~11° triangulation angle at 0.45 m turns into ~0.4 mm of height;
    /// on block-rotation the frames' mean angle error went from −0.0078° (0) to +0.0017° (8 ms).
    pub latency_s: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        ServoConfig {
            half_window_s: 0.4,
            straight_half_window_s: 3.2,
            degree: 1,
            turns: true,
            latency_s: 8e-3,
        }
    }
}

/// Health of the servo stream after decoding.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ServoReport {
    pub topic: String,
    /// Readings kept.
    pub messages: usize,
    /// Messages without a position or with a NaN/inf reading: skipped.
    pub invalid: usize,
    /// Messages that repeated an earlier stamp: dropped (the first kept).
    pub duplicates: usize,
    /// Messages whose stamp was earlier than the one before them (then sorted).
    pub out_of_order: usize,
    /// Lowest and highest reading, rad.
    pub min_rad: f64,
    pub max_rad: f64,
}

/// Servo readings in stamp order (servo clock = IMU clock).
#[derive(Debug, Clone)]
pub struct ServoTrack {
    stamps_ns: Vec<i64>,
    readings_rad: Vec<f64>,
    cfg: ServoConfig,
    pub report: ServoReport,
}

impl ServoTrack {
    /// The track of `(stamp ns, reading rad)` pairs in any order; non-finite readings are
    /// skipped, repeated stamps dropped, and both counted in `report`.
    pub fn new(samples: Vec<(i64, f64)>, topic: &str, cfg: &ServoConfig) -> Result<ServoTrack> {
        if !(cfg.half_window_s.is_finite() && cfg.half_window_s > 0.0) {
            return Err(Error::Usage(format!(
                "servo fit half-window must be a positive number of seconds, got {}",
                cfg.half_window_s
            )));
        }
        if !(1..=2).contains(&cfg.degree) {
            return Err(Error::Usage(format!(
                "servo fit degree must be 1 or 2, got {}",
                cfg.degree
            )));
        }
        if !cfg.straight_half_window_s.is_finite() {
            return Err(Error::Usage(format!(
                "servo straight-fit half-window must be a number of seconds, got {}",
                cfg.straight_half_window_s
            )));
        }
        if !cfg.latency_s.is_finite() {
            return Err(Error::Usage("servo latency must be finite".into()));
        }
        let mut report = ServoReport {
            topic: topic.to_string(),
            ..Default::default()
        };
        let before = samples.len();
        let mut samples: Vec<(i64, f64)> =
            samples.into_iter().filter(|s| s.1.is_finite()).collect();
        report.invalid = before - samples.len();
        (report.out_of_order, report.duplicates) =
            crate::nav::sync::sort_unique_by_stamp(&mut samples);
        report.messages = samples.len();
        report.min_rad = samples.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
        report.max_rad = samples
            .iter()
            .map(|s| s.1)
            .fold(f64::NEG_INFINITY, f64::max);
        let (stamps_ns, readings_rad) = samples.into_iter().unzip();
        Ok(ServoTrack {
            stamps_ns,
            readings_rad,
            cfg: cfg.clone(),
            report,
        })
    }

    /// The track of JointState messages (other kinds are ignored): `position` of the joint
    /// named [`SERVO_JOINT`] when the message names it, else `position[0]`. A message without
    /// that position counts as invalid.
    pub fn from_messages(messages: &[Message], topic: &str, cfg: &ServoConfig) -> Result<Self> {
        let mut samples = Vec::with_capacity(messages.len());
        let mut missing = 0usize;
        for m in messages {
            let Message::JointState(js) = m else { continue };
            let index = js.name.iter().position(|n| n == SERVO_JOINT).unwrap_or(0);
            match js.position.get(index) {
                Some(&r) => samples.push((js.header.stamp_ns, r)),
                None => missing += 1,
            }
        }
        let mut track = ServoTrack::new(samples, topic, cfg)?;
        track.report.invalid += missing;
        Ok(track)
    }

    /// Readings kept.
    pub fn len(&self) -> usize {
        self.stamps_ns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.stamps_ns.is_empty()
    }

    /// Highest minus lowest reading, rad (0 for an empty track).
    pub fn span_rad(&self) -> f64 {
        if self.is_empty() {
            0.0
        } else {
            self.report.max_rad - self.report.min_rad
        }
    }

    /// The reading at servo-clock stamp `stamp_ns` (the latency already added): the local
    /// polynomial fit's value there. None when the window around the stamp holds too few
    /// readings to fit (outside the stream, or in a gap of it).
    pub fn reading_at(&self, stamp_ns: i64) -> Option<f64> {
        let t = stamp_ns as f64 + self.cfg.latency_s * 1e9;
        // The short window decides whether there is a reading at all: a long window would
        // bridge a gap in the stream with readings from both sides of it.
        let short = self.window_fit(t, self.cfg.half_window_s)?;
        if self.cfg.degree == 1 {
            // Doubling windows from twice the short one up to the longest: the last one whose
            // readings still lie on a line gives the reading (the turn test is one-sided, so
            // a bend anywhere in a window stops the growth there).
            let mut straight = None;
            let mut half = 2.0 * self.cfg.half_window_s;
            while half <= self.cfg.straight_half_window_s * (1.0 + 1e-9) {
                match self.window_fit(t, half) {
                    Some(fit) if !fit.turns() => straight = Some(fit.line),
                    _ => break,
                }
                half *= 2.0;
            }
            if let Some(line) = straight {
                return Some(line);
            }
        }
        Some(match short.hinge {
            Some((value, _)) if self.cfg.turns && short.turns() => value,
            _ => short.line,
        })
    }

    /// The fit of the readings within `half_s` of servo-clock time `t` (ns): the line's (or
    /// with degree 2 the parabola's) value at `t` and, for degree 1, the best one-hinge fit's.
    /// None when the window holds too few readings or none on one side of `t`.
    fn window_fit(&self, t: f64, half_s: f64) -> Option<WindowFit> {
        let half_ns = half_s * 1e9;
        let lo = self
            .stamps_ns
            .partition_point(|&s| (s as f64) < t - half_ns);
        let hi = self
            .stamps_ns
            .partition_point(|&s| (s as f64) <= t + half_ns);
        let window = lo..hi;
        // A fit needs one reading more than its unknowns, and readings on both sides of the
        // stamp, or it extrapolates past the end of the stream.
        let unknowns = self.cfg.degree + 1;
        if window.len() < unknowns + 1 {
            return None;
        }
        let first = self.stamps_ns[lo] as f64;
        let last = self.stamps_ns[hi - 1] as f64;
        let step = (last - first) / (window.len() - 1) as f64;
        if first > t + step || last < t - step {
            return None;
        }
        let xs: Vec<f64> = window
            .clone()
            .map(|i| (self.stamps_ns[i] as f64 - t) / half_ns)
            .collect();
        let ys = &self.readings_rad[window];
        if self.cfg.degree == 2 {
            let (c, _) = fit(&xs, ys, 3, |x| [1.0, x, x * x])?;
            return Some(WindowFit {
                line: c[0],
                hinge: None,
            });
        }
        let (line, line_rss) = fit(&xs, ys, 2, |x| [1.0, x, 0.0])?;
        // A sweep that reverses inside the window bends the line fit by up to a quarter of the
        // window's sweep; a hinge (a line whose slope changes at one reading) fits the turn.
        let mut best: Option<(f64, f64)> = None;
        let candidates = xs.get(2..xs.len().saturating_sub(2)).unwrap_or(&[]);
        // At most ~MAX_HINGES candidates: a long window's turn is found to within a few
        // readings either way, and the search stays linear in the window's length.
        let stride = candidates.len().div_ceil(MAX_HINGES).max(1);
        for &h in candidates.iter().step_by(stride) {
            if let Some((c, rss)) = fit(&xs, ys, 3, |x| [1.0, x, (x - h).max(0.0)]) {
                if best.is_none_or(|(_, b)| rss < b) {
                    // The hinge's value at the stamp (x = 0).
                    best = Some((c[0] + c[2] * (-h).max(0.0), rss));
                }
            }
        }
        let hinge = match best {
            Some((value, rss)) if xs.len() > 4 => {
                let dof = (xs.len() - 4) as f64;
                Some((value, (line_rss - rss) / (rss / dof).max(1e-30)))
            }
            _ => None,
        };
        Some(WindowFit {
            line: line[0],
            hinge,
        })
    }

    /// The servo stream of a log: the explicit topic (`--topic-servo`) or the one JointState
    /// topic. None when the log has no JointState topic and none was named; an error when the
    /// named topic is missing or not JointState, or the stream holds no usable reading.
    pub fn read(
        reader: &LogReader,
        topic: Option<&str>,
        cfg: &ServoConfig,
    ) -> Result<Option<Self>> {
        let Some(info) = reader.find_topic(MessageKind::JointState, topic)? else {
            return Ok(None);
        };
        let topic = info.topic.clone();
        let mut messages = Vec::new();
        let mut stream_error = None;
        for item in reader.messages(&[topic.as_str()]) {
            match item {
                Ok(item) => messages.push(item.msg),
                Err(e) => {
                    stream_error = Some(e);
                    break;
                }
            }
        }
        let track = ServoTrack::from_messages(&messages, &topic, cfg)?;
        if track.is_empty() {
            let why = match stream_error {
                Some(e) => format!("unreadable ({e})"),
                None if messages.is_empty() => "holds no messages".to_string(),
                None => format!(
                    "holds {} messages but no finite servo reading in position[]",
                    messages.len()
                ),
            };
            return Err(Error::input(
                reader.path(),
                format!("servo topic {topic} {why}"),
            ));
        }
        Ok(Some(track))
    }
}

/// Hinge positions tried per window (evenly spread over its readings).
const MAX_HINGES: usize = 40;

/// One window's fits at its stamp.
struct WindowFit {
    line: f64,
    /// The best hinge's value and its gain: the drop in residual sum over the hinge's residual
    /// variance.
    hinge: Option<(f64, f64)>,
}

impl WindowFit {
    /// Whether the sweep turns (or rests) inside the window: the hinge explains the readings
    /// far better than noise could (HINGE_GAIN).
    fn turns(&self) -> bool {
        self.hinge.is_some_and(|(_, gain)| gain > HINGE_GAIN)
    }
}

/// How much better than a line a hinge must fit (residual-sum drop over the hinge's residual
/// variance) to be believed. The drop of the best of ~37 candidate hinges on noise alone is a
/// maximum of that many χ²(1)-like terms, rarely above 15; 20 keeps straight stretches straight
/// (`tests/modes_servo.rs`: the hinged fit's RMS equals the line's where the sweep is straight).
const HINGE_GAIN: f64 = 20.0;

/// Least squares of `ys` on the first `k` (2 or 3) functions `basis` gives at `xs`: the
/// coefficients (unused ones 0) and the residual sum of squares.
fn fit(
    xs: &[f64],
    ys: &[f64],
    k: usize,
    basis: impl Fn(f64) -> [f64; 3],
) -> Option<([f64; 3], f64)> {
    // Readings are centred on their mean so the residual sum keeps its precision.
    let mean = ys.iter().sum::<f64>() / ys.len().max(1) as f64;
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for (&x, &y) in xs.iter().zip(ys) {
        let row = Vector3::from(basis(x));
        ata += row * row.transpose();
        atb += row * (y - mean);
    }
    let c: Vector3<f64> = if k == 2 {
        let c2 = ata
            .fixed_view::<2, 2>(0, 0)
            .into_owned()
            .lu()
            .solve(&atb.fixed_rows::<2>(0).into_owned())?;
        Vector3::new(c2[0], c2[1], 0.0)
    } else {
        ata.lu().solve(&atb)?
    };
    let rss = xs
        .iter()
        .zip(ys)
        .map(|(&x, &y)| (y - mean - c.dot(&Vector3::from(basis(x)))).powi(2))
        .sum::<f64>();
    let coefficients = [c[0] + mean, c[1], c[2]];
    coefficients
        .iter()
        .all(|v| v.is_finite())
        .then_some((coefficients, rss))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(rate_rad_s: f64, hz: f64, n: usize) -> Vec<(i64, f64)> {
        (0..n)
            .map(|k| {
                let t = k as f64 / hz;
                ((t * 1e9) as i64, 0.1 + rate_rad_s * t)
            })
            .collect()
    }

    #[test]
    fn a_linear_sweep_is_recovered_exactly_between_readings() {
        for degree in [1, 2] {
            let cfg = ServoConfig {
                degree,
                latency_s: 0.0,
                ..ServoConfig::default()
            };
            let track = ServoTrack::new(ramp(0.05, 50.0, 200), "/s", &cfg).unwrap();
            for t in [0.5, 1.013, 2.5, 3.99] {
                let r = track.reading_at((t * 1e9) as i64).unwrap();
                assert!(
                    (r - (0.1 + 0.05 * t)).abs() < 1e-9,
                    "degree {degree} t {t}: {r}"
                );
            }
        }
    }

    #[test]
    fn the_latency_shifts_the_reading_by_the_sweep_over_it() {
        let track = ServoTrack::new(ramp(0.05, 50.0, 400), "/s", &ServoConfig::default()).unwrap();
        let latency = ServoConfig::default().latency_s;
        for t in [1.0, 3.37, 6.0] {
            let r = track.reading_at((t * 1e9) as i64).unwrap();
            assert!(
                (r - (0.1 + 0.05 * (t + latency))).abs() < 1e-9,
                "t {t}: {r}"
            );
        }
    }

    #[test]
    fn stamps_beyond_the_stream_or_in_a_gap_have_no_reading() {
        let mut s = ramp(0.05, 50.0, 100);
        // A 1 s gap from 1.0 to 2.0 s.
        s.retain(|&(t, _)| !(1_000_000_000..2_000_000_000).contains(&t));
        s.extend(
            ramp(0.05, 50.0, 150)
                .into_iter()
                .filter(|&(t, _)| t >= 2_000_000_000),
        );
        let track = ServoTrack::new(s, "/s", &ServoConfig::default()).unwrap();
        assert!(track.reading_at(-300_000_000).is_none());
        assert!(track.reading_at(1_500_000_000).is_none());
        assert!(track.reading_at(3_300_000_000).is_none());
        assert!(track.reading_at(500_000_000).is_some());
        assert!(track.reading_at(2_500_000_000).is_some());
    }

    #[test]
    fn bad_readings_are_skipped_and_counted() {
        let mut s = ramp(0.05, 50.0, 50);
        s.push((s[10].0, 9.0)); // a duplicate stamp: the first in log order is kept
        s.push((5, f64::NAN));
        s.swap(3, 4);
        let track = ServoTrack::new(s, "/s", &ServoConfig::default()).unwrap();
        assert_eq!(track.report.invalid, 1);
        assert_eq!(track.report.duplicates, 1);
        assert_eq!(track.report.out_of_order, 2);
        assert_eq!(track.len(), 50);
        assert!(track.report.max_rad < 1.0);
    }

    #[test]
    fn joint_state_messages_without_a_position_count_as_invalid() {
        use crate::log::msg::{Header, JointStateMsg};
        let msg = |stamp_ns: i64, name: Vec<&str>, position: Vec<f64>| {
            Message::JointState(JointStateMsg {
                header: Header {
                    stamp_ns,
                    frame_id: String::new(),
                },
                name: name.into_iter().map(String::from).collect(),
                position,
                velocity: vec![],
                effort: vec![],
            })
        };
        let messages = vec![
            msg(0, vec!["laser_servo"], vec![0.5]),
            msg(20_000_000, vec![], vec![]),
            msg(40_000_000, vec!["other", "laser_servo"], vec![7.0, 0.6]),
        ];
        let track = ServoTrack::from_messages(&messages, "/s", &ServoConfig::default()).unwrap();
        assert_eq!(track.report.invalid, 1);
        assert_eq!(track.len(), 2);
        assert_eq!((track.report.min_rad, track.report.max_rad), (0.5, 0.6));
    }

    #[test]
    fn unusable_fit_settings_are_refused() {
        for cfg in [
            ServoConfig {
                degree: 3,
                ..ServoConfig::default()
            },
            ServoConfig {
                half_window_s: 0.0,
                ..ServoConfig::default()
            },
        ] {
            assert!(matches!(
                ServoTrack::new(ramp(0.0, 50.0, 10), "/s", &cfg),
                Err(Error::Usage(_))
            ));
        }
    }
}
