//! `uwsld info`: per-topic rates, gaps and stamp anomalies, from header stamps.
use super::cdr;
use super::reader::LogReader;
use crate::error::Result;

/// A gap is an interval longer than this many median periods.
pub const GAP_FACTOR: f64 = 3.0;
/// How many of the largest gaps each topic lists.
pub const LARGEST_GAPS: usize = 5;

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Gap {
    /// Stamp of the message before the gap.
    pub start_ns: i64,
    pub length_s: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicSummary {
    pub topic: String,
    pub ros_type: String,
    /// Whether uwsld decodes this type (stamps of other types are MCAP log times).
    pub decoded: bool,
    pub count: u64,
    pub first_ns: Option<i64>,
    pub last_ns: Option<i64>,
    pub rate_hz: Option<f64>,
    pub median_period_s: Option<f64>,
    pub max_gap_s: Option<f64>,
    /// Intervals longer than `GAP_FACTOR` x the median period.
    pub gap_count: u64,
    pub largest_gaps: Vec<Gap>,
    /// Stamps earlier than the one before them (in log-time order).
    pub out_of_order: u64,
    /// Stamps equal to the one before them.
    pub duplicates: u64,
    /// Messages whose header could not be decoded (their log time was used).
    pub undecodable: u64,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LogSummary {
    pub path: String,
    pub size_bytes: u64,
    pub message_count: u64,
    pub start_ns: Option<i64>,
    pub end_ns: Option<i64>,
    pub duration_s: f64,
    pub topics: Vec<TopicSummary>,
    /// Set when the log is truncated or corrupt: where reading stopped.
    pub damage: Option<String>,
}

fn stats(t: &mut TopicSummary, stamps: &[i64]) {
    t.count = stamps.len() as u64;
    t.first_ns = stamps.iter().copied().min();
    t.last_ns = stamps.iter().copied().max();
    if stamps.len() < 2 {
        return;
    }
    let diffs: Vec<i64> = stamps
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .collect();
    t.out_of_order = diffs.iter().filter(|&&d| d < 0).count() as u64;
    t.duplicates = diffs.iter().filter(|&&d| d == 0).count() as u64;
    if let (Some(a), Some(b)) = (t.first_ns, t.last_ns) {
        if b > a {
            t.rate_hz = Some((stamps.len() - 1) as f64 / ((b - a) as f64 * 1e-9));
        }
    }
    let mut pos: Vec<i64> = diffs.iter().copied().filter(|&d| d > 0).collect();
    if pos.is_empty() {
        return;
    }
    pos.sort_unstable();
    let median = pos[pos.len() / 2] as f64 * 1e-9;
    t.median_period_s = Some(median);
    t.max_gap_s = pos.last().map(|&d| d as f64 * 1e-9);
    let mut gaps: Vec<Gap> = stamps
        .windows(2)
        .filter(|w| (w[1].saturating_sub(w[0])) as f64 * 1e-9 > GAP_FACTOR * median)
        .map(|w| Gap {
            start_ns: w[0],
            length_s: (w[1] - w[0]) as f64 * 1e-9,
        })
        .collect();
    t.gap_count = gaps.len() as u64;
    gaps.sort_by(|a, b| {
        b.length_s
            .total_cmp(&a.length_s)
            .then(a.start_ns.cmp(&b.start_ns))
    });
    gaps.truncate(LARGEST_GAPS);
    t.largest_gaps = gaps;
}

impl LogReader {
    /// Scans every message once, decoding only headers, and summarises each topic.
    pub fn summary(&self) -> Result<LogSummary> {
        let mut per: Vec<(TopicSummary, Vec<i64>)> = self
            .topics()
            .iter()
            .map(|t| {
                (
                    TopicSummary {
                        topic: t.topic.clone(),
                        ros_type: t.ros_type.clone(),
                        decoded: t.kind.is_some(),
                        count: 0,
                        first_ns: None,
                        last_ns: None,
                        rate_hz: None,
                        median_period_s: None,
                        max_gap_s: None,
                        gap_count: 0,
                        largest_gaps: Vec::new(),
                        out_of_order: 0,
                        duplicates: 0,
                        undecodable: 0,
                    },
                    Vec::with_capacity(t.message_count.min(1 << 24) as usize),
                )
            })
            .collect();
        let mut damage = None;
        for item in self.raw_all() {
            let raw = match item {
                Ok(r) => r,
                Err(e) => {
                    damage = Some(e.to_string());
                    break;
                }
            };
            let Some(c) = self.channel(raw.channel) else {
                continue;
            };
            let Some(slot) = self.topics().iter().position(|t| {
                t.topic == c.topic
                    && t.ros_type == c.schema_name
                    && t.channel_ids.contains(&raw.channel)
            }) else {
                continue;
            };
            let log_time = i64::try_from(raw.log_time).unwrap_or(i64::MAX);
            let stamp = if c.kind.is_some() {
                match cdr::decode_header(raw.data()) {
                    Ok(h) if h.stamp_ns != 0 => h.stamp_ns,
                    Ok(_) => log_time,
                    Err(_) => {
                        per[slot].0.undecodable += 1;
                        log_time
                    }
                }
            } else {
                log_time
            };
            per[slot].1.push(stamp);
        }
        let mut topics = Vec::with_capacity(per.len());
        for (mut t, stamps) in per {
            stats(&mut t, &stamps);
            topics.push(t);
        }
        let start_ns = topics.iter().filter_map(|t| t.first_ns).min();
        let end_ns = topics.iter().filter_map(|t| t.last_ns).max();
        let duration_s = match (start_ns, end_ns) {
            (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
            _ => 0.0,
        };
        Ok(LogSummary {
            path: self.path().display().to_string(),
            size_bytes: self.file_size(),
            message_count: topics.iter().map(|t| t.count).sum(),
            start_ns,
            end_ns,
            duration_s,
            topics,
            damage,
        })
    }
}
