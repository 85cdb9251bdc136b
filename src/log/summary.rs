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
    pub type_name: String,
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
                        type_name: t.type_name.clone(),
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
                    && t.type_name == c.schema_name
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

fn stamp_text(ns: Option<i64>) -> String {
    match ns {
        Some(ns) => format!(
            "{}.{:09} s",
            ns.div_euclid(1_000_000_000),
            ns.rem_euclid(1_000_000_000)
        ),
        None => "-".into(),
    }
}

fn size_text(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u < UNITS.len() - 1 {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

impl LogSummary {
    /// Human-readable form, in the spirit of `ros2 bag info`.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "File:      {}", self.path);
        let _ = writeln!(s, "Size:      {}", size_text(self.size_bytes));
        let _ = writeln!(s, "Duration:  {:.3} s", self.duration_s);
        let _ = writeln!(s, "Start:     {}", stamp_text(self.start_ns));
        let _ = writeln!(s, "End:       {}", stamp_text(self.end_ns));
        let _ = writeln!(s, "Messages:  {}", self.message_count);
        if self.message_count == 0 {
            let _ = writeln!(s, "The log holds no messages.");
        }
        let _ = writeln!(s, "Topics:");
        let w = self.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
        let tw = self
            .topics
            .iter()
            .map(|t| t.type_name.len())
            .max()
            .unwrap_or(0);
        for t in &self.topics {
            let rate = t.rate_hz.map_or("-".into(), |r| format!("{r:.2} Hz"));
            let period = t
                .median_period_s
                .map_or("-".into(), |p| format!("{:.2} ms", p * 1e3));
            let max_gap = t.max_gap_s.map_or("-".into(), |g| format!("{g:.3} s"));
            let _ = writeln!(
                s,
                "  {:<w$}  {:<tw$}  {:>7} msgs  {:>11}  median period {:>9}  max interval {:>9}  gaps {}",
                t.topic,
                if t.type_name.is_empty() { "(no schema)" } else { &t.type_name },
                t.count,
                rate,
                period,
                max_gap,
                t.gap_count,
            );
            for g in &t.largest_gaps {
                let _ = writeln!(
                    s,
                    "  {:<w$}    gap of {:.3} s after {}",
                    "",
                    g.length_s,
                    stamp_text(Some(g.start_ns))
                );
            }
            if t.out_of_order > 0 || t.duplicates > 0 {
                let _ = writeln!(
                    s,
                    "  {:<w$}    {} stamps out of order, {} duplicated",
                    "", t.out_of_order, t.duplicates
                );
            }
            if t.undecodable > 0 {
                let _ = writeln!(
                    s,
                    "  {:<w$}    {} headers could not be decoded (log time used)",
                    "", t.undecodable
                );
            }
            if !t.decoded {
                let _ = writeln!(
                    s,
                    "  {:<w$}    type not used by uwsld; times are MCAP log times",
                    ""
                );
            }
        }
        if let Some(d) = &self.damage {
            let _ = writeln!(s, "Warning: {d}");
        }
        s
    }
}
