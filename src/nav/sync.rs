//! Time synchronisation: decode the IMU, DVL and ground-truth streams into sample types on their
//! header stamps, report each stream's health (rate, jitter, gaps, duplicates, order), match
//! stamps of two streams, and interpolate a pose track at any stamp.
use crate::log::Message;
use crate::nav::types::{DvlSample, ImuSample, Pose};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// A gap is an interval longer than this many median intervals.
pub const GAP_FACTOR: f64 = 3.0;

/// Poses in stamp order, interpolated between samples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoseTrack {
    pub poses: Vec<Pose>,
}

impl PoseTrack {
    /// Sorts by stamp and drops repeated stamps, so `at` can bisect.
    pub fn new(mut poses: Vec<Pose>) -> Self {
        poses.sort_by_key(|p| p.stamp_ns);
        poses.dedup_by_key(|p| p.stamp_ns);
        PoseTrack { poses }
    }

    /// Pose at `stamp_ns`: position and velocity linear, attitude SLERP between the two
    /// neighbouring poses; None outside [first, last].
    pub fn at(&self, stamp_ns: i64) -> Option<Pose> {
        let (first, last) = self.span_ns()?;
        if stamp_ns < first || stamp_ns > last {
            return None;
        }
        let i = self.poses.partition_point(|p| p.stamp_ns <= stamp_ns);
        let a = &self.poses[i - 1];
        if a.stamp_ns == stamp_ns || i == self.poses.len() {
            return Some(*a);
        }
        let b = &self.poses[i];
        let s = (stamp_ns - a.stamp_ns) as f64 / (b.stamp_ns - a.stamp_ns) as f64;
        Some(Pose {
            stamp_ns,
            position: a.position.lerp(&b.position, s),
            orientation: a
                .orientation
                .try_slerp(&b.orientation, s, 1e-12)
                .unwrap_or(a.orientation),
            velocity: a.velocity.lerp(&b.velocity, s),
        })
    }

    /// First and last stamps, None when the track is empty.
    pub fn span_ns(&self) -> Option<(i64, i64)> {
        Some((self.poses.first()?.stamp_ns, self.poses.last()?.stamp_ns))
    }
}

/// Health of one sensor stream after decoding.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StreamReport {
    pub topic: String,
    /// Samples kept (valid or not) after dropping duplicates.
    pub count: usize,
    /// 1 / median interval, Hz (0 with fewer than two samples).
    pub rate_hz: f64,
    /// Standard deviation of the intervals, s.
    pub jitter_s: f64,
    /// Intervals longer than [`GAP_FACTOR`] median intervals: (start, end) stamps, ns.
    pub gaps: Vec<(i64, i64)>,
    /// Samples that repeated an earlier stamp and were dropped.
    pub duplicates: usize,
    /// Samples whose stamp was earlier than the one before them in the log (then sorted).
    pub out_of_order: usize,
    /// Samples the message marks invalid or that hold NaN/inf (IMU: skipped; DVL: kept as
    /// invalid pings).
    pub invalid: usize,
}

/// Sorts `(stamp, value)` pairs by stamp and drops repeated stamps, keeping the first in log
/// order; returns how many were out of order and how many were dropped as duplicates.
pub(crate) fn sort_unique_by_stamp<T>(items: &mut Vec<(i64, T)>) -> (usize, usize) {
    let out_of_order = items.windows(2).filter(|w| w[1].0 < w[0].0).count();
    // A stable sort keeps the first of equal stamps first, which dedup then keeps.
    items.sort_by_key(|it| it.0);
    let before = items.len();
    items.dedup_by_key(|it| it.0);
    (out_of_order, before - items.len())
}

/// Sorts `(stamp, value)` pairs, drops repeated stamps (keeping the first in log order) and
/// fills the order, duplicate, rate, jitter and gap fields of `report`.
fn order_and_measure<T>(mut items: Vec<(i64, T)>, report: &mut StreamReport) -> Vec<(i64, T)> {
    (report.out_of_order, report.duplicates) = sort_unique_by_stamp(&mut items);
    report.count = items.len();
    let dts: Vec<f64> = items
        .windows(2)
        .map(|w| (w[1].0 - w[0].0) as f64 * 1e-9)
        .collect();
    if !dts.is_empty() {
        let mut sorted = dts.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        report.rate_hz = if median > 0.0 { 1.0 / median } else { 0.0 };
        let mean = dts.iter().sum::<f64>() / dts.len() as f64;
        report.jitter_s =
            (dts.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / dts.len() as f64).sqrt();
        report.gaps = items
            .windows(2)
            .zip(&dts)
            .filter(|(_, &dt)| dt > GAP_FACTOR * median)
            .map(|(w, _)| (w[0].0, w[1].0))
            .collect();
    }
    items
}

/// IMU samples of `sensor_msgs/msg/Imu` messages (other types are ignored), sorted by stamp;
/// samples with a NaN or infinite rate or force are skipped and counted as invalid.
pub fn imu_from_messages(messages: &[Message], topic: &str) -> (Vec<ImuSample>, StreamReport) {
    let mut report = StreamReport {
        topic: topic.to_string(),
        ..Default::default()
    };
    let mut items = Vec::new();
    for m in messages {
        let Message::Imu(imu) = m else { continue };
        let gyro = Vector3::from(imu.angular_velocity);
        let accel = Vector3::from(imu.linear_acceleration);
        if !(gyro.iter().chain(accel.iter()).all(|c| c.is_finite())) {
            report.invalid += 1;
            continue;
        }
        items.push((imu.header.stamp_ns, (gyro, accel)));
    }
    let samples = order_and_measure(items, &mut report)
        .into_iter()
        .map(|(stamp_ns, (gyro, accel))| ImuSample {
            stamp_ns,
            gyro,
            accel,
        })
        .collect();
    (samples, report)
}

/// Velocity and reported σ of a DVL ping; None when the message marks it invalid.
fn dvl_ping(
    velocity: [f64; 3],
    cov0: f64,
    good_beams: Option<u8>,
) -> Option<(Vector3<f64>, Option<f64>)> {
    let v = Vector3::from(velocity);
    let valid = v.iter().all(|c| c.is_finite())
        && !cov0.is_nan()
        && cov0 >= 0.0
        && good_beams.is_none_or(|b| b > 0);
    valid.then(|| (v, (cov0 > 0.0 && cov0.is_finite()).then(|| cov0.sqrt())))
}

/// DVL pings of `marine_acoustic_msgs/msg/Dvl` and `TwistWithCovarianceStamped` messages,
/// sorted by stamp. Invalid pings (NaN velocity, covariance[0] < 0, no good beams) are kept
/// with `velocity: None` so the health timeline shows them, and counted.
pub fn dvl_from_messages(messages: &[Message], topic: &str) -> (Vec<DvlSample>, StreamReport) {
    let mut report = StreamReport {
        topic: topic.to_string(),
        ..Default::default()
    };
    let mut items = Vec::new();
    for m in messages {
        let (stamp, ping) = match m {
            Message::Dvl(d) => (
                d.header.stamp_ns,
                dvl_ping(d.velocity, d.velocity_covariance[0], Some(d.num_good_beams)),
            ),
            Message::TwistCov(t) => (t.header.stamp_ns, dvl_ping(t.linear, t.covariance[0], None)),
            _ => continue,
        };
        items.push((stamp, ping));
    }
    let samples: Vec<DvlSample> = order_and_measure(items, &mut report)
        .into_iter()
        .map(|(stamp_ns, ping)| DvlSample {
            stamp_ns,
            velocity: ping.map(|p| p.0),
            sigma_m_s: ping.and_then(|p| p.1),
        })
        .collect();
    report.invalid = samples.iter().filter(|s| s.velocity.is_none()).count();
    (samples, report)
}

/// Ground-truth poses (`geometry_msgs/msg/PoseStamped`), sorted, repeated stamps dropped, with
/// the velocity by central differences (one-sided at the ends). Non-finite poses are skipped.
pub fn poses_from_messages(messages: &[Message]) -> Vec<Pose> {
    let mut poses: Vec<Pose> = messages
        .iter()
        .filter_map(|m| {
            let Message::Pose(p) = m else { return None };
            let [x, y, z, w] = p.orientation;
            let q = nalgebra::Quaternion::new(w, x, y, z);
            let position = Vector3::from(p.position);
            let finite = position.iter().all(|c| c.is_finite())
                && q.coords.iter().all(|c| c.is_finite())
                && q.norm() > 1e-9;
            finite.then(|| Pose {
                stamp_ns: p.header.stamp_ns,
                position,
                orientation: UnitQuaternion::from_quaternion(q),
                velocity: Vector3::zeros(),
            })
        })
        .collect();
    poses.sort_by_key(|p| p.stamp_ns);
    poses.dedup_by_key(|p| p.stamp_ns);
    let n = poses.len();
    for i in 0..n {
        let a = i.saturating_sub(1);
        let b = (i + 1).min(n - 1);
        if b > a {
            let dt = (poses[b].stamp_ns - poses[a].stamp_ns) as f64 * 1e-9;
            poses[i].velocity = (poses[b].position - poses[a].position) / dt;
        }
    }
    poses
}

/// For each query stamp, the index of the nearest reference stamp when it is within
/// `threshold_ns` (the paper's matching-interval search), else None. `reference` need not be
/// sorted; ties go to the earlier stamp.
pub fn match_stamps(query: &[i64], reference: &[i64], threshold_ns: i64) -> Vec<Option<usize>> {
    let mut order: Vec<usize> = (0..reference.len()).collect();
    order.sort_by_key(|&i| (reference[i], i));
    let sorted: Vec<i64> = order.iter().map(|&i| reference[i]).collect();
    query
        .iter()
        .map(|&q| {
            let j = sorted.partition_point(|&r| r < q);
            let mut best: Option<(i64, usize)> = None;
            for k in [j.wrapping_sub(1), j] {
                if let Some(&r) = sorted.get(k) {
                    let d = (r - q).abs();
                    if d <= threshold_ns && best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, k));
                    }
                }
            }
            best.map(|(_, k)| order[k])
        })
        .collect()
}

/// How many query stamps found no reference stamp within the threshold.
pub fn unmatched(matches: &[Option<usize>]) -> usize {
    matches.iter().filter(|m| m.is_none()).count()
}
